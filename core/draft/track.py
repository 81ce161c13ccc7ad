"""Per-frame limb correction (host, MuJoCo C): keep planted feet and grasping palms exactly on
their task-space targets while the rest of the body follows the interpolated nominal pose."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

LIMB_DOFS = {
    "l_foot": ("l_hip_flex", "l_hip_abd", "l_hip_rot", "l_knee_flex", "l_ankle_flex",
               "l_ankle_inv"),
    "r_foot": ("r_hip_flex", "r_hip_abd", "r_hip_rot", "r_knee_flex", "r_ankle_flex",
               "r_ankle_inv"),
    "l_palm": ("l_shoulder_flex", "l_shoulder_abd", "l_shoulder_rot", "l_elbow_flex",
               "l_wrist_flex", "l_wrist_dev"),
    "r_palm": ("r_shoulder_flex", "r_shoulder_abd", "r_shoulder_rot", "r_elbow_flex",
               "r_wrist_flex", "r_wrist_dev"),
}  # fmt: skip
MAX_ITERS = 30
TOL_M = 2e-5
ROT_WEIGHT_M = 0.1  # 1 rad of orientation error counts as 10 cm
DAMPING = 1e-4
KNEE_MIN_RAD = 0.05
MAX_STEP = 0.1  # rad (m for the root) per iteration
ROOT_W = 0.3  # column weight of the root translation in the correction
ROOT_Z_SHARE = 0.03  # of ROOT_W for the root's height during the walk (the drafter): near-straight
# knees move a foot (almost) only horizontally, so with the full weight the least squares raised
# the pelvis instead of bending the knees and undid the walk's pelvis drop (footsteps.walk_drop_m):
# the draft walked stiff-legged 6 cm above it and dropped the pelvis 4.3 cm in 2 frames to reach
# the first straight step after the turn, the stance foot's slip peak of the executed walk


@dataclass(frozen=True)
class LimbTable:
    site_id: dict[str, int]
    qadr: dict[str, np.ndarray]
    dadr: dict[str, np.ndarray]
    lo: dict[str, np.ndarray]
    hi: dict[str, np.ndarray]


def limb_table(sim, ranges_rad: np.ndarray) -> LimbTable:
    idx = {n: i for i, n in enumerate(sim.hinge_names)}
    out: dict[str, dict] = {"site_id": {}, "qadr": {}, "dadr": {}, "lo": {}, "hi": {}}
    for limb, joints in LIMB_DOFS.items():
        j = np.array([idx[n] for n in joints])
        out["site_id"][limb] = sim.site_ids[limb]
        out["qadr"][limb] = sim.hinge_qpos_adr[j]
        out["dadr"][limb] = sim.hinge_dof_adr[j]
        out["lo"][limb], out["hi"][limb] = ranges_rad[j, 0], ranges_rad[j, 1]
    return LimbTable(**out)


# soles flat; palm normals and (keyframes.PALM_ROLL_SHARE) their roll: the held box stays square
AXIS_W = {"foot": (1.5, 1.5, 1.5), "palm": (0.3, 0.0, 1.0)}


def _rot_err(cur: np.ndarray, tgt: np.ndarray, w) -> np.ndarray:
    """Small-angle rotation (world) taking `cur`'s weighted axes onto `tgt`'s (both 3x3):
    feet keep their full orientation, palms their normal and their x axis, as the keyframe IK
    does."""
    return 0.5 * sum(w[i] * np.cross(cur[:, i], tgt[:, i]) for i in range(3))


def _blend_targets(d: mujoco.MjData, tab: LimbTable, targets: dict) -> dict:
    """(pos, rot, weight) -> (pos, rot): a target of weight w < 1 is taken w of the way from
    the site's current pose (so a limb taken over or let go moves smoothly)."""
    from scipy.spatial.transform import Rotation

    out = {}
    for limb, (pos, rot, weight) in targets.items():
        if weight >= 1.0:
            out[limb] = (pos, rot)
            continue
        s = tab.site_id[limb]
        cur_p, cur_r = d.site_xpos[s].copy(), d.site_xmat[s].reshape(3, 3).copy()
        if rot is not None:
            rel = Rotation.from_matrix(cur_r.T @ rot).as_rotvec()
            rot = cur_r @ Rotation.from_rotvec(weight * rel).as_matrix()
        out[limb] = (cur_p + weight * (pos - cur_p), rot)
    return out


def correct_frame(
    m: mujoco.MjModel,
    d: mujoco.MjData,
    tab: LimbTable,
    q: np.ndarray,
    targets: dict[str, tuple[np.ndarray, np.ndarray | None, float]],
    root_w: float | np.ndarray = ROOT_W,
    palm_roll_w: float | None = None,
) -> tuple[np.ndarray, float]:
    """Weighted damped least squares on the targeted limbs' hinges plus the root translation
    (weight ROOT_W, or (3,) per axis: the pelvis shifts, e.g. lowers, only where the limbs alone
    cannot reach), trunk and root rotation held. targets: limb -> (position (3,), rotation (3, 3)
    or None for position only, weight in [0, 1]: a target ramped in from 0 takes over gradually).
    Returns (corrected qpos, worst position error m)."""
    q = q.copy()
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    for limb, (pos, *_) in targets.items():
        # a knee that must move its foot must start off full extension to bend the right way
        off = np.linalg.norm(pos - d.site_xpos[tab.site_id[limb]])
        if limb.endswith("foot") and off > TOL_M:
            a = tab.qadr[limb][3]
            q[a] = max(q[a], KNEE_MIN_RAD)
    targets = _blend_targets(d, tab, targets)
    limbs = list(targets)
    cols = np.concatenate([[0, 1, 2], *[tab.dadr[n] for n in limbs]])
    qadr = np.concatenate([[0, 1, 2], *[tab.qadr[n] for n in limbs]])
    lo = np.concatenate([[-np.inf] * 3, *[tab.lo[n] for n in limbs]])
    hi = np.concatenate([[np.inf] * 3, *[tab.hi[n] for n in limbs]])
    w = np.ones(len(cols))
    w[:3] = root_w
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    worst = 0.0
    for _ in range(MAX_ITERS):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        worst = 0.0
        rows, errs = [], []
        for limb, (pos, rot) in targets.items():
            s = tab.site_id[limb]
            e_p = pos - d.site_xpos[s]
            if rot is None:  # position only
                e_r = np.zeros(3)
            else:
                aw = AXIS_W[limb[2:]]
                if palm_roll_w is not None and limb.endswith("palm"):
                    aw = (palm_roll_w, *aw[1:])
                e_r = _rot_err(d.site_xmat[s].reshape(3, 3), rot, aw)
            worst = max(worst, float(np.linalg.norm(e_p)))
            mujoco.mj_jacSite(m, d, jp, jr, s)
            rot_w = 0.0 if rot is None else ROT_WEIGHT_M
            rows += [jp[:, cols], rot_w * jr[:, cols]]
            errs += [e_p, rot_w * e_r]
        jac, err = np.vstack(rows), np.concatenate(errs)
        if np.abs(err).max() < TOL_M:  # orientation too: a foot left tilted would let the
            break  # solution depend on whether another target made the loop run
        jw = jac * w
        dq = w * (jw.T @ np.linalg.solve(jw @ jw.T + DAMPING * np.eye(len(err)), err))
        dq *= min(1.0, MAX_STEP / max(float(np.abs(dq).max()), 1e-12))  # no wild DLS steps
        q_new = np.clip(q[qadr] + dq, lo, hi)
        if np.abs(q_new - q[qadr]).max() < 1e-7:
            break
        q[qadr] = q_new
    return q, worst
