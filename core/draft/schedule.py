"""Contact schedule c(t), smoothed phase gates χ(t) and relative transforms T_rel,j(t)."""

from __future__ import annotations

import numpy as np

from core.draft.profiles import alpha

GATE_WINDOW_S = 0.2


def phase_gates(t: np.ndarray, contacts: np.ndarray, window_s: float = GATE_WINDOW_S) -> np.ndarray:
    """χ_j(t) ∈ [0, 1]: c_j(t) smoothed across each switch by α over `window_s` centred on it.

    contacts (K, M) 0/1 -> (K, M). Far from a switch χ = c; at the switch χ = 0.5."""
    t = np.asarray(t, float)
    out = np.empty(contacts.shape, float)
    for j in range(contacts.shape[1]):
        c = contacts[:, j] > 0.5
        switch = np.nonzero(c[1:] != c[:-1])[0]
        if len(switch) == 0:
            out[:, j] = c.astype(float)
            continue
        ts = 0.5 * (t[switch] + t[switch + 1])
        dist = np.min(np.abs(t[:, None] - ts[None, :]), axis=1)
        signed = np.where(c, dist, -dist)
        out[:, j] = alpha(0.5 + signed / window_s)
    return out


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of wxyz quaternions, broadcasting over leading axes."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_angle_rad(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angle between two unit quaternions (rad)."""
    d = np.abs(np.sum(a * b, axis=-1))
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))


def relative_transforms(
    site_pos: np.ndarray, site_mat: np.ndarray, obj_pos: np.ndarray, obj_quat: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """T_rel,j = T_j⁻¹ ξ: object pose in each keypoint-site frame.

    site_pos (K, M, 3), site_mat (K, M, 3, 3), obj_pos (K, 3), obj_quat (K, 4) wxyz
    -> rel_pos (K, M, 3), rel_quat (K, M, 4)."""
    import mujoco

    d = obj_pos[:, None, :] - site_pos
    rel_pos = np.einsum("kmji,kmj->kmi", site_mat, d)
    k, m = site_pos.shape[:2]
    site_quat = np.empty((k, m, 4))
    for a in range(k):
        for b in range(m):
            mujoco.mju_mat2Quat(site_quat[a, b], site_mat[a, b].reshape(9))
    rel_quat = quat_mul(quat_conj(site_quat), obj_quat[:, None, :])
    rel_quat *= np.where(rel_quat[..., :1] < 0, -1.0, 1.0)
    return rel_pos, rel_quat
