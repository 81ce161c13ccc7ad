"""Adapter from the nets to core.execute.rollout's controller protocol (obs in, Δτ, α_d out)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import Array

from core.nets.config import NetDims
from core.nets.controller import BioTerms, Controller, StepInputs, StepOut, step, trainable_filter

PALM_GATES = (2, 3)  # l_palm, r_palm in KEYPOINTS = (l_foot, r_foot, l_palm, r_palm)
PRIOR_CTX_DIM = 5  # prior_context: gravity direction in the pelvis frame (3) + 2 palm loads


class NetState(NamedTuple):
    """Controller state carried by the scan: LiMN memory and the latest step's outputs (copy
    `state.last` into the per-step frame dict to stack π, w, τ_bio, λ_bio for the losses)."""

    h: Array
    last: StepOut


def quat_to_mat(quat_wxyz: Array) -> Array:
    """(3, 3) rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = quat_wxyz / jnp.linalg.norm(quat_wxyz)
    return jnp.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def prior_context(root_quat_wxyz: Array, gates: Array, load_ratio: Array | float) -> Array:
    """(5,) LagBioPN context: unit gravity direction in the pelvis frame (what a hinge-only
    V(q) cannot see) and the palm gates × object mass / body mass (the carried load)."""
    g_pelvis = quat_to_mat(root_quat_wxyz).T @ jnp.array([0.0, 0.0, -1.0], root_quat_wxyz.dtype)
    palms = jnp.stack([gates[i] for i in PALM_GATES]) * load_ratio
    return jnp.concatenate([g_pelvis, palms.astype(g_pelvis.dtype)])


def inputs_from_obs(
    obs: dict[str, Array], dims: NetDims, scene_context: Array, load_ratio: Array | float
) -> StepInputs:
    """StepInputs from rollout.observation's dict.

    Reads q, qd, q_hat (29,), gates (M,), root (7,), object (7,); optional qd_hat, qdd_hat (draft
    hinge velocity/acceleration at k, zeros if absent) and scene (overrides scene_context, so
    a vmapped sweep can vary it per trial). The object position is taken relative to the root.
    The prior is evaluated on the draft's hinge state (q̂, q̂̇, q̂̈): τ_bio is then the prior's
    torque for the intended motion, and ℓ_bio pulls the applied τ toward it."""
    q, zeros = obs["q"], jnp.zeros_like(obs["q"])
    obj, root = obs["object"], obs["root"]
    object_pose = jnp.concatenate([obj[:3] - root[:3], obj[3:]])
    if dims.n_prior_ctx == 0:
        bio_ctx = jnp.zeros((0,), q.dtype)
    elif dims.n_prior_ctx == PRIOR_CTX_DIM:
        bio_ctx = prior_context(root[3:7], obs["gates"], load_ratio)
    else:
        raise ValueError(
            f"dims.n_prior_ctx: {dims.n_prior_ctx} is not 0 or {PRIOR_CTX_DIM} (prior_context)"
        )
    qd_hat = obs.get("qd_hat", zeros)
    return StepInputs(
        q=q, qdot=obs["qd"], object_pose=object_pose, gates_chi=obs["gates"],
        scene_context=jnp.asarray(obs.get("scene", scene_context), q.dtype),
        draft_q=obs["q_hat"], draft_qdot=qd_hat,
        bio_q=obs["q_hat"], bio_qdot=qd_hat, bio_qddot=obs.get("qdd_hat", zeros), bio_ctx=bio_ctx,
    )  # fmt: skip


def execute_controller(
    ctrl: Controller, *, nu: int, scene_context: Array, load_ratio: float = 0.0
) -> tuple[Callable[[Any, NetState, dict[str, Array]], tuple[Array, Array, NetState]], Any,
           NetState]:  # fmt: skip
    """(controller_fn, params_0, state_0) for core.execute.rollout's Controller protocol.

    controller_fn(params, state, obs) -> (Δτ (nu,), α_d (n_act,), state'): Δτ is PCRNN's output
    on the first n_act actuators (the hinges) and 0 on the rest (the root residual). params_0 is
    the trainable partition (trainable_filter); the rest of ctrl is closed over (frozen ψ,
    ε_τ, switched-off nets). Start each rollout from state_0 (h = 0)."""
    params, static = eqx.partition(ctrl, trainable_filter(ctrl))
    if ctrl.dims.n_act > nu:
        raise ValueError(f"nu: {nu} is below dims.n_act = {ctrl.dims.n_act}")
    context = jnp.asarray(scene_context, jnp.float32)

    def controller_fn(p, state: NetState, obs: dict[str, Array]):
        c = eqx.combine(p, static)
        out = step(c, state.h, inputs_from_obs(obs, c.dims, context, load_ratio))
        dtau = jnp.zeros((nu,), out.delta_tau.dtype).at[: c.dims.n_act].set(out.delta_tau)
        return dtau, out.alpha_d, NetState(out.h_next, out)

    d = ctrl.dims
    zero_out = StepOut(
        jnp.zeros(d.n_act), jnp.ones(d.n_act), jnp.zeros(6), jnp.zeros(6),
        jnp.zeros(ctrl.config.d_h), BioTerms(jnp.zeros(d.n_prior), jnp.zeros(())),
    )  # fmt: skip
    state0 = NetState(ctrl.initial_memory(), jax.tree_util.tree_map(jnp.asarray, zero_out))
    return controller_fn, params, state0
