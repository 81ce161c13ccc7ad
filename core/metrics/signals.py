"""Per-frame physical signals of an executed rollout (pure NumPy, host side)."""

from __future__ import annotations

import numpy as np

GRAVITY_M_S2 = 9.81


def quat_to_mat(quat_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) from unit quaternions (..., 4) in MuJoCo's wxyz order."""
    q = np.asarray(quat_wxyz, dtype=float)
    q = q / np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), 1e-12)
    w, x, y, z = np.moveaxis(q, -1, 0)
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def quat_angle_deg(quat_a: np.ndarray, quat_b: np.ndarray) -> np.ndarray:
    """Angle (deg) of the relative rotation between two quaternion arrays (..., 4)."""
    a = np.asarray(quat_a, dtype=float)
    b = np.asarray(quat_b, dtype=float)
    a = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-12)
    b = b / np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), 1e-12)
    dot = np.clip(np.abs(np.sum(a * b, axis=-1)), 0.0, 1.0)
    return np.degrees(2.0 * np.arccos(dot))


def penetration_max_cm(contact_dist_m: np.ndarray) -> float:
    """Deepest penetration (cm) over all frames and contact slots; dist < 0 is penetration.

    Args:
      contact_dist_m: (T, ncon) signed contact distances as MJX reports them.
    """
    if contact_dist_m.size == 0:
        return 0.0
    return float(max(0.0, -float(np.min(contact_dist_m))) * 100.0)


def _tangential_speed(v: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """(T, M) |v| without its component along the interval's mean normal (frames k, k+1)."""
    n = 0.5 * (normal[1:] + normal[:-1])
    n = n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    v_t = v - np.sum(v * n, axis=-1, keepdims=True) * n
    return np.linalg.norm(v_t, axis=-1)


def tangential_slip_speed_m_s(
    keypoint_pos_m: np.ndarray,
    keypoint_normal: np.ndarray,
    object_pose: np.ndarray,
    on_object: np.ndarray,
    dt_s: float,
) -> np.ndarray:
    """Tangential sliding speed (m/s) of each keypoint over its contact surface, per frame.

    Ground keypoints (feet) slide relative to the world; object keypoints (palms) slide relative
    to the object's material point under them. The normal component (along the keypoint's
    contact normal) is removed.

    Args:
      keypoint_pos_m: (T+1, M, 3) keypoint site positions.
      keypoint_normal: (T+1, M, 3) unit contact normals (site z axes).
      object_pose: (T+1, 7) object position and wxyz quaternion.
      on_object: (M,) bool, True for keypoints whose contact partner is the object.
      dt_s: frame spacing.

    Returns:
      (T, M) speeds for the intervals between frames k and k+1.
    """
    p = np.asarray(keypoint_pos_m, dtype=float)
    rot = quat_to_mat(object_pose[:, 3:7])  # (T+1, 3, 3)
    rel_obj = np.einsum("tji,tmj->tmi", rot, p - object_pose[:, None, 0:3])  # object frame
    v_world = np.diff(p, axis=0) / dt_s
    v_rel = np.einsum("tij,tmj->tmi", rot[1:], np.diff(rel_obj, axis=0) / dt_s)
    v = np.where(np.asarray(on_object, bool)[None, :, None], v_rel, v_world)
    return _tangential_speed(v, keypoint_normal)


def contact_point_slip_m_s(
    contact_pos_m: np.ndarray,
    keypoint_pos_m: np.ndarray,
    keypoint_rot: np.ndarray,
    keypoint_normal: np.ndarray,
    object_pose: np.ndarray,
    on_object: np.ndarray,
    dt_s: float,
) -> np.ndarray:
    """Tangential sliding speed (m/s) at each keypoint's contact point, per interval.

    The keypoint body's material point under its contact at frame k is carried rigidly (with
    the keypoint's site frame) to frame k+1. Its tangential displacement, relative to the
    partner's material point under it (the world for feet, the object for palms), over dt is
    the slip. A foot or palm that rolls over its contact moves its site but not that point, so
    rolling is not slip; a sole that slides moves it by the slide.

    contact_pos_m (T+1, M, 3) is the keypoint's contact point (core.execute.frames) and
    keypoint_rot (T+1, M, 3, 3) its site's frame; the other arguments and the (T, M) result are
    tangential_slip_speed_m_s's.
    """
    c = np.asarray(contact_pos_m, float)[:-1]
    moved = _carried(c, keypoint_pos_m, keypoint_rot)
    rot = quat_to_mat(object_pose[:, 3:7])[:, None]  # (T+1, 1, 3, 3): one frame for all M
    o_moved = _carried(c, object_pose[:, None, 0:3], rot)
    partner = np.where(np.asarray(on_object, bool)[None, :, None], o_moved - c, 0.0)
    v = (moved - c - partner) / dt_s
    return _tangential_speed(v, keypoint_normal)


def _carried(p: np.ndarray, pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """Points p (T, M, 3) at frames 0..T-1 carried rigidly with the frames (pos (T+1, ..., 3),
    rot (T+1, ..., 3, 3)) to frames 1..T."""
    local = np.einsum("...ji,...j->...i", rot[:-1], p - pos[:-1])
    return pos[1:] + np.einsum("...ij,...j->...i", rot[1:], local)


def scheduled_slip_peak_at(
    slip_m_s: np.ndarray, scheduled: np.ndarray, in_contact: np.ndarray
) -> tuple[float, int, int]:
    """(peak cm/s, interval k (frames k -> k+1), keypoint j) of scheduled_slip_peak_cm_s;
    (0.0, -1, -1) when no interval counts or nothing counted slid."""
    sched = np.asarray(scheduled) > 0.5
    real = np.asarray(in_contact) > 0.5
    mask = sched[1:] & sched[:-1] & real[1:] & real[:-1]
    v = np.where(mask, slip_m_s, 0.0)
    if not mask.any() or not np.max(v) > 0.0:
        return 0.0, -1, -1
    k, j = np.unravel_index(int(np.argmax(v)), v.shape)
    return float(v[k, j] * 100.0), int(k), int(j)


def scheduled_slip_peak_cm_s(
    slip_m_s: np.ndarray, scheduled: np.ndarray, in_contact: np.ndarray
) -> float:
    """Peak slip (cm/s) over intervals where a contact is both scheduled and realised at both
    ends. Args are (T, M) speeds and (T+1, M) 0/1 schedule and realised-contact flags."""
    return scheduled_slip_peak_at(slip_m_s, scheduled, in_contact)[0]


def positive_power_w(tau: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """Positive joint power (W) per frame: sum over joints of max(τ_i·q̇_i, 0).

    Args: tau (T, n) joint torques N·m, qvel (T, n) joint velocities rad/s.
    """
    return np.sum(np.maximum(np.asarray(tau) * np.asarray(qvel), 0.0), axis=-1)


def work_kj(power_pos_w: np.ndarray, dt_s: float) -> float:
    """Time integral (kJ) of a positive power signal sampled once per interval of dt_s."""
    return float(np.sum(power_pos_w) * dt_s / 1000.0)


def residual_bw(residual: np.ndarray, body_weight_n: float) -> np.ndarray:
    """Root residual per frame as a fraction of body weight: the largest |component| / BW.

    The bound (residual_bound_bw) applies per component, as the actuators' ctrlrange does.
    Args: residual (T, 6) force N (0:3) and moment N·m (3:6, per 1 m of arm) at the root.
    """
    r = np.asarray(residual, dtype=float)
    return np.max(np.abs(r), axis=-1) / body_weight_n


def accel_norm_m_s2(pos_m: np.ndarray, dt_s: float) -> np.ndarray:
    """Acceleration magnitude (T+1, ...) by central second differences (edges repeated)."""
    p = np.asarray(pos_m, dtype=float)
    if p.shape[0] < 3:
        return np.zeros(p.shape[:1] + p.shape[2:-1])
    a = (p[2:] - 2 * p[1:-1] + p[:-2]) / dt_s**2
    a = np.concatenate([a[:1], a, a[-1:]], axis=0)
    return np.linalg.norm(a, axis=-1)


def box_lowest_point_z_m(object_pose: np.ndarray, size_m: tuple[float, float, float]) -> np.ndarray:
    """Height (m) of the lowest corner of a box object per frame. object_pose (T, 7)."""
    half = 0.5 * np.asarray(size_m, dtype=float)
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    corners = signs * half  # (8, 3)
    rot = quat_to_mat(object_pose[:, 3:7])
    z = object_pose[:, None, 2] + np.einsum("tj,cj->tc", rot[:, 2, :], corners)
    return np.min(z, axis=-1)


def event_window(signal: np.ndarray, frame: int, half_width: int) -> np.ndarray:
    """Frames [frame - w, frame + w] of a (T, ...) signal, edge values repeated outside."""
    idx = np.clip(np.arange(frame - half_width, frame + half_width + 1), 0, len(signal) - 1)
    return np.asarray(signal)[idx]
