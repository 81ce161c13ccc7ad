"""Stance frames (x, y, yaw) on the floor: the heading-aligned frames keyframes are solved in
and the moving frame a walk carries the body along. Root poses are kept local to a frame."""

from __future__ import annotations

import mujoco
import numpy as np


def rz(yaw: float) -> np.ndarray:
    """Rotation about world z by `yaw` (rad), (3, 3)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def yaw_quat(yaw: float) -> np.ndarray:
    """wxyz quaternion of a rotation about z."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def point_to_world(frame: np.ndarray, p_local: np.ndarray) -> np.ndarray:
    """Points (..., 3) given in a stance frame -> world (z unchanged)."""
    r = rz(float(frame[2]))
    return np.asarray(p_local) @ r.T + np.array([frame[0], frame[1], 0.0])


def point_to_local(frame: np.ndarray, p_world: np.ndarray) -> np.ndarray:
    r = rz(float(frame[2]))
    return (np.asarray(p_world) - np.array([frame[0], frame[1], 0.0])) @ r


def rot_to_world(frame: np.ndarray, r_local: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) in a frame -> world."""
    return np.einsum("ij,...jk->...ik", rz(float(frame[2])), r_local)


def rot_to_local(frame: np.ndarray, r_world: np.ndarray) -> np.ndarray:
    return np.einsum("ji,...jk->...ik", rz(float(frame[2])), r_world)


def rotvec_mat(v: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    th = float(np.linalg.norm(v))
    mujoco.mju_axisAngle2Quat(q, np.asarray(v, float) / max(th, 1e-12), th)
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, q)
    return m.reshape(3, 3)


def mat_rotvec(r: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r).reshape(9))
    v = np.zeros(3)
    mujoco.mju_quat2Vel(v, q, 1.0)
    return v


def mat_quat(r: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r).reshape(9))
    return q


def root_to_world(frame: np.ndarray, x_local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Root (position, wxyz quaternion) in world from x = [pos, rotvec, ...] local to `frame`."""
    pos = point_to_world(frame, x_local[0:3])
    rot = rot_to_world(frame, rotvec_mat(x_local[3:6]))
    return pos, mat_quat(rot)


def x_to_local(frame: np.ndarray, x_world: np.ndarray) -> np.ndarray:
    """x = [root pos, root rotvec, hinges] in world -> the same vector local to `frame`."""
    out = np.array(x_world, float)
    out[0:3] = point_to_local(frame, x_world[0:3])
    out[3:6] = mat_rotvec(rot_to_local(frame, rotvec_mat(x_world[3:6])))
    return out
