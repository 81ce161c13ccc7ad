"""Host work once per model shape: index tables (static) and the traced model/draft arrays."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from core.model import HANDLE_GEOMS, KEYPOINTS, has_handles

N_HINGE = 29
N_RESIDUAL = 6
FOOT_KEYPOINTS = ("l_foot", "r_foot")
PALM_KEYPOINTS = ("l_palm", "r_palm")
# per keypoint of core.model.KEYPOINTS: is its partner the object (palms) or the floor (feet)?
KEYPOINT_ON_OBJECT: tuple[bool, ...] = tuple(k in PALM_KEYPOINTS for k in KEYPOINTS)
SURFACES = ("pickup", "platform")
ROOT_HOLD_M = 0.02
ROOT_HOLD_RAD = 0.05
# Explicit root-moment damping uses this inertia. With 10 kg m^2 (kd 184 N m s/rad) it was unstable
# on the pelvis (kd h / I > 2): a bang-bang limit cycle at the residual bound twisted the pelvis at
# ~1 rad/s and made the planted feet chatter and slide even for a still stand pose.
ROOT_INERTIA_KGM2 = 0.1


@dataclass(frozen=True)
class Layout:
    """Static facts of a model shape (identical for every variant built from one topology).

    Slot arrays index MJX's fixed-size contact list (d.contact); keypoint slot groups are padded
    with -1 to a common width.
    """

    nq: int
    nv: int
    nu: int
    hinge_qpos_adr: tuple[int, ...]
    hinge_dof_adr: tuple[int, ...]
    object_qpos_adr: int
    object_dof_adr: int
    object_body_id: int
    object_geom_id: int
    pelvis_body_id: int
    keypoint_site_ids: tuple[int, ...]
    keypoint_on_object: tuple[bool, ...]
    track_body_ids: tuple[int, ...]  # humanoid bodies whose positions are tracked
    keypoint_slots: tuple[tuple[int, ...], ...]  # (M, w) slots of keypoint-partner pairs
    nonfoot_floor_slots: tuple[int, ...]
    object_floor_slots: tuple[int, ...]
    clearance_slots: tuple[int, ...]  # humanoid vs pickup/platform/obstacles
    object_support_slots: tuple[int, ...]  # object vs pickup/platform/obstacles
    grip_slots: tuple[int, ...]  # palms vs object
    ncon: int
    balance_gain: float = 0.0  # execution.balance_gain (static: 0 keeps the law's graph as it was)
    root_velocity_target: bool = False  # execution.root_velocity_target (static, as above)

    def key(self) -> tuple:
        """Hashable identity of the shape (for in-process caches of compiled functions)."""
        return tuple(getattr(self, f.name) for f in dataclasses.fields(self))


def _register(cls: type) -> type:
    fields = [f.name for f in dataclasses.fields(cls)]
    return jax.tree_util.register_dataclass(cls, data_fields=fields, meta_fields=[])


@_register
@dataclass(frozen=True)
class SimArrays:
    """Variant-specific numbers, traced under jit (so one compile serves many variants)."""

    m: Any  # mjx.Model
    torque_limit: jax.Array  # (29,) N·m
    residual_limit: jax.Array  # (6,) N, N·m
    kp: jax.Array  # (29,) N·m/rad
    kd: jax.Array  # (29,) N·m·s/rad
    base_damping: jax.Array  # (nv,) dof_damping of the built model
    jnt_range: jax.Array  # (29, 2) rad
    body_weight_n: jax.Array  # ()
    friction: jax.Array  # (ncon,) Coulomb μ of each contact slot
    root_kp: jax.Array  # (6,) residual PD on the root pose: N/m, N·m/rad
    root_kd: jax.Array  # (6,) N·s/m, N·m·s/rad
    grip_safety: jax.Array  # () the ID's squeeze over what friction needs to hold the object


@_register
@dataclass(frozen=True)
class DraftArrays:
    """The draft as traced arrays (frames k = 0..H)."""

    qpos: jax.Array  # (H+1, nq)
    qvel: jax.Array  # (H+1, nv)
    gates: jax.Array  # (H+1, M) χ
    contacts: jax.Array  # (H+1, M) c
    t_rel_pos: jax.Array  # (H+1, M, 3)
    t_rel_mat: jax.Array  # (H+1, M, 3, 3)
    keypoint_pos: jax.Array  # (H+1, M, 3) draft keypoints (forward kinematics of q̂)
    body_pos: jax.Array  # (H+1, nb, 3) draft positions of the tracked bodies
    goal_pos: jax.Array  # (3,)
    goal_quat: jax.Array  # (4,)


def _geom_groups(mj: Any, geom_pairs: np.ndarray) -> dict[str, Any]:
    """Classify every contact slot by the geoms it joins."""
    import mujoco

    pelvis = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, "pelvis")
    human = {g for g in range(mj.ngeom) if mj.body_rootid[mj.geom_bodyid[g]] == pelvis}
    gname = [mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in range(mj.ngeom)]
    # a keypoint's own geoms are the geoms on its site's body (names may change, bodies don't)
    kp_body = {
        mj.site_bodyid[mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, k)]: k
        for k in FOOT_KEYPOINTS + PALM_KEYPOINTS
    }

    def kind(g: int) -> str:
        n = gname[g]
        if g in human:
            kp = kp_body.get(mj.geom_bodyid[g])
            if kp is None:
                return "body"
            return ("foot_" if kp in FOOT_KEYPOINTS else "palm_") + kp[0]
        if n == "object_geom" or n in HANDLE_GEOMS:  # a hand-hold is part of the object
            return "object"
        if n == "floor":
            return "floor"
        return "scene" if n in SURFACES or n.startswith("obstacle") else "other"

    kinds = [frozenset((kind(int(a)), kind(int(b)))) for a, b in geom_pairs]
    human_kinds = {"foot_l", "foot_r", "palm_l", "palm_r", "body"}

    def slots(pred) -> tuple[int, ...]:
        return tuple(i for i, k in enumerate(kinds) if pred(k))

    kp_slots = [
        slots(lambda k: k == {"foot_l", "floor"}),
        slots(lambda k: k == {"foot_r", "floor"}),
        slots(lambda k: k == {"palm_l", "object"}),
        slots(lambda k: k == {"palm_r", "object"}),
    ]
    return {
        "keypoint_slots": kp_slots,
        "nonfoot_floor_slots": slots(
            lambda k: "floor" in k and bool(k & {"body", "palm_l", "palm_r"})
        ),
        "object_floor_slots": slots(lambda k: k == {"object", "floor"}),
        "clearance_slots": slots(lambda k: "scene" in k and bool(k & human_kinds)),
        "object_support_slots": slots(lambda k: k == {"object", "scene"}),
        "grip_slots": kp_slots[2] + kp_slots[3],
    }


_FORWARD: dict[str, Any] = {}


def stand_data(sim: Any) -> Any:
    """MJX data of the model at its stand pose (jitted forward; contact slots in MJX order)."""
    from mujoco import mjx

    if "fn" not in _FORWARD:
        _FORWARD["fn"] = jax.jit(lambda m, q: mjx.forward(m, mjx.make_data(m).replace(qpos=q)))
    return _FORWARD["fn"](sim.mjx_model, jnp.asarray(sim.qpos_stand, jnp.float32))


def make_layout(sim: Any, d_stand: Any = None, geom_pairs: np.ndarray | None = None) -> Layout:
    """Index tables of a SimModel. The contact slots are MJX's (one mjx.forward at the stand
    pose gives their order), or those of `geom_pairs` (e.g. MuJoCo C's explicit pairs, with no
    MJX call) where given."""
    mj = sim.mj_model
    if geom_pairs is None:
        d = stand_data(sim) if d_stand is None else d_stand
        geom_pairs = np.asarray(d._impl.contact.geom)
    groups = _geom_groups(mj, geom_pairs)
    width = max(1, max(len(s) for s in groups["keypoint_slots"]))
    kp_slots = tuple(tuple(s) + (-1,) * (width - len(s)) for s in groups["keypoint_slots"])
    pelvis = sim.body_ids["pelvis"]
    track = tuple(b for b in range(1, mj.nbody) if mj.body_rootid[b] == pelvis)
    return Layout(
        nq=mj.nq,
        nv=mj.nv,
        nu=mj.nu,
        hinge_qpos_adr=tuple(int(i) for i in sim.hinge_qpos_adr),
        hinge_dof_adr=tuple(int(i) for i in sim.hinge_dof_adr),
        object_qpos_adr=int(sim.object_qpos_adr),
        object_dof_adr=int(sim.object_dof_adr),
        object_body_id=int(sim.body_ids["object"]),
        object_geom_id=int(sim.geom_ids["object_geom"]),
        pelvis_body_id=int(pelvis),
        keypoint_site_ids=tuple(int(i) for i in sim.keypoint_site_ids),
        keypoint_on_object=KEYPOINT_ON_OBJECT,
        track_body_ids=track,
        keypoint_slots=kp_slots,
        nonfoot_floor_slots=groups["nonfoot_floor_slots"],
        object_floor_slots=groups["object_floor_slots"],
        clearance_slots=groups["clearance_slots"],
        object_support_slots=groups["object_support_slots"],
        grip_slots=groups["grip_slots"],
        ncon=int(geom_pairs.shape[0]),
        balance_gain=float(sim.spec.execution.balance_gain),
        root_velocity_target=bool(sim.spec.execution.root_velocity_target),
    )


def make_sim_arrays(sim: Any, d_stand: Any = None, dtype=jnp.float32) -> SimArrays:
    """Traced variant numbers of a SimModel."""
    from core.execute.init_ff import GRIP_SAFETY, HANDLE_GRIP_SAFETY

    mj = sim.mj_model
    d = stand_data(sim) if d_stand is None else d_stand
    friction = np.asarray(d._impl.contact.friction)[:, 0]
    hinge_jnt = [mj.dof_jntid[a] for a in sim.hinge_dof_adr]
    # The residual also acts as a bounded PD on the root pose (as RRA does): it saturates at
    # its bound for 2 cm / 0.05 rad error; damping critical for the whole body's mass/inertia.
    bound = np.asarray(sim.residual_limit, dtype=float)
    root_kp = np.concatenate([bound[:3] / ROOT_HOLD_M, bound[3:] / ROOT_HOLD_RAD])
    inertia = np.array([sim.body_mass_kg] * 3 + [ROOT_INERTIA_KGM2] * 3)
    root_kd = 2.0 * np.sqrt(root_kp * inertia)
    f = lambda x: jnp.asarray(np.asarray(x, dtype=float), dtype=dtype)  # noqa: E731
    return SimArrays(
        m=sim.mjx_model,
        torque_limit=f(sim.torque_limit),
        residual_limit=f(sim.residual_limit),
        kp=f(sim.kp),
        kd=f(sim.kd),
        base_damping=f(mj.dof_damping),
        jnt_range=f(mj.jnt_range[hinge_jnt]),
        body_weight_n=f(sim.body_mass_kg * 9.81),
        friction=f(friction),
        root_kp=f(root_kp),
        root_kd=f(root_kd),
        grip_safety=f(HANDLE_GRIP_SAFETY if has_handles(sim) else GRIP_SAFETY),
    )


def make_draft_arrays(sim: Any, lay: Layout, draft: Any, dtype=jnp.float32) -> DraftArrays:
    """Traced draft arrays, with the draft's keypoints and body positions by MJX kinematics."""
    from mujoco import mjx

    from core.metrics.signals import quat_to_mat

    m = sim.mjx_model
    d0 = mjx.make_data(m)

    @jax.jit
    def kin(qpos):
        d = mjx.kinematics(m, d0.replace(qpos=qpos))
        return d.site_xpos[np.asarray(lay.keypoint_site_ids)], d.xpos[
            np.asarray(lay.track_body_ids)
        ]

    kp, body = jax.vmap(kin)(jnp.asarray(draft.qpos))
    f = lambda x: jnp.asarray(np.asarray(x, dtype=float), dtype=dtype)  # noqa: E731
    return DraftArrays(
        qpos=f(draft.qpos),
        qvel=f(draft.qvel),
        gates=f(draft.gates),
        contacts=f(draft.contacts),
        t_rel_pos=f(draft.t_rel_pos),
        t_rel_mat=f(quat_to_mat(np.asarray(draft.t_rel_quat))),
        keypoint_pos=kp.astype(dtype),
        body_pos=body.astype(dtype),
        goal_pos=f(draft.goal_pos),
        goal_quat=f(draft.goal_quat),
    )
