"""Benchmark: Module B networks at humanoid size: per-step cost, BPTT over H, distillation."""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _timed(fn, *args, repeat: int = 3):
    """(first call incl. compile [s], best of `repeat` later calls [s], result)."""
    import jax

    t = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t)
    return round(first, 3), round(best, 5), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--horizon", type=int, default=300, help="scan length H for BPTT")
    ap.add_argument("--distill-steps", type=int, default=200)
    ap.add_argument("--teacher-rows", type=int, default=2048)
    args = ap.parse_args()
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(ROOT / ".jax_cache"))
    import equinox as eqx
    import jax
    import jax.numpy as jnp
    import numpy as np

    from core.nets import (
        NetConfig,
        NetDims,
        StepInputs,
        dataset_dist_loss,
        distill,
        init,
        regularisers,
        step,
        trainable_filter,
    )

    dims = NetDims(n_q=29, n_act=29, n_gates=4, n_ctx=4, n_prior=29, n_prior_ctx=4)
    cfg = NetConfig()
    ctrl = init(jax.random.PRNGKey(0), dims, cfg, torque_limit_nm=np.full(29, 100.0))
    rng = np.random.default_rng(0)
    sizes = dict(q=29, qdot=29, object_pose=7, gates_chi=4, scene_context=4, draft_q=29,
                 draft_qdot=29, bio_q=29, bio_qdot=29, bio_qddot=29, bio_ctx=4)  # fmt: skip
    seq = StepInputs(**{k: jnp.asarray(rng.standard_normal((args.horizon, n)), jnp.float32)
                        for k, n in sizes.items()})  # fmt: skip
    one = jax.tree_util.tree_map(lambda x: x[0], seq)
    f_step, r_step, _ = _timed(eqx.filter_jit(step), ctrl, ctrl.initial_memory(), one)

    params, static = eqx.partition(ctrl, trainable_filter(ctrl))

    def loss(p):
        c = eqx.combine(p, static)

        def body(h, inp):
            out = step(c, h, inp)
            return out.h_next, out

        _, outs = jax.lax.scan(jax.checkpoint(body), c.initial_memory(), seq)
        reg = regularisers(c, outs, outs.delta_tau + seq.bio_q, seq.bio_qdot)
        return jnp.sum(outs.delta_tau**2) + jnp.sum(outs.weights[:, 0]) + sum(reg.values())

    f_bptt, r_bptt, _ = _timed(eqx.filter_jit(jax.value_and_grad(loss)), params)

    # Synthetic teacher with the prior's own structure: another random LagBioPN's τ_bio.
    n = args.teacher_rows
    truth = init(jax.random.PRNGKey(9), dims, cfg).prior
    tq, tqd, tqdd, tctx = (jnp.asarray(rng.standard_normal((n, k)), jnp.float32)
                           for k in (29, 29, 29, 4))  # fmt: skip
    ttau = eqx.filter_jit(jax.vmap(truth.tau_bio))(tq, tqd, tqdd, tctx)
    loss_fn = eqx.filter_jit(dataset_dist_loss)
    before = float(loss_fn(ctrl.prior, tq, tqd, tqdd, ttau, tctx))
    t = time.perf_counter()
    fitted = distill(ctrl.prior, tq, tqd, tqdd, ttau, args.distill_steps, jax.random.PRNGKey(1),
                     teacher_ctx=tctx, lr=1e-3)  # fmt: skip
    jax.block_until_ready(fitted)
    t_distill = time.perf_counter() - t
    after = float(loss_fn(fitted, tq, tqd, tqdd, ttau, tctx))
    n_train = sum(x.size for x in jax.tree_util.tree_leaves(params) if eqx.is_array(x))
    out = {
        "device": str(jax.devices()[0]), "dims": "29 hinges, M=4, d_h=16, width 64, depth 2",
        "trainable_params": int(n_train),
        "step_first_call_s": f_step, "step_s": r_step,
        f"bptt_H{args.horizon}_first_call_s": f_bptt, f"bptt_H{args.horizon}_s": r_bptt,
        f"distill_{args.distill_steps}_steps_s_incl_compile": round(t_distill, 2),
        "distill_L_dist_before_after": [round(before, 3), round(after, 3)],
        "teacher_tau_rms_nm": round(float(jnp.sqrt(jnp.mean(ttau**2))), 3),
        "load_avg_1min": os.getloadavg()[0],
    }  # fmt: skip
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
