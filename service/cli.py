"""Service commands of the `exechoi` CLI (plugged in through the `exechoi.cli` entry point)."""

from __future__ import annotations

import typer


def serve(
    host: str = typer.Option("127.0.0.1", help="bind address"),
    port: int = typer.Option(8000, help="TCP port"),
) -> None:
    """Start the HTTP service."""
    import uvicorn

    from service.app import create_app

    typer.echo(f"ExecHOI Planner at http://{host}:{port}/")
    uvicorn.run(create_app(), host=host, port=port)


def register(app: typer.Typer) -> None:
    app.command()(serve)
