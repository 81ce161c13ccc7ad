"""`run_sweep`: the draft held fixed, Module B re-executed over a mass × friction (× clearance)
grid with randomised replays per cell → envelope.json and the Fig. 5 heatmap.

Replays are randomised by their initial state: replay r of cell c draws, from the explicit PRNG
SeedSequence([seed, c, r]), N(0, 0.01 rad) noise on every hinge angle and N(0, 5 mm) on the
object's x, y (core.evaluate.prep); the execution seed is recorded per replay. A clearance offset
δ moves the executed goal platform's top by δ (m) while the draft still places at the nominal
height (scene.clearance_offset_m = δ is recorded in the cell spec).
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from core.evaluate.batch import BatchSettings
from core.evaluate.tables import REQUIRED_KEY as REQUIRED_HELD
from core.spec import SpecError, VariantSpec, parse_spec

MASS_RANGE_KG = (0.5, 60.0)
FRICTION_RANGE = (0.05, 2.0)
CLEARANCE_RANGE_M = (-0.1, 0.1)
# per cell, the joint of the fixed draft's required strength held 0.5 s (REQUIRED_HELD); rows
# carry core.evaluate.batched.REQUIRED_KEYS (core.ergonomics.strength.required_summary)
REQUIRED_JOINT = "ergo/required_strength_sustained_joint"
DEFAULT_FRICTION = (0.3, 1.2)  # friction range of `--friction N` (a count)


def grid_axis(name: str, values: Sequence[float], lo: float, hi: float) -> list[float]:
    """Validated axis values (SpecError naming the axis and its allowed range)."""
    vals = [float(v) for v in values]
    if not vals or len(vals) > 64:
        raise SpecError([f"{name}: give 1..64 values (got {len(vals)})"])
    bad = [v for v in vals if not (lo <= v <= hi) or not np.isfinite(v)]
    if bad:
        raise SpecError([f"{name}: {bad[0]} is outside the allowed range {lo}..{hi}"])
    return vals


def cell_spec(
    spec: VariantSpec, mass_kg: float, friction: float, clearance_m: float
) -> VariantSpec:
    """The nominal spec with the object's mass and friction and the platform's top changed."""
    data = spec.model_dump(mode="json")
    data["object"].update(mass_kg=mass_kg, density_kg_m3=None, friction=friction)
    data["scene"]["platform"]["height_m"] = spec.scene.platform.height_m + clearance_m
    data["scene"]["clearance_offset_m"] = clearance_m
    return parse_spec(json.loads(json.dumps(data)))


def sweep_trials(axes: dict[str, list[float]], replays: int) -> list[dict[str, Any]]:
    """The grid as trial descriptors, one per (cell, replay), cells in [clearance][mass][friction]
    order: {"cell", "replay", "mass_kg", "friction", "clearance_offset_m"}."""
    grid = [
        (c, m, f)
        for c in axes["clearance_offset_m"]
        for m in axes["mass_kg"]
        for f in axes["friction"]
    ]
    return [
        {"cell": ci, "replay": r, "mass_kg": m, "friction": f, "clearance_offset_m": c}
        for ci, (c, m, f) in enumerate(grid)
        for r in range(replays)
    ]


def sweep_batch(
    spec: dict[str, Any],
    trials: Sequence[dict[str, Any]],
    settings: dict[str, Any],
    draft: Any = None,
    *,
    progress: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> dict[str, Any]:
    """The per-batch work of a sweep, the one callable an executor runs (here or on a Ray
    worker): execute the nominal draft for each trial descriptor (sweep_trials) → {"rows":
    [{cell, replay, seed, phys/... metrics}] in descriptor order, "batch": run_jobs info}.

    spec: the nominal spec as JSON; settings: {"method", "window", "batch": BatchSettings
    fields}; draft: the nominal draft cut to the window (made here from spec when None).
    Replay r of cell c is randomised from SeedSequence([spec seed, c, r]), so a trial's row
    does not depend on which batch it is in."""
    from core.evaluate.batched import required_strength, run_jobs, score
    from core.evaluate.prep import draft_for, make_job, model_arrays
    from core.execute.layout import make_draft_arrays
    from core.model import build, fit_handles
    from core.runner import Infeasible, _json_safe

    nominal = parse_spec(spec)
    seed = int(nominal.execution.seed)
    window = settings.get("window")
    sim0 = build(nominal)
    if draft is None:
        draft = draft_for(sim0, tuple(window) if window else None)
    if not draft.feasible:
        raise Infeasible(draft.reason)
    sim0 = fit_handles(sim0, draft)
    lay0, sa0 = model_arrays(sim0)
    da = make_draft_arrays(sim0, lay0, draft)
    prior_src = (sim0, lay0, sa0, da)  # the nets' prior: distilled once on the fixed draft
    built: dict[int, tuple] = {}
    n_cells = len({int(t["cell"]) for t in trials})
    jobs = []
    for t in trials:
        ci, r = int(t["cell"]), int(t["replay"])
        if ci not in built:
            m, f, c = t["mass_kg"], t["friction"], t["clearance_offset_m"]
            sim = fit_handles(build(cell_spec(nominal, m, f, c)), draft)
            lay, sa = model_arrays(sim)
            if lay.key() != lay0.key():
                raise SpecError(
                    [
                        f"sweep: cell mass={m} friction={f} clearance={c} changes the "
                        "model's contact structure"
                    ]
                )
            built[ci] = (sim, lay, sa)
            if progress is not None:
                progress({"stage": "build", "cell": len(built), "cells": n_cells})
        sim, lay, sa = built[ci]
        key = np.random.default_rng(np.random.SeedSequence([seed, ci, r]))
        label = {"cell": ci, "replay": r, "seed": int(key.integers(0, 2**31 - 1))}
        jobs.append(make_job(label, sim, draft, key, (lay, sa), da, prior_src))
    batch = BatchSettings(**(settings.get("batch") or {}))
    outs, info = run_jobs(jobs, settings["method"], nominal.execution, batch, progress, should_stop)
    # what the fixed draft asks of the joints in each cell (the squeeze scales with the cell's
    # mass over its friction): one inverse dynamics per cell, the same for all its replays
    first: dict[int, Any] = {}
    for j in jobs:
        first.setdefault(int(j.label["cell"]), j)
    need = dict(zip(first, required_strength(list(first.values()), nominal.execution), strict=True))
    rows = [
        {**j.label, **score(j, o)[0], **need[int(j.label["cell"])]}
        for j, o in zip(jobs, outs, strict=True)
    ]
    return _json_safe({"rows": rows, "batch": info})


def run_sweep(
    spec: VariantSpec,
    *,
    mass_kg: Sequence[float],
    friction: Sequence[float],
    clearance_m: Sequence[float] = (0.0,),
    replays: int = 10,
    method: str = "exechoi",
    out_dir: str | Path | None = None,
    window: tuple[int | str, int] | None = None,
    batch: BatchSettings | None = None,
    progress: Callable[[dict], None] | None = None,
    draft_fn: Callable[[Any], Any] | None = None,
    should_stop: Callable[[], bool] | None = None,
    executor: Any = None,
    keep_rows: bool = False,
) -> dict[str, Any]:
    """Feasibility rate per grid cell (success under the §3.2 criteria over `replays` replays).

    Returns a JSON-safe dict {"envelope": {...}, "files": [...]}; envelope["feasibility_rate"]
    is indexed [clearance][mass][friction]. executor: "local" | "ray" | an executor object
    (None: $EXECHOI_EXECUTOR, default local; core.evaluate.executors); keep_rows adds "rows",
    the per-replay metric rows in grid order."""
    from core.evaluate.eval import check_methods

    method = check_methods([method])[0]
    if not 1 <= replays <= 1000:
        raise SpecError([f"replays: must be 1..1000 (got {replays})"])
    axes = {
        "mass_kg": grid_axis("mass", mass_kg, *MASS_RANGE_KG),
        "friction": grid_axis("friction", friction, *FRICTION_RANGE),
        "clearance_offset_m": grid_axis("clearance", clearance_m, *CLEARANCE_RANGE_M),
    }
    t0 = time.perf_counter()
    seed = int(spec.execution.seed)
    from core.evaluate.executors import get_executor
    from core.evaluate.prep import draft_for
    from core.model import build
    from core.runner import Infeasible

    ex = get_executor(executor)
    draft = draft_for(build(spec), window, draft_fn)
    if not draft.feasible:
        raise Infeasible(draft.reason)
    trials = sweep_trials(axes, replays)
    settings = {
        "method": method,
        "window": list(window) if window else None,
        "batch": dataclasses.asdict(batch or BatchSettings()),
    }
    t_prep = time.perf_counter() - t0
    parts = ex.run_batches(
        sweep_batch,
        spec.model_dump(mode="json"),
        trials,
        settings,
        draft,
        progress=progress,
        should_stop=should_stop,
    )
    rows = [row for p in parts for row in p["rows"]]
    if [(r["cell"], r["replay"]) for r in rows] != [(t["cell"], t["replay"]) for t in trials]:
        raise RuntimeError(f"sweep: the {ex.name} executor returned an incomplete grid")
    info = {**parts[0]["batch"], "executor": ex.name, "tasks": len(parts)}
    info["chunks"] = sum(int(p["batch"].get("chunks", 0)) for p in parts)
    if ex.name != "local":  # where each batch ran (RayExecutor adds "worker" to each result)
        info["workers"] = [p.get("worker") for p in parts]
    cells = [
        {
            "mass_kg": t["mass_kg"],
            "friction": t["friction"],
            "clearance_offset_m": t["clearance_offset_m"],
        }
        for t in trials
        if t["replay"] == 0
    ]
    for ci, cell in enumerate(cells):
        mine = [r for r in rows if r["cell"] == ci]
        cell["replays"] = len(mine)
        cell["successes"] = int(sum(bool(r["phys/success"]) for r in mine))
        cell["feasibility_rate"] = cell["successes"] / max(len(mine), 1)
        cell["success_rate"] = cell["feasibility_rate"]  # the name planner_ui reads
        cell["failure_classes"] = dict(Counter(str(r["phys/failure_class"]) for r in mine))
        cell["required_strength_held"] = mine[0][REQUIRED_HELD] if mine else None
        cell["required_strength_joint"] = mine[0][REQUIRED_JOINT] if mine else None
    shape = tuple(len(axes[k]) for k in ("clearance_offset_m", "mass_kg", "friction"))
    rate = np.asarray([c["feasibility_rate"] for c in cells]).reshape(shape)
    need = np.asarray(
        [np.nan if c["required_strength_held"] is None else c["required_strength_held"]
         for c in cells], float,
    ).reshape(shape)  # fmt: skip
    envelope = {
        "axes": axes,
        "axis_order": ["clearance_offset_m", "mass_kg", "friction"],
        "feasibility_rate": rate.tolist(),
        # the strength the fixed draft needs in each cell, held 0.5 s (x the 50th-percentile
        # strength; >= 1: beyond the worker whatever the execution), indexed as feasibility_rate
        "required_strength_held": need.tolist(),
        "cells": cells,
        "complete": len(cells) == int(np.prod(shape))
        and all(c["replays"] == replays for c in cells),
        "settings": _settings(
            spec, method, replays, seed, window, draft, info, t_prep, time.perf_counter() - t0
        ),
    }
    doc: dict[str, Any] = {"envelope": envelope}
    if keep_rows:
        doc["rows"] = rows
    if out_dir is not None:
        doc["files"] = write_sweep(Path(out_dir), envelope, rate)
    from core.runner import _json_safe

    return _json_safe(doc)


def _settings(spec, method, replays, seed, window, draft, info, t_prep, t_all) -> dict:
    from core.evaluate.prep import HINGE_NOISE_RAD, OBJECT_NOISE_M
    from core.runner import package_versions, runtime_settings

    return {
        "method": method,
        "replays": replays,
        "seed": seed,
        "spec_hash": spec.content_hash(),
        "window": list(window) if window else None,
        "horizon": len(draft.t_s) - 1,
        "execution": spec.execution.model_dump(mode="json"),
        "randomisation": {
            "hinge_qpos_sigma_rad": HINGE_NOISE_RAD,
            "object_xy_sigma_m": OBJECT_NOISE_M,
            "prng": "numpy SeedSequence([seed, cell, replay])",
        },
        "clearance_offset": "executed platform top moved by δ; draft fixed",
        "draft_fixed": True,
        "batch": info,
        "packages": package_versions(),
        "runtime": runtime_settings(),
        "timings_s": {"prepare": round(t_prep, 2), "total": round(t_all, 2)},
    }


def write_sweep(out: Path, envelope: dict, rate: np.ndarray) -> list[str]:
    """envelope.json and one Fig. 5 heatmap per clearance offset."""
    from core.evaluate.figures import heatmap
    from core.runner import _json_safe

    out.mkdir(parents=True, exist_ok=True)
    (out / "envelope.json").write_text(json.dumps(_json_safe(envelope), indent=1, allow_nan=False))
    files = ["envelope.json"]
    ax = envelope["axes"]
    for k, c in enumerate(ax["clearance_offset_m"]):
        name = (
            "fig5_heatmap.png" if len(ax["clearance_offset_m"]) == 1 else f"fig5_heatmap_c{k}.png"
        )
        title = f"Feasibility ({envelope['settings']['method']}, clearance {c * 100:+.1f} cm)"
        need = envelope.get("required_strength_held")
        heatmap(out / name, rate[k], ax["mass_kg"], ax["friction"], title,
                None if need is None else np.asarray(need, float)[k])  # fmt: skip
        files.append(name)
    return files
