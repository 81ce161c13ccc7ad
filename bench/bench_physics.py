"""Forward-only physics throughput of the nominal scene: MJX at several batch sizes vs MuJoCo C.

Usage: python bench/bench_physics.py [--batches 1,64,512,4096] [--steps 100] [--json OUT]
Prints one JSON record per configuration (device, batch, steps/s, compile s).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from core.model import build
from core.spec import load_spec

ROOT = Path(__file__).resolve().parents[1]


def bench_c(sim, steps: int) -> dict:
    """Plain MuJoCo C on one CPU core, same model and initial state."""
    m = sim.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = sim.qpos_stand
    mujoco.mj_forward(m, d)
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    dt = time.perf_counter() - t0
    return {
        "engine": "mujoco-c",
        "batch": 1,
        "steps": steps,
        "steps_per_s": steps / dt,
        "finite": bool(np.isfinite(d.qpos).all()),
    }


def bench_mjx(sim, batch: int, steps: int) -> dict:
    mx = sim.mjx_model
    d0 = mjx.make_data(mx).replace(qpos=jnp.asarray(sim.qpos_stand, jnp.float32))
    d0 = mjx.forward(mx, d0)
    key = jax.random.PRNGKey(0)
    # small joint-angle jitter so batch members differ
    noise = 0.01 * jax.random.normal(key, (batch, mx.nq))
    noise = noise.at[:, :7].set(0.0).at[:, -7:].set(0.0)
    qpos = d0.qpos[None] + noise
    db = jax.vmap(lambda q: d0.replace(qpos=q))(qpos)

    def roll(d):
        def body(d, _):
            return jax.vmap(lambda dd: mjx.step(mx, dd))(d), None

        d, _ = jax.lax.scan(body, d, None, length=steps)
        return d

    f = jax.jit(roll)
    t0 = time.perf_counter()
    out = f(db)
    jax.block_until_ready(out.qpos)
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    out = f(db)
    jax.block_until_ready(out.qpos)
    run_s = time.perf_counter() - t0
    return {
        "engine": "mjx",
        "batch": batch,
        "steps": steps,
        "compile_and_first_s": compile_s,
        "run_s": run_s,
        "steps_per_s": batch * steps / run_s,
        "finite": bool(jnp.isfinite(out.qpos).all()),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--batches", default="1,64,512,4096")
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    sim = build(load_spec(ROOT / "examples" / "lift_carry_place.yaml"))
    dev = jax.devices()[0]
    meta = {
        "device": f"{dev.platform}:{getattr(dev, 'device_kind', '')}",
        "host": platform.node(),
        "jax": jax.__version__,
        "mujoco": mujoco.__version__,
        "nq": sim.mj_model.nq,
        "nv": sim.mj_model.nv,
        "ncon_pairs": sim.mj_model.npair,
        "timestep_s": sim.mj_model.opt.timestep,
    }
    rows = [dict(meta, **bench_c(sim, a.steps * 10))]
    print(json.dumps(rows[-1]), flush=True)
    for b in (int(x) for x in a.batches.split(",")):
        rows.append(dict(meta, **bench_mjx(sim, b, a.steps)))
        print(json.dumps(rows[-1]), flush=True)
    if a.json:
        a.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
