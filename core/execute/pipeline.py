"""One variant end to end: model, draft, execution by method, metrics (called by core.runner)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from core.execute.facts import result_arrays, rollout_facts
from core.execute.losses import default_weights
from core.methods import NET_METHODS
from core.metrics import compute_metrics, metric_settings
from core.metrics.signals import positive_power_w


def _notify(progress, msg: dict) -> None:
    if progress is not None:
        progress(msg)


def _ergonomics(spec, sim, arrays: dict, events: dict) -> dict[str, Any]:
    """core.ergonomics.score_rollout when it exists (another module), else an empty dict."""
    try:
        import core.ergonomics as ergo
    except ImportError:
        return {}
    if not hasattr(ergo, "score_rollout"):
        return {}
    facts = ergo.SimFacts.from_sim(sim) if hasattr(ergo, "SimFacts") else sim
    return dict(ergo.score_rollout(spec, facts, arrays, events))


def _run_method(method, fns, sim, lay, draft, sa, da, spec, progress, should_stop):
    """(frames, tau (H, nu), power (H,), history, extra settings) for one method."""
    from core.execute.engine import replay_torques, zero_params

    horizon = da.qpos.shape[0] - 1
    if method == "draft-only":
        frames = fns.replay(sa, da)
        hinge, root = replay_torques(fns, sa, da)
        qd = np.asarray(da.qvel)[1:, np.asarray(lay.hinge_dof_adr)]
        tau = np.concatenate([hinge, root], axis=1)
        return frames, tau, positive_power_w(hinge, qd), [], {"replay": "set q̂, q̂̇; mjx.forward"}
    d0 = fns.x0(sa, da.qpos[0], da.qvel[0])
    if method == "pd-only":
        frames = fns.forward(sa, zero_params(lay, horizon), da, d0)
        return frames, None, None, [], {}
    return _run_nets(method, fns, sim, lay, draft, sa, da, d0, spec, progress, should_stop)


def _run_nets(method, fns, sim, lay, draft, sa, da, d0, spec, progress, should_stop):
    """Alg. 2 for exechoi and the four ablations: (τ̄_ff, θ, φ, ρ) by BPTT, frozen ψ; the
    iterate returned is engine.SELECTION_RULE's, each judged against `draft`."""
    from core.execute.engine import SELECTION_RULE, optimise
    from core.execute.facts import judge_for
    from core.execute.netloop import setup_nets, summarise_outputs

    ex = spec.execution
    if should_stop is not None and should_stop():
        from core.runner import Cancelled

        raise Cancelled("stopped before iteration 0 (before distilling the prior)")
    units, hinge, _ = fns.init_ff(sa, da)
    _notify(progress, {"stage": "distill", "iteration": 0, "iterations": ex.iterations})
    t = time.perf_counter()
    nets = setup_nets(sim, lay, sa, da, method, teacher_tau_nm=hinge)
    nets.prior_info["wall_s"] = round(time.perf_counter() - t, 3)
    params = {"tau_ff": units, "ctrl": nets.params}
    labels = {"tau_ff": "train", "ctrl": nets.labels}
    _notify(progress, {"stage": "compile", "iteration": 0, "iterations": ex.iterations})
    res = optimise(
        fns, sa, da, d0, params,
        iterations=ex.iterations, lr=ex.lr, grad_clip=ex.grad_clip, weights=default_weights(),
        net=nets.inputs, labels=labels, progress=progress, should_stop=should_stop,
        judge=judge_for(sim, lay, draft),
    )  # fmt: skip
    frames = dict(res.frames)
    outs = frames.pop("net")
    extra = {
        "skipped_updates": res.skipped_updates,
        "finite_grad_share": [h["finite_grad_share"] for h in res.history],
        # the rollout and metrics are those of this iterate (engine.SELECTION_RULE)
        "selected_iteration": res.selected_iteration,
        "selection": SELECTION_RULE,
        "iteration_outcomes": [h.get("outcome") for h in res.history],
        "iteration_metrics": [h.get("metrics") for h in res.history],
        "loss_weights": {
            "fixed": default_weights().__dict__,
            "schedule": "BSNN w_k = w_tot π_k on t..s" if nets.switches.bsnn else "constant",
        },
        "controller": "tau_ff + PCRNN Δτ + α_d·PD, BSNN weights, frozen LagBioPN, LiMN memory",
        "modules": {n: getattr(nets.switches, n) for n in nets.switches.ORDER},
        "nets": summarise_outputs(outs),
        "prior": nets.prior_info,
    }
    return frames, None, None, res.history, extra


def check_precision(requested: str) -> str:
    """The physics dtype for spec.execution.precision; float64 needs JAX's x64 mode, which is
    process-wide (a worker started with JAX_ENABLE_X64=1), so it is refused, not faked, here."""
    import jax

    x64 = bool(jax.config.read("jax_enable_x64"))
    if requested == "float64" and not x64:
        raise ValueError(
            "execution.precision: 'float64' needs a worker started with JAX_ENABLE_X64=1 (this"
            " process computes in float32); allowed here: 'float32', 'mixed'"
        )
    return "float64" if x64 else "float32"


def execute(
    spec: Any,
    method: str,
    compiled_for: Callable,
    *,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> Any:
    """Build, draft, execute with `method`, score; returns a core.runner.Result."""
    from core.draft.cache import cached_draft
    from core.execute.layout import make_draft_arrays, make_layout, make_sim_arrays, stand_data
    from core.execute.netloop import net_dtype_for
    from core.model import build, fit_handles
    from core.runner import Cancelled, Infeasible, Result

    if should_stop is not None and should_stop():
        raise Cancelled("stopped before drafting")
    precision = check_precision(spec.execution.precision)
    timings: dict[str, float] = {}
    t = time.perf_counter()
    sim = build(spec)
    draft = cached_draft(sim)
    timings["build_draft_s"] = time.perf_counter() - t
    if not draft.feasible:
        raise Infeasible(draft.reason)
    sim = fit_handles(sim, draft)  # task.coupling "good": the hand-holds go where the palms grip
    _notify(progress, {"stage": "draft", "iteration": 0, "iterations": spec.execution.iterations})
    d_stand = stand_data(sim)
    lay = make_layout(sim, d_stand)
    sa = make_sim_arrays(sim, d_stand)
    da = make_draft_arrays(sim, lay, draft)
    horizon = da.qpos.shape[0] - 1
    fns = compiled_for(lay, horizon, spec.execution.substeps, spec.execution.dt_s, method)
    t = time.perf_counter()
    frames, tau, power, history, extra = _run_method(
        method, fns, sim, lay, draft, sa, da, spec, progress, should_stop
    )
    timings["execute_s"] = time.perf_counter() - t
    t = time.perf_counter()
    frames = {k: np.asarray(v) for k, v in frames.items()}
    if tau is None:
        tau, power = frames["tau"][1:], frames["power_pos_w"][1:]
    _notify(progress, {"stage": "metrics", "iteration": spec.execution.iterations})
    facts = rollout_facts(sim, lay, draft, frames, tau=tau, power_pos_w=power)
    metrics, events = compute_metrics(facts)
    arrays = {**result_arrays(lay, frames, tau), **events}
    # what the drafted motion asks of the joints before the motors clip it (ergo/required_*)
    arrays["required_tau"] = np.asarray(fns.init_ff(sa, da)[1])
    ergo = _ergonomics(spec, sim, arrays, facts.events)
    timings["metrics_s"] = time.perf_counter() - t
    uses_nets = method in NET_METHODS
    nd = net_dtype_for(spec.execution.precision)  # the nets' MLP dtype (core.execute.netloop)
    settings = {
        "method": method,
        "horizon": horizon,
        "iterations": spec.execution.iterations if uses_nets else 0,
        "lr": spec.execution.lr,
        "grad_clip": spec.execution.grad_clip,
        "residual_bound_bw": spec.execution.residual_bound_bw,
        "seed": spec.execution.seed,
        "spec_hash": spec.content_hash(),
        "precision": {
            "requested": spec.execution.precision,
            "physics": precision,
            "nets": nd if uses_nets and nd != "float32" else precision,
        },
        **dict(sim.settings),
        "metrics": metric_settings(),
        **extra,
        "timings_s": {k: round(v, 3) for k, v in timings.items()},
    }
    report = {
        "feasible": bool(draft.feasible),
        "reason": draft.reason,
        "stage_names": list(draft.stage_names),
        "stage_bounds_s": np.asarray(draft.stage_bounds_s).tolist(),
        "events": facts.events,
        "diagnostics": draft.diagnostics,
    }
    return Result(metrics, ergo, arrays, settings, report, history)
