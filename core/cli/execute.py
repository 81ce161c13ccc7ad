"""`exechoi execute`: run one variant with a method and write result.json + rollout.npz."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from core.cli import EXIT_BAD_INPUT, EXIT_INFEASIBLE
from core.cli.validate import load_or_exit
from core.methods import METHODS
from core.spec import SpecError

err = Console(stderr=True, soft_wrap=True)


def execute(
    spec_path: Path = typer.Argument(..., metavar="SPEC", help="YAML or JSON variant spec"),
    method: str = typer.Option("exechoi", "--method", help="|".join(METHODS)),
    out: Path = typer.Option(..., "--out", help="output directory for result.json, rollout.npz"),
    iters: int | None = typer.Option(None, "--iters", help="gradient iterations R (0-500)"),
    horizon: int | None = typer.Option(None, "--horizon", help="control steps H (4-3000)"),
    seed: int | None = typer.Option(None, "--seed", help="PRNG seed (0..2^31-1)"),
) -> None:
    """Execute a variant physically (MJX) and score it."""
    spec = load_or_exit(spec_path)
    if method not in METHODS:
        err.print(f"--method: must be one of {', '.join(METHODS)} (got {method!r})")
        raise typer.Exit(EXIT_BAD_INPUT)
    changes = {
        k: v
        for k, v in (("iterations", iters), ("horizon", horizon), ("seed", seed))
        if v is not None
    }
    if changes:
        try:
            spec = spec.with_execution(**changes)
        except (SpecError, ValueError) as exc:
            from core.spec import format_errors

            lines = format_errors(exc) if hasattr(exc, "errors") else str(exc).splitlines()
            for line in lines:
                err.print(f"{spec_path}: {line}", markup=False, highlight=False)
            raise typer.Exit(EXIT_BAD_INPUT) from None
    from core import runner

    columns = (TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[info]}"))
    with Progress(*columns, TimeElapsedColumn(), console=err, transient=False) as bar:
        total = max(spec.execution.iterations, 1)
        task = bar.add_task(f"{method}: draft", total=total, info="")
        last_stage = ""

        def progress(msg: dict) -> None:
            nonlocal last_stage
            info = ""
            if msg.get("loss") is not None:
                info = f"J={msg['loss']:.4g} finite={msg.get('finite_grad_share', 1.0):.3f}"
            if msg.get("outcome") is not None:  # the iterate as executed (facts.judgement)
                info += f" outcome={msg['outcome']}"
                if "metrics" in msg:
                    info += f" goal={100 * msg['metrics']['object_goal_error_m']:.1f}cm"
            done = msg.get("iteration", 0) + (1 if msg.get("stage") == "optimise" else 0)
            bar.update(task, description=f"{method}: {msg['stage']}", completed=done, info=info)
            # not a terminal (a log file, a batch job): rich draws the bar only when it stops,
            # so say each stage and each gradient iteration on a line of its own
            if not err.is_terminal and (msg["stage"] == "optimise" or msg["stage"] != last_stage):
                last_stage = msg["stage"]
                line = f"{method}: {msg['stage']} {done}/{total} {info}".rstrip()
                err.print(line, markup=False, highlight=False)

        try:
            result = runner.run(spec, method, progress=progress)
        except runner.Infeasible as exc:
            err.print(f"{spec_path}: infeasible: {exc.reason}", markup=False, highlight=False)
            raise typer.Exit(EXIT_INFEASIBLE) from None
        bar.update(task, completed=total)
    js, npz = result.save(out)
    m = result.metrics
    typer.echo(
        f"{method}: success={m['phys/success']} failure={m['phys/failure_class']} "
        f"pen={m['phys/penetration_max_cm']:.2f}cm slip={m['phys/slip_peak_cm_s']:.2f}cm/s"
        f"{_slip_where(m)} "
        f"work={m['phys/work_kj']:.3f}kJ residual_peak={m['phys/root_residual_peak_bw']:.3f}BW"
    )
    typer.echo(f"wrote {js} and {npz}")


def _slip_where(m: dict) -> str:
    where = m.get("phys/slip_peak_contact")
    return f" ({where} at frame {m.get('phys/slip_peak_frame')})" if where else ""


def register(app: typer.Typer) -> None:
    app.command(name="execute")(execute)
