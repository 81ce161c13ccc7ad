"""Many executions of one model family as one vmapped, jitted call per chunk (Module B, Alg. 2).

A Job is one execution: its model arrays (SimArrays: masses, inertias, frictions, geometry are
leaves of the MJX model), its draft arrays and its initial state. Jobs of one Layout, H, S and
dt share one compiled graph per batch size: every leaf is stacked on a leading batch axis (a
model is ≈ 19 kB, so broadcasting shared leaves is not worth a second graph shape).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from core.evaluate import batch as B

GRAD_METHODS = ("exechoi", "no-pcrnn", "no-bsnn", "no-lagbiopn", "no-limn")
_CACHE: dict[tuple, Any] = {}


@dataclass(frozen=True)
class Job:
    """One execution: host model/draft (for metrics) and the traced arrays (for physics)."""

    label: dict[str, Any]
    sim: Any  # core.model.SimModel (metrics read its spec and joint ranges)
    draft: Any  # core.draft.Draft the metrics judge against (the executed window)
    lay: Any  # core.execute.layout.Layout
    sa: Any  # SimArrays
    da: Any  # DraftArrays
    qpos0: np.ndarray  # (nq,) initial state (the draft's frame 0, plus any replay noise)
    qvel0: np.ndarray  # (nv,)


@dataclass
class JobOut:
    """What one execution produced: frames 0..H (host), torques, positive power, history."""

    frames: dict[str, np.ndarray]
    tau: np.ndarray  # (H, nu)
    power_pos_w: np.ndarray  # (H,)
    losses: list[float | None] = field(default_factory=list)
    finite_grad_share: list[float] = field(default_factory=list)
    skipped_updates: int = 0


def _fns(lay: Any, horizon: int, substeps: int, dt_s: float, method: str) -> Any:
    from core.runner import compiled_for

    return compiled_for(lay, horizon, substeps, dt_s, method)


def _batched(lay, horizon, substeps, dt_s, method, ex, size, mesh) -> dict[str, Callable]:
    """Jitted vmapped functions for one family, method kind and batch size (cached)."""
    kind = {"draft-only": "replay", "pd-only": "forward"}.get(method, "bptt")
    key = (
        lay.key(),
        horizon,
        substeps,
        round(dt_s, 9),
        kind,
        size,
        mesh is not None,
        ex.lr,
        ex.grad_clip,
    )
    if key in _CACHE:
        return _CACHE[key]
    fns = _fns(lay, horizon, substeps, dt_s, method)
    out: dict[str, Callable] = {
        "x0": jax.jit(jax.vmap(fns.x0)),
        "init_ff": jax.jit(jax.vmap(fns.init_ff)),
        "replay": jax.jit(jax.vmap(fns.replay)),
        "forward": jax.jit(jax.vmap(fns.forward)),
    }
    if kind == "bptt":
        out.update(_bptt_fns(fns, ex))
    _CACHE[key] = out
    return out


def _bptt_fns(fns: Any, ex: Any) -> dict[str, Callable]:
    """One jitted BPTT iteration over the batch: loss, gradient, clip → AdamW, per-trial skip
    of non-finite updates (the same rule as core.execute.engine.optimise)."""
    import optax

    opt = optax.chain(optax.clip_by_global_norm(ex.grad_clip), optax.adamw(ex.lr))
    vg = jax.vmap(fns.loss_grad, in_axes=(0, 0, 0, 0, None))

    def step(sa, params, da, d0, w, state, last):
        (j, _, fr), g = vg(sa, params, da, d0, w)
        leaves = jax.tree.leaves(g)
        n_fin = sum(jnp.sum(jnp.isfinite(x).reshape(x.shape[0], -1), axis=1) for x in leaves)
        share = n_fin / sum(int(np.prod(x.shape[1:])) for x in leaves)
        ok = (share >= 1.0) & jnp.isfinite(j) & jnp.logical_not(last)
        upd, new_state = jax.vmap(opt.update)(g, state, params)
        new_params = optax.apply_updates(params, upd)

        def pick(new, old):
            return jnp.where(ok.reshape((-1,) + (1,) * (new.ndim - 1)), new, old)

        params = jax.tree.map(pick, new_params, params)
        state = jax.tree.map(pick, new_state, state)
        return params, state, j, share, fr

    return {"opt_init": jax.jit(jax.vmap(opt.init)), "step": jax.jit(step)}


def _executable(fb: dict[str, Any], name: str, args: tuple) -> Any:
    """The ahead-of-time compiled `name` for these argument shapes/shardings (cached)."""
    key = (
        name,
        tuple(
            (
                getattr(x, "shape", None),
                str(getattr(x, "dtype", "")),
                str(getattr(x, "sharding", "")),
            )
            for x in jax.tree.leaves(args)
        ),
    )
    if key not in fb:
        fb[key] = fb[name].lower(*args).compile()
    return fb[key]


def _chunk_inputs(jobs: Sequence[Job], size: int, mesh: Any) -> tuple[Any, Any, Any, Any]:
    sa = B.stack([j.sa for j in jobs], [0] * len(jax.tree.leaves(jobs[0].sa)), size)
    da = B.stack([j.da for j in jobs], [0] * len(jax.tree.leaves(jobs[0].da)), size)
    q0 = B.stack([np.asarray(j.qpos0, np.float32) for j in jobs], [0], size)
    v0 = B.stack([np.asarray(j.qvel0, np.float32) for j in jobs], [0], size)
    place = lambda t: B.place(t, [0] * len(jax.tree.leaves(t)), mesh)  # noqa: E731
    return place(sa), place(da), place(q0), place(v0)


def _check_stop(should_stop: Callable[[], bool] | None, where: str) -> None:
    if should_stop is not None and should_stop():
        from core.runner import Cancelled

        raise Cancelled(f"stopped {where}")


def _run_chunk(jobs, method, fb, ex, size, mesh, timeout_s, should_stop=None) -> list[JobOut]:
    """One compiled call per stage for up to `size` jobs (padded)."""
    from core.execute.losses import default_weights
    from core.metrics.signals import positive_power_w

    n = len(jobs)
    sa, da, q0, v0 = _chunk_inputs(jobs, size, mesh)

    def call(name: str, *args: Any, what: str = "") -> Any:
        exe = _executable(fb, name, args)  # compiles outside the timeout (compiles may be slow)
        return B.call_with_timeout(lambda: exe(*args), timeout_s, what or name)

    if method == "draft-only":
        frames = call("replay", sa, da)
        _, hinge, root = call("init_ff", sa, da)
        outs = []
        for i, fr in enumerate(B.unstack(frames, n)):
            h, r = np.asarray(hinge[i]), np.asarray(root[i])
            qd = np.asarray(jobs[i].da.qvel)[1:, np.asarray(jobs[i].lay.hinge_dof_adr)]
            tau = np.concatenate([h, r], axis=1)
            outs.append(JobOut(fr, tau, positive_power_w(h, qd)))
        return outs
    d0 = call("x0", sa, q0, v0)
    horizon = int(jobs[0].da.qpos.shape[0]) - 1
    if method == "pd-only":
        zeros = np.zeros((size, horizon, jobs[0].lay.nu), np.float32)
        params = {"tau_ff": B.place(zeros, [0], mesh), "ctrl": None}
        frames = call("forward", sa, params, da, d0)
        return [JobOut(fr, fr["tau"][1:], fr["power_pos_w"][1:]) for fr in B.unstack(frames, n)]
    units, _, _ = call("init_ff", sa, da)
    params = {"tau_ff": units, "ctrl": None}
    state = fb["opt_init"](params)
    w = default_weights().as_array()
    losses, shares = [], []
    fr = None
    for r in range(ex.iterations + 1):
        _check_stop(should_stop, f"at iteration {r}")
        last = jnp.asarray(r == ex.iterations)
        step_args = (sa, params, da, d0, w, state, last)
        params, state, j, share, fr = call("step", *step_args, what=f"bptt {r}")
        losses.append(np.asarray(j)[:n])
        shares.append(np.asarray(share)[:n])
    outs = []
    for i, f in enumerate(B.unstack(fr, n)):
        ls = [float(x[i]) if math.isfinite(float(x[i])) else None for x in losses]
        sh = [float(x[i]) for x in shares]
        skipped = sum(1 for k in range(ex.iterations) if sh[k] < 1.0 or ls[k] is None)
        outs.append(JobOut(f, f["tau"][1:], f["power_pos_w"][1:], ls, sh, skipped))
    return outs


def run_jobs(
    jobs: Sequence[Job],
    method: str,
    ex: Any,
    settings: B.BatchSettings | None = None,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> tuple[list[JobOut], dict[str, Any]]:
    """Execute every job with `method` in chunks; returns outputs (job order) and the batch
    settings used (batch size, devices, sharded, estimate)."""
    settings = settings or B.BatchSettings()
    if not jobs:
        return [], {}
    key0 = jobs[0].lay.key()
    horizon = int(jobs[0].da.qpos.shape[0]) - 1
    for j in jobs:
        if j.lay.key() != key0 or int(j.da.qpos.shape[0]) - 1 != horizon:
            raise ValueError(f"job {j.label}: not of the batch's model family (layout, H)")
    grad = method in GRAD_METHODS
    d_bytes = B.tree_bytes(
        jax.eval_shape(
            _fns(jobs[0].lay, horizon, ex.substeps, ex.dt_s, method).x0,
            jobs[0].sa,
            jobs[0].qpos0,
            jobs[0].qvel0,
        )
    )
    f_bytes = 4 * (2 * jobs[0].lay.ncon * 7 + jobs[0].lay.nq + jobs[0].lay.nv + 200)
    est = B.per_trial_bytes(d_bytes, f_bytes, horizon, ex.substeps, grad)
    size = B.choose_batch_size(len(jobs), est, settings)
    mesh = B.mesh_for(settings, size)
    fb = _batched(jobs[0].lay, horizon, ex.substeps, ex.dt_s, method, ex, size, mesh)
    timeout_s = B.call_timeout_s(settings)
    outs: list[JobOut] = []
    for c, rng in enumerate(B.chunks(len(jobs), size)):
        _check_stop(should_stop, f"before chunk {c + 1}")
        chunk = [jobs[i] for i in rng]
        outs += _run_chunk(chunk, method, fb, ex, size, mesh, timeout_s, should_stop)
        if progress is not None:
            progress(
                {
                    "stage": "batch",
                    "method": method,
                    "chunk": c + 1,
                    "done": len(outs),
                    "total": len(jobs),
                }
            )
    info = {
        "batch_size": size,
        "chunks": len(B.chunks(len(jobs), size)),
        "devices": [str(d) for d in B.devices()],
        "sharded": mesh is not None,
        "per_trial_bytes_estimate": est,
        "timeout_s": timeout_s,
    }
    return outs, info


def score(job: Job, out: JobOut) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """phys/... metrics and event/... signals of one execution (core.metrics)."""
    from core.execute.facts import rollout_facts
    from core.metrics import compute_metrics

    facts = rollout_facts(
        job.sim,
        job.lay,
        job.draft,
        out.frames,
        tau=np.asarray(out.tau),
        power_pos_w=np.asarray(out.power_pos_w),
    )
    return compute_metrics(facts)
