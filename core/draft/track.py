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


AXIS_W = {"foot": (1.0, 1.0, 1.0), "palm": (0.1, 0.0, 1.0)}  # palms: normal (z) first


def _rot_err(cur: np.ndarray, tgt: np.ndarray, w) -> np.ndarray:
    """Small-angle rotation (world) taking `cur`'s weighted axes onto `tgt`'s (both 3x3):
    feet keep their full orientation, palms their normal (and loosely their x axis), as the
    keyframe IK does."""
    return 0.5 * sum(w[i] * np.cross(cur[:, i], tgt[:, i]) for i in range(3))


def correct_frame(
    m: mujoco.MjModel,
    d: mujoco.MjData,
    tab: LimbTable,
    q: np.ndarray,
    targets: dict[str, tuple[np.ndarray, np.ndarray]],
) -> tuple[np.ndarray, float]:
    """Damped least squares on each targeted limb's own 6 hinges (limbs are independent given
    the root and trunk). targets: limb -> (position (3,), rotation (3, 3)).
    Returns (corrected qpos, worst position error m)."""
    q = q.copy()
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    for limb, (pos, _) in targets.items():
        # a knee that must move its foot must start off full extension to bend the right way
        off = np.linalg.norm(pos - d.site_xpos[tab.site_id[limb]])
        if limb.endswith("foot") and off > TOL_M:
            a = tab.qadr[limb][3]
            q[a] = max(q[a], KNEE_MIN_RAD)
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    worst = 0.0
    for _ in range(MAX_ITERS):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        worst = 0.0
        for limb, (pos, rot) in targets.items():
            s = tab.site_id[limb]
            e_p = pos - d.site_xpos[s]
            e_r = _rot_err(d.site_xmat[s].reshape(3, 3), rot, AXIS_W[limb[2:]])
            worst = max(worst, float(np.linalg.norm(e_p)))
            mujoco.mj_jacSite(m, d, jp, jr, s)
            cols = tab.dadr[limb]
            jac = np.vstack([jp[:, cols], ROT_WEIGHT_M * jr[:, cols]])
            err = np.concatenate([e_p, ROT_WEIGHT_M * e_r])
            dq = jac.T @ np.linalg.solve(jac @ jac.T + DAMPING * np.eye(6), err)
            a = tab.qadr[limb]
            q[a] = np.clip(q[a] + dq, tab.lo[limb], tab.hi[limb])
        if worst < TOL_M:
            break
    return q, worst
