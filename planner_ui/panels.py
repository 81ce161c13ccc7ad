"""GUI panel content: metric table with best values marked, colour legend, sweep heatmap."""

from __future__ import annotations

import html
import itertools
import math
from typing import Any

import numpy as np

# (metric keys tried in order, label, better: "max" | "min")
METRIC_ROWS: tuple[tuple[tuple[str, ...], str, str], ...] = (
    (("phys/success_rate", "phys/success"), "SR / executable", "max"),
    (("phys/penetration_max_cm",), "penetration max [cm]", "min"),
    (("phys/slip_peak_cm_s",), "slip peak [cm/s]", "min"),
    (("phys/work_kj",), "work [kJ]", "min"),
    (("ergo/niosh_li",), "NIOSH LI [-]", "min"),
    (("ergo/reba_peak",), "REBA peak [-]", "min"),
    (("ergo/l4l5_compression_peak_n",), "L4/L5 compression peak [N]", "min"),
    # the draft's demand held 0.5 s before the motors clip it; above 1 the worker lacks strength
    (("ergo/required_strength_sustained_peak",), "strength needed, held [× 50th pct]", "min"),
    (("phys/root_residual_peak_bw",), "root residual peak [BW]", "min"),
)
LEGEND_STOPS = ((0.0, (48, 18, 160)), (0.5, (235, 120, 40)), (1.0, (250, 240, 30)))


def ramp_rgb(x: float) -> tuple[int, int, int]:
    """Colour of a normalised value x in [0, 1] (dark blue -> orange -> yellow)."""
    x = min(1.0, max(0.0, float(x))) if math.isfinite(x) else 0.0
    for (x0, c0), (x1, c1) in itertools.pairwise(LEGEND_STOPS):
        if x <= x1:
            t = (x - x0) / (x1 - x0)
            r, g, b = (round(a + t * (bb - a)) for a, bb in zip(c0, c1, strict=True))
            return int(r), int(g), int(b)
    return LEGEND_STOPS[-1][1]


def quantised_rgb(value: float, lo: float, hi: float, levels: int = 16) -> tuple[int, int, int]:
    """Ramp colour of value on [lo, hi], quantised so small changes send no update."""
    x = (value - lo) / (hi - lo) if hi > lo else 0.0
    x = min(1.0, max(0.0, x)) if math.isfinite(x) else 0.0
    return ramp_rgb(round(x * (levels - 1)) / (levels - 1))


def metric_value(metrics: dict[str, Any], keys: tuple[str, ...]) -> float | None:
    for k in keys:
        v = metrics.get(k)
        if isinstance(v, bool):
            return 1.0 if v else 0.0
        if isinstance(v, int | float) and math.isfinite(v):
            return float(v)
    return None


def best_index(values: list[float | None], better: str) -> set[int]:
    """Indices holding the best value (ties all marked); none when fewer than two numbers."""
    nums = [(i, v) for i, v in enumerate(values) if v is not None]
    if len(nums) < 2:
        return set()
    target = max(v for _, v in nums) if better == "max" else min(v for _, v in nums)
    if all(math.isclose(v, target, rel_tol=1e-9, abs_tol=1e-12) for _, v in nums):
        return set()  # all equal: nothing stands out
    return {i for i, v in nums if math.isclose(v, target, rel_tol=1e-9, abs_tol=1e-12)}


def _fmt(v: float | None, keys: tuple[str, ...], metrics: dict[str, Any]) -> str:
    if v is None:
        return "–"
    if keys[-1] == "phys/success" and metric_value(metrics, keys[:-1]) is None:
        return "yes" if v >= 0.5 else "no"  # a single trial: executable or not
    return f"{v:.3g}"


def metric_table_html(variants: list[tuple[str, dict[str, Any]]]) -> str:
    """One column per variant (label, merged metrics); the best value of each row is marked
    with ★ (max SR, min of everything else)."""
    head = "".join(f"<th>{html.escape(lbl)}</th>" for lbl, _ in variants)
    rows = []
    for keys, label, better in METRIC_ROWS:
        vals = [metric_value(m, keys) for _, m in variants]
        best = best_index(vals, better)
        cells = "".join(
            f"<td class='{'best' if i in best else ''}'>"
            f"{_fmt(v, keys, variants[i][1])}{' ★' if i in best else ''}</td>"
            for i, v in enumerate(vals)
        )
        rows.append(f"<tr><td>{html.escape(label)}</td>{cells}</tr>")
    return (
        "<table class='metrics' style='font-size:12px;border-collapse:collapse;width:100%'>"
        f"<tr><th>metric</th>{head}</tr>{''.join(rows)}</table>"
        "<div style='font-size:11px'>★ best of the compared variants</div>"
    )


def legend_html(label: str, unit: str, lo: float, hi: float) -> str:
    stops = ", ".join(f"rgb{ramp_rgb(x)} {x * 100:.0f}%" for x, _ in LEGEND_STOPS)
    return (
        f"<div style='font-size:12px'><b>{html.escape(label)}</b> [{html.escape(unit)}]"
        f"<div style='height:12px;background:linear-gradient(to right, {stops})'></div>"
        f"<div style='display:flex;justify-content:space-between'><span>{lo:g}</span>"
        f"<span>{(lo + hi) / 2:g}</span><span>≥ {hi:g}</span></div></div>"
    )


def _cell_value(cell: dict[str, Any]) -> float | None:
    for k in ("success_rate", "sr", "phys/success_rate", "feasible", "success", "phys/success"):
        v = cell.get(k)
        if isinstance(v, bool):
            return 1.0 if v else 0.0
        if isinstance(v, int | float) and math.isfinite(v):
            return float(v)
    return None


def _axis_value(cell: dict[str, Any], *names: str) -> float | None:
    for n in names:
        v = cell.get(n)
        if isinstance(v, int | float):
            return float(v)
    params = cell.get("params") or cell.get("point") or {}
    if isinstance(params, dict):
        for n in names:
            v = params.get(n)
            if isinstance(v, int | float):
                return float(v)
    return None


def _grid_points(grid: dict[str, Any]) -> list[tuple[float, float, dict[str, Any]]] | None:
    """(mass, friction, cell) of each cell of a sweep envelope that names both, or None."""
    cells = next((grid[k] for k in ("cells", "points", "results") if k in grid), None)
    if not isinstance(cells, list):
        return None
    pts = []
    for c in cells:
        if not isinstance(c, dict):
            continue
        mass = _axis_value(c, "object.mass_kg", "mass_kg")
        fric = _axis_value(c, "object.friction", "friction")
        if mass is not None and fric is not None:
            pts.append((mass, fric, c))
    return pts or None


def heatmap_cells(grid: dict[str, Any]) -> tuple[list[float], list[float], np.ndarray] | None:
    """(masses, frictions, SR matrix [mass, friction]) of a sweep envelope, or None.

    Accepts cells listed under `cells` / `points` / `results`, each naming the object mass
    (`object.mass_kg` or `mass_kg`) and friction (`object.friction` or `friction`) directly or
    under `params`, with a success rate (`success_rate`/`sr`) or 0/1 `feasible`/`success`."""
    pts = _grid_points(grid)
    if pts is None:
        return None
    masses = sorted({p[0] for p in pts})
    frics = sorted({p[1] for p in pts})
    sr = np.full((len(masses), len(frics)), np.nan)
    for mass, fric, c in pts:
        v = _cell_value(c)
        sr[masses.index(mass), frics.index(fric)] = np.nan if v is None else v
    return masses, frics, sr


def _cell_need(cell: dict[str, Any]) -> tuple[float, str] | None:
    """(held demand, joint) of a sweep cell's required strength, or None when not recorded."""
    v = cell.get("required_strength_held")
    if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v):
        return float(v), str(cell.get("required_strength_joint") or "")
    return None


def heatmap_html(grid: dict[str, Any] | None) -> str:
    """Mass × friction feasibility table coloured by success rate (or a reason it is absent);
    where the envelope records it, each cell also shows the strength the draft needs there held
    0.5 s (× the 50th percentile), in red where the worker lacks it."""
    parsed = heatmap_cells(grid) if isinstance(grid, dict) else None
    if parsed is None:
        return "<div style='font-size:12px'>No mass × friction sweep among these jobs.</div>"
    masses, frics, sr = parsed
    need = {(m, f): n for m, f, c in _grid_points(grid) or [] if (n := _cell_need(c))}
    head = "".join(f"<th>{f:g}</th>" for f in frics)
    rows = []
    for i, mass in enumerate(masses):
        tds = []
        for j, fric in enumerate(frics):
            v = sr[i, j]
            bg = "#ddd" if np.isnan(v) else f"rgb{ramp_rgb(v)}"
            txt = "–" if np.isnan(v) else f"{v:.2f}"
            tip = ""
            if (mass, fric) in need:
                held, joint = need[(mass, fric)]
                over = held >= 1.0
                ink = "#b00" if over else "#333"
                txt += (f"<br><span class='need{' over' if over else ''}' "
                        f"style='font-size:9px;color:{ink}'>{held:.2f}×</span>")  # fmt: skip
                tip = html.escape(f"strength needed, held 0.5 s: {held:.2f} × {joint}", True)
                tip = f" title='{tip}'"
            tds.append(f"<td style='background:{bg};text-align:center'{tip}>{txt}</td>")
        rows.append(f"<tr><th>{mass:g}</th>{''.join(tds)}</tr>")
    note = "cell = success rate (1 = feasible)"
    if need:
        note += "; below it the strength needed, held 0.5 s (× 50th pct; red: beyond it)"
    return (
        "<table style='font-size:11px;border-collapse:collapse'>"
        f"<tr><th>mass [kg] \\ friction</th>{head}</tr>{''.join(rows)}</table>"
        f"<div style='font-size:11px'>{note}</div>"
    )


def job_picker_markdown(jobs: list[dict[str, Any]], current: list[str]) -> str:
    """Links that open a comparison of the current jobs plus one more (or that one alone)."""
    if not jobs:
        return "No other finished jobs."
    lines = []
    for j in jobs[:30]:
        jid = str(j["id"])
        if jid in current:
            continue
        ids = [*current, jid][-6:]
        name = str(j.get("spec_name", ""))[:40].replace("[", "(").replace("]", ")")
        lines.append(
            f"- {name} · {j.get('method', '')} · `{jid[:8]}` — "
            f"[add](/viewer/c/{','.join(ids)}/) · [alone](/viewer/c/{jid}/)"
        )
    return "\n".join(lines) or "No other finished jobs."
