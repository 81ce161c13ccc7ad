"""The objective J_base of paper Eq. 3 over Ω = {t, c, g, p, e, s} (Table 1) + root residual.

Every term is a pure function of the stacked rollout frames 0..H (`frames`, from
rollout.with_frame0), the draft and the model arrays, returning one value per step k = 0..H-1
(evaluated on x_{k+1}). Discrete contact events (is a keypoint touching? is a slot active?) are
masks under stop_gradient: they select terms but pass no gradient.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import jax
import jax.numpy as jnp
import numpy as np

from core.execute.layout import N_HINGE, DraftArrays, Layout, SimArrays

TERMS = ("t", "c", "g", "p", "e", "s", "res")
CONTACT_TOL_M = 0.005
CLEARANCE_M = 0.01
FRICTION_MARGIN = 0.8  # penalise |f_t| above 80 % of the cone
POWER_BETA_PER_W = 0.05  # softplus sharpness of the positive-power proxy


@dataclass(frozen=True)
class LossWeights:
    """Fixed weights w_⋆ (BSNN replaces them with a per-step schedule later)."""

    t: float = 100.0
    c: float = 10.0
    g: float = 1000.0
    p: float = 1.0
    e: float = 0.1
    s: float = 1.0
    res: float = 10.0

    def as_array(self) -> jax.Array:
        return jnp.array([getattr(self, f.name) for f in fields(self)])


def default_weights() -> LossWeights:
    """A fresh default weight set."""
    return LossWeights()


def _quat_mat_err(mat: jax.Array, mat_hat: jax.Array) -> jax.Array:
    return jnp.sum((mat - mat_hat) ** 2, axis=(-2, -1))


def _object_mat_hat(lay: Layout, da: DraftArrays) -> jax.Array:
    q = da.qpos[:, lay.object_qpos_adr + 3 : lay.object_qpos_adr + 7]
    q = q / jnp.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    return jnp.stack([jnp.stack(r, axis=-1) for r in rows], axis=-2)


def loss_tracking(lay: Layout, fr: dict, da: DraftArrays) -> jax.Array:
    """L_t: draft keypoints, body positions, object pose (m², plus a rotation-matrix error)."""
    hq = np.asarray(lay.hinge_qpos_adr)
    body = jnp.mean(jnp.sum((fr["body_pos"] - da.body_pos) ** 2, -1), -1)
    kp = jnp.mean(jnp.sum((fr["keypoint_pos"] - da.keypoint_pos) ** 2, -1), -1)
    oa = lay.object_qpos_adr
    obj = jnp.sum((fr["qpos"][:, oa : oa + 3] - da.qpos[:, oa : oa + 3]) ** 2, -1)
    obj_rot = 0.01 * _quat_mat_err(fr["object_mat"], _object_mat_hat(lay, da))
    joints = 0.01 * jnp.mean((fr["qpos"][:, hq] - da.qpos[:, hq]) ** 2, -1)
    return (body + kp + obj + obj_rot + joints)[1:]


def _rel_pose(fr: dict) -> tuple[jax.Array, jax.Array]:
    """Object pose in keypoint frames, T_rel,j = T_j(q)^{-1} ξ: (T, M, 3), (T, M, 3, 3)."""
    r = fr["keypoint_mat"]
    p = jnp.einsum("tmji,tmj->tmi", r, fr["object_pos"][:, None] - fr["keypoint_pos"])
    mat = jnp.einsum("tmji,tjk->tmik", r, fr["object_mat"])
    return p, mat


def loss_contact(lay: Layout, fr: dict, da: DraftArrays, dt_s: float) -> jax.Array:
    """L_c: χ-gated tangential slip, contact loss (gap) and T_rel deviation from the draft."""
    gates = da.gates[1:]
    on_obj = jnp.asarray(lay.keypoint_on_object)
    p_rel, mat_rel = _rel_pose(fr)
    kp = fr["keypoint_pos"]
    # palm slip: motion of the palm in the object frame; foot slip: motion in the world
    rel_kp = jnp.einsum("tji,tmj->tmi", fr["object_mat"], kp - fr["object_pos"][:, None])
    v_obj = jnp.einsum("tij,tmj->tmi", fr["object_mat"][1:], jnp.diff(rel_kp, axis=0)) / dt_s
    v_w = jnp.diff(kp, axis=0) / dt_s
    v = jnp.where(on_obj[None, :, None], v_obj, v_w)
    n = fr["keypoint_mat"][1:, :, :, 2]
    v_t = v - jnp.sum(v * n, -1, keepdims=True) * n
    touching = jax.lax.stop_gradient(fr["keypoint_gap"][1:] < CONTACT_TOL_M)
    slip = jnp.where(touching, jnp.sum(v_t**2, -1), 0.0)
    gap = 100.0 * jax.nn.relu(fr["keypoint_gap"][1:]) ** 2
    dev = jnp.sum((p_rel[1:] - da.t_rel_pos[1:]) ** 2, -1) + 0.01 * _quat_mat_err(
        mat_rel[1:], da.t_rel_mat[1:]
    )
    dev = jnp.where(on_obj[None], dev, 0.0)
    return jnp.sum(gates * (slip + gap + dev), -1)


def loss_geometry(lay: Layout, fr: dict) -> jax.Array:
    """L_g: clearance of the body from scene surfaces/obstacles and object penetration (m²)."""
    dist = fr["contact_dist"][1:]
    out = jnp.zeros(dist.shape[0], dist.dtype)
    if lay.clearance_slots:
        out += jnp.sum(jax.nn.relu(CLEARANCE_M - dist[:, np.asarray(lay.clearance_slots)]) ** 2, -1)
    pen_slots = lay.object_support_slots + lay.nonfoot_floor_slots
    if pen_slots:
        out += jnp.sum(jax.nn.relu(-dist[:, np.asarray(pen_slots)]) ** 2, -1)
    return out


def loss_physical(lay: Layout, fr: dict, sa: SimArrays) -> jax.Array:
    """L_p: friction-cone feasibility and grip-force regularisation (forces in body weights)."""
    f = fr["contact_force"][1:] / sa.body_weight_n
    fn, ft = f[..., 0], jnp.sqrt(jnp.sum(f[..., 1:3] ** 2, -1) + 1e-12)
    cone = jnp.sum(jax.nn.relu(ft - FRICTION_MARGIN * sa.friction[None] * fn) ** 2, -1)
    grip = jnp.sum(f[:, np.asarray(lay.grip_slots)][..., 0] ** 2, -1) if lay.grip_slots else 0.0
    return 100.0 * cone + 0.1 * grip


def loss_energy(lay: Layout, fr: dict, sa: SimArrays) -> jax.Array:
    """L_e: smooth positive joint power (τ·q̇)_{+,β} per body weight × 1 m/s."""
    hv = np.asarray(lay.hinge_dof_adr)
    tau = fr["tau"][1:, :N_HINGE] - sa.kd * fr["qvel"][1:, hv]
    p = tau * fr["qvel"][1:, hv]
    sp = jax.nn.softplus(POWER_BETA_PER_W * p) / POWER_BETA_PER_W
    return jnp.sum(sp, -1) / sa.body_weight_n


def loss_smooth(lay: Layout, fr: dict, sa: SimArrays, dt_s: float) -> jax.Array:
    """L_s: torque rate (in limit units per step) and joint jerk (rad/s³, scaled)."""
    hv = np.asarray(lay.hinge_dof_adr)
    tau = fr["tau"][:, :N_HINGE] / sa.torque_limit
    rate = jnp.mean(jnp.diff(tau, axis=0) ** 2, -1)
    rate = rate.at[0].set(0.0)  # frame 0 has no applied torque
    qd = fr["qvel"][:, hv]
    acc = jnp.diff(qd, axis=0) / dt_s
    jerk = jnp.diff(acc, axis=0, prepend=acc[:1]) / dt_s
    return rate + 1e-8 * jnp.mean(jerk**2, -1)


def loss_residual(fr: dict, sa: SimArrays) -> jax.Array:
    """Root-residual penalty: squared wrench in body weights (N, and N·m per 1 m)."""
    return jnp.sum((fr["tau"][1:, N_HINGE:] / sa.body_weight_n) ** 2, -1)


def loss_terms(lay: Layout, fr: dict, da: DraftArrays, sa: SimArrays, dt_s: float) -> jax.Array:
    """(H, 7) per-step values of the terms in TERMS order."""
    return jnp.stack(
        [
            loss_tracking(lay, fr, da),
            loss_contact(lay, fr, da, dt_s),
            loss_geometry(lay, fr),
            loss_physical(lay, fr, sa),
            loss_energy(lay, fr, sa),
            loss_smooth(lay, fr, sa, dt_s),
            loss_residual(fr, sa),
        ],
        axis=-1,
    )


def objective(terms: jax.Array, weights: jax.Array, dt_s: float) -> tuple[jax.Array, jax.Array]:
    """J_base = Σ_k Σ_⋆ w_⋆(t_k) L_⋆ Δt. weights: (7,) fixed or (H, 7) per-step schedule.

    Returns (J, per-term sums (7,))."""
    w = jnp.broadcast_to(weights, terms.shape)
    per_term = jnp.sum(w * terms, axis=0) * dt_s
    return jnp.sum(per_term), per_term
