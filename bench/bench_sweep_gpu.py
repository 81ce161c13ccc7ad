"""Benchmark: a robustness sweep (or a measured fraction of one) through the product's batched
path (core.evaluate.sweep.run_sweep → sweep_batch → batched.run_jobs), with a timing line per
stage so that a run cut short by a time limit still leaves figures to extrapolate from.

    python bench/bench_sweep_gpu.py --mass 7 --friction 7 --replays 10 --iters 40   # Fig. 5
    python bench/bench_sweep_gpu.py --mass 2 --friction 4 --replays 8 --iters 40 \
        --batch-size 64                                # one batch of 64 trials

Streams JSON lines: {"ev": "build"|"compile"|"call"|..., "t": seconds since start, ...}; the last
line is the summary (prepare, build, compile, per-iteration median, wall, trials/s). Timing
hooks wrap batched._executable (AOT compile per shape) and batch.call_with_timeout (each
compiled call, result ready); nothing else is changed.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
T0 = time.perf_counter()


def emit(ev: str, **kw) -> None:
    print(json.dumps({"ev": ev, "t": round(time.perf_counter() - T0, 2), **kw}), flush=True)


def _device_peak_gib(jax) -> float | None:
    try:
        return round(jax.devices()[0].memory_stats()["peak_bytes_in_use"] / 2**30, 2)
    except Exception:
        return None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "examples" / "lift_carry_place.yaml"))
    ap.add_argument("--mass", default="7")
    ap.add_argument("--friction", default="7")
    ap.add_argument("--replays", type=int, default=10)
    ap.add_argument("--iters", type=int, default=40)
    ap.add_argument("--method", default="exechoi")
    ap.add_argument("--batch-size", type=int, default=None)
    ap.add_argument("--window", default=None, help="execute START:FRAMES of the draft")
    a = ap.parse_args()

    import jax

    from core.evaluate import batch as B
    from core.evaluate import batched
    from core.evaluate.args import parse_axis, parse_window
    from core.evaluate.sweep import DEFAULT_FRICTION, run_sweep
    from core.runner import configure_jax
    from core.spec import load_spec

    configure_jax()
    compile_s: dict[str, float] = {}
    calls: list[tuple[str, float]] = []
    orig_exe, orig_call = batched._executable, B.call_with_timeout

    def timed_exe(fb, name, args):
        t = time.perf_counter()
        out = orig_exe(fb, name, args)
        dt = time.perf_counter() - t
        if dt > 0.05:
            compile_s[name] = compile_s.get(name, 0.0) + dt
            emit("compile", name=name, s=round(dt, 2))
        return out

    def timed_call(fn, timeout_s, what):
        t = time.perf_counter()
        out = orig_call(fn, timeout_s, what)
        dt = time.perf_counter() - t
        calls.append((what, dt))
        emit("call", what=what, s=round(dt, 3))
        return out

    batched._executable, B.call_with_timeout = timed_exe, timed_call

    def progress(msg: dict) -> None:
        emit(msg.get("stage", "?"), **{k: v for k, v in msg.items() if k != "stage"})

    spec = load_spec(a.spec).with_execution(iterations=a.iters)
    mass = parse_axis("mass", a.mass, tuple(spec.trial_family.mass_kg))
    friction = parse_axis("friction", a.friction, DEFAULT_FRICTION)
    emit("start", device=str(jax.devices()[0].device_kind), backend=jax.default_backend())
    t = time.perf_counter()
    doc = run_sweep(
        spec,
        mass_kg=mass,
        friction=friction,
        replays=a.replays,
        method=a.method,
        window=parse_window(a.window),
        batch=B.BatchSettings(batch_size=a.batch_size),
        progress=progress,
    )
    wall = time.perf_counter() - t
    env = doc["envelope"]
    st = env["settings"]
    n = len(env["cells"]) * a.replays
    bptt = [s for w, s in calls if w.startswith("bptt")]
    steady = bptt[1:] if len(bptt) > 1 else bptt
    emit(
        "summary",
        grid=[len(mass), len(friction)],
        replays=a.replays,
        executions=n,
        method=a.method,
        iterations=a.iters,
        horizon=st["horizon"],
        substeps=spec.execution.substeps,
        batch=st["batch"],
        device=str(jax.devices()[0].device_kind),
        prepare_s=st["timings_s"]["prepare"],
        compile_s={k: round(v, 1) for k, v in compile_s.items()},
        bptt_calls=len(bptt),
        s_per_iteration_median=round(statistics.median(steady), 3) if steady else None,
        bptt_total_s=round(sum(bptt), 1),
        wall_s=round(wall, 1),
        executions_per_s=round(n / wall, 3),
        feasibility_mean=sum(c["feasibility_rate"] for c in env["cells"]) / len(env["cells"]),
        failure_classes=[c["failure_classes"] for c in env["cells"]][:3],
        window=a.window,
        device_peak_gib=_device_peak_gib(jax),
        peak_rss_gib=round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20, 2),
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
