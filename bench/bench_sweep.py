"""Benchmark: the robustness sweep (paper Fig. 5) end to end — wall time of run_sweep.

Default is the paper's 7 × 7 mass × friction grid with 10 replays per cell (490 executions) at
the spec's H, S and R = 40: a GPU-sized run. For a CPU-sized run shrink it, e.g.

    .venv/bin/python bench/bench_sweep.py --mass 2 --friction 2 --replays 1 --iters 2 \
        --window grasp:24 --batch-size 2

Prints one JSON line: grid, executions, batch size, devices, prepare (build + draft) time,
wall time, executions/s and peak RSS. With --warmup the same sweep first runs with R = 0, which
compiles every graph (the iteration count is a host loop), so the timed run is warm. Set
JAX_COMPILATION_CACHE_DIR to use a persistent cache (say which in the report).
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
    ap.add_argument("--mass", default="7", help="N, LO:HI:N or a,b (kg)")
    ap.add_argument("--friction", default="7", help="N, LO:HI:N or a,b")
    ap.add_argument("--clearance", default="0", help="platform offsets a,b (m)")
    ap.add_argument("--replays", type=int, default=10)
    ap.add_argument("--iters", type=int, default=40, help="gradient iterations R")
    ap.add_argument("--horizon", type=int, default=None, help="draft horizon H (spec's if unset)")
    ap.add_argument("--window", default=None, help="execute START:FRAMES of the draft")
    ap.add_argument("--method", default="exechoi")
    ap.add_argument("--batch-size", type=int, default=None)
    ap.add_argument("--warmup", action="store_true", help="first a run with R = 0 (compiles)")
    ap.add_argument("--out", default="", help="directory for envelope.json + heatmap")
    args = ap.parse_args()

    from core.evaluate.args import parse_axis, parse_window
    from core.evaluate.batch import BatchSettings
    from core.evaluate.sweep import DEFAULT_FRICTION, run_sweep
    from core.spec import load_spec

    spec = load_spec(args.spec).with_execution(iterations=args.iters)
    if args.horizon:
        spec = spec.with_execution(horizon=args.horizon)
    mass = parse_axis("mass", args.mass, tuple(spec.trial_family.mass_kg))
    friction = parse_axis("friction", args.friction, DEFAULT_FRICTION)
    clearance = parse_axis("clearance", args.clearance, (0.0, 0.0), allow_count=False)
    window = parse_window(args.window)
    batch = BatchSettings(batch_size=args.batch_size)
    kw = dict(
        mass_kg=mass,
        friction=friction,
        clearance_m=clearance,
        replays=args.replays,
        method=args.method,
        window=window,
        batch=batch,
    )
    warm_s = None
    if args.warmup:
        t = time.perf_counter()
        run_sweep(spec.with_execution(iterations=0), **kw)
        warm_s = time.perf_counter() - t
        print(f"warmup (R = 0, compiles): {warm_s:.1f} s", file=sys.stderr, flush=True)
    t = time.perf_counter()
    doc = run_sweep(spec, out_dir=args.out or None, **kw)
    wall = time.perf_counter() - t
    env = doc["envelope"]
    st = env["settings"]
    n = len(env["cells"]) * args.replays
    import jax

    rate = env["feasibility_rate"]
    print(
        json.dumps(
            {
                "grid": [len(clearance), len(mass), len(friction)],
                "replays": args.replays,
                "executions": n,
                "method": args.method,
                "iterations": args.iters,
                "horizon": st["horizon"],
                "substeps": spec.execution.substeps,
                "window": args.window,
                "batch": st["batch"],
                "backend": jax.default_backend(),
                "device": str(jax.devices()[0].device_kind),
                "prepare_s": st["timings_s"]["prepare"],
                "warmup_s": round(warm_s, 2) if warm_s is not None else None,
                "wall_s": round(wall, 2),
                "executions_per_s": round(n / wall, 3),
                "feasibility_mean": sum(sum(r) for c in rate for r in c)
                / max(len(env["cells"]), 1),
                "peak_rss_gb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20, 2),
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
