"""Diagnostics: where MJX's elliptic friction cone loses its reverse-mode gradient.

From the nominal model's stand pose (feet and box resting), prints the share of finite
gradient entries of (1) one `mjx.step`, (2) `solver.Context.create`, (3) `solver._update_constraint`
alone and (4) one `solver._linesearch`, for the cone given (BENCHMARKS "The elliptic cone is
forward-only in MJX 3.17": elliptic gives 0 %, 100 %, 100 %, 0 %; pyramidal 100 % throughout).

Usage: python bench/diag_elliptic_grad.py [--cone elliptic|pyramidal] [--impratio 2] [--iters 4]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import yaml
from mujoco import mjx
from mujoco.mjx._src import solver

from core.model import build
from core.spec import parse_spec

ROOT = Path(__file__).resolve().parents[1]


def _share(g) -> float:
    return float(np.isfinite(np.asarray(g)).mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cone", default="elliptic", choices=("elliptic", "pyramidal"))
    ap.add_argument("--impratio", type=float, default=2.0)
    ap.add_argument("--iters", type=int, default=4, help="Newton and line-search iterations")
    a = ap.parse_args()
    data = yaml.safe_load((ROOT / "examples" / "lift_carry_place.yaml").read_text())
    data["execution"].update(cone=a.cone, impratio=a.impratio, solver_iterations=a.iters,
                             ls_iterations=a.iters)  # fmt: skip
    sim = build(parse_spec(data))
    m, mx = sim.mj_model, sim.mjx_model
    d = mujoco.MjData(m)
    d.qpos[:] = sim.qpos_stand
    mujoco.mj_forward(m, d)
    d0 = mjx.put_data(m, d)
    z_obj = sim.object_qpos_adr + 2

    def one_step(u):
        dd = mjx.step(mx, d0.replace(ctrl=u))
        return dd.qpos[2] + dd.qpos[z_obj]

    pre = jax.jit(lambda d_: mjx.fwd_acceleration(
        mx, mjx.fwd_actuation(mx, mjx.fwd_velocity(mx, mjx.fwd_position(mx, d_)))))(d0)  # fmt: skip

    def create(qacc):
        ctx = solver.Context.create(mx, pre.replace(qacc=qacc))
        return jnp.sum(ctx.efc_force) + ctx.cost + jnp.sum(ctx.Mgrad)

    def update_constraint(qacc):
        ctx = solver.Context.create(mx, pre.replace(qacc=qacc), grad=False)
        return jnp.sum(ctx.efc_force) + ctx.cost

    def linesearch(qacc):
        ctx = solver._linesearch(mx, pre, solver.Context.create(mx, pre.replace(qacc=qacc)))
        return jnp.sum(ctx.qacc)

    out = {"cone": a.cone, "impratio": a.impratio, "iterations": a.iters}
    out["step"] = _share(jax.jit(jax.grad(one_step))(jnp.zeros(m.nu, jnp.float32)))
    q0 = pre.qacc_smooth
    for name, fn in (("context_create", create), ("update_constraint", update_constraint),
                     ("linesearch", linesearch)):  # fmt: skip
        out[name] = _share(jax.jit(jax.grad(fn))(q0))
        print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()
