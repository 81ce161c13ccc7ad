"""The Module B control bundle: the four nets, their per-step function and the trainable mask."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from core.nets.bsnn import BSNN, constant_schedule, schedule_loss
from core.nets.config import NetConfig, NetDims, Switches
from core.nets.distill import prior_hyper, prior_like
from core.nets.feature import augment, make_feature
from core.nets.lagbiopn import LagBioPN, bio_step_loss, gate_step_loss
from core.nets.limn import LiMN
from core.nets.pcrnn import PCRNN

CONTROLLER_FORMAT_VERSION = 1


class StepInputs(eqx.Module):
    """Per-step inputs (one example; stack a leading axis and vmap for batches).

    q, qdot, draft_q, draft_qdot: (n_q,); object_pose: (7,); gates_chi: (M,);
    scene_context: (n_ctx,) — see make_feature. bio_q, bio_qdot, bio_qddot: (n_prior,) the
    prior's coordinates and the trajectory acceleration q̈ it is evaluated at (recommended: the
    draft's hinge acceleration at t_k); bio_ctx: (n_prior_ctx,)."""

    q: Array
    qdot: Array
    object_pose: Array
    gates_chi: Array
    scene_context: Array
    draft_q: Array
    draft_qdot: Array
    bio_q: Array
    bio_qdot: Array
    bio_qddot: Array
    bio_ctx: Array


class BioTerms(NamedTuple):
    tau_bio: Array  # (n_prior,) N·m; zeros when lagbiopn is off
    lambda_bio: Array  # scalar; 0 when lagbiopn is off


class StepOut(NamedTuple):
    delta_tau: Array  # (n_act,)
    alpha_d: Array  # (n_act,)
    weights: Array  # (6,) w_⋆ = w_tot π_⋆, order OMEGA
    pi: Array  # (6,)
    h_next: Array  # (d_h,)
    bio: BioTerms


class Controller(eqx.Module):
    """All four nets (always present, so every method has one pytree shape) + static config."""

    limn: LiMN
    pcrnn: PCRNN
    bsnn: BSNN
    prior: LagBioPN
    config: NetConfig = eqx.field(static=True)
    dims: NetDims = eqx.field(static=True)

    @property
    def switches(self) -> Switches:
        return self.config.switches

    @property
    def zt_dim(self) -> int:
        return self.dims.z_dim + self.config.d_h

    @staticmethod
    def init(
        key: Array, dims: NetDims, config: NetConfig, *, torque_limit_nm: Array | None = None
    ) -> Controller:
        return init(key, dims, config, torque_limit_nm=torque_limit_nm)

    def initial_memory(self) -> Array:
        """h_0 (reset at each trajectory start)."""
        return self.limn.initial_state()

    def with_prior(self, prior: LagBioPN) -> Controller:
        """The bundle with a distilled prior (shapes must match)."""
        have = (prior.n, prior.n_ctx, prior.gate.in_size)
        need = (self.dims.n_prior, self.dims.n_prior_ctx, self.zt_dim)
        if have != need:
            raise ValueError(
                f"with_prior: prior has (n, n_ctx, z̃ dim) = {have}, the controller needs {need}"
            )
        return eqx.tree_at(lambda c: c.prior, self, prior)

    def with_switches(self, switches: Switches) -> Controller:
        """Same parameters, other switches (one model per trial, any method)."""
        return dataclasses.replace(self, config=self.config.replace(switches=switches))

    def __call__(self, h: Array, inp: StepInputs) -> StepOut:
        return step(self, h, inp)


def init(
    key: Array, dims: NetDims, config: NetConfig, *, torque_limit_nm: Array | None = None
) -> Controller:
    """Fresh nets. ε_τ = eps_tau_frac · torque_limit_nm [N·m] when limits are given, else
    eps_tau_frac (Δτ then is in units of each actuator's limit; the caller multiplies)."""
    c, zt = config, dims.z_dim + config.d_h
    if torque_limit_nm is None:
        eps = np.full((dims.n_act,), c.eps_tau_frac, np.float32)
    else:
        lim = np.asarray(torque_limit_nm, np.float32)  # host data: concrete, checked here
        if lim.shape != (dims.n_act,) or not np.all(lim > 0):
            raise ValueError(
                f"torque_limit_nm: shape {lim.shape}, expected ({dims.n_act},)"
                " with every entry > 0 N·m"
            )
        eps = c.eps_tau_frac * lim
    k_l, k_p, k_b, k_g = jax.random.split(key, 4)
    limn = LiMN.init(
        k_l,
        dims.z_dim,
        c.d_h,
        c.width,
        c.depth,
        dt_s=c.dt_s,
        tau_min_s=c.tau_min_s,
        tau_init_s=c.tau_init_s,
    )
    pcrnn = PCRNN.init(
        k_p,
        zt,
        dims.n_act,
        c.width,
        c.depth,
        eps_tau=eps,
        alpha_min=c.alpha_min,
        alpha_max=c.alpha_max,
    )
    bsnn = BSNN.init(
        k_b,
        zt,
        c.width,
        c.depth,
        temperature=c.temperature,
        w_tot=c.w_tot,
        const_weights=c.const_weights,
    )
    prior = LagBioPN.init(
        k_g,
        dims.n_prior,
        dims.n_prior_ctx,
        zt,
        c.width,
        c.depth,
        eps_m=c.eps_m,
        inertia_scale=c.inertia_scale,
        potential_scale_j=c.potential_scale_j,
        lambda_max=c.lambda_max,
    )
    return Controller(limn, pcrnn, bsnn, prior, config, dims)


def _frozen_psi(prior: LagBioPN) -> LagBioPN:
    """The prior with stop_gradient on ψ = (l_net, v_net); gradients still reach its inputs."""

    def stop(x):
        return jax.lax.stop_gradient(x) if eqx.is_array(x) else x

    frozen = [jax.tree_util.tree_map(stop, getattr(prior, n)) for n in ("l_net", "v_net")]
    return eqx.tree_at(lambda p: (p.l_net, p.v_net), prior, tuple(frozen))


def check_inputs(dims: NetDims, h: Array, inp: StepInputs, d_h: int) -> None:
    """Trace-time shape check of one example's inputs; ValueError names the field."""
    want = {
        "q": dims.n_q, "qdot": dims.n_q, "object_pose": 7, "gates_chi": dims.n_gates,
        "scene_context": dims.n_ctx, "draft_q": dims.n_q, "draft_qdot": dims.n_q,
        "bio_q": dims.n_prior, "bio_qdot": dims.n_prior, "bio_qddot": dims.n_prior,
        "bio_ctx": dims.n_prior_ctx,
    }  # fmt: skip
    for name, n in want.items():
        shape = jnp.shape(getattr(inp, name))
        if shape != (n,):
            raise ValueError(f"step: inputs.{name} has shape {shape}, expected ({n},)")
    if jnp.shape(h) != (d_h,):
        raise ValueError(f"step: h has shape {jnp.shape(h)}, expected ({d_h},)")


def _flags(ctrl: Controller, on: Array | None) -> tuple:
    """(pcrnn, bsnn, lagbiopn, limn): Python bools from the static switches, or the entries of
    a traced (4,) bool array `on` (one compiled graph then serves every method)."""
    if on is None:
        sw = ctrl.config.switches
        return sw.pcrnn, sw.bsnn, sw.lagbiopn, sw.limn
    if jnp.shape(on) != (4,):
        raise ValueError(f"step: on has shape {jnp.shape(on)}, expected (4,) (Switches order)")
    return tuple(on[i] for i in range(4))


def _pick(flag, on_fn, off_fn):
    """on_fn() if flag else off_fn(): a Python branch for a static flag, else jnp.where on every
    leaf (the off value is then exact, and no cotangent reaches the on branch's parameters)."""
    if isinstance(flag, bool):
        return on_fn() if flag else off_fn()
    return jax.tree_util.tree_map(lambda a, b: jnp.where(flag, a, b), on_fn(), off_fn())


def step(
    ctrl: Controller,
    h: Array,
    inp: StepInputs,
    on: Array | None = None,
    tau_bio: Array | None = None,
) -> StepOut:
    """One control step k (pure): z_k from the state, z̃_k = [z_k, h_k], then every net.

    Switched-off parts return their ablation values: Δτ = 0 and α_d = 1 (pcrnn), the constant
    schedule (bsnn), τ_bio = 0 and λ_bio = 0 (lagbiopn), h_next = h = 0 (limn). The switches
    are config.switches, or `on` (a traced (4,) bool array in Switches.ORDER) when given: every
    net is then evaluated and the off ones replaced by their ablation values. `tau_bio`
    (n_prior,): the frozen prior's torque evaluated by the caller (e.g. once per rollout on
    the draft, outside the scan); the bio_* inputs are then not used."""
    c = ctrl.config
    f_pcrnn, f_bsnn, f_bio, f_limn = _flags(ctrl, on)
    check_inputs(ctrl.dims, h, inp, c.d_h)
    z = make_feature(
        inp.q,
        inp.qdot,
        inp.object_pose,
        inp.gates_chi,
        inp.scene_context,
        inp.draft_q,
        inp.draft_qdot,
        qdot_scale_s=c.qdot_scale_s,
        pos_scale_m=c.pos_scale_m,
        clip=c.feature_clip,
    )
    h = _pick(f_limn, lambda: h, lambda: jnp.zeros_like(h))
    zt = augment(z, h)
    h_next = _pick(f_limn, lambda: ctrl.limn(h, z), lambda: h)
    nd = c.net_dtype  # "bfloat16" = mixed precision (spec execution.precision: mixed)
    delta_tau, alpha_d = _pick(f_pcrnn, lambda: ctrl.pcrnn(zt, nd), lambda: ctrl.pcrnn.off(z.dtype))
    pi, weights = _pick(
        f_bsnn, lambda: ctrl.bsnn(zt, nd), lambda: constant_schedule(c.const_weights, c.w_tot)
    )

    def bio_on() -> BioTerms:
        if tau_bio is not None:
            return BioTerms(jnp.asarray(tau_bio, z.dtype), ctrl.prior.gate_lambda(zt))
        prior = _frozen_psi(ctrl.prior)  # ψ frozen during execution (Alg. 2)
        tb = prior.tau_bio(inp.bio_q, inp.bio_qdot, inp.bio_qddot, inp.bio_ctx)
        return BioTerms(tb, ctrl.prior.gate_lambda(zt))

    bio = _pick(f_bio, bio_on, lambda: BioTerms(jnp.zeros_like(inp.bio_q), jnp.zeros((), z.dtype)))
    return StepOut(delta_tau, alpha_d, weights, pi, h_next, bio)


def regularisers(
    ctrl: Controller, outs: StepOut, tau: Array, qdot: Array, on: Array | None = None
) -> dict[str, Array]:
    """L_sch (Eq. 5), L_bio and L_λ (Eq. 9) over a horizon; exactly 0 for switched-off parts.

    Args:
      outs: StepOut stacked over k = 0..H−1 (the lax.scan output).
      tau: (H, n_prior) applied torque at the prior's coordinates [N·m]; qdot: (H, n_prior).
      on: as in `step` (None = config.switches).
    Returns:
      {"sch": scalar, "bio": scalar, "lambda": scalar}.
    """
    c = ctrl.config
    _, f_bsnn, f_bio, _ = _flags(ctrl, on)
    zero = jnp.zeros((), tau.dtype)
    sch = _pick(f_bsnn, lambda: schedule_loss(outs.pi, c.lambda_ent, c.lambda_sm), lambda: zero)

    def bio_on() -> tuple[Array, Array]:
        bio = jax.vmap(
            lambda t, tb, qd, lam: bio_step_loss(
                t,
                tb,
                qd,
                lam,
                rho_p=c.rho_p,
                beta=c.beta,
                tau_scale_nm=c.tau_scale_nm,
                power_scale_w=c.power_scale_w,
            )
        )(tau, outs.bio.tau_bio, qdot, outs.bio.lambda_bio)
        gate = gate_step_loss(
            outs.bio.lambda_bio, lambda_min=c.lambda_min, eta_lambda=c.eta_lambda, beta=c.beta
        )
        return c.dt_s * jnp.sum(bio), c.dt_s * jnp.sum(gate)

    bio, lam = _pick(f_bio, bio_on, lambda: (zero, zero))
    return {"sch": sch, "bio": bio, "lambda": lam}


def _mark(mask, tree, where):
    """Set mask[where] to True on the inexact-array leaves of tree[where]."""
    sub = jax.tree_util.tree_map(eqx.is_inexact_array, where(tree))
    return eqx.tree_at(where, mask, sub)


def trainable_filter(ctrl: Controller, switches: Switches | None = None) -> Controller:
    """Bool pytree (same structure as ctrl): True exactly on what the optimiser may update.

    Enabled LiMN (gate MLP, τ_raw, A), PCRNN (MLP; never ε_τ), BSNN (MLP), and the LagBioPN
    gate (if config.train_prior_gate); never ψ = (l_net, v_net). Use with
    `eqx.partition(ctrl, trainable_filter(ctrl))` and an optimiser on the first part."""
    sw = switches if switches is not None else ctrl.switches
    mask = jax.tree_util.tree_map(lambda _: False, ctrl)
    if sw.limn:
        mask = _mark(mask, ctrl, lambda c: c.limn)
    if sw.pcrnn:
        mask = _mark(mask, ctrl, lambda c: c.pcrnn.net)
    if sw.bsnn:
        mask = _mark(mask, ctrl, lambda c: c.bsnn.net)
    if sw.lagbiopn and ctrl.config.train_prior_gate:
        mask = _mark(mask, ctrl, lambda c: c.prior.gate)
    return mask


# ---- weight files ---------------------------------------------------------------------------


def save_controller(path: str | Path, ctrl: Controller, spec_hash: str) -> Path:
    """Weights via eqx.tree_serialise_leaves + a JSON header (dims, config, hash, version)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    eqx.tree_serialise_leaves(path, ctrl)
    header = {
        "format_version": CONTROLLER_FORMAT_VERSION,
        "spec_hash": spec_hash,
        "dims": dataclasses.asdict(ctrl.dims),
        "config": dataclasses.asdict(ctrl.config),
        "prior": prior_hyper(ctrl.prior),  # may differ from config (a distilled prior)
    }
    path.with_suffix(".json").write_text(json.dumps(header, indent=1, sort_keys=True))
    return path


def load_controller(path: str | Path, *, expected_spec_hash: str | None = None) -> Controller:
    """Inverse of save_controller (the skeleton is rebuilt from the header, then filled)."""
    path = Path(path)
    header = json.loads(path.with_suffix(".json").read_text())
    if header.get("format_version") != CONTROLLER_FORMAT_VERSION:
        raise ValueError(
            f"{path}: format_version {header.get('format_version')!r}, this code"
            f" reads {CONTROLLER_FORMAT_VERSION}"
        )
    if expected_spec_hash is not None and header["spec_hash"] != expected_spec_hash:
        raise ValueError(f"{path}: spec_hash does not match the expected one")
    cfg = dict(header["config"])
    cfg["switches"] = Switches(**cfg["switches"])
    cfg["const_weights"] = tuple(cfg["const_weights"])
    dims = NetDims(**header["dims"])
    like = eqx.filter_eval_shape(init, jax.random.PRNGKey(0), dims, NetConfig(**cfg))
    like = eqx.tree_at(lambda c: c.prior, like, prior_like(header["prior"]))
    return eqx.tree_deserialise_leaves(path, like)
