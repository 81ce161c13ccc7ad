"""Module A entry point: `make_draft(sim) -> Draft` (paper §2.1, Algorithm 1)."""

from __future__ import annotations

import dataclasses
import time

import mujoco
import numpy as np

from core.draft.balance import balance, smooth
from core.draft.diagnostics import diagnostics
from core.draft.facts import KP, body_facts, goal_pose, object_pose0, scene_boxes
from core.draft.fk import fk_model
from core.draft.footsteps import plan_steps
from core.draft.frames import rz
from core.draft.keyframes import Keyframer, hinge_ranges_rad, ik_geometry
from core.draft.plan import Infeasible, check_reach, task_plan
from core.draft.profiles import minjerk
from core.draft.schedule import phase_gates, relative_transforms
from core.draft.solve_keys import solve_keyframes, world_qpos
from core.draft.stages import STAGES, HorizonTooShort, plan_stages
from core.draft.timeline import RETREAT_SHARES, box_shift, build_timeline, hold_where_grasped
from core.draft.track import ROOT_W, ROOT_Z_SHARE, correct_frame, limb_table
from core.draft.types import Draft

UNTARGETED_DECAY = 0.9  # per frame
COLLISION_INFEASIBLE_M = 0.01  # body-scene penetration that makes a draft infeasible
BALANCE_PAST_PICKUP_S = 0.3  # the COM-over-support pass runs until this long into the carry
PELVIS_Z_SMOOTH_S = 0.1  # sigma of the pelvis height's smoothing (lowered_pelvis_height)
PELVIS_Z_RAMP_S = 0.3  # ... blended in from the carry's start over this long


def _infeasible(sim, t, reason: str, goal, goal_quat, diag: dict) -> Draft:
    m = sim.mj_model
    k = len(t)
    return Draft(
        t_s=t, qpos=np.repeat(sim.qpos_stand[None], k, 0), qvel=np.zeros((k, m.nv)),
        contacts=np.zeros((k, len(KP))), gates=np.zeros((k, len(KP))),
        t_rel_pos=np.zeros((k, len(KP), 3)), t_rel_quat=np.tile([1.0, 0, 0, 0], (k, len(KP), 1)),
        stage_names=STAGES, stage_bounds_s=np.linspace(0, t[-1], len(STAGES) + 1),
        events={}, goal_pos=goal, goal_quat=goal_quat, feasible=False, reason=reason,
        diagnostics=diag,
    )  # fmt: skip


def _qvel(m: mujoco.MjModel, qpos: np.ndarray, dt: float) -> np.ndarray:
    """Central differences on the configuration manifold (one-sided at the ends)."""
    k = len(qpos)
    v = np.zeros((k, m.nv))
    for i in range(k):
        a, b = max(i - 1, 0), min(i + 1, k - 1)
        mujoco.mj_differentiatePos(m, v[i], (b - a) * dt, qpos[a], qpos[b])
    return v


def _correct_all(
    sim, tl, root_shift=None, root_free=None, root_z=None
) -> tuple[np.ndarray, np.ndarray]:
    """World qpos per frame: nominal pose in the moving stance frame, object on its path, limbs
    corrected onto planted feet / grasping palms, each frame warm-started from the previous
    frame's correction (so the limb solution does not jump between IK branches). Without
    `root_shift` the correction may also shift the pelvis; with it (K, 3) the pelvis is the
    nominal one plus that shift and only the limbs move, except by `root_free` (K,) in [0, 1]
    (the weight of the pelvis in the correction, 1 = as without a shift). With `root_z` (K,)
    the pelvis height is that, and the legs alone reach the feet.
    Returns (qpos (K, nq), worst limb position error per frame (K,))."""
    m = sim.mj_model
    d = mujoco.MjData(m)
    tab = limb_table(sim, hinge_ranges_rad(sim))
    foot_rot = body_facts_rot(sim)
    out = np.empty((len(tl.x_local), m.nq))
    errs = np.zeros(len(tl.x_local))
    a = sim.object_qpos_adr
    prev_delta = np.zeros(m.nq)
    limb_adr = np.concatenate([[0, 1, 2], *tab.qadr.values()])  # root translation + limbs
    for k, x in enumerate(tl.x_local):
        q = world_qpos(sim, tl.frame[k], x, sim.qpos_stand)
        q[a : a + 3], q[a + 3 : a + 7] = tl.box_pos[k], tl.box_quat[k]
        if root_shift is not None:
            q[0:3] += root_shift[k]
        nominal = q.copy()
        q[limb_adr] += prev_delta[limb_adr]
        if root_z is not None:
            q[2] = root_z[k]
        targets = {n: (tl.feet_pos[k, i], rz(float(tl.feet_yaw[k, i])) @ foot_rot[i], 1.0)
                   for i, n in enumerate(("l_foot", "r_foot"))}  # fmt: skip
        if tl.palm_active[k]:
            free, w = tl.palm_free[k], float(tl.palm_weight[k])
            for i, n in enumerate(("l_palm", "r_palm")):
                targets[n] = (tl.palm_pos[k, i], None if free else tl.palm_rot[k, i], w)
        for limb, adr in tab.qadr.items():  # an untargeted limb eases back to its nominal,
            if limb not in targets:  # within its joints' ranges (unclipped, a nominal moving
                # toward a limit carried the eased correction past it: the retreat's elbows
                # straightened 10 deg beyond 0 and the executed arms tripped the 5 deg check)
                q[adr] = np.clip(nominal[adr] + UNTARGETED_DECAY * prev_delta[adr],
                                 tab.lo[limb], tab.hi[limb])  # fmt: skip
        # where the balance pass shifts the pelvis only the limbs move; elsewhere (shift ~0:
        # the walk, the platform) the correction may move the pelvis too, as without the pass
        # (held at 0 everywhere, the planted feet skated 1.8 cm/s in the carry)
        root_w = ROOT_W if root_shift is None else ROOT_W * float(root_free[k])
        # in the walk the legs take the pelvis drop: its height stays (almost) the nominal's
        axes = np.array([1.0, 1.0, ROOT_Z_SHARE if tl.walk_drop_m[k] > 0 else 1.0])
        if root_z is not None:
            axes[2] = 0.0
        out[k], errs[k] = correct_frame(m, d, tab, q, targets, root_w * axes, tl.palm_roll_share)
        prev_delta = out[k] - nominal
    return out, errs


def body_facts_rot(sim) -> np.ndarray:
    d = mujoco.MjData(sim.mj_model)
    d.qpos[:] = sim.qpos_stand
    mujoco.mj_kinematics(sim.mj_model, d)
    return np.array([d.site(n).xmat.reshape(3, 3).copy() for n in KP[:2]])


def make_draft(sim, *, horizon: int | None = None) -> Draft:
    """Draft D̂ = {q̂, ξ̂, c} on [0, T] with T̂_rel and diagnostics (see docs/INTERFACES.md).

    Args:
      sim: core.model.SimModel of the variant.
      horizon: frames H (default spec.execution.horizon); T = H·dt.
    Returns:
      Draft; `feasible=False` with a planner-readable `reason` when the task cannot be drafted."""
    t_start = time.perf_counter()
    spec = sim.spec
    dt = spec.execution.dt_s
    h = spec.execution.horizon if horizon is None else horizon
    t = np.arange(h + 1) * dt
    goal, goal_quat = goal_pose(sim)
    facts = body_facts(sim)
    box0, box_quat = object_pose0(sim)
    diag: dict = {"settings": {"dt_s": dt, "horizon": h, "technique": spec.task.technique}}
    try:
        half = np.asarray(spec.object.size_m) / 2
        check_reach(sim, facts, goal, half)
        tp = task_plan(sim, facts, box0, box_quat, goal)
        goal_quat = tp.goal_quat
        speed = spec.task.transport_speed_m_s
        steps = plan_steps(tp.pick_frame, tp.place_frame, tp.foot_local, speed, sim.stature_m)
        dist = float(np.hypot(*(tp.place_frame[:2] - tp.pick_frame[:2])))
        what = (f"turning {abs(np.degrees(tp.turn_rad)):.0f} deg and walking {dist:.2f} m at "
                f"{speed:.2f} m/s")  # fmt: skip
        sp = plan_stages(0.0, steps.duration_s, h * dt, what)  # fmt: skip
        kf = Keyframer(sim, facts, scene_boxes(sim), ik_geometry(sim, facts),
                       spec.task.technique, *fk_model(sim.mj_model))  # fmt: skip
        t_ik = time.perf_counter()
        keys, info = solve_keyframes(kf, tp)
        diag["ik_s"] = time.perf_counter() - t_ik
    except (Infeasible, HorizonTooShort) as exc:
        diag["draft_s"] = time.perf_counter() - t_start
        return _infeasible(sim, t, str(exc), goal, goal_quat, diag)
    tl = build_timeline(t, sp, keys, info["grasp"], tp, steps, sim, facts, info["free_palms"])
    draft = _assemble(sim, t, tl, sp, goal, goal_quat)
    diag.update(info["keyframes"] and {"keyframes": info["keyframes"]})
    diag["gait"] = tl.gait
    diag.update(draft.diagnostics)
    diag.update(diagnostics(sim, draft, tl))
    diag["draft_s"] = time.perf_counter() - t_start
    return _collision_verdict(draft.with_diagnostics(diag))


def _collision_verdict(draft: Draft) -> Draft:
    """A draft whose body passes more than COLLISION_INFEASIBLE_M into the scene is no plan:
    feasible=False with the body part, surface, time and stage (the arrays stay for viewing)."""
    g = draft.diagnostics
    depth = -g["min_clearance_body_scene_m"]
    if depth <= COLLISION_INFEASIBLE_M:
        return draft
    part, surface = g["min_clearance_pair"].replace("_geom", "").split("/")
    t = float(draft.t_s[g["min_clearance_frame"]])
    i = int(np.searchsorted(draft.stage_bounds_s, t, side="right")) - 1
    stage = draft.stage_names[min(max(i, 0), len(draft.stage_names) - 1)]
    reason = (f"no collision-free motion found: the worker's {part} passes {100 * depth:.0f} cm "
              f"into the {surface} at t = {t:.1f} s ({stage})")  # fmt: skip
    return dataclasses.replace(draft, feasible=False, reason=reason)


def _assemble(sim, t, tl, sp, goal, goal_quat) -> Draft:
    """Corrected qpos, qvel, contact schedule, gates, T_rel and events -> a feasible Draft
    (diagnostics hold the limb-correction residuals only)."""
    dt = float(t[1] - t[0])
    # balanced over the pick-up (reach, grasp, lift: where the executed humanoid fell); at the
    # platform a pelvis shift re-corrected the held arms with 2.4 rad/s elbow jumps
    until = sp.span("carry")[0] + BALANCE_PAST_PICKUP_S
    r0, r1 = sp.span("retreat")
    again = r0 + RETREAT_SHARES[1] * (r1 - r0)  # ... and again once the hands are lowered
    qpos, track_err, bal, (shift, free) = balance(
        sim, tl, lambda *a: _correct_all(sim, tl, *a), dt, until, again
    )
    z = lowered_pelvis_height(qpos[:, 2], t, sp.span("carry")[0])
    bal["pelvis_lowered_max_m"] = float((qpos[:, 2] - z).max())
    events = {k: int(np.ceil(v / dt - 1e-9)) for k, v in tl.events_s.items()}
    k0 = events["lift_onset"]
    onset_palms = _keypoint_frames(sim, qpos[k0 : k0 + 1])[0][0, 2:4]
    tl, miss, share = hold_where_grasped(tl, t, sp, onset_palms, k0)
    bal["grip_hold_miss_m"] = np.round(miss, 4).tolist()
    qpos, track_err = _correct_all(sim, tl, shift, free, z)
    site_pos, site_mat = _keypoint_frames(sim, qpos)  # the box does not move the keypoints
    a = sim.object_qpos_adr
    qpos[:, a : a + 3] += box_shift(tl, t, sp, site_pos[:, 2:4], miss, share)
    qvel = _qvel(sim.mj_model, qpos, dt)
    frames = np.arange(len(t))
    palms_on = ((frames >= events["lift_onset"]) & (frames < events["release"])).astype(float)
    contacts = np.concatenate([tl.feet_on, np.repeat(palms_on[:, None], 2, 1)], 1)
    rel_pos, rel_quat = relative_transforms(site_pos, site_mat, qpos[:, a : a + 3],
                                            qpos[:, a + 3 : a + 7])  # fmt: skip
    track = {"limb_track_err_max_m": float(track_err.max()),
             "limb_track_err_frames_over_1mm": int(np.sum(track_err > 1e-3)),
             "balance": bal}  # fmt: skip
    return Draft(
        t_s=t, qpos=qpos, qvel=qvel, contacts=contacts, gates=phase_gates(t, contacts),
        t_rel_pos=rel_pos, t_rel_quat=rel_quat, stage_names=sp.names, stage_bounds_s=sp.bounds_s,
        events=events, goal_pos=goal, goal_quat=goal_quat, feasible=True, reason="",
        diagnostics=track,
    )  # fmt: skip


def lowered_pelvis_height(z: np.ndarray, t: np.ndarray, t0: float) -> np.ndarray:
    """The corrected pelvis height z (K,) smoothed over PELVIS_Z_SMOOTH_S and never raised,
    from t0 (the carry) on, blended in over PELVIS_Z_RAMP_S. Where the pelvis rises to stand
    over straightening legs (the walk's end) the corrected height stops within two frames as
    the knees reach full extension: knees 15.6 -> 7.7 -> 0 deg, 6,900 deg/s^2, and the executed
    stance feet slid 1.4 cm in one frame (BENCHMARKS "Where the successes' slip comes from").
    A lower pelvis is always reachable, so the knees stay bent through the corner instead."""
    sig = PELVIS_Z_SMOOTH_S / float(t[1] - t[0])
    col = z[:, None]
    low = np.minimum(smooth(np.minimum(col, smooth(col, sig)), sig), col)[:, 0]
    return z + minjerk((t - t0) / PELVIS_Z_RAMP_S) * (low - z)


def _keypoint_frames(sim, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    m = sim.mj_model
    d = mujoco.MjData(m)
    ids = sim.keypoint_site_ids
    pos = np.empty((len(qpos), len(ids), 3))
    mat = np.empty((len(qpos), len(ids), 3, 3))
    for k, q in enumerate(qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        pos[k] = d.site_xpos[ids]
        mat[k] = d.site_xmat[ids].reshape(-1, 3, 3)
    return pos, mat
