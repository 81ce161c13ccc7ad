"""Build the simulation model (MjModel + MJX model + name tables) from a variant spec."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
from mujoco import mjx

from core import mjx_patches
from core.body.gains import joint_effective_inertia, pd_gains
from core.body.humanoid import ANKLE_ARMATURE_KGM2_PER_KG, ARMATURE_KGM2, add_humanoid
from core.body.joints import HINGE_NAMES, LUMBAR_NAMES, torque_limits_nm
from core.body.stance import stand_qpos
from core.scene.checks import check_buildable
from core.scene.errors import BuildError
from core.scene.scene import (
    HANDLE_GEOMS,
    HANDLE_THICK_M,
    OBJECT_CONDIM,
    add_contact_pairs,
    add_scene,
    contact_pairs,
    handle_across,
)
from core.spec import VariantSpec

mjx_patches.apply()

KEYPOINTS: tuple[str, ...] = ("l_foot", "r_foot", "l_palm", "r_palm")
RESIDUAL_NAMES: tuple[str, ...] = ("res_fx", "res_fy", "res_fz", "res_mx", "res_my", "res_mz")
GRAVITY_M_S2 = 9.81
SOLIMP = (0.9, 0.95, 0.001, 0.5, 2.0)  # MuJoCo's default impedance curve
PD_HOLD_RAD = 0.1  # kp = torque limit / PD_HOLD_RAD (full torque at 0.1 rad error); at 0.25
# the ankles (kp ~ 9.6 N m/rad per kg) were weaker than the toppling stiffness m g h_com of a
# 95th-percentile man (h_com ~ 1.03 m) and the PD pose hold fell
PD_DAMPING_RATIO = 0.3  # kd >= 2 zeta sqrt(kp I_eff) (I_eff: larger of the two sides) ...
# (measured: at 0.3 the velocity-tracking term kd·(q̂̇ − q̇) kicks the planted feet 7-12 cm at the
# start of the nominal reach, at 0.1 only 3 cm; but at 0.1 three AdamW steps on the grasp window
# did not lower J (7.70 -> 7.35 -> 7.70) where at 0.3 they do (8.89 -> 8.81 -> 8.25 -> 7.88))
KNEE_DAMPING_RATIO = 0.1  # the knees only: at 0.3 (kd 184 N m s/rad) the damping torque at the
# onset of the nominal squat (knee 0 -> 1.1 rad/s in two frames) slid both planted feet 7-12 cm
# forward and the humanoid fell at the grasp; at 0.1 the feet stay within 2 cm (C reference)
PD_KP_H_OVER_KD = 1.0  # ... and kd >= kp * timestep / 1.0: with kd integrated implicitly, the
# explicit spring is then stable even for light joints (first-order limit kp * h / kd < 2)

__all__ = ["HANDLE_GEOMS", "HINGE_NAMES", "KEYPOINTS", "BuildError", "SimModel", "build",
           "fit_handles", "has_handles", "place_handles"]  # fmt: skip


@dataclass(frozen=True)
class SimModel:
    """Everything built once per variant on the host; arrays only after this (see INTERFACES)."""

    spec: VariantSpec
    mj_model: mujoco.MjModel
    mjx_model: mjx.Model
    body_mass_kg: float
    stature_m: float
    hinge_names: tuple[str, ...]
    hinge_qpos_adr: np.ndarray
    hinge_dof_adr: np.ndarray
    object_qpos_adr: int
    object_dof_adr: int
    keypoint_site_ids: np.ndarray
    site_ids: dict[str, int]
    body_ids: dict[str, int]
    geom_ids: dict[str, int]
    lumbar_hinge_idx: np.ndarray
    torque_limit: np.ndarray
    residual_limit: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    qpos_stand: np.ndarray
    settings: dict = field(default_factory=dict)
    segment_mass_kg: dict[str, float] = field(default_factory=dict)
    contact_pairs: tuple[tuple[str, str, float, str], ...] = ()


def _names(m: mujoco.MjModel, objtype, count: int) -> dict[str, int]:
    out = {}
    for i in range(count):
        name = mujoco.mj_id2name(m, objtype, i)
        if name:
            out[name] = i
    return out


def _options(spec_mj: mujoco.MjSpec, spec: VariantSpec) -> float:
    ex = spec.execution
    timestep_s = ex.dt_s / ex.substeps
    opt = spec_mj.option
    opt.timestep = timestep_s
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    opt.iterations = ex.solver_iterations
    opt.ls_iterations = ex.ls_iterations
    opt.cone = (
        mujoco.mjtCone.mjCONE_ELLIPTIC if ex.cone == "elliptic" else mujoco.mjtCone.mjCONE_PYRAMIDAL
    )
    opt.impratio = ex.impratio
    opt.gravity = (0.0, 0.0, -GRAVITY_M_S2)
    # no self-collision and no implicit geom-geom contacts: only the explicit pairs collide
    spec_mj.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    return timestep_s


def _actuators(spec_mj: mujoco.MjSpec, torque_limit: np.ndarray, residual_limit: np.ndarray):
    for name, lim in zip(HINGE_NAMES, torque_limit, strict=True):
        a = spec_mj.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        a.set_to_motor()
        # ctrlrange records the strength, but MuJoCo must not clamp ctrl to it: the execution
        # law clips the muscle torque u and commands u + kd·q̇ (the model integrates the joint
        # damping −kd·q̇ implicitly; see core.execute.rollout._substeps)
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        a.ctrlrange = (-float(lim), float(lim))
    for k, (name, lim) in enumerate(zip(RESIDUAL_NAMES, residual_limit, strict=True)):
        a = spec_mj.add_actuator(name=name, target="root", trntype=mujoco.mjtTrn.mjTRN_JOINT)
        a.set_to_motor()
        gear = np.zeros(6)
        gear[k] = 1.0
        a.gear = gear
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.ctrlrange = (-float(lim), float(lim))


def _compile(spec_mj: mujoco.MjSpec) -> mujoco.MjModel:
    try:
        return spec_mj.compile()
    except ValueError as exc:  # MuJoCo compile errors: report as a build problem
        raise BuildError([f"(model): MuJoCo could not compile the model: {exc}"]) from None


def _no_geom_contacts(m: mujoco.MjModel) -> None:
    m.geom_contype[:] = 0
    m.geom_conaffinity[:] = 0


STAND_SINK_M = 0.002  # start the soles and the box this deep in their supports: both MuJoCo C
# and MJX then see the resting contacts from the first step (at exactly 0 m they disagree)


def _stand_pose(m: mujoco.MjModel, spec: VariantSpec, obj_adr: int):
    q, lean_rad = stand_qpos(m, m.qpos0.copy(), STAND_SINK_M)
    (x, y), h = spec.scene.pickup.position_m, spec.scene.pickup.height_m
    q[obj_adr : obj_adr + 3] = (x, y, h + spec.object.size_m[2] / 2 - STAND_SINK_M / 4)
    q[obj_adr + 3 : obj_adr + 7] = (1.0, 0.0, 0.0, 0.0)
    return q, lean_rad


def _pd_gains(m, qpos, torque_limit, timestep_s):
    """kp from strength; kd from the joint's effective inertia (see core.body.gains)."""
    joint_ids = [m.joint(n).id for n in HINGE_NAMES]
    inertia = joint_effective_inertia(m, qpos, joint_ids, m.body("pelvis").id)
    kp, kd = pd_gains(
        torque_limit, inertia, timestep_s, PD_HOLD_RAD, PD_DAMPING_RATIO, PD_KP_H_OVER_KD
    )
    _, kd_knee = pd_gains(
        torque_limit, inertia, timestep_s, PD_HOLD_RAD, KNEE_DAMPING_RATIO, PD_KP_H_OVER_KD
    )
    knee = np.array([n.endswith("knee_flex") for n in HINGE_NAMES])
    return kp, np.where(knee, kd_knee, kd)


def _put_model(m: mujoco.MjModel) -> mjx.Model:
    """mjx.put_model, with the one size-dependent static field made size-independent.

    `_impl.geom_rbound_hfield` is a static numpy field (part of the jit cache key) that MJX
    reads only for height-field collisions; we have none, so zeroing it lets every worker size,
    object size and surface placement share one compiled graph per scene structure."""
    mx = mjx.put_model(m)
    if m.nhfield == 0:
        zeros = np.zeros_like(mx._impl.geom_rbound_hfield)
        mx = mx.tree_replace({"_impl.geom_rbound_hfield": zeros})
    return mx


def build(spec: VariantSpec, base_dir: str | Path = ".") -> SimModel:
    """Build the humanoid + scene model for a spec (host work, once per variant).

    Args:
      spec: a validated VariantSpec.
      base_dir: directory relative mesh paths in the spec are resolved against.
    Returns:
      SimModel (see docs/INTERFACES.md). Raises BuildError for unbuildable geometry."""
    check_buildable(spec, base_dir)
    stature_m, mass_kg = spec.worker.resolved()
    spec_mj = mujoco.MjSpec()
    spec_mj.modelname = "exechoi"
    timestep_s = _options(spec_mj, spec)
    info = add_humanoid(spec_mj, stature_m, mass_kg, spec.worker.sex)
    handles = spec.task.coupling == "good"  # NIOSH: handles or hand-hold cut-outs
    add_scene(spec_mj, spec.scene, spec.object, base_dir, handles=handles)
    timeconst_s = max(spec.execution.contact_timeconst_s, 2.0 * timestep_s)
    pairs = contact_pairs(spec.scene, spec.object, spec.execution.grip_torsion_m, handles)
    add_contact_pairs(spec_mj, pairs, (timeconst_s, 1.0), SOLIMP)
    torque_limit = torque_limits_nm(mass_kg)
    weight_n = mass_kg * GRAVITY_M_S2
    residual_limit = np.full(6, spec.execution.residual_bound_bw * weight_n)
    _actuators(spec_mj, torque_limit, residual_limit)
    m = _compile(spec_mj)
    _no_geom_contacts(m)
    hinge_ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in HINGE_NAMES]
    hinge_qpos_adr = m.jnt_qposadr[hinge_ids].astype(int)
    hinge_dof_adr = m.jnt_dofadr[hinge_ids].astype(int)
    obj_j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "object_root")
    obj_qadr, obj_dadr = int(m.jnt_qposadr[obj_j]), int(m.jnt_dofadr[obj_j])
    qpos_stand, lean_rad = _stand_pose(m, spec, obj_qadr)
    kp, kd = _pd_gains(m, qpos_stand, torque_limit, timestep_s)
    m.dof_damping[hinge_dof_adr] = kd
    site_ids = _names(m, mujoco.mjtObj.mjOBJ_SITE, m.nsite)
    settings = {
        "dt_s": spec.execution.dt_s,
        "substeps": spec.execution.substeps,
        "timestep_s": timestep_s,
        "integrator": "implicitfast",
        "solver": "newton",
        "solver_iterations": spec.execution.solver_iterations,  # not R: results also hold
        # "iterations" (the gradient iterations), and this dict is merged into theirs
        "ls_iterations": spec.execution.ls_iterations,
        "cone": spec.execution.cone,
        "condim": OBJECT_CONDIM,  # every pair but the palm-object ones when grip_torsion_m > 0
        "grip_torsion_m": spec.execution.grip_torsion_m,
        "grip_condim": next(
            p.condim for p in pairs if p.geom1.endswith("_palm_geom") and p.geom2 == "object_geom"
        ),
        "hand_holds": handles,  # task.coupling "good": a lip over each palm (fit_handles)
        "root_velocity_target": spec.execution.root_velocity_target,
        "solref": [timeconst_s, 1.0],
        "solimp": list(SOLIMP),
        "impratio": float(m.opt.impratio),
        "balance_gain": spec.execution.balance_gain,
        "friction": {f"{p.geom1}/{p.geom2}": p.friction for p in pairs},
        "armature_kgm2": ARMATURE_KGM2,
        "ankle_armature_kgm2": ANKLE_ARMATURE_KGM2_PER_KG * mass_kg,
        "stand_lean_deg": round(float(np.degrees(lean_rad)), 3),
        "pd": {
            "hold_rad": PD_HOLD_RAD,
            "zeta": PD_DAMPING_RATIO,
            "zeta_knee": KNEE_DAMPING_RATIO,
            "kp_h_over_kd": PD_KP_H_OVER_KD,
        },
        "mjx_patches": [
            "closest_segment_point_plane_guard",
            "solver_fixed_scan",
            "elliptic_ls_point_safe_denominators",
        ],
        "mujoco": mujoco.__version__,
    }
    return SimModel(
        spec=spec,
        mj_model=m,
        mjx_model=_put_model(m),
        body_mass_kg=float(np.sum(m.body_mass[1 : m.body("object").id])),
        stature_m=stature_m,
        hinge_names=HINGE_NAMES,
        hinge_qpos_adr=hinge_qpos_adr,
        hinge_dof_adr=hinge_dof_adr,
        object_qpos_adr=obj_qadr,
        object_dof_adr=obj_dadr,
        keypoint_site_ids=np.array([site_ids[k] for k in KEYPOINTS], int),
        site_ids=site_ids,
        body_ids=_names(m, mujoco.mjtObj.mjOBJ_BODY, m.nbody),
        geom_ids=_names(m, mujoco.mjtObj.mjOBJ_GEOM, m.ngeom),
        lumbar_hinge_idx=np.array([HINGE_NAMES.index(n) for n in LUMBAR_NAMES], int),
        torque_limit=torque_limit,
        residual_limit=residual_limit,
        kp=kp,
        kd=kd,
        qpos_stand=qpos_stand,
        settings=settings,
        segment_mass_kg=dict(info.segment_mass_kg),
        contact_pairs=tuple((p.geom1, p.geom2, p.friction, p.friction_source) for p in pairs),
    )


def has_handles(sim: SimModel) -> bool:
    """Whether the object has hand-holds (built for task.coupling "good")."""
    return HANDLE_GEOMS[0] in sim.geom_ids


def fit_handles(sim: SimModel, draft) -> SimModel:
    """The model with each hand-hold moved over its palm as the draft closes the grip.

    A hand-hold is where the hand takes the box, so it is placed from the draft (any object
    with duck-typed `qpos` (T, nq) and `contacts` (T, 4) in KEYPOINTS order): at the first frame
    where both palms are scheduled on the object, each lip (aligned with the box, 1 cm wider
    than the palm on either side along the face, reaching from HANDLE_IN_M inside the side face
    to HANDLE_OUT_M out of it) is centred over its palm box's upper end face (the wrist end:
    the fingers point down the side face), its underside level with that face's centre, so the
    palm's raised corner (the palm is tilted ~25 deg in the face's plane) sits in the lip as a
    hand in a cut-out. A lip whose underside only touched the palm's highest corner let the box
    pitch ~12 deg about it and land 5.7 cm off its goal (C reference, the 13.0 kg trial;
    BENCHMARKS "Hand-holds (session 26)"). Lifting, the palm pushes up on the lip,
    so the box's weight bears on the hands' upper edges rather than on the friction of their
    squeeze. A model without hand-holds, or a draft that never grips, is returned as it is.
    Returns a new SimModel (place_handles: its MjModel copied, its MJX model put again);
    `settings` records each lip's box-frame centre and the frame it was fitted at."""
    if not has_handles(sim):
        return sim
    on = np.asarray(draft.contacts)[:, 2:4] > 0
    grip = np.flatnonzero(on.all(axis=1))
    if grip.size == 0:
        return sim
    k = int(grip[0])
    m = sim.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = np.asarray(draft.qpos)[k]
    mujoco.mj_kinematics(m, d)
    ob = sim.body_ids["object"]
    rot, origin = d.xmat[ob].reshape(3, 3), d.xpos[ob]
    hy = float(sim.spec.object.size_m[1]) / 2
    fitted = {}
    for side, name, sign in zip("lr", HANDLE_GEOMS, (-1.0, 1.0), strict=True):
        g = sim.geom_ids[f"{side}_palm_geom"]
        axes = rot.T @ d.geom_xmat[g].reshape(3, 3)  # the palm's axes in the box frame
        # the palm box's upper end face (its +z: toward the wrist) in the box frame; the lip's
        # underside is level with its centre, so the palm's raised corner sits in the lip
        top = (d.geom_xpos[g] - origin) @ rot + axes[:, 2] * m.geom_size[g][2]
        centre = top + axes[:, 2] * HANDLE_THICK_M / 2
        # across the face: from HANDLE_IN_M inside the side face to HANDLE_OUT_M out of it
        want_y, _ = handle_across(hy, sign)
        centre = centre + axes[:, 1] * (want_y - centre[1]) / axes[1, 1]
        fitted[name] = centre
    return place_handles(sim, fitted, fit_frame=k)


def place_handles(sim: SimModel, centres_m: dict, fit_frame: int | None = None,
                  put_mjx: bool = True) -> SimModel:  # fmt: skip
    """The model with each hand-hold's lip centred at `centres_m[name]` (box frame, as
    fit_handles records them in settings["hand_hold_pos_m"]): aligned with the box, 1 cm wider
    than its palm on either side along the face, HANDLE_THICK_M thick, reaching from HANDLE_IN_M
    inside the side face to HANDLE_OUT_M out of it. The viewer redraws a stored result's lips
    with it (put_mjx False: no MJX model is needed there). Returns a new SimModel (its MjModel
    copied); a model without hand-holds is returned as it is."""
    import copy
    import dataclasses

    if not has_handles(sim):
        return sim
    m = copy.copy(sim.mj_model)
    hy = float(sim.spec.object.size_m[1]) / 2
    placed = {}
    for side, name, sign in zip("lr", HANDLE_GEOMS, (-1.0, 1.0), strict=True):
        g, h = sim.geom_ids[f"{side}_palm_geom"], sim.geom_ids[name]
        _, half_y = handle_across(hy, sign)
        size = [float(m.geom_size[g][0]) + 0.01, half_y, HANDLE_THICK_M / 2]
        centre = [float(v) for v in centres_m[name]]
        # aligned with the box (the geom's frame keeps the body's rotation: MuJoCo's sameframe
        # flag, and MJX, read geom_quat alike only while it stays the identity)
        m.geom_size[h], m.geom_pos[h] = size, centre
        m.geom_rbound[h] = float(np.linalg.norm(size))
        m.geom_aabb[h] = [0.0, 0.0, 0.0, *size]
        placed[name] = [round(v, 4) for v in centre]
    settings = {**sim.settings, "hand_hold_pos_m": placed}
    if fit_frame is not None:
        settings["hand_hold_fit_frame"] = fit_frame
    mjx_model = _put_model(m) if put_mjx else None
    return dataclasses.replace(sim, mj_model=m, mjx_model=mjx_model, settings=settings)
