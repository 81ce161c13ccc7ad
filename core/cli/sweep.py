"""`exechoi sweep`: the draft held fixed, Module B over a mass × friction (× clearance) grid."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from core.cli.eval import fail, prepare, progress_printer, run_guarded
from core.spec import SpecError


def sweep_cmd(
    spec_path: Path = typer.Argument(..., metavar="SPEC", help="YAML or JSON variant spec"),
    mass: str = typer.Option(..., "--mass", help="N (over trial_family.mass_kg), LO:HI:N or a,b"),
    friction: str = typer.Option(..., "--friction", help="N (over 0.3-1.2), LO:HI:N or a,b"),
    replays: int = typer.Option(10, "--replays", help="randomised replays per cell (1-1000)"),
    out: Path = typer.Option(..., "--out", help="directory for envelope.json and the heatmap"),
    clearance: str = typer.Option("0", "--clearance", help="platform offsets, m (a,b or LO:HI:N)"),
    method: str = typer.Option("exechoi", "--method", help="execution method"),
    iterations: int | None = typer.Option(None, "--iterations", help="override R (0-500)"),
    window: str | None = typer.Option(None, "--window", help="execute START:FRAMES of the draft"),
    batch_size: int | None = typer.Option(None, "--batch-size", help="executions per call"),
    no_shard: bool = typer.Option(False, "--no-shard", help="one device even if several"),
    timeout_s: float | None = typer.Option(None, "--timeout", help="per batched call, s"),
    quiet: bool = typer.Option(False, "--quiet", "-q"),
) -> None:
    """Feasibility envelope: rate of successful executions per grid cell (paper Fig. 5)."""
    from core.evaluate.args import parse_axis
    from core.evaluate.sweep import (
        CLEARANCE_RANGE_M,
        DEFAULT_FRICTION,
        FRICTION_RANGE,
        MASS_RANGE_KG,
        grid_axis,
        run_sweep,
    )

    spec, win, batch = prepare(spec_path, iterations, window, batch_size, no_shard, timeout_s)
    problems, axes = [], {}
    for name, text, rng, allowed in (
        ("mass", mass, spec.trial_family.mass_kg, MASS_RANGE_KG),
        ("friction", friction, DEFAULT_FRICTION, FRICTION_RANGE),
        ("clearance", clearance, (-0.02, 0.02), CLEARANCE_RANGE_M),
    ):
        try:
            vals = parse_axis(name, text, tuple(rng), allow_count=name != "clearance")
            axes[name] = grid_axis(name, vals, *allowed)
        except SpecError as exc:
            problems += exc.problems
    if problems:
        fail(str(spec_path), problems)
    doc = run_guarded(
        lambda: run_sweep(
            spec,
            mass_kg=axes["mass"],
            friction=axes["friction"],
            clearance_m=axes["clearance"],
            replays=replays,
            method=method,
            out_dir=out,
            window=win,
            batch=batch,
            progress=progress_printer(quiet),
        ),
        spec_path,
    )
    env = doc["envelope"]
    typer.echo(
        json.dumps(
            {
                "axes": env["axes"],
                "feasibility_rate": env["feasibility_rate"],
                "required_strength_held": env["required_strength_held"],
                "files": [str(out / f) for f in doc["files"]],
            }
        )
    )


def register(app: typer.Typer) -> None:
    app.command(name="sweep")(sweep_cmd)
