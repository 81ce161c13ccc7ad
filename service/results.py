"""Reading stored results: rollout arrays from artifacts, reports, comparison tables."""

from __future__ import annotations

import csv
import html
import io
import math
from typing import Any

import numpy as np

from service.schemas import ComparisonRow

# The documented rule of core.ergonomics.rank (mirrored here: HTTP handlers cannot import the
# engine, and the service reaches core only through core.runner, which would load JAX).
DEFAULT_RANK_BY = ["ergo/niosh_li", "ergo/reba_peak", "ergo/l4l5_compression_peak_n"]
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


def _li_key(m: dict[str, Any]) -> tuple[int, float]:
    """NIOSH LI rounded to 0.01; 'not applicable' after every numeric LI, out of range last."""
    li = _num(m.get("ergo/niosh_li"))
    if li is not None:
        return 0, round(li, 2)
    return (
        (1, 0.0) if str(m.get("ergo/niosh_status", "")).startswith("not applicable") else (2, 0.0)
    )


def _default_key(m: dict[str, Any]) -> tuple[Any, ...]:
    reba = _num(m.get("ergo/reba_peak"))
    comp = _num(m.get("ergo/l4l5_compression_peak_n"))
    return (*_li_key(m), math.inf if reba is None else reba,
            math.inf if comp is None else round(comp))  # fmt: skip


def rank_rows(
    rows: list[dict[str, Any]], rank_by: list[str] | None
) -> tuple[list[dict[str, Any]], list[str]]:
    """Executable variants first, ordered by NIOSH LI, REBA peak, L4/L5 compression peak (or
    lexicographically by `rank_by` keys, lower is better, missing worst), then job id;
    non-executable variants last in job-id order. Returns rows with `rank`, and the keys."""
    keys = rank_by or DEFAULT_RANK_BY

    def key(r: dict[str, Any]) -> tuple[Any, ...]:
        m = r["metrics"]
        if rank_by is None:
            vals: tuple[Any, ...] = _default_key(m)
        else:
            vals = tuple(math.inf if (v := _num(m.get(k))) is None else v for k in rank_by)
        return (*vals, str(r["job_id"]))

    ok = sorted((r for r in rows if r["executable"]), key=key)
    bad = sorted((r for r in rows if not r["executable"]), key=lambda r: str(r["job_id"]))
    ordered = ok + bad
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
