"""Event-aligned figures 2–4 and the Fig. 5 feasibility heatmap (matplotlib, Agg, PNG)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from core.evaluate.tables import LABELS

EVENT_FIGURES = (  # file, signal key, title, y label
    (
        "fig2_hand_acc.png",
        "event/hand_acc_m_s2",
        "Hand acceleration at phase transition",
        "|hand acc| (m/s²)",
    ),
    (
        "fig3_stance_slip.png",
        "event/stance_slip_cm_s",
        "Stance-foot tangential slip at lift onset",
        "slip speed (cm/s)",
    ),
    (
        "fig4_platform_sd.png",
        "event/platform_min_sd_m",
        "Clearance/penetration at placement",
        "min signed distance to platform (m)",
    ),
)


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def rollout_rows(signals: Sequence[dict[str, np.ndarray]], key: str) -> np.ndarray:
    """(n, 2w+1) rows of one event signal over rollouts ((k, 2w+1) blocks are all kept)."""
    rows = []
    for s in signals:
        if key in s:
            a = np.asarray(s[key], float)
            rows.extend(a if a.ndim == 2 else a[None])
    return np.asarray(rows, float) if rows else np.zeros((0, 0))


def event_stats(signals_by_method: dict[str, list[dict]], key: str) -> dict[str, dict]:
    """mean and std over rollouts per method, with the offsets (s)."""
    out = {}
    for m, sigs in signals_by_method.items():
        rows = rollout_rows(sigs, key)
        if rows.size == 0:
            continue
        offs = next(np.asarray(s["event/offsets_s"]) for s in sigs if "event/offsets_s" in s)
        out[m] = {"offsets_s": offs, "mean": rows.mean(0), "std": rows.std(0), "n": len(rows)}
    return out


def event_figure(path: Path, stats: dict[str, dict], title: str, ylabel: str) -> Path:
    """mean ± std bands per method, dashed line at Δt = 0."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.0, 3.6), dpi=120)
    for m, s in stats.items():
        x, mu, sd = s["offsets_s"], s["mean"], s["std"]
        (line,) = ax.plot(x, mu, label=f"{LABELS.get(m, m)} (n={s['n']})")
        ax.fill_between(x, mu - sd, mu + sd, color=line.get_color(), alpha=0.2, linewidth=0)
    ax.axvline(0.0, color="k", linestyle="--", linewidth=1.0)
    ax.set_xlabel("Δt relative to event (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if stats:
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def event_figures(out_dir: Path, signals_by_method: dict[str, list[dict]]) -> list[Path]:
    """Figures 2–4 as PNG in out_dir."""
    paths = []
    for name, key, title, ylabel in EVENT_FIGURES:
        paths.append(
            event_figure(out_dir / name, event_stats(signals_by_method, key), title, ylabel)
        )
    return paths


RED = "#e8382f"
_CELL = {"ha": "center", "va": "center"}


def heatmap(
    path: Path,
    rate: np.ndarray,
    mass_kg: Sequence[float],
    friction: Sequence[float],
    title: str,
    need: np.ndarray | None = None,
) -> Path:
    """Fig. 5: feasibility rate over (mass rows, friction columns), cells annotated. need (same
    shape): the strength the draft needs in each cell, held 0.5 s (x the 50th percentile),
    written under the rate, in red with the cell outlined where it is at least the strength."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.6, 4.6), dpi=120)
    im = ax.imshow(rate, origin="lower", vmin=0.0, vmax=1.0, cmap="viridis", aspect="auto")
    ax.set_xticks(range(len(friction)), [f"{f:.2f}" for f in friction])
    ax.set_yticks(range(len(mass_kg)), [f"{m:.1f}" for m in mass_kg])
    ax.set_xlabel("friction μ")
    ax.set_ylabel("object mass (kg)")
    for i in range(rate.shape[0]):
        for j in range(rate.shape[1]):
            ink = "w" if rate[i, j] < 0.6 else "k"
            n = np.nan if need is None else float(need[i, j])
            shown = not np.isnan(n)
            ax.text(j, i + 0.15 * shown, f"{rate[i, j]:.2f}", **_CELL, fontsize=7, color=ink)
            if not shown:
                continue
            over = n >= 1.0
            style = {"color": RED, "weight": "bold"} if over else {"color": ink}
            ax.text(j, i - 0.2, f"{n:.2f}×", **_CELL, fontsize=6, **style)
            if over:
                box = plt.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, lw=1.5, edgecolor=RED)
                ax.add_patch(box)
    if need is not None:
        note = "below each rate: strength needed, held 0.5 s (× 50th pct); red: beyond it"
        ax.text(0.0, -0.2, note, transform=ax.transAxes, fontsize=6, va="top")
    fig.colorbar(im, ax=ax, label="feasibility rate")
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
