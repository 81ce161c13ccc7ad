"""`exechoi eval`: every method on the same sampled trials and seeds → Table 3 and Figs 2–4."""

from __future__ import annotations

import json
import os
from pathlib import Path

import typer
from rich.console import Console

from core.cli import EXIT_BAD_INPUT, EXIT_INFEASIBLE
from core.cli.validate import load_or_exit
from core.spec import SpecError

err = Console(stderr=True, soft_wrap=True)
EXIT_TIMEOUT = 4


def fail(prefix: str, problems: list[str]) -> None:
    for line in problems:
        err.print(f"{prefix}: {line}", markup=False, highlight=False)
    raise typer.Exit(EXIT_BAD_INPUT)


def prepare(spec_path: Path, iterations, window, batch_size, no_shard, timeout_s):
    """(spec, window, BatchSettings) from the shared options, or exit 2 naming the problem."""
    from core.evaluate.args import parse_window
    from core.evaluate.batch import BatchSettings

    spec = load_or_exit(spec_path)
    try:
        if iterations is not None:
            spec = spec.with_execution(iterations=iterations)
        win = parse_window(window)
        batch = BatchSettings(batch_size=batch_size, shard=not no_shard, timeout_s=timeout_s)
    except SpecError as exc:
        fail(str(spec_path), exc.problems)
    except ValueError as exc:  # pydantic ValidationError or BatchSettings
        from pydantic import ValidationError

        from core.spec import format_errors

        fail(str(spec_path), format_errors(exc) if isinstance(exc, ValidationError) else [str(exc)])
    return spec, win, batch


def run_guarded(fn, spec_path: Path):
    """fn(), turning batch timeouts (hung XLA threads: exit at once) and infeasible drafts into
    exit codes."""
    from core.evaluate.batch import BatchTimeout
    from core.runner import Infeasible

    try:
        return fn()
    except SpecError as exc:
        fail(str(spec_path), exc.problems)
    except Infeasible as exc:
        err.print(f"{spec_path}: infeasible: {exc.reason}", markup=False, highlight=False)
        raise typer.Exit(EXIT_INFEASIBLE) from None
    except BatchTimeout as exc:
        err.print(f"{spec_path}: {exc}", markup=False, highlight=False)
        os._exit(EXIT_TIMEOUT)  # the hung call's threads would block a normal exit


def progress_printer(quiet: bool):
    def progress(msg: dict) -> None:
        if not quiet and msg.get("stage") == "batch":
            err.print(f"{msg['method']}: {msg['done']}/{msg['total']} executions", highlight=False)

    return progress


def eval_cmd(
    spec_path: Path = typer.Argument(..., metavar="SPEC", help="YAML or JSON variant spec"),
    trials: int = typer.Option(..., "--trials", help="trials sampled per seed (1-100000)"),
    seeds: int = typer.Option(1, "--seeds", help="seeds (spec seed + 0..K-1), 1-1000"),
    methods: str = typer.Option("draft-only,pd-only,exechoi", "--methods", help="comma list"),
    out: Path = typer.Option(..., "--out", help="directory for table.md/json and figures"),
    iterations: int | None = typer.Option(None, "--iterations", help="override R (0-500)"),
    window: str | None = typer.Option(None, "--window", help="execute START:FRAMES of each draft"),
    batch_size: int | None = typer.Option(None, "--batch-size", help="trials per call (1-4096)"),
    no_shard: bool = typer.Option(False, "--no-shard", help="one device even if several"),
    timeout_s: float | None = typer.Option(None, "--timeout", help="per batched call, s"),
    quiet: bool = typer.Option(False, "--quiet", "-q"),
) -> None:
    """Run every method on the same trials and seeds; write the paper's Table 3 and Figs 2–4."""
    from core.evaluate.args import parse_methods
    from core.evaluate.eval import run_eval

    spec, win, batch = prepare(spec_path, iterations, window, batch_size, no_shard, timeout_s)
    try:
        ms = parse_methods(methods)
    except SpecError as exc:
        fail("--methods", exc.problems)
    doc = run_guarded(
        lambda: run_eval(
            spec,
            trials=trials,
            seeds=seeds,
            methods=ms,
            out_dir=out,
            window=win,
            batch=batch,
            progress=progress_printer(quiet),
        ),
        spec_path,
    )
    typer.echo((out / "table.md").read_text())
    typer.echo(json.dumps({"files": [str(out / f) for f in doc["files"]]}))


def register(app: typer.Typer) -> None:
    app.command(name="eval")(eval_cmd)
