"""The shared feature z(t) of Module B and its memory-augmented form z̃ = [z, h]."""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array


def _check_shape(name: str, x: Array, shape: tuple[int, ...]) -> Array:
    x = jnp.asarray(x)
    if x.shape != shape:
        raise ValueError(f"make_feature: {name} has shape {x.shape}, expected {shape}")
    return x


def soft_clip(x: Array, c: float) -> Array:
    """c·tanh(x / c): identity near 0, bounded by c; keeps z finite and O(1) for any input."""
    return c * jnp.tanh(x / c)


def canonical_quat(quat_wxyz: Array) -> Array:
    """Unit quaternion with w ≥ 0 (q and −q are the same rotation, the net sees one)."""
    n = jnp.sqrt(jnp.sum(quat_wxyz**2) + 1e-12)
    u = quat_wxyz / n
    return jnp.where(u[0] < 0, -u, u)


def make_feature(
    q: Array,
    qdot: Array,
    object_pose: Array,
    gates_chi: Array,
    scene_context: Array,
    draft_q_t: Array,
    draft_qdot_t: Array,
    *,
    qdot_scale_s: float = 0.1,
    pos_scale_m: float = 1.0,
    clip: float = 5.0,
) -> Array:
    """Shared feature z(t) (pure; shapes are checked at trace time).

    Args:
      q: (n_q,) generalised coordinates [rad] (the runner's choice, e.g. the 29 hinges).
      qdot: (n_q,) their velocities [rad/s].
      object_pose: (7,) object position [m] and orientation quaternion (w, x, y, z); the
        position should be relative to the pelvis (world-aligned axes) so z is
        translation-invariant.
      gates_chi: (M,) phase gates χ_j(t) in [0, 1].
      scene_context: (n_ctx,) dimensionless scene descriptors, pre-normalised by the caller
        (e.g. object mass / body mass, friction μ, platform height / stature).
      draft_q_t, draft_qdot_t: (n_q,) the draft q̂(t), q̂̇(t) at the same step.
      qdot_scale_s, pos_scale_m, clip: normalisation (NetConfig.qdot_scale_s, ...).

    Returns:
      z: (4·n_q + 7 + M + n_ctx,) = soft_clip([q̂, q − q̂, s·q̇, s·(q̇ − q̂̇), p/ℓ, quat, χ, ctx]),
      every entry in (−clip, clip).
    """
    q = jnp.asarray(q)
    if q.ndim != 1:
        raise ValueError(f"make_feature: q has shape {q.shape}, expected (n_q,)")
    n_q = q.shape[0]
    qdot = _check_shape("qdot", qdot, (n_q,))
    draft_q_t = _check_shape("draft_q_t", draft_q_t, (n_q,))
    draft_qdot_t = _check_shape("draft_qdot_t", draft_qdot_t, (n_q,))
    object_pose = _check_shape("object_pose", object_pose, (7,))
    gates_chi = jnp.asarray(gates_chi)
    scene_context = jnp.asarray(scene_context)
    for name, x in (("gates_chi", gates_chi), ("scene_context", scene_context)):
        if x.ndim != 1:
            raise ValueError(f"make_feature: {name} has shape {x.shape}, expected a vector")
    parts = [
        draft_q_t,
        q - draft_q_t,
        qdot_scale_s * qdot,
        qdot_scale_s * (qdot - draft_qdot_t),
        object_pose[:3] / pos_scale_m,
        canonical_quat(object_pose[3:]),
        gates_chi,
        scene_context,
    ]
    dtype = jnp.result_type(*parts)
    z = jnp.concatenate([p.astype(dtype) for p in parts])
    return soft_clip(z, clip)


def augment(z: Array, h: Array) -> Array:
    """z̃ = [z, h] (h ≡ 0 when LiMN is switched off)."""
    return jnp.concatenate([z, h.astype(z.dtype)])
