"""`exechoi validate`: check variant specs and print their normalised form."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.console import Console

from core.spec import SpecError, load_spec

err = Console(stderr=True, soft_wrap=True)


def load_or_exit(path: Path):
    """Load a spec or print one line per problem and exit with code 2."""
    try:
        return load_spec(path)
    except SpecError as exc:
        for line in exc.problems:
            err.print(f"{path}: {line}", markup=False, highlight=False)
        raise typer.Exit(2) from None


def build_or_exit(spec, spec_path: Path):
    """Build the spec's model or print one line per BuildError problem and exit with code 2."""
    from core.model import BuildError, build

    try:
        return build(spec, base_dir=spec_path.parent)
    except BuildError as exc:
        for line in exc.problems:
            err.print(f"{spec_path}: {line}", markup=False, highlight=False)
        raise typer.Exit(2) from None


def validate(
    specs: list[Path] = typer.Argument(..., help="YAML or JSON variant spec files"),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="print only the hash per spec"),
) -> None:
    """Validate specs; print the normalised spec (canonical JSON) and its content hash."""
    failed = False
    for path in specs:
        try:
            spec = load_spec(path)
        except SpecError as exc:
            failed = True
            for line in exc.problems:
                err.print(f"{path}: {line}", markup=False, highlight=False)
            continue
        if quiet:
            typer.echo(f"{spec.content_hash()}  {path}")
        else:
            doc = {
                "file": str(path),
                "hash": spec.content_hash(),
                "spec": spec.model_dump(mode="json"),
            }
            typer.echo(json.dumps(doc, indent=2))
    if failed:
        raise typer.Exit(2)


def register(app: typer.Typer) -> None:
    app.command()(validate)
