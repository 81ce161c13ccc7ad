"""Host-side facts a draft needs from the built model: body dimensions, scene boxes, poses."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

KP = ("l_foot", "r_foot", "l_palm", "r_palm")


@dataclass(frozen=True)
class SceneBox:
    name: str
    geom_id: int
    center: np.ndarray  # (3,)
    rot: np.ndarray  # (3, 3)
    half: np.ndarray  # (3,)


@dataclass(frozen=True)
class BodyFacts:
    """Measured on the stand pose with mujoco C kinematics."""

    foot_pos: np.ndarray  # (2, 3) sole sites, left/right
    foot_rot: np.ndarray  # (2, 3, 3)
    toe_ahead_m: float  # toe site ahead of the sole site
    pelvis_pos: np.ndarray  # (3,) root position
    leg_length_m: float  # hip joint to sole site
    shoulder_pos: np.ndarray  # (2, 3)
    arm_length_m: float  # shoulder joint to palm site, arm straight
    max_hand_height_m: float  # palm site with the arm raised straight overhead
    torso_radius_m: float
    humanoid_geoms: tuple[int, ...]
    humanoid_mass_kg: np.ndarray  # (nbody,)


def _kin(m: mujoco.MjModel, q: np.ndarray) -> mujoco.MjData:
    d = mujoco.MjData(m)
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    return d


def body_facts(sim) -> BodyFacts:
    m = sim.mj_model
    d = _kin(m, sim.qpos_stand)
    foot = np.array([d.site(n).xpos for n in KP[:2]])
    foot_rot = np.array([d.site(n).xmat.reshape(3, 3) for n in KP[:2]])
    toe = float(d.site("l_toe").xpos[0] - foot[0, 0])
    hip = d.xanchor[m.joint("l_hip_flex").id]
    leg = float(np.linalg.norm(hip - foot[0]))
    sh = np.array([d.xanchor[m.joint(f"{s}_shoulder_flex").id] for s in "lr"])
    arm = float(np.linalg.norm(sh[0] - d.site("l_palm").xpos))
    q = sim.qpos_stand.copy()
    q[m.jnt_qposadr[m.joint("l_shoulder_flex").id]] = np.pi
    reach = float(_kin(m, q).site("l_palm").xpos[2])
    obj_body = m.body("object").id
    geoms = tuple(
        i for i in range(m.ngeom) if 0 < m.geom_bodyid[i] < obj_body and m.geom_type[i] != 0
    )
    mass = np.where((np.arange(m.nbody) > 0) & (np.arange(m.nbody) < obj_body), m.body_mass, 0)
    return BodyFacts(
        foot_pos=foot,
        foot_rot=foot_rot,
        toe_ahead_m=toe,
        pelvis_pos=sim.qpos_stand[0:3].copy(),
        leg_length_m=leg,
        shoulder_pos=sh,
        arm_length_m=arm,
        max_hand_height_m=reach,
        torso_radius_m=float(m.geom_size[m.geom("torso_geom").id][0]),
        humanoid_geoms=geoms,
        humanoid_mass_kg=mass.astype(float),
    )


def scene_boxes(sim) -> list[SceneBox]:
    """Pickup, platform and obstacles as oriented boxes (mesh obstacles by their local AABB)."""
    m = sim.mj_model
    d = _kin(m, sim.qpos_stand)
    out = []
    for name, gid in sim.geom_ids.items():
        if not (name in ("pickup", "platform") or name.startswith("obstacle_")):
            continue
        rot = d.geom_xmat[gid].reshape(3, 3)
        if m.geom_type[gid] == mujoco.mjtGeom.mjGEOM_BOX:
            center, half = d.geom_xpos[gid].copy(), m.geom_size[gid].copy()
        else:
            aabb = m.geom_aabb[gid]
            center, half = d.geom_xpos[gid] + rot @ aabb[:3], aabb[3:].copy()
        out.append(SceneBox(name, gid, center, rot.copy(), half))
    return out


def object_pose0(sim) -> tuple[np.ndarray, np.ndarray]:
    a = sim.object_qpos_adr
    return sim.qpos_stand[a : a + 3].copy(), sim.qpos_stand[a + 3 : a + 7].copy()


def goal_pose(sim) -> tuple[np.ndarray, np.ndarray]:
    """Platform centre at platform height + half the box height, box level, yaw 0."""
    sc, ob = sim.spec.scene, sim.spec.object
    (x, y), h = sc.platform.position_m, sc.platform.height_m
    return np.array([x, y, h + ob.size_m[2] / 2]), np.array([1.0, 0.0, 0.0, 0.0])
