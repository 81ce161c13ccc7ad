"""The `exechoi` command line: engine commands from core.cli.*, others from entry points."""

from __future__ import annotations

import importlib
import pkgutil
from importlib.metadata import entry_points

import typer

app = typer.Typer(
    name="exechoi",
    help="ExecHOI Planner: simulate manual-handling task variants and score their strain.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

EXIT_BAD_INPUT = 2
EXIT_INFEASIBLE = 3


def _register_all() -> None:
    # Each core.cli.<module> with a `register(app)` adds its commands; packages outside core
    # (the service) plug in through the `exechoi.cli` entry-point group, so core never imports
    # them.
    for mod in pkgutil.iter_modules(__path__):
        m = importlib.import_module(f"{__name__}.{mod.name}")
        if hasattr(m, "register"):
            m.register(app)
    for ep in entry_points(group="exechoi.cli"):
        ep.load()(app)


def main() -> None:
    _register_all()
    app()
