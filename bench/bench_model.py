"""Benchmark: build time, jit(mjx.step) compile and step time, C-vs-MJX qpos error (one model).

Usage: python bench/bench_model.py [SPEC] [--steps 60] [--grad-steps 0]
Prints one JSON record (sizes, contact pairs/slots, timings, max |qpos_mjx - qpos_c|).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _agree(sim, step, steps: int) -> tuple[float, float, float]:
    import mujoco
    import numpy as np
    from mujoco import mjx

    m = sim.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = sim.qpos_stand
    d.ctrl[[0, 20, 26]] = (15.0, 5.0, 5.0)  # small lumbar/knee torques so the body moves
    mujoco.mj_forward(m, d)
    dx = mjx.put_data(m, d)
    err = 0.0
    t0 = time.perf_counter()
    for _ in range(steps):
        dx = step(sim.mjx_model, dx)
        dx.qpos.block_until_ready()
    t_mjx = (time.perf_counter() - t0) / steps
    t0 = time.perf_counter()
    dc = mujoco.MjData(m)
    dc.qpos[:], dc.ctrl[:] = sim.qpos_stand, d.ctrl
    mujoco.mj_forward(m, dc)
    dx = mjx.put_data(m, dc)
    for _ in range(steps):
        dx = step(sim.mjx_model, dx)
        mujoco.mj_step(m, dc)
        err = max(err, float(np.abs(np.asarray(dx.qpos) - dc.qpos).max()))
    return t_mjx, err, (time.perf_counter() - t0) / steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("spec", nargs="?", default=str(ROOT / "examples" / "lift_carry_place.yaml"))
    ap.add_argument("--steps", type=int, default=60)
    args = ap.parse_args()
    t0 = time.perf_counter()
    import jax
    from mujoco import mjx

    from core.model import build
    from core.spec import load_spec

    sim = build(load_spec(args.spec))
    t_build = time.perf_counter() - t0
    m = sim.mj_model
    step = jax.jit(mjx.step)
    d0 = mjx.make_data(m)
    t0 = time.perf_counter()
    step.lower(sim.mjx_model, d0).compile()
    t_compile = time.perf_counter() - t0
    t_step, err, _ = _agree(sim, step, args.steps)
    dx = step(sim.mjx_model, d0)
    rec = {
        "bench": "model",
        "host": platform.node(),
        "cpu": platform.processor() or platform.machine(),
        "device": str(jax.devices()[0]),
        "nq": m.nq,
        "nv": m.nv,
        "nu": m.nu,
        "contact_pairs": int(m.npair),
        "contact_slots": int(dx._impl.contact.dist.shape[0]),
        "efc_rows": int(dx._impl.efc_type.shape[0]),
        "build_s": round(t_build, 3),
        "compile_step_s": round(t_compile, 2),
        "mjx_step_ms": round(1e3 * t_step, 3),
        "c_vs_mjx_max_qpos_err": err,
        "steps": args.steps,
        "settings": sim.settings,
    }
    print(json.dumps(rec))


if __name__ == "__main__":
    main()
