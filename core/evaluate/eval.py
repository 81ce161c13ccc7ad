"""`run_eval`: every method on the same sampled trials and seeds → Table 3, failures, Figs 2–4."""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from core.evaluate.batch import BatchSettings
from core.evaluate.trials import Trial
from core.methods import METHODS
from core.spec import SpecError, VariantSpec


def check_methods(methods: Sequence[str]) -> list[str]:
    """Validated, de-duplicated method list (SpecError naming the allowed ones)."""
    bad = [m for m in methods if m not in METHODS]
    if bad or not methods:
        raise SpecError([f"methods: {', '.join(bad) or '(none)'} not in {', '.join(METHODS)}"])
    return list(dict.fromkeys(methods))


def _prepare(trials: Sequence[Trial], seed: int, window, draft_fn, progress) -> tuple[list, list]:
    """Jobs of the trials whose draft is feasible, and records of those that are not."""
    from core.evaluate.prep import draft_for, make_job
    from core.model import BuildError, build, fit_handles

    jobs, infeasible = [], []
    for t in trials:
        label = {"seed": seed, "trial": t.index, "trial_seed": t.seed, "params": t.params}
        try:
            sim = build(t.spec)
            draft = draft_for(sim, window, draft_fn)
        except BuildError as err:
            infeasible.append({**label, "reason": "; ".join(err.problems)})
            continue
        if not draft.feasible:
            infeasible.append({**label, "reason": draft.reason})
        else:
            jobs.append(make_job(label, fit_handles(sim, draft), draft))
        if progress is not None:
            progress({"stage": "draft", "seed": seed, "trial": t.index, "trials": len(trials)})
    return jobs, infeasible


def _execute(jobs, methods, ex, batch, progress, stop, keep_arrays) -> tuple[dict, dict, dict]:
    """Per method: per-job records (metrics + label), event signals, batch info."""
    from core.evaluate.batched import required_strength, run_jobs, score

    records: dict[str, list] = {}
    signals: dict[str, list] = {}
    info: dict[str, Any] = {}
    need = required_strength(jobs, ex)  # the drafts' demand: the same for every method
    for m in methods:
        outs, info[m] = run_jobs(jobs, m, ex, batch, progress, stop)
        records[m], signals[m] = [], []
        for job, out, req in zip(jobs, outs, need, strict=True):
            metrics, events = score(job, out)
            rec = {
                **job.label,
                **metrics,
                **req,
                "executed": True,
                "losses": out.losses,
                "skipped_updates": out.skipped_updates,
                "selected_iteration": out.selected_iteration,
                "iteration_outcomes": out.outcomes,
                "iteration_metrics": out.iterate_metrics,
            }
            if out.nets is not None:  # the nets ran in the loop (grad methods)
                rec["nets"] = out.nets
                rec["prior"] = {k: out.prior.get(k) for k in ("cached", "dist_loss", "samples")}
            if keep_arrays:
                rec["arrays"] = {
                    "qpos": out.frames["qpos"],
                    "tau": out.tau,
                    "job": job,
                    "events": events,
                }
            records[m].append(rec)
            signals[m].append(events)
    return records, signals, info


def eval_batch(
    spec: dict[str, Any],
    trials: Sequence[dict[str, Any]],
    settings: dict[str, Any],
    draft_fn: Callable[[Any], Any] | None = None,
    *,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> dict[str, Any]:
    """The per-batch work of an eval, the one callable an executor runs (here or on a Ray
    worker): sample, build and draft trials {"seed", "index"} of the spec's trial family, run
    every method on them → {"records": {method: [record]}, "signals", "infeasible", "batch":
    {method: run_jobs info}}. settings: {"methods", "window", "batch": BatchSettings fields,
    "keep_arrays"}. Trial i of seed s depends only on (s, i) (core.evaluate.trials)."""
    from core.evaluate.trials import sample_trial
    from core.spec import parse_spec

    nominal = parse_spec(spec)
    window = tuple(settings["window"]) if settings.get("window") else None
    seeds = list(dict.fromkeys(int(t["seed"]) for t in trials))
    jobs, infeasible = [], []
    t0 = time.perf_counter()
    for s in seeds:
        mine = [sample_trial(nominal, int(t["index"]), s) for t in trials if int(t["seed"]) == s]
        j, inf = _prepare(mine, s, window, draft_fn, progress)
        jobs += j
        infeasible += inf
    t_prep = time.perf_counter() - t0
    methods = list(settings["methods"])
    batch = BatchSettings(**(settings.get("batch") or {}))
    records, signals, info = (
        _execute(
            jobs, methods, nominal.execution, batch, progress, should_stop, settings["keep_arrays"]
        )
        if jobs
        else ({m: [] for m in methods}, {m: [] for m in methods}, {})
    )
    return {
        "records": records,
        "signals": signals,
        "infeasible": infeasible,
        "batch": info,
        "horizon": int(jobs[0].da.qpos.shape[0]) - 1 if jobs else None,
        "prepare_s": t_prep,
    }


def run_eval(
    spec: VariantSpec,
    *,
    trials: int,
    seeds: int = 1,
    methods: Sequence[str] = ("draft-only", "pd-only", "exechoi"),
    out_dir: str | Path | None = None,
    window: tuple[int | str, int] | None = None,
    batch: BatchSettings | None = None,
    progress: Callable[[dict], None] | None = None,
    draft_fn: Callable[[Any], Any] | None = None,
    keep_arrays: bool = False,
    should_stop: Callable[[], bool] | None = None,
    executor: Any = None,
) -> dict[str, Any]:
    """Sample `trials` trials per seed (seeds spec.execution.seed + 0..seeds-1), run every
    method on the same trials, aggregate Table 3; write table.md/json and Figs 2–4 if out_dir.

    window: (start, frames) executes only that part of each draft (start: frame, draft event
    or "grasp"), for CPU-sized runs. Returns a JSON-safe dict (plus "records" with arrays when
    keep_arrays)."""
    from core.evaluate import tables

    methods = check_methods(methods)
    if not 1 <= seeds <= 1000:
        raise SpecError([f"seeds: must be 1..1000 (got {seeds})"])
    from core.evaluate.executors import get_executor

    if not 1 <= trials <= 100_000:
        raise SpecError([f"trials: must be 1..100000 (got {trials})"])
    ex = get_executor(executor)
    t0 = time.perf_counter()
    seed_list = [spec.execution.seed + k for k in range(seeds)]
    descriptors = [{"seed": s, "index": i} for s in seed_list for i in range(trials)]
    settings = {
        "methods": methods,
        "window": list(window) if window else None,
        "batch": dataclasses.asdict(batch or BatchSettings()),
        "keep_arrays": keep_arrays,
    }
    parts = ex.run_batches(
        eval_batch,
        spec.model_dump(mode="json"),
        descriptors,
        settings,
        draft_fn,
        progress=progress,
        should_stop=should_stop,
    )
    records = {m: [r for p in parts for r in p["records"][m]] for m in methods}
    signals = {m: [x for p in parts for x in p["signals"][m]] for m in methods}
    infeasible = [x for p in parts for x in p["infeasible"]]
    info = next((p["batch"] for p in parts if p["batch"]), {})
    info = {m: {**v, "executor": ex.name, "tasks": len(parts)} for m, v in info.items()}
    t_prep = sum(p["prepare_s"] for p in parts)  # sampled, built, drafted in the batches
    for m in methods:
        records[m] += [
            {**r, "phys/success": False, "phys/failure_class": "infeasible", "executed": False}
            for r in infeasible
        ]
    horizon = next((p["horizon"] for p in parts if p["horizon"] is not None), None)
    horizon = spec.execution.horizon if horizon is None else horizon
    by_seed = {
        m: {s: [r for r in records[m] if r["seed"] == s] for s in seed_list} for m in methods
    }
    first = {m: tables.iterate0_row(by_seed[m]) for m in methods}
    table = {
        "title": f"Object-carrying results — {spec.name}",
        "methods": methods,
        "rows": {m: tables.method_row(by_seed[m]) for m in methods},
        "failures": {m: tables.failure_breakdown(records[m]) for m in methods},
        "required_strength": {m: tables.required_by_class(records[m]) for m in methods},
        "iterate0": {m: row for m, row in first.items() if row is not None},
        "scale": {
            "trials": trials,
            "seeds": seeds,
            "horizon": horizon,
            "substeps": spec.execution.substeps,
            "iterations": spec.execution.iterations,
            "window": list(window) if window else None,
        },
    }
    settings = _settings(spec, seed_list, window, info, t_prep, time.perf_counter() - t0)
    doc = {"table": table, "settings": settings, "infeasible": infeasible}
    if out_dir is not None:
        doc["files"] = write_eval(Path(out_dir), doc, records, signals)
    from core.runner import _json_safe

    out = _json_safe(doc)
    if keep_arrays:
        out["records"] = records
    return out


def _settings(spec, seed_list, window, info, t_prep, t_all) -> dict[str, Any]:
    from core.metrics import metric_settings
    from core.runner import package_versions, runtime_settings

    return {
        "spec_hash": spec.content_hash(),
        "seeds": seed_list,
        "trial_family": spec.trial_family.model_dump(mode="json"),
        "execution": spec.execution.model_dump(mode="json"),
        "window": window,
        "batch": info,
        "metrics": metric_settings(),
        "timings_s": {"prepare": round(t_prep, 2), "total": round(t_all, 2)},
        "packages": package_versions(),
        "runtime": runtime_settings(),
    }


def write_eval(out: Path, doc: dict, records: dict, signals: dict) -> list[str]:
    """table.md, table.json (table + failures + per-trial metrics + settings), fig2–4 PNG."""
    from core.evaluate import figures, tables
    from core.runner import _json_safe

    out.mkdir(parents=True, exist_ok=True)
    (out / "table.md").write_text(tables.render_md(doc["table"]))
    per_trial = {
        m: [{k: v for k, v in r.items() if k != "arrays"} for r in recs]
        for m, recs in records.items()
    }
    body = _json_safe({**doc, "trials": per_trial})
    (out / "table.json").write_text(json.dumps(body, indent=1, allow_nan=False))
    pngs = figures.event_figures(out, signals)
    return ["table.md", "table.json"] + [p.name for p in pngs]
