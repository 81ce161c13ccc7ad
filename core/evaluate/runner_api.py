"""The service-facing pair core.runner forwards to: evaluate(...) and sweep(...) -> Result.

Signatures follow docs/INTERFACES.md (service ↔ core.runner): the worker calls
`evaluate(spec, method, *, trials, progress, should_stop)` for kind `eval` and
`sweep(spec, method, *, grid, trials, progress, should_stop)` for kind `sweep`, where `grid`
maps spec field paths to values and `trials` is the number of replays per cell.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from core.spec import SpecError, VariantSpec

GRID_KEYS = {  # accepted grid keys -> run_sweep axis
    "object.mass_kg": "mass_kg",
    "mass_kg": "mass_kg",
    "mass": "mass_kg",
    "object.friction": "friction",
    "friction": "friction",
    "scene.clearance_offset_m": "clearance_m",
    "clearance_offset_m": "clearance_m",
    "clearance": "clearance_m",
}


def _result_cls():
    from core.runner import Result

    class SummaryResult(Result):
        """A Result whose to_json() also carries the eval table or sweep envelope, and whose
        save() writes the eval/sweep files (table.md/json, PNG figures, envelope.json)."""

        extra: dict[str, Any]
        writer: Callable[[Path], list[str]] | None

        def to_json(self) -> dict[str, Any]:
            return {**super().to_json(), **self.extra}

        def save(self, out_dir: str | Path) -> tuple[Path, Path]:
            paths = super().save(out_dir)
            if self.writer is not None:
                self.writer(Path(out_dir))
            return paths

    return SummaryResult


def _make(metrics, settings, extra, writer) -> Any:
    cls = _result_cls()
    res = cls(metrics=metrics, ergonomics={}, arrays={}, settings=settings, draft_report={})
    res.extra, res.writer = extra, writer
    return res


def evaluate(
    spec: VariantSpec,
    method: str | list[str],
    *,
    trials: int,
    seeds: int = 1,
    progress=None,
    should_stop=None,
    **kw: Any,
) -> Any:
    """run_eval for one method or a comma list; metrics `eval/<method>/<column>_mean|_std`."""
    from core.evaluate.eval import run_eval

    methods = method.split(",") if isinstance(method, str) else list(method)
    doc = run_eval(
        spec,
        trials=trials,
        seeds=seeds,
        methods=methods,
        progress=progress,
        should_stop=should_stop,
        keep_arrays=True,
        **kw,
    )
    records = doc.pop("records")
    metrics: dict[str, Any] = {}
    for m, row in doc["table"]["rows"].items():
        for col, cell in row.items():
            if isinstance(cell, dict) and "mean" in cell:
                metrics[f"eval/{m}/{col}_mean"] = cell["mean"]
                metrics[f"eval/{m}/{col}_std"] = cell["std"]
    metrics = {k: (-1.0 if v is None else v) for k, v in metrics.items()}

    def writer(out: Path) -> list[str]:
        from core.evaluate.eval import write_eval

        signals = {
            m: [r["arrays"]["events"] for r in recs if "arrays" in r] for m, recs in records.items()
        }
        return write_eval(out, doc, records, signals)

    return _make(metrics, doc["settings"], {"table": doc["table"]}, writer)


def grid_axes(spec: VariantSpec, grid: dict[str, list[float]]) -> dict[str, list[float]]:
    """run_sweep axes from a service grid (missing axes: the spec's own value)."""
    bad = [k for k in grid if k not in GRID_KEYS]
    if bad:
        raise SpecError([f"grid: unknown axis {bad[0]!r}; allowed {', '.join(GRID_KEYS)}"])
    axes = {
        "mass_kg": [spec.object.resolved_mass_kg()],
        "friction": [spec.object.friction],
        "clearance_m": [0.0],
    }
    for k, v in grid.items():
        axes[GRID_KEYS[k]] = [float(x) for x in v]
    return axes


def sweep(
    spec: VariantSpec,
    method: str,
    *,
    grid: dict[str, list[float]],
    trials: int = 10,
    progress=None,
    should_stop=None,
    **kw: Any,
) -> Any:
    """run_sweep over the grid with `trials` replays per cell; to_json() has "envelope"."""
    from core.evaluate.sweep import run_sweep, write_sweep

    doc = run_sweep(
        spec,
        **grid_axes(spec, grid),
        replays=trials,
        method=method,
        progress=progress,
        should_stop=should_stop,
        **kw,
    )
    env = doc["envelope"]
    rates = [c["feasibility_rate"] for c in env["cells"]]
    metrics = {
        "sweep/feasibility_mean": sum(rates) / max(len(rates), 1),
        "sweep/feasibility_min": min(rates) if rates else -1.0,
        "sweep/cells": len(rates),
        "sweep/executions": sum(c["replays"] for c in env["cells"]),
    }

    def writer(out: Path) -> list[str]:
        import numpy as np

        return write_sweep(out, env, np.asarray(env["feasibility_rate"]))

    return _make(metrics, env["settings"], {"envelope": env}, writer)
