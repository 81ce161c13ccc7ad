"""Offline distillation of LagBioPN on teacher trajectories (Eq. 8) and versioned weight files."""

from __future__ import annotations

import json
import os
import uuid
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax import Array

from core.nets.lagbiopn import LagBioPN, dist_loss

PRIOR_FORMAT_VERSION = 1


def psi_filter(prior: LagBioPN) -> LagBioPN:
    """Mask of ψ = (l_net, v_net) float arrays: what distillation trains (never the gate)."""
    mask = jax.tree_util.tree_map(lambda _: False, prior)
    for part in ("l_net", "v_net"):
        sub = jax.tree_util.tree_map(eqx.is_inexact_array, getattr(prior, part))
        mask = eqx.tree_at(lambda m, p=part: getattr(m, p), mask, sub)
    return mask


def _teacher_arrays(q, qd, qdd, tau, ctx, n: int, n_ctx: int) -> tuple[Array, ...]:
    arrays = {"teacher_q": q, "teacher_qd": qd, "teacher_qdd": qdd, "teacher_tau": tau}
    out = []
    n_rows = np.shape(q)[0] if np.ndim(q) == 2 else -1
    for name, a in arrays.items():
        a = np.asarray(a, np.float32)
        if a.ndim != 2 or a.shape[1] != n or a.shape[0] != n_rows or n_rows < 1:
            raise ValueError(
                f"distill: {name} has shape {a.shape}, expected (N ≥ 1, {n})"
                f" with the same N as teacher_q"
            )
        if not np.all(np.isfinite(a)):
            raise ValueError(f"distill: {name} has non-finite entries")
        out.append(jnp.asarray(a))
    if ctx is None:
        ctx = np.zeros((n_rows, n_ctx), np.float32)
    ctx = np.asarray(ctx, np.float32)
    if ctx.shape != (n_rows, n_ctx):
        want = (n_rows, n_ctx)
        raise ValueError(f"distill: teacher_ctx has shape {ctx.shape}, expected {want}")
    return (*out, jnp.asarray(ctx))


def teacher_from_rollout(
    q: np.ndarray, qdot: np.ndarray, tau: np.ndarray, dt_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Teacher samples from one feasible rollout at the prior's coordinates (host side).

    Args:
      q, qdot: (H+1, n) states x_0..x_H [rad, rad/s]; tau: (H, n) torque applied at k [N·m];
      dt_s: control step [s].
    Returns:
      (q_k, q̇_k, q̈_k, τ_k) for k = 0..H−1, each (H, n), with q̈_k = (q̇_{k+1} − q̇_k)/Δt (the
      acceleration the semi-implicit step realised under τ_k).
    """
    q, qdot, tau = (np.asarray(a, np.float64) for a in (q, qdot, tau))
    if q.ndim != 2 or qdot.shape != q.shape or tau.shape != (q.shape[0] - 1, q.shape[1]):
        raise ValueError(
            f"teacher_from_rollout: shapes q {q.shape}, qdot {qdot.shape}, tau"
            f" {tau.shape}; expected (H+1, n), (H+1, n), (H, n)"
        )
    if not dt_s > 0:
        raise ValueError(f"teacher_from_rollout: dt_s {dt_s!r} must be > 0 s")
    qdd = np.diff(qdot, axis=0) / dt_s
    return q[:-1], qdot[:-1], qdd, tau


def dataset_dist_loss(
    prior,
    q,
    qd,
    qdd,
    tau,
    ctx=None,
    *,
    lambda_p=1e-2,
    beta=1.0,
    tau_scale_nm=1.0,
    power_scale_w=1.0,
) -> Array:
    """Mean L_dist over teacher samples (N, n); scalar."""
    n_ctx = getattr(prior, "n_ctx", 0)
    if ctx is None:
        ctx = jnp.zeros((q.shape[0], n_ctx), q.dtype)

    def one(qi, qdi, qddi, ti, ci):
        return dist_loss(
            prior,
            qi,
            qdi,
            qddi,
            ti,
            ci,
            lambda_p=lambda_p,
            beta=beta,
            tau_scale_nm=tau_scale_nm,
            power_scale_w=power_scale_w,
        )

    return jnp.mean(jax.vmap(one)(q, qd, qdd, tau, ctx))


def distill(
    prior: LagBioPN,
    teacher_q: Array,
    teacher_qd: Array,
    teacher_qdd: Array,
    teacher_tau: Array,
    steps: int,
    key: Array,
    *,
    teacher_ctx: Array | None = None,
    lr: float = 1e-3,
    batch_size: int = 256,
    grad_clip: float = 1.0,
    lambda_p: float = 1e-2,
    beta: float = 1.0,
    tau_scale_nm: float = 1.0,
    power_scale_w: float = 1.0,
) -> LagBioPN:
    """Fit ψ (L and V nets) to teacher torques by Adam on L_dist (Eq. 8); gate untouched.

    Args:
      teacher_q, teacher_qd, teacher_qdd, teacher_tau: (N, n) feasible-teacher samples in the
        prior's coordinates [rad, rad/s, rad/s², N·m] (e.g. inverse dynamics of a successful
        rollout at the hinges). teacher_ctx: (N, n_ctx) or None.
      steps: Adam steps (minibatches of batch_size drawn with replacement, or the full set
        when N ≤ batch_size). key: PRNG key for the minibatches.
    Returns:
      the fitted prior (same structure and static fields).
    """
    if not isinstance(steps, int) or steps < 0:
        raise ValueError(f"distill: steps {steps!r} must be an int ≥ 0")
    q, qd, qdd, tau, ctx = _teacher_arrays(
        teacher_q, teacher_qd, teacher_qdd, teacher_tau, teacher_ctx, prior.n, prior.n_ctx
    )
    n_rows = q.shape[0]
    params, static = eqx.partition(prior, psi_filter(prior))
    opt = optax.chain(optax.clip_by_global_norm(grad_clip), optax.adam(lr))
    kw = dict(lambda_p=lambda_p, beta=beta, tau_scale_nm=tau_scale_nm, power_scale_w=power_scale_w)

    def loss_fn(p, idx):
        model = eqx.combine(p, static)
        return dataset_dist_loss(model, q[idx], qd[idx], qdd[idx], tau[idx], ctx[idx], **kw)

    @eqx.filter_jit
    def run(p, k):
        def body(carry, k_step):
            p, s = carry
            if n_rows <= batch_size:
                idx = jnp.arange(n_rows)
            else:
                idx = jax.random.randint(k_step, (batch_size,), 0, n_rows)
            grads = jax.grad(loss_fn)(p, idx)
            updates, s = opt.update(grads, s, p)
            return (eqx.apply_updates(p, updates), s), None

        (p, _), _ = jax.lax.scan(body, (p, opt.init(p)), jax.random.split(k, steps))
        return p

    if steps == 0:
        return prior
    return eqx.combine(run(params, key), static)


# ---- versioned weight files ---------------------------------------------------------------


def prior_hyper(prior: LagBioPN) -> dict:
    """The hyperparameters that rebuild this prior's skeleton (JSON-safe)."""
    width = prior.l_net.width_size
    depth = prior.l_net.depth
    zt_dim = prior.gate.in_size
    return {
        "n": prior.n,
        "n_ctx": prior.n_ctx,
        "zt_dim": zt_dim,
        "width": width,
        "depth": depth,
        "eps_m": prior.eps_m,
        "inertia_scale": prior.inertia_scale,
        "potential_scale_j": prior.potential_scale_j,
        "lambda_max": prior.lambda_max,
    }


def prior_like(hyper: dict) -> LagBioPN:
    """A shape-only skeleton (eval_shape: no compute) for eqx.tree_deserialise_leaves."""
    return eqx.filter_eval_shape(
        LagBioPN.init,
        jax.random.PRNGKey(0),
        hyper["n"],
        hyper["n_ctx"],
        hyper["zt_dim"],
        hyper["width"],
        hyper["depth"],
        eps_m=hyper["eps_m"],
        inertia_scale=hyper["inertia_scale"],
        potential_scale_j=hyper["potential_scale_j"],
        lambda_max=hyper["lambda_max"],
    )


def prior_filename(spec_hash: str) -> str:
    """`lagbiopn-v<format>-<first 16 hex of the spec hash>.eqx`."""
    if not spec_hash or not all(ch in "0123456789abcdef" for ch in spec_hash.lower()):
        raise ValueError(f"spec_hash: {spec_hash!r} must be a non-empty hex string")
    return f"lagbiopn-v{PRIOR_FORMAT_VERSION}-{spec_hash.lower()[:16]}.eqx"


def save_prior(
    directory: str | Path, prior: LagBioPN, spec_hash: str, *, meta: dict | None = None
) -> Path:
    """Write the weights (eqx.tree_serialise_leaves) and a JSON header beside them; return the
    .eqx path. The header holds the format version, full spec hash and hyperparameters.

    Atomic for concurrent workers sharing one cache directory: both files are written under
    unique temporary names and renamed into place, the header first, so a reader that finds
    the .eqx file finds it whole and its header beside it (two workers distilling the same
    prior both write complete files; the last rename wins)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / prior_filename(spec_hash)
    header = {
        "format_version": PRIOR_FORMAT_VERSION,
        "spec_hash": spec_hash,
        "hyper": prior_hyper(prior),
        "meta": meta or {},
    }
    tag = f".{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp"
    tmp_w, tmp_h = path.with_name(path.name + tag), path.with_suffix(".json" + tag)
    try:
        eqx.tree_serialise_leaves(tmp_w, prior)
        tmp_h.write_text(json.dumps(header, indent=1, sort_keys=True))
        os.replace(tmp_h, path.with_suffix(".json"))
        os.replace(tmp_w, path)
    finally:
        tmp_w.unlink(missing_ok=True)
        tmp_h.unlink(missing_ok=True)
    return path


def load_prior(path: str | Path, *, expected_spec_hash: str | None = None) -> LagBioPN:
    """Read a prior written by save_prior, checking format version and (optionally) hash."""
    path = Path(path)
    header = json.loads(path.with_suffix(".json").read_text())
    if header.get("format_version") != PRIOR_FORMAT_VERSION:
        raise ValueError(
            f"{path}: format_version {header.get('format_version')!r}, this code"
            f" reads {PRIOR_FORMAT_VERSION}"
        )
    if expected_spec_hash is not None and header["spec_hash"] != expected_spec_hash:
        raise ValueError(
            f"{path}: spec_hash {header['spec_hash'][:16]}… does not match the"
            f" expected {expected_spec_hash[:16]}…"
        )
    like = prior_like(header["hyper"])
    return eqx.tree_deserialise_leaves(path, like)
