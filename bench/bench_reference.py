"""Benchmark: one execution of the nominal draft (H control steps × S substeps, ID feed-forward,
no optimisation) in MuJoCo C (core.execute.c_reference) and in MJX (the compiled forward
rollout), side by side, and how far the two motions are apart.

Usage: python bench/bench_reference.py [--spec SPEC] [--json OUT]
Prints one JSON record (wall times, compile time, steps/s, max root distance C vs MJX).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "examples" / "lift_carry_place.yaml"))
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()

    import jax
    import numpy as np

    from core.draft import make_draft
    from core.execute.c_reference import Gains, rollout_c
    from core.execute.layout import make_draft_arrays, make_layout, make_sim_arrays, stand_data
    from core.model import build
    from core.runner import compiled_for
    from core.spec import load_spec

    spec = load_spec(a.spec)
    ex = spec.execution
    sim = build(spec)
    draft = make_draft(sim)
    ds = stand_data(sim)
    lay, sa = make_layout(sim, ds), make_sim_arrays(sim, ds)
    da = make_draft_arrays(sim, lay, draft)
    h = da.qpos.shape[0] - 1
    fns = compiled_for(lay, h, ex.substeps, ex.dt_s, "pd-only")
    units, _, _ = fns.init_ff(sa, da)
    params = {"tau_ff": units, "ctrl": None}
    d0 = fns.x0(sa, da.qpos[0], da.qvel[0])
    t0 = time.perf_counter()
    fr = fns.forward(sa, params, da, d0)
    jax.block_until_ready(fr["qpos"])
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    fr = fns.forward(sa, params, da, d0)
    jax.block_until_ready(fr["qpos"])
    mjx_s = time.perf_counter() - t0
    limit = np.concatenate([np.asarray(sa.torque_limit), np.asarray(sa.residual_limit)])
    t0 = time.perf_counter()
    c = rollout_c(sim.mj_model, Gains.from_sim_arrays(sa), np.asarray(lay.hinge_qpos_adr),
                  np.asarray(da.qpos, float), np.asarray(da.qvel[0], float),
                  np.asarray(units, float) * limit, ex.substeps)  # fmt: skip
    c_s = time.perf_counter() - t0
    dist = np.linalg.norm(np.asarray(fr["qpos"])[:, :3] - c["qpos"][:, :3], axis=1)
    steps = h * ex.substeps
    dev = jax.devices()[0]
    rec = {
        "device": f"{dev.platform}:{getattr(dev, 'device_kind', '')}",
        "host": platform.node(),
        "horizon": h,
        "substeps": ex.substeps,
        "mjx_compile_and_first_s": round(compile_s, 2),
        "mjx_rollout_s": round(mjx_s, 3),
        "mjx_steps_per_s": round(steps / mjx_s),
        "c_rollout_s": round(c_s, 3),
        "c_steps_per_s": round(steps / c_s),
        "root_dist_c_vs_mjx_m": {"frame_10": float(dist[10]), "max": float(np.nanmax(dist))},
    }
    print(json.dumps(rec), flush=True)
    if a.json:
        a.json.write_text(json.dumps(rec, indent=2))


if __name__ == "__main__":
    main()
