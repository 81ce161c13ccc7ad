"""`exechoi draft SPEC --out DIR`: Module A kinematic draft to draft.npz + draft.json."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import typer

from core.cli.validate import build_or_exit, load_or_exit

EXIT_INFEASIBLE = 3


def save_draft(draft, out_dir: Path) -> None:
    """draft.npz (arrays) and draft.json (stages, feasibility, diagnostics)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        out_dir / "draft.npz",
        t_s=draft.t_s, qpos=draft.qpos, qvel=draft.qvel, contacts=draft.contacts,
        gates=draft.gates, t_rel_pos=draft.t_rel_pos, t_rel_quat=draft.t_rel_quat,
        stage_bounds_s=draft.stage_bounds_s, goal_pos=draft.goal_pos, goal_quat=draft.goal_quat,
    )  # fmt: skip
    b = draft.stage_bounds_s
    doc = {
        "feasible": bool(draft.feasible),
        "reason": draft.reason,
        "stages": [
            {"name": n, "start_s": float(b[i]), "end_s": float(b[i + 1])}
            for i, n in enumerate(draft.stage_names)
        ],
        "events": {k: int(v) for k, v in draft.events.items()},
        "goal_pos_m": [float(v) for v in draft.goal_pos],
        "diagnostics": draft.diagnostics,
    }
    (out_dir / "draft.json").write_text(json.dumps(doc, indent=2, allow_nan=False, default=float))


def draft(
    spec_path: Path = typer.Argument(..., help="YAML or JSON variant spec"),
    out: Path = typer.Option(..., "--out", help="output directory"),
) -> None:
    """Draft the variant kinematically (Module A). Exit 3 when the task is infeasible."""
    spec = load_or_exit(spec_path)
    from core.draft import make_draft

    sim = build_or_exit(spec, spec_path)
    d = make_draft(sim)
    save_draft(d, out)
    if not d.feasible:
        typer.echo(f"infeasible: {d.reason}", err=True)
        raise typer.Exit(EXIT_INFEASIBLE)
    diag = d.diagnostics
    typer.echo(
        f"draft ok: {len(d.t_s) - 1} frames, stages {', '.join(d.stage_names)}; "
        f"foot skate {100 * diag['max_foot_skate_m_s']:.2f} cm/s, "
        f"palm gap {1000 * diag['max_palm_box_gap_m']:.1f} mm, "
        f"palm slide in the box {100 * diag['max_palm_slide_in_box_m']:.1f} cm, "
        f"min clearance {1000 * diag['min_clearance_body_scene_m']:.1f} mm -> {out}"
    )


def register(app: typer.Typer) -> None:
    app.command(name="draft")(draft)
