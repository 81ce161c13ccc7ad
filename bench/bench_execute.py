"""Benchmark: one ExecHOI execution of the nominal example (H=300, S=2, R=40) on this machine.

Reports build+draft time, compile time (first gradient call), seconds per gradient iteration,
total wall time and peak RSS. Usage:

    .venv/bin/python bench/bench_execute.py [--iters 40] [--spec examples/lift_carry_place.yaml]

Set JAX_COMPILATION_CACHE_DIR= (empty) to measure a cold compile; by default the persistent
cache in .jax_cache is used if it is set in the environment.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "examples" / "lift_carry_place.yaml"))
    ap.add_argument("--iters", type=int, default=40)
    ap.add_argument("--method", default="exechoi")
    ap.add_argument("--precision", default="float32", choices=("float32", "mixed"))
    ap.add_argument("--out", default="", help="optional directory for result.json/rollout.npz")
    args = ap.parse_args()

    from core import runner
    from core.spec import load_spec

    spec = load_spec(args.spec).with_execution(iterations=args.iters, precision=args.precision)
    stamps: list[tuple[str, float]] = []
    t0 = time.perf_counter()

    def progress(msg: dict) -> None:
        stamps.append((f"{msg['stage']}:{msg.get('iteration', 0)}", time.perf_counter() - t0))
        t = stamps[-1][1]
        if msg["stage"] == "optimise":
            share = msg["finite_grad_share"]
            print(f"  iter {msg['iteration']:3d} J={msg['loss']} finite={share:.4f} t={t:.1f}s")
        elif not stamps[:-1] or stamps[-2][0] != stamps[-1][0]:
            print(f"  stage {msg['stage']} starts at t={t:.1f}s", flush=True)

    res = runner.run(spec, args.method, progress=progress)
    total = time.perf_counter() - t0
    opt = [t for name, t in stamps if name.startswith("optimise")]
    compile_start = next((t for name, t in stamps if name.startswith("compile")), None)
    # the first optimise report comes after compile + the first gradient evaluation
    per_iter = (opt[-1] - opt[0]) / (len(opt) - 1) if len(opt) > 1 else float("nan")
    first = (opt[0] - compile_start) if opt and compile_start is not None else float("nan")
    peak_rss_gib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    report = {
        "spec": args.spec,
        "method": args.method,
        "horizon": spec.execution.horizon,
        "substeps": spec.execution.substeps,
        "iterations": args.iters,
        "precision": res.settings.get("precision"),
        "total_s": round(total, 1),
        "build_draft_s": res.settings["timings_s"].get("build_draft_s"),
        "stage_starts_s": {n: round(t, 1) for n, t in dict(reversed(stamps)).items()},
        "compile_plus_first_grad_s": round(first, 1),
        "s_per_iteration": round(per_iter, 3),
        "peak_rss_gib": round(peak_rss_gib, 2),
        "skipped_updates": res.settings.get("skipped_updates"),
        "min_finite_grad_share": min(res.settings.get("finite_grad_share") or [1.0]),
        "loss_first_last": [res.history[0]["loss"], res.history[-1]["loss"]] if res.history else [],
        "metrics": res.metrics,
    }
    print(json.dumps(report, indent=2))
    if args.out:
        res.save(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
