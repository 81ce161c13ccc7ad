"""Continuity and contact diagnostics of a draft (JSON-safe numbers with units in the keys)."""

from __future__ import annotations

import mujoco
import numpy as np

from core.draft.balance import zmp_outside_support
from core.draft.schedule import quat_angle_rad

DIST_MAX_M = 0.5


def _boundary_jumps(draft, sim) -> list[dict]:
    dt = float(draft.t_s[1] - draft.t_s[0])
    acc = np.diff(draft.qvel, axis=0)  # per-frame velocity change
    hinge = sim.hinge_dof_adr
    out = []
    for name, tb in zip(draft.stage_names[1:], draft.stage_bounds_s[1:-1], strict=True):
        k = round(tb / dt)
        sl = slice(max(k - 1, 0), min(k + 1, len(acc)))
        out.append({
            "stage": name, "t_s": float(tb), "frame": k,
            "joint_vel_jump_rad_s": float(np.abs(acc[sl][:, hinge]).max()),
            "root_lin_vel_jump_m_s": float(np.linalg.norm(acc[sl][:, 0:3], axis=1).max()),
            "root_ang_vel_jump_rad_s": float(np.linalg.norm(acc[sl][:, 3:6], axis=1).max()),
        })  # fmt: skip
    return out


def _clearance(sim, draft) -> dict:
    m = sim.mj_model
    d = mujoco.MjData(m)
    scene = [g for n, g in sim.geom_ids.items()
             if n in ("floor", "pickup", "platform") or n.startswith("obstacle_")]  # fmt: skip
    floor = sim.geom_ids["floor"]
    obj_body = m.body("object").id
    body_geoms = [g for g in range(m.ngeom) if 0 < m.geom_bodyid[g] < obj_body]
    foot_bodies = {sim.body_ids["l_foot"], sim.body_ids["r_foot"]}
    feet = {g for g in body_geoms if m.geom_bodyid[g] in foot_bodies}
    obj = sim.geom_ids["object_geom"]
    body_min, foot_floor_min, obj_min = np.inf, np.inf, np.inf
    worst = ("", -1)
    fromto = np.zeros(6)
    for k, q in enumerate(draft.qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for g in body_geoms:
            for s in scene:
                dist = mujoco.mj_geomDistance(m, d, g, s, DIST_MAX_M, fromto)
                if g in feet and s == floor:
                    foot_floor_min = min(foot_floor_min, dist)
                elif dist < body_min:
                    body_min, worst = dist, (f"{m.geom(g).name}/{m.geom(s).name}", k)
        for s in scene:
            obj_min = min(obj_min, mujoco.mj_geomDistance(m, d, obj, s, DIST_MAX_M, fromto))
    return {
        "min_clearance_body_scene_m": float(body_min),
        "min_clearance_pair": worst[0],
        "min_clearance_frame": int(worst[1]),
        "min_foot_floor_distance_m": float(foot_floor_min),
        "min_object_scene_distance_m": float(obj_min),
    }


def _box_sdf(p: np.ndarray, c: np.ndarray, rot: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Signed distance of points p (K, P, 3) to boxes (centre (K, 3), rotation (K, 3, 3))."""
    local = np.einsum("kji,kpj->kpi", rot, p - c[:, None, :])
    q = np.abs(local) - half
    return np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(-1), 0)


def palms_in_box(sim, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The palm sites' poses in the box frame per frame: positions (K, 2, 3) and rotations
    (K, 2, 3, 3), (l_palm, r_palm)."""
    m = sim.mj_model
    d = mujoco.MjData(m)
    a = sim.object_qpos_adr
    ids = [sim.site_ids[n] for n in ("l_palm", "r_palm")]
    pos, rot = np.empty((len(qpos), 2, 3)), np.empty((len(qpos), 2, 3, 3))
    box = np.empty(9)
    for k, q in enumerate(qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mju_quat2Mat(box, q[a + 3 : a + 7])
        b = box.reshape(3, 3)
        pos[k] = (d.site_xpos[ids] - q[a : a + 3]) @ b
        rot[k] = b.T @ d.site_xmat[ids].reshape(2, 3, 3)
    return pos, rot


def palm_roll_in_box(sim, qpos: np.ndarray, k0: int) -> tuple[np.ndarray, np.ndarray]:
    """Each palm's orientation relative to the box against its pose at frame k0 (the grasp):
    roll (deg) of its finger axis about the grip axis (the box axis nearest the palm normal at
    k0; the rotation the held box turns by in the hands) and the tilt (deg) of its normal off
    that axis. Returns ((K, 2), (K, 2)) in (l_palm, r_palm) order."""
    return _roll_tilt(palms_in_box(sim, qpos)[1], k0)


def _roll_tilt(rel: np.ndarray, k0: int) -> tuple[np.ndarray, np.ndarray]:
    """palm_roll_in_box from the palm frames in the box frame (K, 2, 3, 3)."""
    roll, tilt = np.empty((len(rel), 2)), np.empty((len(rel), 2))
    for p in range(2):
        ax = np.zeros(3)
        i = int(np.argmax(np.abs(rel[k0, p, :, 2])))
        ax[i] = np.sign(rel[k0, p, i, 2])
        f = rel[:, p, :, 1] - np.outer(rel[:, p, :, 1] @ ax, ax)  # finger axis off the grip axis
        f0 = f[k0]
        roll[:, p] = np.degrees(np.arctan2(np.cross(f0, f) @ ax, f @ f0))
        tilt[:, p] = np.degrees(np.arccos(np.clip(rel[:, p, :, 2] @ ax, -1.0, 1.0)))
    return roll, tilt


def diagnostics(sim, draft, tl) -> dict:
    """Boundary velocity jumps, foot skate while on, clearance, palm-box gap, goal error."""
    dt = float(draft.t_s[1] - draft.t_s[0])
    m = sim.mj_model
    d = mujoco.MjData(m)
    ids = sim.keypoint_site_ids
    pos = np.empty((len(draft.qpos), len(ids), 3))
    for k, q in enumerate(draft.qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        pos[k] = d.site_xpos[ids]
    speed = np.linalg.norm(np.diff(pos, axis=0), axis=-1) / dt  # (H, M)
    on = (draft.contacts[1:] > 0.5) & (draft.contacts[:-1] > 0.5)
    skate = float(np.max(np.where(on[:, :2], speed[:, :2], 0.0)))
    a = sim.object_qpos_adr
    obj = draft.qpos[:, a : a + 3]
    half = np.asarray(sim.spec.object.size_m) / 2
    rot = np.empty((len(obj), 9))
    for k, quat in enumerate(draft.qpos[:, a + 3 : a + 7]):
        mujoco.mju_quat2Mat(rot[k], quat)
    sdf = _box_sdf(pos[:, 2:4], obj, rot.reshape(-1, 3, 3), half)  # > 0 off the faces
    gap = np.maximum(sdf, 0.0)
    grasped = draft.contacts[:, 2] > 0.5
    acc = np.diff(draft.qvel[:, sim.hinge_dof_adr], axis=0)
    out = {
        "boundaries": _boundary_jumps(draft, sim),
        "max_joint_vel_change_per_frame_rad_s": float(np.abs(acc).max()),
        "max_joint_speed_rad_s": float(np.abs(draft.qvel[:, sim.hinge_dof_adr]).max()),
        "max_foot_skate_m_s": skate,
        "max_palm_box_gap_m": float(gap[grasped].max()) if grasped.any() else 0.0,
        # the held palms are targeted inside the faces (core.draft.timeline.GRIP_PENETRATION_M)
        "max_palm_box_penetration_m": float(-sdf[grasped].min()) if grasped.any() else 0.0,
        "goal_pos_err_m": float(np.linalg.norm(obj[-1] - draft.goal_pos)),
        "goal_ang_err_deg": float(
            np.degrees(quat_angle_rad(draft.qpos[-1, a + 3 : a + 7], draft.goal_quat))
        ),
    }
    k0, k1 = draft.events["lift_onset"], draft.events["release"]
    rel_pos, rel_rot = palms_in_box(sim, draft.qpos)
    roll, _ = _roll_tilt(rel_rot, k0)
    out["max_palm_roll_in_box_deg"] = float(np.abs(roll[k0:k1]).max())  # the held box stays put
    # the palm sites' slide over the held box since the grasp: 0 for a rigid grip; a palm that
    # misses its box-fixed target (an arm out of reach) slides over the face by what it misses
    slide = (rel_pos - rel_pos[k0])[k0:k1]
    out["max_palm_slide_in_box_m"] = float(np.linalg.norm(slide, axis=-1).max())
    step = np.linalg.norm(np.diff(slide, axis=0), axis=-1) / dt
    out["palm_slide_in_box_peak_m_s"] = float(step.max()) if len(step) else 0.0
    out["zmp_outside_support_max_m"] = _zmp_by_stage(sim, draft, tl, dt)
    out.update(_clearance(sim, draft))
    return out


def _zmp_by_stage(sim, draft, tl, dt: float) -> dict:
    """Per stage, the drafted ZMP's largest distance outside the planted soles (m): how far the
    draft is from a motion the ground forces alone can make (core.draft.balance.zmp)."""
    held = draft.contacts[:, 2] > 0.5
    off = zmp_outside_support(sim, draft.qpos, draft.contacts[:, :2], held, tl.frame[:, 2], dt)
    out = {}
    for i, name in enumerate(draft.stage_names):
        a, b = draft.stage_bounds_s[i], draft.stage_bounds_s[i + 1]
        v = off[(draft.t_s >= a) & (draft.t_s < b)]
        v = v[np.isfinite(v)]
        out[name] = round(float(v.max()), 4) if len(v) else 0.0
    return out
