"""Benchmark: one BPTT iteration of Alg. 2 with the nets (exechoi) vs an ablation (no-pcrnn),
optionally vs τ_ff + PD alone, on a short window of the nominal draft (the test's shape).

    .venv/bin/python bench/bench_nets_loop.py --window 8 --iterations 3 [--plain]

Prints JSON: compile+first iteration [s], median later iteration [s] per method, and J.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _window(draft, k0: int, k1: int):
    sl = slice(k0, k1 + 1)
    dt = float(draft.t_s[1] - draft.t_s[0])
    return dataclasses.replace(
        draft, t_s=draft.t_s[sl] - draft.t_s[k0], qpos=draft.qpos[sl].copy(),
        qvel=draft.qvel[sl].copy(), contacts=draft.contacts[sl], gates=draft.gates[sl],
        t_rel_pos=draft.t_rel_pos[sl], t_rel_quat=draft.t_rel_quat[sl],
        stage_bounds_s=np.array([0.0, (k1 - k0) * dt]), events={},
    )  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--window", type=int, default=8)
    ap.add_argument("--iterations", type=int, default=3)
    ap.add_argument("--methods", default="exechoi,no-pcrnn")
    ap.add_argument("--plain", action="store_true", help="also τ_ff + PD without the nets")
    args = ap.parse_args()
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(ROOT / ".jax_cache"))
    from core.draft import make_draft
    from core.execute.engine import optimise
    from core.execute.layout import make_draft_arrays, make_layout, make_sim_arrays, stand_data
    from core.execute.losses import default_weights
    from core.execute.netloop import setup_nets
    from core.model import build
    from core.runner import compiled_for, configure_jax
    from core.spec import load_spec

    configure_jax()
    sim = build(load_spec(ROOT / "examples" / "lift_carry_place.yaml"))
    draft = make_draft(sim)
    k0 = int(np.flatnonzero(draft.contacts[:, 2:].min(axis=1) > 0.5)[0]) + 2
    d = _window(draft, k0, k0 + args.window)
    ds = stand_data(sim)
    lay, sa = make_layout(sim, ds), make_sim_arrays(sim, ds)
    da = make_draft_arrays(sim, lay, d)
    ex = sim.spec.execution
    fns = compiled_for(lay, args.window, ex.substeps, ex.dt_s, "exechoi")
    d0 = fns.x0(sa, da.qpos[0], da.qvel[0])
    units, hinge, _ = fns.init_ff(sa, da)
    out = {"window": args.window, "iterations": args.iterations, "load_avg": os.getloadavg()}
    cache = tempfile.mkdtemp(prefix="exechoi-bench-")
    methods = args.methods.split(",")
    runs = [(f"{i}:{m}", m) for i, m in enumerate(methods)]
    runs += [(f"{len(methods)}:plain", None)] if args.plain else []
    for name, method in runs:
        t = time.perf_counter()
        kw = {}
        if method is not None:
            n = setup_nets(sim, lay, sa, da, method, teacher_tau_nm=hinge, cache_dir=cache)
            ctrl = n.params
            kw = {"net": n.inputs, "labels": {"tau_ff": "train", "ctrl": n.labels}}
        else:
            ctrl = None
        setup_s = time.perf_counter() - t
        res = optimise(
            fns, sa, da, d0, {"tau_ff": units, "ctrl": ctrl}, iterations=args.iterations,
            lr=ex.lr, grad_clip=ex.grad_clip, weights=default_weights(), **kw,
        )  # fmt: skip
        walls = [h["wall_s"] for h in res.history]
        out[name] = {
            "setup_s": round(setup_s, 2),
            "first_iteration_incl_compile_s": walls[0],
            "iteration_median_s": statistics.median(walls[1:]),
            "iteration_s": walls,
            "loss": [h["loss"] for h in res.history],
        }
        print(name, json.dumps(out[name]), flush=True)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
