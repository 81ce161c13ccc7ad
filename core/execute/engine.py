"""Compiled execution functions per model shape, the BPTT loop (Alg. 2) and the baselines."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
from mujoco import mjx

from core.execute.frames import frame_facts
from core.execute.init_ff import inverse_dynamics_ff
from core.execute.layout import N_HINGE, DraftArrays, Layout, SimArrays
from core.execute.losses import TERMS, LossWeights, loss_terms, objective
from core.execute.rollout import Controller, frame0, initial_data, rollout, with_frame0
from core.methods import METHODS


@dataclass(frozen=True)
class Compiled:
    """Jitted functions of one (model shape, H, S, method kind); reused across jobs of that shape.

    `net` (optional last argument of forward/loss_grad) switches on Module B's networks: the
    {"frozen", "on", "scene", "load"} inputs of core.execute.netloop, with params["ctrl"] the
    nets' trainable partition. Without it (params["ctrl"] None) τ_ff + PD runs alone. The jit
    cache keys on the argument structure, so each path traces once; every net method (exechoi
    and the four ablations) shares the net graph (the switches are traced)."""

    x0: Callable  # (sa, qpos, qvel) -> d0
    init_ff: Callable  # (sa, da) -> (units (H, nu), hinge N·m, root N/N·m)
    forward: Callable  # (sa, params, da, d0, net=None) -> frames 0..H
    loss_grad: Callable  # (sa, params, da, d0, w, net=None) -> ((J, per_term, frames), grads)
    replay: Callable  # (sa, da) -> frames 0..H of the kinematic replay


def compile_fns(
    lay: Layout, horizon: int, substeps: int, dt_s: float, controller: Controller | None = None
) -> Compiled:
    """Build (lazily jitted) functions; XLA compiles each on its first call.

    controller: a custom hook for the net-less path (state None); the nets use their own."""
    from core.execute import netloop

    del horizon  # shapes come from the arguments; kept in the cache key by the caller
    net_ctrl = netloop.make_controller(lay)

    def net_rollout(sa, params, da, d0, net):
        ctrl = eqx.combine(params["ctrl"], net["frozen"])
        qd_hat, qdd_hat = netloop.draft_hinge_motion(lay, da, dt_s)[1:]
        tau_bio = netloop.draft_tau_bio(ctrl, lay, da, dt_s, net["load"])
        p = {"train": params["ctrl"], **net, "qd_hat": qd_hat, "qdd_hat": qdd_hat,
             "tau_bio": tau_bio}  # fmt: skip
        x0 = (d0, netloop.initial_state(ctrl))
        traj = rollout(
            lay, sa, {"tau_ff": params["tau_ff"], "ctrl": p}, da, x0,
            substeps=substeps, controller=net_ctrl,
        )  # fmt: skip
        outs = traj.pop("ctrl_state").last
        return ctrl, with_frame0(frame0(lay, sa, d0), traj), outs

    def frames_of(sa, params, da, d0):
        traj = rollout(lay, sa, params, da, (d0, None), substeps=substeps, controller=controller)
        return with_frame0(frame0(lay, sa, d0), traj)

    def loss(params, sa, da, d0, w):
        fr = frames_of(sa, params, da, d0)
        j, per_term = objective(loss_terms(lay, fr, da, sa, dt_s), w, dt_s)
        return j, (per_term, fr)

    def loss_grad(sa, params, da, d0, w):
        (j, (per_term, fr)), g = jax.value_and_grad(loss, has_aux=True)(params, sa, da, d0, w)
        return (j, per_term, fr), g

    def net_frames(sa, params, da, d0, net):
        _, fr, outs = net_rollout(sa, params, da, d0, net)
        return {**fr, "net": netloop.outputs_dict(outs)}

    def net_loss(params, sa, da, d0, w, net):
        ctrl, fr, outs = net_rollout(sa, params, da, d0, net)
        terms = loss_terms(lay, fr, da, sa, dt_s)
        j, per_term = netloop.net_objective(ctrl, outs, net["on"], terms, w, fr, lay, dt_s)
        return j, (per_term, {**fr, "net": netloop.outputs_dict(outs)})

    def net_loss_grad(sa, params, da, d0, w, net):
        vg = jax.value_and_grad(net_loss, has_aux=True)
        (j, (per_term, fr)), g = vg(params, sa, da, d0, w, net)
        return (j, per_term, fr), g

    # the net path takes the Controller's frozen partition (arrays + static callables such as
    # MLP activations): filter_jit makes the non-array leaves static. The plain path keeps
    # jax.jit and its names, so its persistent-cache entries stay valid.
    plain = {"forward": jax.jit(frames_of), "loss_grad": jax.jit(loss_grad)}
    nets = {"forward": eqx.filter_jit(net_frames), "loss_grad": eqx.filter_jit(net_loss_grad)}

    def forward_any(sa, params, da, d0, net=None):
        if net is None:
            return plain["forward"](sa, params, da, d0)
        return nets["forward"](sa, params, da, d0, net)

    def loss_grad_any(sa, params, da, d0, w, net=None):
        if net is None:
            return plain["loss_grad"](sa, params, da, d0, w)
        return nets["loss_grad"](sa, params, da, d0, w, net)

    def replay(sa, da):
        def one(q, v):
            d = mjx.forward(sa.m, mjx.make_data(sa.m).replace(qpos=q, qvel=v))
            out = frame_facts(lay, sa.m, d)
            out.update(qpos=d.qpos, qvel=d.qvel, finite=jnp.all(jnp.isfinite(d.qpos)))
            return out

        return jax.lax.map(lambda qv: one(*qv), (da.qpos, da.qvel))

    return Compiled(
        x0=jax.jit(initial_data),
        init_ff=jax.jit(lambda sa, da: inverse_dynamics_ff(lay, sa, da, dt_s)),
        forward=forward_any,
        loss_grad=loss_grad_any,
        replay=jax.jit(replay),
    )


@dataclass
class OptimResult:
    """The outcome of R BPTT iterations."""

    params: dict[str, Any]  # the selected iterate's (see optimise)
    frames: dict[str, Any]  # frames 0..H of the selected parameters
    history: list[dict[str, Any]] = field(default_factory=list)
    skipped_updates: int = 0
    selected_iteration: int = 0  # the iterate returned (optimise: SELECTION_RULE)
    last_params: dict[str, Any] | None = None  # after the last update (iterate R), whatever J
    last_frames: dict[str, Any] | None = None  # the rollout of last_params


def selectable(j: Any, share: Any) -> Any:
    """Whether an iterate may be returned by optimise (elementwise): finite J, all-finite grad."""
    return np.isfinite(j) & (np.asarray(share) == 1.0)


SELECTION_RULE = (
    "among iterates 0..R with finite J and an all-finite gradient: a success first, then one"
    " with no failure (timeout), then any failure; the lowest J within the best of these"
)


def outcome_tier(failure_class: str | None) -> int:
    """The outcome's rank in iterate selection (SELECTION_RULE): 0 success ('none'), 1 the goal
    not reached or not held but nothing failed ('timeout'), 2 a failure (drop, fall, constraint
    violation, divergence). None (no judge) ranks every iterate alike: selection by J alone."""
    if failure_class is None or failure_class == "none":
        return 0
    return 1 if failure_class == "timeout" else 2


def finite_share(tree: Any) -> float:
    """Share of finite entries over every leaf of a gradient pytree."""
    leaves = [np.asarray(x) for x in jax.tree.leaves(tree)]
    total = sum(x.size for x in leaves)
    return float(sum(np.isfinite(x).sum() for x in leaves) / max(total, 1))


def make_optimizer(lr: float, grad_clip: float, labels: Any = None) -> Any:
    """clip → AdamW; with labels ({"tau_ff": "train", "ctrl": <per-leaf "train"|"frozen">}),
    "frozen" leaves get a zero update (the ablations' "excluded from optimisation": no step,
    no weight decay, so they stay bit-identical)."""
    adamw = optax.adamw(lr)
    if labels is None:
        return optax.chain(optax.clip_by_global_norm(grad_clip), adamw)
    inner = optax.multi_transform({"train": adamw, "frozen": optax.set_to_zero()}, labels)
    return optax.chain(optax.clip_by_global_norm(grad_clip), inner)


def optimise(
    fns: Compiled,
    sa: SimArrays,
    da: DraftArrays,
    d0: Any,
    params: dict[str, Any],
    *,
    iterations: int,
    lr: float,
    grad_clip: float,
    weights: LossWeights | jax.Array,
    net: dict[str, Any] | None = None,
    labels: Any = None,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    judge: Callable[[dict[str, Any]], Any] | None = None,
) -> OptimResult:
    """Alg. 2: R iterations of BPTT through the whole horizon with clip → AdamW.

    With `net` (core.execute.netloop.NetSetup.inputs) the nets run in the loop and
    (τ̄_ff, θ, φ, ρ) are updated together; `labels` marks the leaves a method excludes.
    `weights` are the fixed w_⋆ (7,); with the nets only the root residual's is used (BSNN's
    w_k replaces the rest). Non-finite gradients (or loss) skip the update and are counted;
    every iteration records J, the per-term sums and the share of finite gradient entries. One
    more evaluation after the last update scores the last iterate (same compiled graph,
    gradient discarded).

    Returned: the best iterate over 0..R among those whose loss and gradient were finite (its
    parameters and rollout; `selected_iteration`), not blindly the last. "Best" is
    SELECTION_RULE: with `judge` (frames → failure class, 'none' for a success, or
    core.execute.facts.judge_for's {"outcome", "metrics"}) an iterate's executed outcome ranks
    first and J breaks ties within a tier; without it, the lowest J. Each iteration's judged
    class is recorded (history "outcome"), and its headline metrics where the judge gives them
    (history "metrics": goal error, penetration, slip, work...). Why not J alone: J is a
    surrogate — session 4 measured J swinging 7 K–33 K over R = 40 (so the last iterate was
    often far from the best seen), and a lower J can be a rollout whose box is dropped while a
    higher one places it.
    """
    from core.execute.netloop import NET_TERMS

    opt = make_optimizer(lr, grad_clip, labels)
    # Commit every parameter to its device before the first call: freshly initialised arrays
    # (the nets') are uncommitted, the optimiser's outputs are committed, and jit lowers the
    # two differently — without this the whole BPTT graph compiled a second time at
    # iteration 1 (measured 2026-12-17: +130 s at H = 300 on the 2-core CPU).
    params = _commit(params)
    # the optimiser state too: opt.init's arrays are uncommitted as well (update relowered)
    state = _commit(opt.init(params))
    update = jax.jit(opt.update)
    w = weights.as_array() if isinstance(weights, LossWeights) else jnp.asarray(weights)
    names = TERMS if net is None else NET_TERMS
    out = OptimResult(params=params, frames={})
    best: tuple[int, float] | None = None
    for r in range(iterations + 1):
        if should_stop is not None and should_stop():
            from core.runner import Cancelled

            raise Cancelled(f"stopped at iteration {r}")
        t0 = time.perf_counter()
        (j, per_term, fr), g = fns.loss_grad(sa, params, da, d0, w, net)
        share = finite_share(g)
        j_f = float(j)
        rec = {
            "iteration": r,
            "loss": j_f if math.isfinite(j_f) else None,
            "terms": {k: float(v) for k, v in zip(names, np.asarray(per_term), strict=True)},
            "finite_grad_share": share,
        }
        ok, cls = bool(selectable(j_f, share)), None
        if judge is not None and ok:
            cls, metrics = verdict(judge(fr))
            rec["outcome"] = cls
            if metrics is not None:
                rec["metrics"] = metrics
        key = (outcome_tier(cls), j_f)
        if ok and (best is None or key < best):
            best, out.selected_iteration, out.frames, out.params = key, r, fr, params
        elif best is None and r == iterations:  # nothing finite at all: the last, as it is
            out.selected_iteration, out.frames, out.params = r, fr, params
        if r == iterations:
            out.last_params, out.last_frames = params, fr
            rec["wall_s"] = round(time.perf_counter() - t0, 3)
            out.history.append({**rec, "final": True})
            break
        if share < 1.0 or not math.isfinite(j_f):
            out.skipped_updates += 1
            rec["skipped"] = True
        else:
            upd, state = update(g, state, params)
            params = optax.apply_updates(params, upd)
        jax.block_until_ready(params)
        rec["wall_s"] = round(time.perf_counter() - t0, 3)
        out.history.append(rec)
        if progress is not None:
            progress({"stage": "optimise", "iterations": iterations, **rec})
    return out


def verdict(judged: Any) -> tuple[str, dict[str, Any] | None]:
    """(class, metrics or None) of a judge's answer: a class alone, or facts.judgement's dict."""
    if isinstance(judged, str):
        return judged, None
    return str(judged["outcome"]), judged.get("metrics")


def _commit(tree: Any) -> Any:
    """Every array of `tree` committed to the one device it lives on (see optimise)."""
    return jax.tree.map(lambda x: jax.device_put(x, _device_of(x)), tree)


def _device_of(x: Any) -> Any:
    """The one device an array lives on (the default device for host arrays)."""
    devs = getattr(x, "devices", None)
    return next(iter(devs())) if callable(devs) else jax.devices()[0]


def zero_params(lay: Layout, horizon: int, dtype=jnp.float32) -> dict[str, Any]:
    """τ̄_ff ≡ 0 (PD-only)."""
    return {"tau_ff": jnp.zeros((horizon, lay.nu), dtype), "ctrl": None}


def replay_torques(fns: Compiled, sa: SimArrays, da: DraftArrays) -> tuple[np.ndarray, ...]:
    """Inverse-dynamics torques the kinematic replay implies (hinge N·m (H,29), root (H,6))."""
    _, hinge, root = fns.init_ff(sa, da)
    return np.asarray(hinge), np.asarray(root)


__all__ = [
    "METHODS",
    "N_HINGE",
    "SELECTION_RULE",
    "Compiled",
    "OptimResult",
    "compile_fns",
    "finite_share",
    "make_optimizer",
    "optimise",
    "outcome_tier",
    "replay_torques",
    "verdict",
    "zero_params",
]
