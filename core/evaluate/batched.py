"""Many executions of one model family as one vmapped, jitted call per chunk (Module B, Alg. 2).

A Job is one execution: its model arrays (SimArrays: masses, inertias, frictions, geometry are
leaves of the MJX model), its draft arrays and its initial state. Jobs of one Layout, H, S and
dt share one compiled graph per batch size: every leaf is stacked on a leading batch axis (a
model is ≈ 19 kB, so broadcasting shared leaves is not worth a second graph shape).

The grad methods (exechoi and its four ablations) run Module B's networks in the loop exactly
as the single-execution runner does (core.execute.pipeline._run_nets): per job the runner's
NetSetup (core.execute.netloop.setup_nets: fresh nets from the job's seed, the LagBioPN prior
distilled once per draft on the inverse-dynamics teacher and cached on disk, frozen), the
method's switches as a traced (4,) array and its optimiser mask as traced per-leaf booleans
(clip → AdamW on every leaf, the update of a "frozen" leaf replaced by 0, which is what the
runner's optax.multi_transform(set_to_zero) does), vmapped over the jobs. So every grad method
shares ONE compiled step per batch size.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from core.evaluate import batch as B
from core.methods import NET_METHODS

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
    # (sim, lay, sa, da) whose draft teaches the LagBioPN prior (a sweep's nominal draft, shared
    # by every cell); None: the job's own (sim, lay, sa, da), as the single-execution runner
    prior_src: tuple | None = None


@dataclass
class JobOut:
    """What one execution produced: frames 0..H (host), torques, positive power, history."""

    frames: dict[str, np.ndarray]
    tau: np.ndarray  # (H, nu)
    power_pos_w: np.ndarray  # (H,)
    losses: list[float | None] = field(default_factory=list)
    finite_grad_share: list[float] = field(default_factory=list)
    skipped_updates: int = 0
    nets: dict[str, Any] | None = None  # netloop.summarise_outputs of the final rollout
    prior: dict[str, Any] | None = None  # the distilled prior's info (path, cached, L_dist)
    selected_iteration: int = 0  # whose rollout `frames` is (engine.SELECTION_RULE)
    outcomes: list[str | None] = field(default_factory=list)  # judged class per iteration
    # judged headline metrics per iteration (facts.judgement's; None where not judged)
    iterate_metrics: list[dict[str, Any] | None] = field(default_factory=list)


def _fns(lay: Any, horizon: int, substeps: int, dt_s: float, method: str) -> Any:
    from core.runner import compiled_for

    return compiled_for(lay, horizon, substeps, dt_s, method)


REQUIRED_KEYS = (
    "ergo/required_strength_sustained_peak",
    "ergo/required_strength_sustained_joint",
    "ergo/required_strength_demand_peak",
)


def required_strength(jobs: Sequence[Job], ex: Any) -> list[dict[str, Any]]:
    """Per job, what its draft asks of the joints before the motors clip (core.ergonomics.
    strength.required_summary of the runner's unbatched inverse dynamics, init_ff): the same for
    every method, so computed once per job; REQUIRED_KEYS of each."""
    from core.ergonomics import strength

    out = []
    for job in jobs:
        horizon = int(job.da.qpos.shape[0]) - 1
        _, hinge, _ = _fns(job.lay, horizon, ex.substeps, ex.dt_s, "draft-only").init_ff(
            job.sa, job.da
        )
        s, _ = strength.required_summary(
            np.asarray(hinge, float), np.asarray(job.sim.torque_limit, float),
            job.sim.hinge_names, ex.dt_s,
        )  # fmt: skip
        out.append({k: s[k] for k in REQUIRED_KEYS})
    return out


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


def _per_trial(flag: jax.Array, x: jax.Array) -> jax.Array:
    """A (B,) flag broadcast against a leaf with a leading batch axis."""
    return flag.reshape((-1,) + (1,) * (x.ndim - 1))


def _finite_share(g: Any) -> tuple[jax.Array, jax.Array]:
    """Per trial: (all entries of every gradient leaf finite, their finite share). The test is
    on the integer count: XLA turns `count / total` into `count * (1 / total)`, and with the
    rounded reciprocal an all-finite share is 0.99999994 for some totals (60105, the H = 8
    net graph: every update was skipped, 2026-12-17), so the share is exactly 1.0 when all are."""
    leaves = jax.tree.leaves(g)
    n_fin = sum(jnp.sum(jnp.isfinite(x).reshape(x.shape[0], -1), axis=1) for x in leaves)
    total = sum(int(np.prod(x.shape[1:])) for x in leaves)
    all_finite = n_fin == total
    return all_finite, jnp.where(all_finite, 1.0, n_fin / total)


def _update_or_skip(opt, g, state, params, j, last, mask=None) -> tuple[Any, Any, jax.Array]:
    """One optimiser step per trial, kept only where the gradient is all finite, J is finite
    and this is not the final evaluation (engine.optimise's rule); `mask` (per-leaf booleans):
    a frozen leaf's update is exactly 0 (set_to_zero). Returns (params, state, share)."""
    import optax

    all_finite, share = _finite_share(g)
    ok = all_finite & jnp.isfinite(j) & jnp.logical_not(last)
    upd, new_state = jax.vmap(opt.update)(g, state, params)
    if mask is not None:
        zero = lambda u, m: jnp.where(_per_trial(m, u), u, jnp.zeros_like(u))  # noqa: E731
        upd = jax.tree.map(zero, upd, mask)
    new_params = optax.apply_updates(params, upd)

    def pick(new, old):
        return jnp.where(_per_trial(ok, new), new, old)

    return jax.tree.map(pick, new_params, params), jax.tree.map(pick, new_state, state), share


def _bptt_fns(fns: Any, ex: Any) -> dict[str, Callable]:
    """One jitted BPTT iteration over the batch: loss, gradient, clip → AdamW, per-trial skip
    of non-finite updates (the same rule as core.execute.engine.optimise)."""
    import optax

    opt = optax.chain(optax.clip_by_global_norm(ex.grad_clip), optax.adamw(ex.lr))
    vg = jax.vmap(fns.loss_grad, in_axes=(0, 0, 0, 0, None))

    def step(sa, params, da, d0, w, state, last):
        (j, _, fr), g = vg(sa, params, da, d0, w)
        params, state, share = _update_or_skip(opt, g, state, params, j, last)
        return params, state, j, share, fr

    return {"opt_init": jax.jit(jax.vmap(opt.init)), "step": jax.jit(step)}


def _net_step(fns: Any, ex: Any, static: Any) -> Callable:
    """One jitted BPTT iteration with the nets, vmapped over the batch: J and gradients of
    (τ̄_ff, θ, φ, ρ) (netloop.net_objective), clip → AdamW per trial, the method's frozen leaves
    kept bit-identical (traced mask), per-trial skip of non-finite updates (engine.optimise)."""
    import equinox as eqx
    import optax

    opt = optax.chain(optax.clip_by_global_norm(ex.grad_clip), optax.adamw(ex.lr))

    def one(sa, params, da, d0, w, dyn):
        return fns.loss_grad(sa, params, da, d0, w, eqx.combine(dyn, static))

    vg = jax.vmap(one, in_axes=(0, 0, 0, 0, None, 0))

    def step(sa, params, da, d0, w, dyn, mask, state, last):
        (j, _, fr), g = vg(sa, params, da, d0, w, dyn)
        params, state, share = _update_or_skip(opt, g, state, params, j, last, mask)
        return params, state, j, share, fr

    return jax.jit(step)


def _net_fns(fb: dict[str, Any], fns: Any, ex: Any, static: Any) -> dict[str, Callable]:
    """The family's net step, built on first use around the frozen partition's static part
    (MLP activations etc., identical for every job of one layout; checked)."""
    import optax

    if "net_step" not in fb:
        opt = optax.chain(optax.clip_by_global_norm(ex.grad_clip), optax.adamw(ex.lr))
        fb["net_step"] = _net_step(fns, ex, static)
        fb["net_opt_init"] = jax.jit(jax.vmap(opt.init))
        fb["net_static"] = static
    ref = fb["net_static"]
    same = jax.tree.structure(static) == jax.tree.structure(ref) and all(
        a is b or a == b for a, b in zip(jax.tree.leaves(static), jax.tree.leaves(ref), strict=True)
    )
    if not same:
        raise ValueError("batched nets: the jobs' controllers differ in their static structure")
    return fb


def job_nets(jobs: Sequence[Job], method: str, progress=None) -> list[tuple[Any, Any]]:
    """(NetSetup, τ̄_ff init or None) of every job for `method`: the runner's NetSetup
    (netloop.setup_nets); the prior is distilled once per teacher draft (then loaded from the
    disk cache, frozen); the scene inputs are always the job's own (a sweep cell's mass and
    friction). A job that is its own teacher also gets the runner's (unbatched) inverse-dynamics
    τ̄_ff init, so its execution starts exactly where the single run starts."""
    from core.execute.netloop import load_ratio, scene_context, setup_nets

    ex = jobs[0].sim.spec.execution
    done: dict[int, Any] = {}
    out = []
    for i, job in enumerate(jobs):
        src = job.prior_src or (job.sim, job.lay, job.sa, job.da)
        key = id(src[3]) if job.prior_src is not None else -1 - i
        if key not in done:
            sim, lay, sa, da = src
            horizon = int(da.qpos.shape[0]) - 1
            fns = _fns(lay, horizon, ex.substeps, ex.dt_s, method)
            units, hinge, _ = fns.init_ff(sa, da)  # the runner's (unbatched) teacher torques
            if progress is not None:
                progress({"stage": "distill", "method": method, "job": i + 1, "total": len(jobs)})
            done[key] = (setup_nets(sim, lay, sa, da, method, teacher_tau_nm=hinge), units)
        ns, units = done[key]
        if job.prior_src is not None:
            inputs = dict(ns.inputs, scene=jnp.asarray(scene_context(job.sim)))
            inputs["load"] = jnp.asarray(load_ratio(job.sim), jnp.float32)
            ns, units = dataclasses.replace(ns, inputs=inputs), None
        out.append((ns, units))
    return out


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


def _run_chunk(
    jobs, method, fb, ex, size, mesh, timeout_s, should_stop=None, nets=None
) -> list[JobOut]:
    """One compiled call per stage for up to `size` jobs (padded); `nets`: the jobs' NetSetup
    (job_nets) for a grad method, None for τ̄_ff + PD alone."""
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
    if nets is None:  # net-less BPTT (τ̄_ff + PD only; kept for callers without nets)
        params = {"tau_ff": units, "ctrl": None}
        state = fb["opt_init"](params)
        step, extra = "step", ()
    else:
        import equinox as eqx

        own_units = [u for _, u in nets]
        nets = [ns for ns, _ in nets]
        if all(u is not None for u in own_units):  # the runner's init (see job_nets)
            units = B.place(B.stack([np.asarray(u) for u in own_units], [0], size), [0], mesh)
        dyns, statics = zip(*(eqx.partition(n.inputs, eqx.is_array) for n in nets), strict=True)
        _net_fns(fb, _fns(jobs[0].lay, horizon, ex.substeps, ex.dt_s, method), ex, statics[0])
        masks = [jax.tree.map(lambda lab: np.asarray(lab == "train"), n.labels) for n in nets]
        place = lambda t: B.place(t, [0] * len(jax.tree.leaves(t)), mesh)  # noqa: E731
        stack = lambda ts: place(B.stack(ts, [0] * len(jax.tree.leaves(ts[0])), size))  # noqa: E731
        params = {"tau_ff": units, "ctrl": stack([n.params for n in nets])}
        extra = (stack(list(dyns)), {"tau_ff": place(np.ones(size, bool)), "ctrl": stack(masks)})
        state = fb["net_opt_init"](params)
        step = "net_step"
    w = default_weights().as_array()
    losses, shares = [], []
    from core.execute.facts import judge_for

    best = _BestIterate(size, [judge_for(jb.sim, jb.lay, jb.draft) for jb in jobs])
    for r in range(ex.iterations + 1):
        _check_stop(should_stop, f"at iteration {r}")
        last = jnp.asarray(r == ex.iterations)
        step_args = (sa, params, da, d0, w, *extra, state, last)
        params, state, j, share, fr = call(step, *step_args, what=f"bptt {r}")
        losses.append(np.asarray(j)[:n])
        shares.append(np.asarray(share)[:n])
        best.offer(r, np.asarray(j), np.asarray(share), fr, last=r == ex.iterations)
    outs = []
    for i, f in enumerate(B.unstack(best.frames, n)):
        ls = [float(x[i]) if math.isfinite(float(x[i])) else None for x in losses]
        sh = [float(x[i]) for x in shares]
        skipped = sum(1 for k in range(ex.iterations) if sh[k] < 1.0 or ls[k] is None)
        summary = prior = None
        if "net" in f:
            from core.execute.netloop import summarise_outputs

            f = dict(f)
            summary, prior = summarise_outputs(f.pop("net")), nets[i].prior_info
        outs.append(JobOut(f, f["tau"][1:], f["power_pos_w"][1:], ls, sh, skipped, summary, prior,
                           int(best.iteration[i]), best.outcomes[i], best.metrics[i]))  # fmt: skip
    return outs


class _BestIterate:
    """Per trial, the rollout engine.optimise would return (engine.SELECTION_RULE): over
    iterations 0..R whose J and gradient were finite, the best judged outcome tier, then the
    lowest J — kept on the device (a where-select per iteration over the stacked frames); a
    trial with none keeps the last evaluation. `judges` (one per trial, facts.judge_for) turn
    a trial's frames into its failure class (and headline metrics, kept per iteration in
    `metrics`); without them the rule is the lowest J alone."""

    UNRANKED = 3  # above every engine.outcome_tier: never preferred to a ranked iterate

    def __init__(self, size: int, judges: Sequence[Callable[[dict], Any]] | None = None) -> None:
        self.j = np.full(size, np.inf)  # stays inf until a trial has a selectable iterate
        self.tier = np.full(size, self.UNRANKED)  # until a trial has a selectable iterate
        self.iteration = np.zeros(size, int)
        self.frames: Any = None
        self.judges = list(judges) if judges is not None else None
        self.outcomes: list[list[str | None]] = [[] for _ in range(size)]
        self.metrics: list[list[dict[str, Any] | None]] = [[] for _ in range(size)]

    def _tiers(self, ok: np.ndarray, j: np.ndarray, frames: Any) -> np.ndarray:
        """Each trial's outcome tier at this iterate. Judged only where it could be selected
        (finite, and not a trial already holding a success with a lower J); the others get
        UNRANKED and None in `outcomes`."""
        from core.execute.engine import outcome_tier, verdict

        if self.judges is None:
            return np.zeros(len(j), int)
        n = len(self.judges)
        tier = np.full(len(j), self.UNRANKED)
        need = ok & ~((self.tier == 0) & (j >= self.j))
        need[n:] = False  # padding rows
        idx = np.flatnonzero(need)
        host = B.unstack(jax.tree.map(lambda a: a[idx], frames), len(idx)) if len(idx) else []
        judged = {int(i): verdict(self.judges[i](fr)) for i, fr in zip(idx, host, strict=True)}
        for i in range(n):
            cls, metrics = judged.get(i, (None, None))
            self.outcomes[i].append(cls)
            self.metrics[i].append(metrics)
            if cls is not None:
                tier[i] = outcome_tier(cls)
        return tier

    def offer(self, r: int, j: np.ndarray, share: np.ndarray, frames: Any, last: bool) -> None:
        from core.execute.engine import selectable

        ok = selectable(j, share)
        tier = self._tiers(ok, j, frames)
        better = ok & ((tier < self.tier) | ((tier == self.tier) & (j < self.j)))
        take = better | (last & np.isinf(self.j) & ~ok)
        if self.frames is None:
            take = np.ones_like(take)
        self.j = np.where(better, j, self.j)
        self.tier = np.where(better, tier, self.tier)
        self.iteration = np.where(take, r, self.iteration)
        if self.frames is None or take.all():
            self.frames = frames
        elif take.any():
            self.frames = jax.tree.map(lambda a, b: _select(take, a, b), frames, self.frames)


def _select(mask: np.ndarray, a: jax.Array, b: jax.Array) -> jax.Array:
    return jnp.where(jnp.asarray(mask).reshape((-1,) + (1,) * (a.ndim - 1)), a, b)


def run_jobs(
    jobs: Sequence[Job],
    method: str,
    ex: Any,
    settings: B.BatchSettings | None = None,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    with_nets: bool = True,
) -> tuple[list[JobOut], dict[str, Any]]:
    """Execute every job with `method` in chunks; returns outputs (job order) and the batch
    settings used (batch size, devices, sharded, estimate). A grad method runs Module B's nets
    (the single-execution runner's NetSetup per job, see the module doc); with_nets=False runs
    τ̄_ff + PD alone (the pre-nets BPTT)."""
    settings = settings or B.BatchSettings()
    if not jobs:
        return [], {}
    key0 = jobs[0].lay.key()
    horizon = int(jobs[0].da.qpos.shape[0]) - 1
    for j in jobs:
        if j.lay.key() != key0 or int(j.da.qpos.shape[0]) - 1 != horizon:
            raise ValueError(f"job {j.label}: not of the batch's model family (layout, H)")
    grad = method in NET_METHODS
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
    nets = None
    t0 = time.perf_counter()
    if grad and with_nets:
        _check_stop(should_stop, "before distilling the priors")
        nets = job_nets(jobs, method, progress)
    nets_s = time.perf_counter() - t0
    outs: list[JobOut] = []
    chunk_s = []
    for c, rng in enumerate(B.chunks(len(jobs), size)):
        _check_stop(should_stop, f"before chunk {c + 1}")
        chunk = [jobs[i] for i in rng]
        mine = None if nets is None else [nets[i] for i in rng]
        t0 = time.perf_counter()
        outs += _run_chunk(chunk, method, fb, ex, size, mesh, timeout_s, should_stop, mine)
        chunk_s.append(round(time.perf_counter() - t0, 2))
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
        "nets": nets is not None,
        # wall seconds: the nets' set-up (priors distilled or loaded) and each chunk's calls
        # (the first chunk's include compiling the method's graphs, unless cached)
        "timings_s": {"nets": round(nets_s, 2), "chunks": chunk_s},
    }
    if grad:
        from core.execute.engine import SELECTION_RULE

        info["selection"] = SELECTION_RULE
    return outs, info


def score(job: Job, out: JobOut) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """phys/... metrics and event/... signals of one execution (core.metrics)."""
    from core.execute.facts import score_frames

    return score_frames(
        job.sim, job.lay, job.draft, out.frames, tau=out.tau, power_pos_w=out.power_pos_w
    )
