"""Generate the parametric humanoid proxy into a mujoco.MjSpec (capsules + box feet/palms)."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from core.body import deleva
from core.body.joints import HINGES

SOLE_SPHERE_R_M = 0.01  # radius of the 4 sole contact spheres per foot
SOLE_GEOMS = tuple(f"{p}_sole{k}_geom" for p in "lr" for k in range(4))
ARMATURE_KGM2 = 0.01  # added rotor-like inertia on every hinge: keeps light joints stable
# Ankle armature per kg of body mass. The foot is a ~1 kg body: in MuJoCo's soft contact model
# a contact's regularisation scales with its constraint-space inverse inertia, so the toe
# contacts (long lever about the ankle) came out far softer than the heel ones; the centre of
# pressure stayed under the heel and even a rigidly held body toppled forward in 1-2 s at
# h = 1/60 s (measured; fine at 1/240 s). 0.004 kg m^2/kg (0.35 kg m^2 at 86 kg) let
# 5th-95th percentile bodies stand 10 s under a plain PD pose hold; it costs ~6 N m at a foot
# swing acceleration of 1000 deg/s^2.
ANKLE_ARMATURE_KGM2_PER_KG = 0.004
_Q_DOWN = (0.0, 1.0, 0.0, 0.0)  # site frame with z pointing down (sole normal)
_S45 = float(np.sqrt(0.5))


@dataclass(frozen=True)
class HumanoidInfo:
    """Facts of a generated humanoid (host side)."""

    stature_m: float
    body_mass_kg: float
    segment_mass_kg: dict[str, float]  # per MuJoCo body
    pelvis_height_m: float  # root z that puts the soles on the floor at the zero pose


def _inertial(body, mass_kg: float, com: tuple[float, float, float], inertia) -> None:
    body.explicitinertial = True
    body.mass = float(mass_kg)
    body.ipos = np.asarray(com, float)
    body.inertia = np.asarray(inertia, float)


def _capsule(body, name: str, p0, p1, radius_m: float):
    g = body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[radius_m, 0, 0])
    g.fromto = np.array([*p0, *p1], float)
    return g


def _box(body, name: str, pos, half) -> mujoco.MjsGeom:
    return body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, pos=pos, size=half)


def _hinges_for(body, body_name: str, mass_kg: float = 0.0) -> None:
    for h in HINGES:
        if h.body == body_name:
            ankle = "_ankle_" in h.name
            body.add_joint(
                name=h.name,
                type=mujoco.mjtJoint.mjJNT_HINGE,
                axis=np.array(h.axis, float),
                range=np.asarray(h.range_deg, float),  # MjSpec reads degrees (compiler.degree)
                limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                armature=ANKLE_ARMATURE_KGM2_PER_KG * mass_kg if ankle else ARMATURE_KGM2,
            )


def _seg_body(parent, name: str, pos, seg: deleva.Segment, com_z: float):
    """A child body whose CoM lies on its long (z) axis at com_z (body frame)."""
    b = parent.add_body(name=name, pos=np.asarray(pos, float))
    _inertial(b, seg.mass_kg, (0.0, 0.0, com_z), seg.diag_inertia())
    _hinges_for(b, name)
    return b


def _arm(torso, side: str, sg: dict[str, deleva.Segment], s: float, shoulder_pos) -> None:
    sign = 1.0 if side == "l" else -1.0
    ua, fa, hd = sg["upper_arm"], sg["forearm"], sg["hand"]
    b = _seg_body(torso, f"{side}_upper_arm", shoulder_pos, ua, -ua.com_frac * ua.length_m)
    _capsule(b, f"{side}_upper_arm_geom", (0, 0, -0.02 * s), (0, 0, -ua.length_m), 0.042 * s)
    b = _seg_body(b, f"{side}_forearm", (0, 0, -ua.length_m), fa, -fa.com_frac * fa.length_m)
    _capsule(b, f"{side}_forearm_geom", (0, 0, 0), (0, 0, -fa.length_m + 0.01 * s), 0.034 * s)
    b = _seg_body(b, f"{side}_hand", (0, 0, -fa.length_m), hd, -hd.com_frac * hd.length_m)
    half = (0.042 * s, 0.0125 * s, 0.085 * s)  # palm box: width (x), thickness (y), length (z)
    _box(b, f"{side}_palm_geom", (0, 0, -half[2]), half)
    # palm surface faces the midline (-y for the left hand); site z = outward palm normal
    q = (_S45, _S45, 0.0, 0.0) if side == "l" else (_S45, -_S45, 0.0, 0.0)
    b.add_site(name=f"{side}_palm", pos=(0, -sign * half[1], -half[2]), quat=q)


def _leg(
    pelvis,
    side: str,
    sg: dict[str, deleva.Segment],
    s: float,
    hip_pos,
    ankle_h: float,
    body_mass_kg: float,
):
    th, sh, ft = sg["thigh"], sg["shank"], sg["foot"]
    b = _seg_body(pelvis, f"{side}_thigh", hip_pos, th, -th.com_frac * th.length_m)
    _capsule(b, f"{side}_thigh_geom", (0, 0, -0.03 * s), (0, 0, -th.length_m), 0.062 * s)
    b = _seg_body(b, f"{side}_shank", (0, 0, -th.length_m), sh, -sh.com_frac * sh.length_m)
    _capsule(b, f"{side}_shank_geom", (0, 0, 0), (0, 0, -sh.length_m + 0.05 * s), 0.047 * s)
    foot = b.add_body(name=f"{side}_foot", pos=(0, 0, -sh.length_m))
    lf = ft.length_m
    heel_x, toe_x = -0.23 * lf, 0.77 * lf
    com = (heel_x + ft.com_frac * lf, 0.0, -0.5 * ankle_h)
    i_sag, i_trans, i_long = ft.diag_inertia()
    # the foot's long axis is x: its longitudinal moment is about x, sagittal about z
    _inertial(foot, ft.mass_kg, com, (i_long, i_trans, i_sag))
    _hinges_for(foot, f"{side}_foot", body_mass_kg)
    hz = 0.4 * ankle_h
    _box(
        foot,
        f"{side}_foot_geom",
        (0.5 * (heel_x + toe_x), 0, -ankle_h + hz),
        (lf / 2, 0.05 * s, hz),
    )
    # sole contact points: 4 small spheres whose bottoms lie in the sole plane. MJX's
    # plane-box collision keeps only vertices within 1 mm of the deepest one, so a box sole
    # tilted by a few tenths of a degree drops its toe contacts and departs from MuJoCo C;
    # sphere-plane contacts are exact, continuous and the cheapest MJX collision.
    hw = 0.04 * s
    for k, (x, y) in enumerate(((heel_x, hw), (heel_x, -hw), (toe_x, hw), (toe_x, -hw))):
        r = SOLE_SPHERE_R_M
        foot.add_geom(
            name=f"{side}_sole{k}_geom",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[r, 0, 0],
            pos=(x + (r if k < 2 else -r), y, -ankle_h + r),
        )
    foot.add_site(name=f"{side}_heel", pos=(heel_x, 0, -ankle_h))
    foot.add_site(name=f"{side}_toe", pos=(toe_x, 0, -ankle_h))
    foot.add_site(name=f"{side}_foot", pos=(0.5 * (heel_x + toe_x), 0, -ankle_h), quat=_Q_DOWN)


def add_humanoid(spec: mujoco.MjSpec, stature_m: float, mass_kg: float, sex: str) -> HumanoidInfo:
    """Add the humanoid (body `pelvis` with free joint `root`) to `spec`'s worldbody.

    Frames: every body frame is world-aligned at the zero pose (upright, arms hanging, feet
    flat); the pelvis frame sits at the mid-hip joint centre (MIDH)."""
    sg = deleva.segments(stature_m, mass_kg, sex)
    s = deleva.length_scale(stature_m, sex)
    ankle_h = deleva.ankle_height_m(stature_m, sex)
    lt, tr, hd = sg["lower_trunk"], sg["trunk"], sg["head"]
    hip_z = ankle_h + sg["shank"].length_m + sg["thigh"].length_m
    pelvis = spec.worldbody.add_body(name="pelvis", pos=(0, 0, hip_z))
    pelvis.add_freejoint(name="root")
    # pelvis = de Leva lower trunk (OMPH -> MIDH); CoM measured from OMPH downward
    _inertial(pelvis, lt.mass_kg, (0, 0, (1 - lt.com_frac) * lt.length_m), lt.diag_inertia())
    hip_y = (0.085 if sex == "male" else 0.09) * s
    _capsule(pelvis, "pelvis_geom", (0, -0.07 * s, 0.04 * s), (0, 0.07 * s, 0.04 * s), 0.1 * s)
    pelvis.add_site(name="pelvis", pos=(0, 0, 0))
    # torso = trunk minus lower trunk, its CoM placed so the whole trunk CoM matches de Leva
    torso_len = tr.length_m - lt.length_m
    torso_mass = tr.mass_kg - lt.mass_kg
    trunk_com_z = tr.length_m * (1 - tr.com_frac)  # above MIDH
    pelvis_com_z = (1 - lt.com_frac) * lt.length_m
    torso_com_z = (tr.mass_kg * trunk_com_z - lt.mass_kg * pelvis_com_z) / torso_mass
    torso = pelvis.add_body(name="torso", pos=(0, 0, lt.length_m))  # lumbar joint at OMPH
    gyr = tuple(torso_mass * (r * torso_len) ** 2 for r in tr.gyration)
    _inertial(torso, torso_mass, (0, 0, torso_com_z - lt.length_m), gyr)
    _hinges_for(torso, "torso")
    _capsule(torso, "torso_geom", (0, 0, 0.1 * s), (0, 0, torso_len - 0.13 * s), 0.125 * s)
    torso.add_site(name="l4l5", pos=(0, 0, 0))
    head = _seg_body(torso, "head", (0, 0, torso_len), hd, hd.length_m * (1 - hd.com_frac))
    r_head = 0.095 * s
    head.add_geom(
        name="head_geom",
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[r_head, 0, 0],
        pos=(0, 0, hd.length_m - r_head),
    )
    _capsule(head, "neck_geom", (0, 0, -0.02 * s), (0, 0, hd.length_m - 2 * r_head), 0.045 * s)
    head.add_site(name="vertex", pos=(0, 0, hd.length_m))
    shoulder_z = torso_len - 0.05 * s
    for side, sign in (("l", 1.0), ("r", -1.0)):
        _arm(torso, side, sg, s, (0, sign * 0.18 * s, shoulder_z))
    for side, sign in (("l", 1.0), ("r", -1.0)):
        _leg(pelvis, side, sg, s, (0, sign * hip_y, 0), ankle_h, mass_kg)
    masses = {"pelvis": lt.mass_kg, "torso": torso_mass, "head": hd.mass_kg}
    for side in ("l", "r"):
        for seg, body in (("upper_arm", "upper_arm"), ("forearm", "forearm"), ("hand", "hand")):
            masses[f"{side}_{body}"] = sg[seg].mass_kg
        for seg in ("thigh", "shank", "foot"):
            masses[f"{side}_{seg}"] = sg[seg].mass_kg
    return HumanoidInfo(stature_m, mass_kg, masses, hip_z)
