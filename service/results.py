"""Reading stored results: rollout arrays from artifacts, reports, comparison tables."""

from __future__ import annotations

import csv
import html
import io
import math
from typing import Any

import numpy as np

from service.schemas import ComparisonRow

# Lower is better for each; the first key present in every executable row decides first.
DEFAULT_RANK_BY = [
    "ergo/lifting_index",
    "ergo/niosh_li",
    "ergo/l4l5_compression_peak_n",
    "ergo/l4l5_compression_n",
    "ergo/reba_score",
    "ergo/rula_score",
]
GATE = "phys/success"


def npz_to_json(data: bytes) -> dict[str, Any]:
    """Arrays of a .npz as nested lists, non-finite entries as null."""
    out: dict[str, Any] = {}
    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        for name in z.files:
            a = np.asarray(z[name])
            if a.dtype.kind == "f":
                obj = np.where(np.isfinite(a), a, np.nan).astype(object)
                obj[~np.isfinite(a)] = None
                out[name] = {"shape": list(a.shape), "dtype": str(a.dtype), "data": obj.tolist()}
            else:
                out[name] = {"shape": list(a.shape), "dtype": str(a.dtype), "data": a.tolist()}
    return out


def _num(v: Any) -> float | None:
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, int | float) and math.isfinite(v):
        return float(v)
    return None


def executable(metrics: dict[str, Any]) -> bool:
    """The executability gate: the physical execution succeeded."""
    v = metrics.get(GATE)
    return bool(v) if isinstance(v, bool | int | float) else False


def rank_rows(
    rows: list[dict[str, Any]], rank_by: list[str] | None
) -> tuple[list[dict[str, Any]], list[str]]:
    """Executable variants first; within each group lexicographic by the rank keys (lower
    is better, missing = worst), then by name. Returns rows with `rank` and the keys used."""
    keys = rank_by or [k for k in DEFAULT_RANK_BY if any(k in r["metrics"] for r in rows)]

    def sort_key(r: dict[str, Any]) -> tuple[Any, ...]:
        vals = tuple(
            (0, v) if (v := _num(r["metrics"].get(k))) is not None else (1, 0.0) for k in keys
        )
        return (0 if r["executable"] else 1, *vals, r["spec_name"], str(r["job_id"]))

    ordered = sorted(rows, key=sort_key)
    for i, r in enumerate(ordered, start=1):
        r["rank"] = i
    return ordered, keys


def comparison_csv(columns: list[str], rows: list[ComparisonRow]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["rank", "job_id", "spec_name", "method", "executable", *columns])
    for r in rows:
        w.writerow(
            [r.rank, r.job_id, r.spec_name, r.method, r.executable]
            + ["" if r.metrics.get(c) is None else r.metrics.get(c) for c in columns]
        )
    return buf.getvalue()


def report_html(
    title: str,
    metrics: dict[str, Any],
    ergo: dict[str, Any],
    settings: dict[str, Any],
    figures: list[tuple[str, str]],
) -> str:
    """A self-contained HTML report: metric tables, settings, and stored figures."""

    def table(d: dict[str, Any]) -> str:
        body = "".join(
            f"<tr><td>{html.escape(str(k))}</td><td>{html.escape(str(v))}</td></tr>"
            for k, v in sorted(d.items())
        )
        return f"<table border='1' cellpadding='3'>{body}</table>"

    figs = "".join(
        f"<figure><img alt='{html.escape(n)}' src='{src}'><figcaption>{html.escape(n)}"
        "</figcaption></figure>"
        for n, src in figures
    )
    return (
        f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
        f"</head><body><h1>{html.escape(title)}</h1><h2>Executability</h2>{table(metrics)}"
        f"<h2>Ergonomics</h2>{table(ergo)}<h2>Settings</h2>{table(settings)}"
        f"<h2>Figures</h2>{figs or '<p>No figures stored for this job.</p>'}</body></html>"
    )
