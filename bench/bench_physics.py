"""Forward-only physics throughput of the nominal scene: MJX at several batch sizes vs MuJoCo C.

Usage: python bench/bench_physics.py [--batches 1,64,512,4096] [--steps 100] [--json OUT] [--spec S]
    [--variants upstream-solver,no-contact,iter1 --variant-batch 4096]
Prints one JSON record per configuration (device, batch, steps/s, compile s, active contacts).
Variants are diagnostics only (why a batch runs at the speed it does), never product settings:
upstream-solver = MJX's own while_loop Newton solver instead of core.mjx_patches' fixed scan
(stops once every batch member converged); no-contact = contacts disabled; iter1 = one Newton
iteration and 4 line-search steps.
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


def variant_model(sim, variant: str):
    """The MJX model for a diagnostic variant (see the module docstring)."""
    from mujoco.mjx._src.types import DisableBit

    mx = sim.mjx_model
    if variant in ("base", "upstream-solver"):
        return mx
    if variant == "no-contact":
        return mx.replace(opt=mx.opt.replace(disableflags=mx.opt.disableflags | DisableBit.CONTACT))
    if variant == "iter1":
        return mx.replace(opt=mx.opt.replace(iterations=1, ls_iterations=4))
    raise ValueError(f"unknown variant {variant!r}")


def bench_mjx(sim, batch: int, steps: int, variant: str = "base") -> dict:
    from core import mjx_patches

    mx = variant_model(sim, variant)
    if variant == "upstream-solver":
        mjx_patches.revert()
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
    if variant == "upstream-solver":
        mjx_patches.apply()
    dist = np.asarray(out._impl.contact.dist)  # (batch, ncon slots) at the last step
    return {
        "engine": "mjx",
        "variant": variant,
        "batch": batch,
        "contact_slots": int(dist.shape[-1]),
        "active_contacts_mean": float((dist < 0).sum(-1).mean()),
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
    ap.add_argument("--variants", default="", help="diagnostic variants, comma list")
    ap.add_argument("--variant-batch", type=int, default=4096)
    ap.add_argument("--spec", type=Path, default=ROOT / "examples" / "lift_carry_place.yaml")
    a = ap.parse_args()
    sim = build(load_spec(a.spec))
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
        "cone": sim.settings["cone"],
        "iterations": sim.mj_model.opt.iterations,
    }
    rows = [dict(meta, **bench_c(sim, a.steps * 10))]
    print(json.dumps(rows[-1]), flush=True)
    for b in (int(x) for x in a.batches.split(",")):
        rows.append(dict(meta, **bench_mjx(sim, b, a.steps)))
        print(json.dumps(rows[-1]), flush=True)
    for v in filter(None, a.variants.split(",")):
        rows.append(dict(meta, **bench_mjx(sim, a.variant_batch, a.steps, v)))
        print(json.dumps(rows[-1]), flush=True)
    if a.json:
        a.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
