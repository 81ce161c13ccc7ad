"""The standing pose: feet flat at the origin, body leaning at the ankles so the centre of
mass is above the middle of the feet (an upright zero pose puts it 6 cm from the heel edge,
and a stiff PD pose hold then rocks backward over the heels and falls)."""

from __future__ import annotations

import math

import mujoco
import numpy as np

COM_FOOT_FRACTION = 0.4  # CoM above this fraction of the heel-to-toe length (~2.5 deg lean)


def _ground_and_centre(m: mujoco.MjModel, q: np.ndarray, sink_m: float) -> np.ndarray:
    """Shift the root so the ankles sit above x = y = 0 and the soles sink_m into the floor."""
    d = mujoco.MjData(m)
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    sole_z = min(d.site(f"{s}_foot").xpos[2] for s in "lr")
    ankle_x = 0.5 * sum(d.body(f"{s}_foot").xpos[0] for s in "lr")
    q = q.copy()
    q[0] -= ankle_x
    q[2] -= sole_z + sink_m
    return q


def stand_qpos(m: mujoco.MjModel, q0: np.ndarray, sink_m: float) -> tuple[np.ndarray, float]:
    """(qpos with the humanoid standing, lean angle in rad). Other bodies keep q0's values."""
    d = mujoco.MjData(m)
    q = q0.copy()
    q[3:7] = (1.0, 0.0, 0.0, 0.0)
    q = _ground_and_centre(m, q, sink_m)
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    pelvis = m.body("pelvis").id
    com = d.subtree_com[pelvis]
    ankle = d.body("l_foot").xpos
    heel_x, toe_x = d.site("l_heel").xpos[0], d.site("l_toe").xpos[0]
    target_x = heel_x + COM_FOOT_FRACTION * (toe_x - heel_x)
    lean_rad = math.asin((target_x - com[0]) / float(np.linalg.norm(com - ankle)))
    # pitch the whole body forward about +y and dorsiflex both ankles by the same angle,
    # so the feet stay flat
    q[3:7] = (math.cos(lean_rad / 2), 0.0, math.sin(lean_rad / 2), 0.0)
    for s in "lr":
        q[m.joint(f"{s}_ankle_flex").qposadr[0]] = lean_rad
    return _ground_and_centre(m, q, sink_m), lean_rad
