"""Table 3 of the paper (SR, Pen, Slip, Work: mean ± std over seeds) and failure breakdowns."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np

from core.methods import BASELINES

LABELS = {
    "draft-only": "Draft-only (A)",
    "pd-only": "PD-only",
    "exechoi": "ExecHOI (full)",
    "no-pcrnn": "w/o PCRNN",
    "no-bsnn": "w/o BSNN",
    "no-lagbiopn": "w/o LagBioPN",
    "no-limn": "w/o LiMN",
}
COLUMNS = (  # key in the table, metric key, header
    ("sr", "phys/success", "SR ↑"),
    ("pen_cm", "phys/penetration_max_cm", "Pen ↓ (cm)"),
    ("slip_cm_s", "phys/slip_peak_cm_s", "Slip ↓ (cm/s)"),
    ("work_kj", "phys/work_kj", "Work ↓ (kJ)"),
    ("residual_peak_bw", "phys/root_residual_peak_bw", "Residual peak (BW)"),
)
FAILURE_ORDER = (
    "none",
    "object_drop",
    "humanoid_fall",
    "constraint_violation",
    "timeout",
    "diverged",
    "infeasible",
)


def _mean_std(values: Sequence[float]) -> dict[str, float | None]:
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], float)
    if v.size == 0:
        return {"mean": None, "std": None, "n": 0}
    std = float(np.std(v, ddof=1)) if v.size > 1 else 0.0
    return {"mean": float(np.mean(v)), "std": std, "n": int(v.size)}


def seed_summary(records: Sequence[dict[str, Any]]) -> dict[str, float | None]:
    """One seed's numbers: SR over all its trials (infeasible drafts count as failures), the
    other columns as means over executed trials."""
    out: dict[str, float | None] = {}
    for key, metric, _ in COLUMNS:
        if key == "sr":
            out[key] = float(np.mean([bool(r.get(metric, False)) for r in records]))
            continue
        vals = [r[metric] for r in records if r.get("executed") and metric in r]
        out[key] = float(np.mean(vals)) if vals else None
    return out


def method_row(by_seed: dict[int, list[dict[str, Any]]]) -> dict[str, Any]:
    """mean ± std over seeds of each column, plus the per-seed values."""
    seeds = {s: seed_summary(recs) for s, recs in sorted(by_seed.items())}
    row = {key: _mean_std([seeds[s][key] for s in seeds]) for key, _, _ in COLUMNS}
    row["per_seed"] = {str(s): v for s, v in seeds.items()}
    return row


ITERATE_KEYS = {  # COLUMNS key -> key in a record's iteration_metrics
    "pen_cm": "penetration_max_cm",
    "slip_cm_s": "slip_peak_cm_s",
    "work_kj": "work_kj",
    "residual_peak_bw": "root_residual_peak_bw",
}


def iterate_record(rec: dict[str, Any], r: int) -> dict[str, Any]:
    """A trial record as its iterate r scored (iteration_outcomes / iteration_metrics, the
    judge's headline metrics), in the record keys seed_summary reads. An iterate that was not
    judged (non-finite J, or not needed by the selection) is not executed there and no success."""
    outcomes, metrics = rec.get("iteration_outcomes") or [], rec.get("iteration_metrics") or []
    cls = outcomes[r] if r < len(outcomes) else None
    m = metrics[r] if r < len(metrics) else None
    out: dict[str, Any] = {"phys/success": cls == "none", "executed": m is not None}
    if m is not None:
        for key, metric, _ in COLUMNS:
            if key in ITERATE_KEYS and ITERATE_KEYS[key] in m:
                out[metric] = m[ITERATE_KEYS[key]]
    return out


def iterate0_row(by_seed: dict[int, list[dict[str, Any]]]) -> dict[str, Any] | None:
    """method_row of the same trials at iterate 0 (R = 0: before the first BPTT update), or
    None when the records hold no per-iterate scores (a forward method, or R = 0)."""
    recs = [r for rs in by_seed.values() for r in rs]
    if not any(len(r.get("iteration_metrics") or []) > 1 for r in recs):
        return None
    return method_row({s: [iterate_record(r, 0) for r in rs] for s, rs in by_seed.items()})


def failure_breakdown(records: Sequence[dict[str, Any]]) -> dict[str, int]:
    c = Counter(str(r.get("phys/failure_class", "infeasible")) for r in records)
    return {k: int(c.get(k, 0)) for k in FAILURE_ORDER} | {
        k: int(v) for k, v in c.items() if k not in FAILURE_ORDER
    }


REQUIRED_KEY = "ergo/required_strength_sustained_peak"


def required_by_class(records: Sequence[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per failure class of the executed records: how many, and the range and mean of their
    drafts' required strength held 0.5 s (× the 50th-percentile strength; above 1 the worker
    lacks it; core.ergonomics.strength.required_summary)."""
    by: dict[str, list[float]] = {}
    for r in records:
        v = r.get(REQUIRED_KEY)
        if r.get("executed", True) and isinstance(v, int | float) and math.isfinite(v):
            by.setdefault(str(r.get("phys/failure_class", "infeasible")), []).append(float(v))
    order = [c for c in FAILURE_ORDER if c in by] + sorted(c for c in by if c not in FAILURE_ORDER)
    return {
        c: {"n": len(by[c]), "min": min(by[c]), "max": max(by[c]), "mean": float(np.mean(by[c]))}
        for c in order
    }


def _fmt(cell: dict[str, Any], digits: int) -> str:
    if cell["mean"] is None:
        return "–"
    return f"{cell['mean']:.{digits}f} ± {cell['std']:.{digits}f}"


DIGITS = {"sr": 2, "pen_cm": 2, "slip_cm_s": 2, "work_kj": 2, "residual_peak_bw": 3}


def _md_row(label: str, row: dict[str, Any]) -> str:
    cells = [_fmt(row[k], DIGITS[k]) for k, _, _ in COLUMNS]
    return f"| {label} | " + " | ".join(cells) + " |"


def render_md(table: dict[str, Any]) -> str:
    """table.md: the paper's Table 3 layout, then the failure-class breakdown and the scale."""
    heads = [h for _, _, h in COLUMNS]
    lines = [
        f"# {table['title']}",
        "",
        "| Method | " + " | ".join(heads) + " |",
        "|---|" + "---|" * len(heads),
    ]
    groups = (
        ("Baselines", [m for m in table["methods"] if m in BASELINES]),
        ("Ablations", [m for m in table["methods"] if m not in BASELINES]),
    )
    for name, methods in groups:
        if not methods:
            continue
        lines.append(f"| *{name}* |" + " |" * len(heads))
        lines += [_md_row(LABELS.get(m, m), table["rows"][m]) for m in methods]
    lines += [
        "",
        "mean ± std over seeds; SR counts infeasible drafts as failures; Pen/Slip/Work "
        "are means over executed trials (each trial ends at its first failure).",
    ]
    first = table.get("iterate0") or {}
    if first:
        lines += [
            "",
            "## What the BPTT iterations changed: iterate 0 (R = 0) and the returned iterate",
            "",
            "| Method | " + " | ".join(heads) + " |",
            "|---|" + "---|" * len(heads),
        ]
        for m in [m for m in table["methods"] if m in first]:
            lines.append(_md_row(f"{LABELS.get(m, m)}, iterate 0", first[m]))
            lines.append(_md_row(f"{LABELS.get(m, m)}, returned", table["rows"][m]))
        lines += [
            "",
            "iterate 0 is the rollout before the first update (the judge's metrics of that "
            "iterate); returned: the iterate the selection rule kept (table above).",
        ]
    lines += [
        "",
        "## Failure classes (trials × seeds)",
        "",
    ]
    classes = [
        c for c in FAILURE_ORDER if any(table["failures"][m].get(c) for m in table["methods"])
    ]
    lines.append("| Method | " + " | ".join(classes) + " |")
    lines.append("|---|" + "---|" * len(classes))
    for m in table["methods"]:
        counts = [str(table["failures"][m].get(c, 0)) for c in classes]
        lines.append(f"| {LABELS.get(m, m)} | " + " | ".join(counts) + " |")
    need = table.get("required_strength") or {}
    if any(need.get(m) for m in table["methods"]):
        lines += [
            "",
            "## The drafts' required strength by outcome",
            "",
            "| Method | outcome: n, strength needed held 0.5 s (min–max) |",
            "|---|---|",
        ]
        for m in [m for m in table["methods"] if need.get(m)]:
            cells = "; ".join(
                f"{c} {v['n']}, {v['min']:.2f}–{v['max']:.2f}" for c, v in need[m].items()
            )
            lines.append(f"| {LABELS.get(m, m)} | {cells} |")
        lines += [
            "",
            "× the worker's 50th-percentile joint strength, from each draft's inverse dynamics "
            "before the motors clip it (above 1: the drafted motion needs more than the worker "
            "has; `ergo/required_strength_sustained_*`).",
        ]
    s = table["scale"]
    lines += [
        "",
        f"Scale: {s['trials']} trials × {s['seeds']} seeds, H = {s['horizon']}, "
        f"S = {s['substeps']}, R = {s['iterations']}, window = {s['window']}.",
        "",
    ]
    return "\n".join(lines)
