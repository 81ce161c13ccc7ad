"""Diagnose batched vs single net BPTT (issue #6): iteration-0 gradients and AdamW updates, leaf
by leaf, at the opt-in equivalence test's settings (nominal spec, R = 1, window grasp:8, H = 8,
S = 2, trials 0 and 1 of seed 0 in one batch of 2; methods exechoi and no-lagbiopn).

Two processes (one process holding both net graphs crashed inside XLA, see
tests/core/test_evaluate.py), sharing the drafts (pickled) and the distilled priors (cache dir):

    .venv/bin/python bench/diag_batched_grads.py batched --work /tmp/diag   # drafts, priors
    .venv/bin/python bench/diag_batched_grads.py single --work /tmp/diag    # loads both
    .venv/bin/python bench/diag_batched_grads.py compare --work /tmp/diag

`batched` runs the vmapped net loss_grad with clip -> AdamW and the method's mask exactly as
core.evaluate.batched._net_step does (returning g and the masked update too), then J at
params + update. `single` runs the runner's compiled loss_grad unbatched and
engine.make_optimizer(labels) (what engine.optimise does), then J at params + its own update
and at params + the batched update (the cross check). `compare` prints per leaf: max |Δg|,
max relative Δg, sign flips of g (and the largest |g| among them), entries whose update
differs by more than lr/2 and the |g| there.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
METHODS = ("exechoi", "no-lagbiopn")
WINDOW = ("grasp", 8)
TRIALS = (0, 1)


def _setup(work: Path):
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(work / "jax_cache"))
    os.environ["EXECHOI_CACHE_DIR"] = str(work / "priors")
    from core.runner import configure_jax
    from core.spec import load_spec

    configure_jax()
    return load_spec(ROOT / "examples" / "lift_carry_place.yaml").with_execution(iterations=1)


def _jobs(spec, work: Path, fresh: bool):
    """The test's jobs; the full drafts made here (fresh) or loaded (the batched run's)."""
    from core.draft import make_draft
    from core.evaluate.eval import _prepare
    from core.evaluate.trials import sample_trial

    path = work / "drafts.pkl"
    drafts = {} if fresh else pickle.loads(path.read_bytes())

    def draft_fn(sim):
        h = sim.spec.content_hash()
        if fresh:
            drafts[h] = make_draft(sim)
        return drafts[h]

    seed = spec.execution.seed
    trials = [sample_trial(spec, i, seed) for i in TRIALS]
    jobs, infeasible = _prepare(trials, seed, WINDOW, draft_fn, None)
    assert not infeasible, infeasible
    if fresh:
        path.write_bytes(pickle.dumps(drafts))
    return jobs


def _flat(tree) -> dict[str, np.ndarray]:
    import jax

    leaves, _ = jax.tree_util.tree_flatten_with_path(tree)
    return {jax.tree_util.keystr(p): np.asarray(x) for p, x in leaves}


def _make_step(fns, opt, static):
    """batched._net_step's computation, returning J, g and the masked update."""
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    def one(sa, params, da, d0, w, dyn):
        return fns.loss_grad(sa, params, da, d0, w, eqx.combine(dyn, static))

    vg = jax.vmap(one, in_axes=(0, 0, 0, 0, None, 0))

    def keep(u, k):
        return jnp.where(k.reshape((-1,) + (1,) * (u.ndim - 1)), u, jnp.zeros_like(u))

    @jax.jit
    def step(sa, params, da, d0, w, dyn, mask, state):
        (j, per_term, fr), g = vg(sa, params, da, d0, w, dyn)
        upd, _ = jax.vmap(opt.update)(g, state, params)
        return j, g, jax.tree.map(keep, upd, mask), per_term, fr

    return step


def run_batched(work: Path) -> None:
    import equinox as eqx
    import jax
    import jax.numpy as jnp
    import optax

    from core.evaluate import batch as B
    from core.evaluate.batched import _chunk_inputs, _fns, job_nets
    from core.execute.engine import _commit
    from core.execute.losses import default_weights

    spec = _setup(work)
    ex = spec.execution
    jobs = _jobs(spec, work, fresh=not (work / "drafts.pkl").exists())
    horizon = int(jobs[0].da.qpos.shape[0]) - 1
    fns = _fns(jobs[0].lay, horizon, ex.substeps, ex.dt_s, "exechoi")
    size = len(jobs)
    sa, da, q0, v0 = _chunk_inputs(jobs, size, None)
    d0 = jax.jit(jax.vmap(fns.x0))(sa, q0, v0)
    opt = optax.chain(optax.clip_by_global_norm(ex.grad_clip), optax.adamw(ex.lr))
    w = default_weights().as_array()
    step = None
    out: dict[str, np.ndarray] = {}
    for m in METHODS:
        nets = job_nets(jobs, m)
        units = B.stack([np.asarray(u) for _, u in nets], [0], size)
        nets = [ns for ns, _ in nets]
        dyns, statics = zip(*(eqx.partition(n.inputs, eqx.is_array) for n in nets), strict=True)
        static = statics[0]
        stack = lambda ts: B.stack(ts, [0] * len(jax.tree.leaves(ts[0])), size)  # noqa: E731
        masks = [jax.tree.map(lambda lab: np.asarray(lab == "train"), n.labels) for n in nets]
        params = {"tau_ff": jnp.asarray(units), "ctrl": stack([n.params for n in nets])}
        dyn = stack(list(dyns))
        mask = {"tau_ff": np.ones(size, bool), "ctrl": stack(masks)}
        if step is None:  # one graph for both methods (the switches are traced)
            step = _make_step(fns, opt, static)
        # committed inputs throughout (engine.optimise: uncommitted ones relower the graph)
        params, dyn, mask = _commit(params), _commit(dyn), _commit(mask)
        sa, da, d0, w = _commit(sa), _commit(da), _commit(d0), _commit(w)
        state = _commit(jax.jit(jax.vmap(opt.init))(params))
        j0, g, upd, t0, f0 = step(sa, params, da, d0, w, dyn, mask, state)
        p1 = optax.apply_updates(params, upd)
        j1, _, _, t1, f1 = step(sa, p1, da, d0, w, dyn, mask, state)
        print(m, "batched J0", np.asarray(j0).tolist(), "J1", np.asarray(j1).tolist(), flush=True)
        # lane coupling: trial 0 in both lanes (same graph): J1 of lane 0 should not move
        dup = lambda t: jax.tree.map(lambda x: jnp.stack([x[0], x[0]]), t)  # noqa: E731
        args = (dup(sa), dup(p1), dup(da), dup(d0), w, dup(dyn), dup(mask), dup(state))
        jd = step(*args)[0]
        print(m, "batched J1 with trial 0 in both lanes", np.asarray(jd).tolist(), flush=True)
        out[f"{m}|0|J1dup"] = np.asarray(jd[0])
        for i in range(size):
            pick = lambda t, i=i: jax.tree.map(lambda x: x[i], t)  # noqa: E731
            for tag, tree in (
                ("t0", pick(t0)),
                ("t1", pick(t1)),
                ("f0", pick(f0)),
                ("f1", pick(f1)),
                ("p0", pick(params)),
                ("g", pick(g)),
                ("u", pick(upd)),
                ("dyn", pick(dyn)),
                ("mask", pick(mask)),
            ):
                for k, v in _flat(tree).items():
                    out[f"{m}|{i}|{tag}|{k}"] = v
            out[f"{m}|{i}|J0"] = np.asarray(j0[i])
            out[f"{m}|{i}|J1"] = np.asarray(j1[i])
    np.savez(work / "batched.npz", **out)


def run_single(work: Path) -> None:
    import jax
    import optax

    from core.execute.engine import _commit, make_optimizer
    from core.execute.losses import default_weights
    from core.execute.netloop import setup_nets
    from core.runner import compiled_for

    spec = _setup(work)
    ex = spec.execution
    jobs = _jobs(spec, work, fresh=False)
    bat = dict(np.load(work / "batched.npz"))
    w = default_weights().as_array()
    out: dict[str, np.ndarray] = {}
    for m in METHODS:
        for i, job in enumerate(jobs):
            sim, lay, sa, da = job.sim, job.lay, job.sa, job.da
            fns = compiled_for(lay, int(da.qpos.shape[0]) - 1, ex.substeps, ex.dt_s, m)
            d0 = fns.x0(sa, da.qpos[0], da.qvel[0])
            units, hinge, _ = fns.init_ff(sa, da)
            nets = setup_nets(sim, lay, sa, da, m, teacher_tau_nm=hinge)
            assert nets.prior_info["cached"], "the single run must load the batch's prior"
            params = _commit({"tau_ff": units, "ctrl": nets.params})
            labels = {"tau_ff": "train", "ctrl": nets.labels}
            opt = make_optimizer(ex.lr, ex.grad_clip, labels)
            state = _commit(opt.init(params))
            (j0, t0, f0), g = fns.loss_grad(sa, params, da, d0, w, nets.inputs)
            upd, _ = jax.jit(opt.update)(g, state, params)
            p1 = optax.apply_updates(params, upd)
            (j1, t1, f1), _ = fns.loss_grad(sa, p1, da, d0, w, nets.inputs)
            # the batched update applied to the single path's params (same start: checked)
            leaves, treedef = jax.tree_util.tree_flatten_with_path(upd)
            ub = [bat[f"{m}|{i}|u|{jax.tree_util.keystr(p)}"] for p, _ in leaves]
            ub = jax.tree_util.tree_unflatten(treedef, ub)
            pb = optax.apply_updates(params, ub)
            (j1x, _, _), _ = fns.loss_grad(sa, pb, da, d0, w, nets.inputs)
            print(m, i, "single J0", float(j0), "J1", float(j1), "J1(batched update)",
                  float(j1x), flush=True)  # fmt: skip
            for tag, tree in (("p0", params), ("g", g), ("u", upd), ("t0", t0), ("t1", t1),
                              ("f0", f0), ("f1", f1)):  # fmt: skip
                for k, v in _flat(tree).items():
                    out[f"{m}|{i}|{tag}|{k}"] = v
            dyn = {k: v for k, v in nets.inputs.items()}
            import equinox as eqx

            for k, v in _flat(eqx.filter(dyn, eqx.is_array)).items():
                out[f"{m}|{i}|dyn|{k}"] = v
            out[f"{m}|{i}|J0"] = np.asarray(j0)
            out[f"{m}|{i}|J1"] = np.asarray(j1)
            out[f"{m}|{i}|J1x"] = np.asarray(j1x)
    np.savez(work / "single.npz", **out)


def compare(work: Path, lr: float = 3e-4) -> dict:
    b = dict(np.load(work / "batched.npz"))
    s = dict(np.load(work / "single.npz"))
    report: dict = {}
    for m in METHODS:
        for i in range(len(TRIALS)):
            pre = f"{m}|{i}|"
            row: dict = {
                "J0": [float(b[pre + "J0"]), float(s[pre + "J0"])],
                "J1": [float(b[pre + "J1"]), float(s[pre + "J1"])],
                "J1_single_graph_batched_update": float(s[pre + "J1x"]),
            }
            for tag in ("p0", "dyn"):
                keys = [k for k in s if k.startswith(pre + tag + "|")]
                diff = [k for k in keys if not np.array_equal(s[k], b[k])]
                row[f"{tag}_leaves_differing"] = [k[len(pre) :] for k in diff]
            leaves = {}
            tot = {"n": 0, "flips": 0, "step_diff": 0, "zero_g_both": 0}
            for k in sorted(x for x in s if x.startswith(pre + "g|")):
                name = k[len(pre + "g|") :]
                gs, gb = s[k].ravel(), b[k].ravel()
                us, ub = s[pre + "u|" + name].ravel(), b[pre + "u|" + name].ravel()
                mask = b[pre + "mask|" + name]
                d = np.abs(gs - gb)
                flips = np.sign(gs) != np.sign(gb)
                big = np.abs(us - ub) > lr / 2
                tot["n"] += gs.size
                tot["flips"] += int(flips.sum())
                tot["step_diff"] += int(big.sum())
                tot["zero_g_both"] += int(((gs == 0) & (gb == 0)).sum())
                leaves[name] = {
                    "n": int(gs.size),
                    "train": bool(np.all(mask)),
                    "max_abs_g": float(np.abs(gs).max()),
                    "max_abs_dg": float(d.max()),
                    "max_rel_dg": float((d / np.maximum(np.abs(gs), 1e-30)).max()),
                    "rel_dg_norm": float(np.linalg.norm(gs - gb) / max(np.linalg.norm(gs), 1e-30)),
                    "flips": int(flips.sum()),
                    "max_abs_g_flipped": float(np.abs(gs[flips]).max()) if flips.any() else 0.0,
                    "step_diff": int(big.sum()),
                    "max_abs_g_step_diff": float(np.abs(gs[big]).max()) if big.any() else 0.0,
                    "max_abs_du": float(np.abs(us - ub).max()),
                    "u_nonzero_single": int((us != 0).sum()),
                    "u_nonzero_batched": int((ub != 0).sum()),
                }
            row["totals"] = tot
            row["leaves"] = leaves
            report[f"{m}|{i}"] = row
    return report


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("mode", choices=("batched", "single", "compare"))
    ap.add_argument("--work", type=Path, default=Path("/tmp/diag_batched_grads"))
    args = ap.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    if args.mode == "batched":
        run_batched(args.work)
    elif args.mode == "single":
        run_single(args.work)
    else:
        rep = compare(args.work)
        (args.work / "compare.json").write_text(json.dumps(rep, indent=1))
        for key, row in rep.items():
            print(key, {k: v for k, v in row.items() if k != "leaves"})
            for name, leaf in row["leaves"].items():
                if leaf["flips"] or leaf["step_diff"] or leaf["rel_dg_norm"] > 1e-4:
                    print("   ", name, leaf)


if __name__ == "__main__":
    main()
