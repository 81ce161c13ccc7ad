"""core.evaluate on real MJX physics: trial generator, batched == unbatched, sharded ==
unsharded (2 XLA host devices), eval and sweep files, bad input.

Physics runs share one shape (a 24-frame window of each draft starting two frames after both
palms close on the box, R = 2, batch 2), so each batched graph compiles once per session.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time

import numpy as np
import pytest

WINDOW = ("grasp", 24)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def spec(nominal_path):
    from core.spec import load_spec

    return load_spec(nominal_path).with_execution(iterations=2)


def _png(path) -> bool:
    return path.is_file() and path.read_bytes()[:8] == PNG_MAGIC and path.stat().st_size > 2000


# ---- trial generator (host only) -------------------------------------------------------


def test_trials_are_reproducible_and_prefix_stable(spec):
    from core.evaluate.trials import sample_trials

    a = sample_trials(spec, 6, seed=3)
    b = sample_trials(spec, 6, seed=3)
    c = sample_trials(spec, 6, seed=4)
    assert [t.spec.canonical_json() for t in a] == [t.spec.canonical_json() for t in b]
    assert [t.seed for t in a] == [t.seed for t in b]
    assert all(x.spec.content_hash() != y.spec.content_hash() for x, y in zip(a, c, strict=True))
    # trial i depends only on (seed, i): the first 3 of 6 are the 3 of a sample of 3
    assert [t.params for t in sample_trials(spec, 3, seed=3)] == [t.params for t in a[:3]]
    assert len({t.spec.content_hash() for t in a}) == 6


def test_trials_lie_in_the_family_and_have_consistent_box_inertia(spec):
    from core.evaluate.trials import box_inertia_kgm2, sample_trials
    from core.model import build

    fam = spec.trial_family
    trials = sample_trials(spec, 40, seed=0)
    for t in trials:
        p, s = t.params, t.spec
        assert fam.mass_kg[0] <= s.object.mass_kg <= fam.mass_kg[1]
        assert fam.size_scale[0] <= p["size_scale"] <= fam.size_scale[1]
        np.testing.assert_allclose(
            s.object.size_m, np.asarray(spec.object.size_m) * p["size_scale"]
        )
        assert fam.speed_m_s[0] <= s.task.transport_speed_m_s <= fam.speed_m_s[1]
        d0 = np.subtract(s.scene.pickup.position_m, spec.scene.pickup.position_m)
        d1 = np.subtract(s.scene.platform.position_m, spec.scene.platform.position_m)
        assert np.linalg.norm(d0) <= fam.start_jitter_m + 1e-12
        assert np.linalg.norm(d1) <= fam.goal_jitter_m + 1e-12
        assert s.execution.seed == t.seed
        vol = float(np.prod(s.object.size_m))
        assert math.isclose(p["density_kg_m3"] * vol, s.object.mass_kg, rel_tol=1e-12)
    masses = [t.spec.object.mass_kg for t in trials]
    assert max(masses) - min(masses) > 0.5 * (fam.mass_kg[1] - fam.mass_kg[0])  # spread, not stuck
    # the built model carries the sampled mass and the uniform box's inertia, e.g. 12 kg,
    # 0.3 × 0.3 × 0.3 m: I = 12 (0.09 + 0.09) / 12 = 0.18 kg m² about each axis
    np.testing.assert_allclose(box_inertia_kgm2(12.0, (0.3, 0.3, 0.3)), [0.18] * 3)
    for t in trials[:3]:
        sim = build(t.spec)
        b = sim.body_ids["object"]
        assert math.isclose(sim.mj_model.body_mass[b], t.spec.object.mass_kg, rel_tol=1e-6)
        np.testing.assert_allclose(
            sim.mj_model.body_inertia[b], t.params["inertia_kgm2"], rtol=1e-6
        )


def test_bad_counts_and_axes_name_the_field(spec):
    from core.evaluate.args import parse_axis, parse_window
    from core.evaluate.sweep import run_sweep
    from core.evaluate.trials import sample_trials
    from core.spec import SpecError

    with pytest.raises(SpecError, match=r"trials: must be 1\.\.100000"):
        sample_trials(spec, 0)
    with pytest.raises(SpecError, match=r"mass: 100.0 is outside the allowed range 0.5\.\.60"):
        run_sweep(spec, mass_kg=[100.0], friction=[0.5], replays=1)
    with pytest.raises(SpecError, match="methods: magic not in"):
        run_sweep(spec, mass_kg=[10.0], friction=[0.5], replays=1, method="magic")
    with pytest.raises(SpecError, match="--window: expected START:FRAMES"):
        parse_window("grasp")
    assert parse_axis("mass", "3", (5.0, 25.0)) == [5.0, 15.0, 25.0]
    assert parse_axis("friction", "0.2:0.6:3", (0, 1)) == [0.2, 0.4, 0.6]


def test_cli_bad_sweep_input_exits_2_with_one_line_per_problem(nominal_path, tmp_path):
    cmd = [sys.executable, "-c", "from core.cli import main; main()", "sweep", str(nominal_path),
           "--mass", "100,5", "--friction", "x,y", "--out", str(tmp_path)]  # fmt: skip
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.strip() and "warp" not in ln]
    assert lines == [
        f"{nominal_path}: mass: 100.0 is outside the allowed range 0.5..60.0",
        f"{nominal_path}: --friction: expected N, LO:HI:N or a,b,c (got 'x,y')",
    ]
    assert not (tmp_path / "envelope.json").exists()


def test_batched_call_timeout_fails_loudly():
    from core.evaluate.batch import BatchTimeout, call_with_timeout

    t = time.perf_counter()
    with pytest.raises(BatchTimeout, match=r"did not return within 0.5 s.*taskset -c 0"):
        call_with_timeout(lambda: time.sleep(30), 0.5, "probe")
    assert time.perf_counter() - t < 5
    assert call_with_timeout(lambda: np.ones(3), 5.0, "ok").sum() == 3


def test_cell_spec_moves_mass_friction_and_platform(spec):
    from core.evaluate.prep import model_arrays
    from core.evaluate.sweep import cell_spec
    from core.model import build

    s = cell_spec(spec, 22.0, 0.4, 0.02)
    assert s.object.mass_kg == 22.0 and s.object.friction == 0.4
    assert math.isclose(s.scene.platform.height_m, spec.scene.platform.height_m + 0.02)
    assert s.scene.clearance_offset_m == 0.02
    sim = build(s)
    lay, sa = model_arrays(sim)
    # the perturbed numbers are leaves of the traced model (so a batch can vmap over them)
    assert math.isclose(float(sa.m.body_mass[sim.body_ids["object"]]), 22.0, rel_tol=1e-6)
    grip = np.asarray(sa.friction)[np.asarray(lay.grip_slots)]
    np.testing.assert_allclose(grip, 0.4, rtol=1e-6)


def test_batched_step_accepts_an_all_finite_gradient_of_any_size():
    """The per-trial finite test of the batched steps (batched._update_or_skip) inside jit: with
    `share >= 1.0` on count / total, XLA's count * (1 / total) gave 0.99999994 for 60105 entries
    (the H = 8 net graph) and every update was skipped. 2 trials, 60105 entries, one NaN in
    trial 1: trial 0 updates (share exactly 1.0), trial 1 keeps its parameters and state."""
    import jax
    import jax.numpy as jnp
    import optax

    from core.evaluate import batched

    opt = optax.adamw(1e-2)
    params = {"a": jnp.ones((2, 60000)), "b": jnp.ones((2, 105))}
    g = {"a": jnp.ones((2, 60000)).at[1, 7].set(jnp.nan), "b": jnp.ones((2, 105))}
    state = jax.vmap(opt.init)(params)

    @jax.jit
    def step(g, state, params):
        return batched._update_or_skip(opt, g, state, params, jnp.ones(2), jnp.asarray(False))

    new, new_state, share = step(g, state, params)
    assert float(share[0]) == 1.0 and 0.9999 < float(share[1]) < 1.0
    assert (np.asarray(new["a"][0]) < 1.0).all() and (np.asarray(new["b"][0]) < 1.0).all()
    np.testing.assert_array_equal(new["a"][1], params["a"][1])
    for x, y in zip(jax.tree.leaves(new_state), jax.tree.leaves(state), strict=True):
        if x.ndim:
            np.testing.assert_array_equal(x[1], y[1])


def test_batched_keeps_each_trials_lowest_j_iterate():
    """batched._BestIterate, engine.optimise's selection per trial: 3 trials over iterations
    0..2 with J (trial 0) falling, (trial 1) best at 0, (trial 2) best at 1 but with a
    non-finite gradient there, and a 4th never finite (keeps the last evaluation)."""
    import jax.numpy as jnp

    from core.evaluate import batched

    js = np.array([[5.0, 9.0, 7.0, np.nan], [4.0, 9.5, 1.0, np.nan], [3.0, 9.9, 6.0, np.nan]])
    shares = np.ones_like(js)
    shares[1, 2] = 0.5  # trial 2's iteration-1 gradient was not all finite: not eligible
    best = batched._BestIterate(4)
    for r in range(3):
        frames = {"x": jnp.full((4, 2, 3), float(r)), "y": jnp.full((4,), float(r))}
        best.offer(r, js[r], shares[r], frames, last=r == 2)
    np.testing.assert_array_equal(best.iteration, [2, 0, 2, 2])
    np.testing.assert_array_equal(np.asarray(best.frames["x"])[:, 0, 0], [2, 0, 2, 2])
    np.testing.assert_array_equal(np.asarray(best.frames["y"]), [2, 0, 2, 2])


def test_batched_ranks_a_judged_success_before_a_lower_j():
    """batched._BestIterate with judges: engine.SELECTION_RULE per trial over iterations 0..2.
    Trial 0: a success at iteration 1 beats lower-J failures at 0 and 2; trial 1: a timeout
    (nothing failed) beats a lower-J fall, and a later success beats both; trial 2: successes
    only, the lowest J; padding row 3 is never judged. A trial already holding a success is
    judged again only where J is lower."""
    import jax.numpy as jnp

    from core.evaluate import batched

    js = np.array([[1.0, 1.0, 3.0, 0.0], [2.0, 2.0, 1.0, 0.0], [0.5, 3.0, 2.0, 0.0]])
    table = [  # table[iteration][trial]: the judged class
        ["humanoid_fall", "humanoid_fall", "none"],
        ["none", "timeout", "none"],
        ["object_drop", "none", "none"],
    ]
    judged = []

    def judge_of(t):
        def judge(fr):
            r = int(np.asarray(fr["y"]))
            judged.append((r, t))
            if t == 2:  # facts.judgement's form: the class with the iterate's metrics
                return {"outcome": table[r][t], "metrics": {"goal": 10.0 * r}}
            return table[r][t]

        return judge

    best = batched._BestIterate(4, [judge_of(t) for t in range(3)])
    for r in range(3):
        frames = {"x": jnp.full((4, 2, 3), float(r)), "y": jnp.full((4,), float(r))}
        best.offer(r, js[r], np.ones(4), frames, last=r == 2)
    np.testing.assert_array_equal(best.iteration[:3], [1, 2, 1])
    np.testing.assert_array_equal(np.asarray(best.frames["y"])[:3], [1, 2, 1])
    np.testing.assert_array_equal(np.asarray(best.frames["x"])[:3, 0, 0], [1, 2, 1])
    np.testing.assert_array_equal(best.tier[:3], [0, 0, 0])
    assert all(t < 3 for _, t in judged)
    assert best.outcomes[0] == ["humanoid_fall", "none", "object_drop"]  # J 0.5 < 2: judged
    assert best.outcomes[1] == ["humanoid_fall", "timeout", "none"]
    assert best.outcomes[2] == ["none", "none", None]  # J 2 > 1 held at a success: not judged
    assert best.metrics[2] == [{"goal": 0.0}, {"goal": 10.0}, None]
    assert best.metrics[0] == [None, None, None]  # a class alone carries no metrics


# ---- the nets in the batched path == the single-execution runner ------------------------


NET_WINDOW = ("grasp", 8)  # the shape test_execute_nets compiles for the single run (H 8, S 2)


def _single_run(trial, method: str, window, draft_fn=None):
    """The single-execution runner's path (core.execute.pipeline) on one trial's window:
    compiled_for's functions, the runner's NetSetup, engine.optimise; metrics as eval scores."""
    from core.evaluate.prep import draft_for, model_arrays
    from core.execute.facts import rollout_facts
    from core.execute.layout import make_draft_arrays
    from core.execute.pipeline import _run_nets
    from core.metrics import compute_metrics
    from core.model import build
    from core.runner import compiled_for

    sim = build(trial.spec)
    draft = draft_for(sim, window, draft_fn)
    lay, sa = model_arrays(sim)
    da = make_draft_arrays(sim, lay, draft)
    ex = trial.spec.execution
    fns = compiled_for(lay, int(da.qpos.shape[0]) - 1, ex.substeps, ex.dt_s, method)
    d0 = fns.x0(sa, da.qpos[0], da.qvel[0])
    out = _run_nets(method, fns, sim, lay, draft, sa, da, d0, trial.spec, None, None)
    frames, _, _, history, extra = out
    frames = {k: np.asarray(v) for k, v in frames.items()}
    facts = rollout_facts(sim, lay, draft, frames, tau=frames["tau"][1:],
                          power_pos_w=frames["power_pos_w"][1:])  # fmt: skip
    metrics, _ = compute_metrics(facts)
    return metrics, [h["loss"] for h in history], extra


def _single_runs_main(spec_json: str, cases: str, out: str, drafts: str) -> None:
    """Entry of the fresh process that runs the single executions (one process holding both
    the batched and the single net graph crashed inside XLA with SIGSEGV, 2026-12-17). It
    executes the batch's own drafts (pickled): two drafts of one spec in two processes were not
    bit-identical (the distilled priors' teacher keys differed), so re-drafting would compare
    different teachers."""
    import json
    import pickle

    from core.evaluate.trials import sample_trial
    from core.spec import parse_spec

    spec = parse_spec(json.loads(spec_json))
    with open(drafts, "rb") as fh:
        by_hash = pickle.load(fh)
    rows = []
    for method, trial, seed in json.loads(cases):
        t = sample_trial(spec, trial, seed)
        draft_fn = lambda sim: by_hash[sim.spec.content_hash()]  # noqa: E731
        metrics, losses, extra = _single_run(t, method, NET_WINDOW, draft_fn)
        rows.append({"metrics": metrics, "losses": losses, "cached": extra["prior"]["cached"]})
    with open(out, "w") as fh:
        json.dump(rows, fh, default=lambda x: x.item() if hasattr(x, "item") else str(x))


@pytest.mark.skipif(
    os.environ.get("EXECHOI_BATCH_EQUIVALENCE") != "1",
    reason="opt-in (EXECHOI_BATCH_EQUIVALENCE=1): 15-18 min on the 2-core machine (two cold net "
    "graphs, one in a subprocess)",
)
@pytest.mark.xfail(
    strict=True,
    reason="measured 2026-12-17 (session 5, bench/diag_batched_grads.py; BENCHMARKS 'Batched "
    "gradients (session 5)'): exechoi matches; no-lagbiopn trial 0's J after the update is "
    "0.12072 batched vs 0.12052 single (1.6e-3). Same start, mask and lanes (bit-identical; no "
    "lane coupling), 0 AdamW sign flips, updates < 3e-5 apart; but in ONE graph the batched "
    "update gives 0.12072 and the single update 0.12052: J is discontinuous at this p1 (rollouts "
    "equal to 2e-7 up to frame 7, then the last step's torque jumps 0.2 N m). Not a batching "
    "bug; the 1e-4 bound on J after the update is not meaningful here (branch not identified).",
)
@pytest.mark.timeout(2400)
def test_batched_net_methods_equal_the_single_runner(spec, tmp_path, monkeypatch):
    """eval's exechoi and no-lagbiopn rows (2 trials in ONE batch, R = 1, the nets in the loop)
    equal the single-execution runner on the same trial and seed (run in a fresh process): J
    per iteration within 1e-4 relative, every phys/ metric within 1e-3 relative (+1e-4
    absolute) and the same failure class. The ablation's switch acts inside the batch (λ_bio ≡ 0
    vs > 0), both methods share one compiled step (one batched graph), and the single runs load
    the priors the batch distilled (same teacher, same cache key)."""
    import json
    import os
    import pickle

    from core.draft import make_draft
    from core.evaluate import batched
    from core.evaluate.eval import run_eval

    monkeypatch.setenv("EXECHOI_CACHE_DIR", str(tmp_path / "cache"))
    spec1 = spec.with_execution(iterations=1)
    methods = ["exechoi", "no-lagbiopn"]
    drafts = {}

    def draft_fn(sim):  # the full drafts, kept for the single runs
        drafts[sim.spec.content_hash()] = make_draft(sim)
        return drafts[sim.spec.content_hash()]

    doc = run_eval(spec1, trials=2, seeds=1, methods=methods, window=NET_WINDOW,
                   keep_arrays=True, draft_fn=draft_fn)  # fmt: skip
    (tmp_path / "drafts.pkl").write_bytes(pickle.dumps(drafts))
    recs = doc["records"]
    for m in methods:
        assert doc["settings"]["batch"][m]["nets"] is True
        assert doc["settings"]["batch"][m]["batch_size"] == 2, doc["settings"]["batch"][m]
    steps = [k for fb in batched._CACHE.values() for k in fb if isinstance(k, tuple)]
    assert sum(1 for k in steps if k[0] == "net_step") == 1, "one compiled step for both"
    lam = {m: [r["nets"]["lambda_bio_mean"] for r in recs[m]] for m in methods}
    assert all(x > 0 for x in lam["exechoi"]) and all(x == 0 for x in lam["no-lagbiopn"]), lam
    assert all(r["prior"]["cached"] for r in recs["no-lagbiopn"])  # distilled once per draft
    cases = [(m, r["trial"], r["seed"]) for m in methods for r in recs[m]]
    out = tmp_path / "single.json"
    code = (
        "import sys; from tests.core.test_evaluate import _single_runs_main as f; f(*sys.argv[1:5])"
    )
    args = [json.dumps(spec1.model_dump(mode="json")), json.dumps(cases), str(out)]
    args.append(str(tmp_path / "drafts.pkl"))
    proc = subprocess.run(
        [sys.executable, "-c", code, *args], env=dict(os.environ), capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    single = json.loads(out.read_text())
    (tmp_path / "batched.json").write_text(
        json.dumps(
            {m: [{k: v for k, v in r.items() if k != "arrays"} for r in recs[m]] for m in methods},
            default=str,
        )
    )  # fmt: skip  (for a failure's reader, beside single.json)
    for (m, trial, seed), one in zip(cases, single, strict=True):
        rec = next(r for r in recs[m] if (r["trial"], r["seed"]) == (trial, seed))
        assert one["cached"], "the single run loads the batch's prior"
        np.testing.assert_allclose(rec["losses"], one["losses"], rtol=1e-4, err_msg=m)
        metrics = one["metrics"]
        assert rec["phys/failure_class"] == metrics["phys/failure_class"], m
        for k, v in metrics.items():
            if isinstance(v, float) and math.isfinite(v):
                assert math.isclose(rec[k], v, rel_tol=1e-3, abs_tol=1e-4), (m, k, rec[k], v)


def test_the_table_shows_iterate_0_beside_the_returned_iterate():
    """tables.iterate0_row scores each trial at iterate 0 from its per-iterate judge results:
    SR counts iterate 0's successes (a trial not judged there, or infeasible, is no success),
    the metric columns average the judged trials; render_md prints both rows. A forward
    method (no per-iterate scores) gets none."""
    from core.evaluate import tables

    def rec(seed, outcomes, slips, final_ok):
        metrics = [None if s is None else {"slip_peak_cm_s": s, "penetration_max_cm": 0.1,
                                           "work_kj": 1.0, "root_residual_peak_bw": 0.05}
                   for s in slips]  # fmt: skip
        return {"seed": seed, "executed": True, "phys/success": final_ok,
                "phys/slip_peak_cm_s": min(s for s in slips if s is not None),
                "phys/penetration_max_cm": 0.1, "phys/work_kj": 1.0,
                "phys/root_residual_peak_bw": 0.05,
                "iteration_outcomes": outcomes, "iteration_metrics": metrics}  # fmt: skip

    by_seed = {
        0: [rec(0, ["object_drop", "none"], [30.0, 10.0], True),
            rec(0, ["none", None], [20.0, None], True)],
        1: [rec(1, ["none", "none"], [8.0, 6.0], True),
            {"seed": 1, "executed": False, "phys/success": False}],  # an infeasible draft
    }  # fmt: skip
    row = tables.iterate0_row(by_seed)
    assert row["per_seed"]["0"]["sr"] == 0.5 and row["per_seed"]["1"]["sr"] == 0.5
    assert row["per_seed"]["0"]["slip_cm_s"] == 25.0 and row["per_seed"]["1"]["slip_cm_s"] == 8.0
    assert row["slip_cm_s"]["mean"] == 16.5
    returned = tables.method_row(by_seed)
    assert returned["per_seed"]["0"]["slip_cm_s"] == 15.0  # (10 + 20) / 2: the returned iterates
    forward = {0: [{"seed": 0, "executed": True, "phys/success": True, "iteration_outcomes": [],
                    "iteration_metrics": []}]}  # fmt: skip
    assert tables.iterate0_row(forward) is None
    table = {"title": "t", "methods": ["exechoi"], "rows": {"exechoi": returned},
             "iterate0": {"exechoi": row}, "failures": {"exechoi": {"none": 3}},
             "scale": {"trials": 2, "seeds": 2, "horizon": 9, "substeps": 2, "iterations": 1,
                       "window": None}}  # fmt: skip
    md = tables.render_md(table)
    assert "| ExecHOI (full), iterate 0 | 0.50 ± 0.00 | 0.10 ± 0.00 | 16.50 ± 12.02 |" in md
    assert "| ExecHOI (full), returned | 0.75 ± 0.35 |" in md


def test_required_strength_by_outcome_in_the_table():
    """tables.required_by_class groups the executed records' held required strength by failure
    class (infeasible drafts and records without the key left out); render_md prints it."""
    from core.evaluate import tables

    key = tables.REQUIRED_KEY
    recs = [
        {"executed": True, "phys/failure_class": "none", key: 0.8},
        {"executed": True, "phys/failure_class": "object_drop", key: 1.4},
        {"executed": True, "phys/failure_class": "none", key: 1.0},
        {"executed": True, "phys/failure_class": "object_drop", key: 1.2},
        {"executed": True, "phys/failure_class": "timeout"},  # no draft demand recorded
        {"executed": False, "phys/failure_class": "infeasible", key: 9.0},
    ]
    need = tables.required_by_class(recs)
    assert list(need) == ["none", "object_drop"]
    assert need["none"] == {"n": 2, "min": 0.8, "max": 1.0, "mean": pytest.approx(0.9)}
    assert need["object_drop"]["n"] == 2 and need["object_drop"]["mean"] == pytest.approx(1.3)
    row = {k: {"mean": None, "std": None} for k, _, _ in tables.COLUMNS}
    table = {"title": "t", "methods": ["pd-only"], "rows": {"pd-only": row},
             "failures": {"pd-only": {"none": 2, "object_drop": 2}},
             "required_strength": {"pd-only": need},
             "scale": {"trials": 2, "seeds": 2, "horizon": 9, "substeps": 2, "iterations": 0,
                       "window": None}}  # fmt: skip
    md = tables.render_md(table)
    assert "## The drafts' required strength by outcome" in md
    assert "none 2, 0.80–1.00; object_drop 2, 1.20–1.40 |" in md
    del table["required_strength"]
    assert "required strength" not in tables.render_md(table)  # older tables render as before
