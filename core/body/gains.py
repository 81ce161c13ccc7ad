"""PD gains for the hinge joints: stiffness from strength, damping from effective inertia."""

from __future__ import annotations

import mujoco
import numpy as np


def _axis_inertia(m, d, bodies: np.ndarray, anchor: np.ndarray, axis: np.ndarray) -> float:
    """Moment of inertia (kg m^2) of a set of bodies about the line (anchor, axis)."""
    total = 0.0
    for b in bodies:
        rot = d.ximat[b].reshape(3, 3)
        i_com = rot @ np.diag(m.body_inertia[b]) @ rot.T
        r = d.xipos[b] - anchor
        r_perp = r - axis * (r @ axis)
        total += axis @ i_com @ axis + m.body_mass[b] * (r_perp @ r_perp)
    return float(total)


def joint_effective_inertia(m, qpos, joint_ids, humanoid_root: int) -> np.ndarray:
    """Per hinge: max(inertia of its distal subtree, inertia of the rest of the humanoid)
    about the joint axis, at `qpos`. With the feet planted the ankle moves the whole body, so
    the diagonal of M (distal side only, free root) underestimates what a joint drives."""
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    humanoid = np.array([b for b in range(m.nbody) if _is_below(m, b, humanoid_root)], int)
    out = []
    for j in joint_ids:
        body = m.jnt_bodyid[j]
        anchor, axis = d.xanchor[j], d.xaxis[j] / np.linalg.norm(d.xaxis[j])
        distal = np.array([b for b in humanoid if _is_below(m, b, body)], int)
        proximal = np.setdiff1d(humanoid, distal)
        out.append(
            max(
                _axis_inertia(m, d, distal, anchor, axis),
                _axis_inertia(m, d, proximal, anchor, axis),
            )
        )
    return np.array(out)


def _is_below(m, b: int, root: int) -> bool:
    while b > 0:
        if b == root:
            return True
        b = m.body_parentid[b]
    return False


def pd_gains(torque_limit, inertia, timestep_s, hold_rad, zeta, kp_h_over_kd):
    """kp = torque_limit / hold_rad; kd = max(2 zeta sqrt(kp I), kp h / kp_h_over_kd).

    The second bound keeps the explicitly integrated spring stable when kd is integrated
    implicitly (first-order limit kp h / kd < 2)."""
    kp = np.asarray(torque_limit) / hold_rad
    kd = np.maximum(2.0 * zeta * np.sqrt(kp * inertia), kp * timestep_s / kp_h_over_kd)
    return kp, kd
