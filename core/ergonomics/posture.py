"""Posture extraction: humanoid hinge angles + root orientation + foot contacts -> REBA/RULA angles.

Hinge names and signs follow docs/INTERFACES.md. Geometry we assume for the lumbar chain
(pelvis -> torso): lumbar_flex about the pelvis +y axis (positive tips the torso towards +x,
forward), lumbar_bend about −x (positive towards +y, the worker's left), lumbar_twist about +z,
applied in that order. Trunk flexion and side-bend are then measured on the torso's long axis
relative to *vertical*, in the pelvis heading frame (so a pitched pelvis adds to the lumbar
flexion); trunk twist is lumbar_twist (torso against pelvis). The neck, upper arms, elbows and
wrists are already relative to their parent segment, as REBA/RULA measure them.
"""

from __future__ import annotations

import numpy as np

from core.ergonomics.angles import PostureAngles

FOOT_CONTACT_HEIGHT_M = 0.03  # fallback: a foot site below this height bears weight


def quat_to_mat(q_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) from unit quaternions (..., 4) in MuJoCo's w, x, y, z order."""
    q = np.asarray(q_wxyz, float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def _rot(axis: str, ang: np.ndarray) -> np.ndarray:
    c, s = np.cos(ang), np.sin(ang)
    o, z = np.ones_like(ang), np.zeros_like(ang)
    rows = {
        "x": [[o, z, z], [z, c, -s], [z, s, c]],
        "y": [[c, z, s], [z, o, z], [-s, z, c]],
    }[axis]
    return np.moveaxis(np.array(rows), (0, 1), (-2, -1))


def heading_frame(root_quat_wxyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal forward and left unit vectors (N, 3) of the pelvis (from its lateral axis,
    which stays horizontal when the pelvis pitches forward)."""
    lateral = quat_to_mat(root_quat_wxyz)[..., :, 1]
    up = np.array([0.0, 0.0, 1.0])
    fwd = np.cross(lateral, up)
    fwd = fwd / np.maximum(np.linalg.norm(fwd, axis=-1, keepdims=True), 1e-9)
    return fwd, np.cross(up, fwd)


def trunk_axis_world(root_quat_wxyz, lumbar_flex_rad, lumbar_bend_rad) -> np.ndarray:
    """Unit vector (N, 3) along the torso's long axis (pelvis -> head) in the world frame."""
    r_lumbar = _rot("y", np.asarray(lumbar_flex_rad, float)) @ _rot(
        "x", -np.asarray(lumbar_bend_rad, float)
    )
    r = quat_to_mat(root_quat_wxyz) @ r_lumbar
    return r[..., :, 2]


def upper_arm_elevation_deg(flex_deg: np.ndarray, abd_deg: np.ndarray) -> np.ndarray:
    """Angle between the upper arm and the trunk's downward axis, signed − for extension.

    For a flexion hinge and an abduction hinge about orthogonal axes the arm's downward
    component is cos(flex)·cos(abd) in either order, so the elevation needs no axis order.
    """
    f, a = np.radians(flex_deg), np.radians(abd_deg)
    elev = np.degrees(np.arccos(np.clip(np.cos(f) * np.cos(a), -1.0, 1.0)))
    behind = (np.asarray(flex_deg) < 0) & (np.abs(flex_deg) >= np.abs(abd_deg))
    return np.where(behind, -elev, elev)


def extract(hinge_rad: np.ndarray, hinge_names, root_quat_wxyz: np.ndarray,
            feet_contact: np.ndarray) -> PostureAngles:  # fmt: skip
    """REBA/RULA angles per frame.

    Args:
      hinge_rad: (N, 29) hinge angles in rad, columns named by `hinge_names`.
      root_quat_wxyz: (N, 4) pelvis orientation.
      feet_contact: (N, 2) bool, [left, right] foot bearing weight.
    Returns: PostureAngles (degrees).
    """
    q = np.asarray(hinge_rad, float)
    idx = {n: i for i, n in enumerate(hinge_names)}
    missing = [n for n in _NEEDED if n not in idx]
    if missing:
        raise ValueError(f"hinge_names: missing {', '.join(missing)}")

    def h(name: str) -> np.ndarray:
        return q[:, idx[name]]

    def deg(name: str) -> np.ndarray:
        return np.degrees(h(name))

    def both(suffix: str) -> np.ndarray:
        return np.stack([deg(f"l_{suffix}"), deg(f"r_{suffix}")], axis=1)

    u = trunk_axis_world(root_quat_wxyz, h("lumbar_flex"), h("lumbar_bend"))
    fwd, left = heading_frame(root_quat_wxyz)
    u_up = u[:, 2]
    trunk_flex = np.degrees(np.arctan2(np.sum(u * fwd, -1), u_up))
    trunk_bend = np.degrees(np.arcsin(np.clip(np.sum(u * left, -1), -1.0, 1.0)))
    feet = np.asarray(feet_contact, bool)
    knees = both("knee_flex")
    stance_knee = np.where(feet.any(axis=1), np.where(feet, knees, -np.inf).max(axis=1),
                           knees.max(axis=1))  # fmt: skip
    flex, abd = both("shoulder_flex"), both("shoulder_abd")
    n = q.shape[0]
    no = np.zeros((n, 2), bool)
    return PostureAngles(
        trunk_flex_deg=trunk_flex,
        trunk_bend_deg=trunk_bend,
        trunk_twist_deg=deg("lumbar_twist"),
        neck_flex_deg=deg("neck_flex"),
        neck_bend_deg=np.zeros(n),
        neck_twist_deg=deg("neck_twist"),
        legs_bilateral=feet.all(axis=1),
        knee_flex_deg=stance_knee,
        upper_arm_flex_deg=upper_arm_elevation_deg(flex, abd),
        upper_arm_abd_deg=abd,
        upper_arm_rot_deg=both("shoulder_rot"),
        elbow_flex_deg=both("elbow_flex"),
        wrist_flex_deg=both("wrist_flex"),
        wrist_dev_deg=both("wrist_dev"),
        shoulder_raised=no,
        arm_supported=no,
        wrist_twist_end=no,
    )


_NEEDED = (
    "lumbar_flex", "lumbar_bend", "lumbar_twist", "neck_flex", "neck_twist",
    *(f"{s}_{j}" for s in "lr" for j in ("shoulder_flex", "shoulder_abd", "shoulder_rot",
                                         "elbow_flex", "wrist_flex", "wrist_dev", "knee_flex")),
)  # fmt: skip


def rapid_change(series_deg: np.ndarray, dt_s: float, window_s: float = 0.5,
                 range_deg: float = 45.0) -> np.ndarray:  # fmt: skip
    """Frames (N,) bool where any column of `series_deg` (N, k) spans more than `range_deg`
    within a centred window of `window_s` (REBA's 'rapid large posture change'; ours)."""
    x = np.asarray(series_deg, float).reshape(len(series_deg), -1)
    half = max(1, round(0.5 * window_s / dt_s))
    pad = np.pad(x, ((half, half), (0, 0)), mode="edge")
    win = np.lib.stride_tricks.sliding_window_view(pad, 2 * half + 1, axis=0)
    return ((win.max(-1) - win.min(-1)) > range_deg).any(axis=1)


def feet_contact_from_height(keypoint_pos: np.ndarray) -> np.ndarray:
    """(N, 2) bool: foot sites (KEYPOINTS[0:2]) below FOOT_CONTACT_HEIGHT_M (fallback only)."""
    return np.asarray(keypoint_pos)[:, 0:2, 2] < FOOT_CONTACT_HEIGHT_M
