"""Service commands of the `exechoi` CLI: serve, worker, db, apikey (via the entry point)."""

from __future__ import annotations

import gc
from pathlib import Path

import typer

db_app = typer.Typer(help="Database migrations (alembic).", no_args_is_help=True)
key_app = typer.Typer(help="API keys.", no_args_is_help=True)

DB_OPT = typer.Option(None, "--db", help="database URL (default: EXECHOI_DATABASE_URL or SQLite)")


def _settings(**overrides):  # type: ignore[no-untyped-def]
    from service.settings import Settings

    return Settings(**{k: v for k, v in overrides.items() if v is not None})


def serve(
    host: str = typer.Option("127.0.0.1", help="bind address"),
    port: int = typer.Option(8000, min=1, max=65535, help="TCP port"),
    workers: int = typer.Option(None, "--workers", min=0, max=64, help="local worker processes"),
    data_dir: Path = typer.Option(None, "--data-dir", help="SQLite file and demo key live here"),
    db: str = DB_OPT,
    demo: bool = typer.Option(True, "--demo/--no-demo", help="submit the examples once"),
    access_log: bool = typer.Option(
        False, "--access-log/--no-access-log", help="log every request (costs CPU per request)"
    ),
) -> None:
    """Start the HTTP service with local workers (SQLite under the data dir by default)."""
    import uvicorn

    from service import db as dbm
    from service.app import create_app

    settings = _settings(workers=workers, data_dir=data_dir, database_url=db)
    dbm.upgrade(settings.db_url())
    base = f"http://{host}:{port}"
    if demo:
        from service.demo import demo_key, submit_examples

        engine = dbm.make_engine(settings.db_url())
        factory = dbm.session_factory(engine)
        key = demo_key(factory, settings.data_dir)
        for name, job_id, new in submit_examples(factory, settings):
            typer.echo(f"demo job {job_id} {name} ({'queued' if new else 'already submitted'})")
        engine.dispose()
        typer.echo(f"demo API key: {key}")
        typer.echo(f"  curl -H 'Authorization: Bearer {key}' {base}/v1/jobs")
    typer.echo(f"ExecHOI Planner at {base}/  API docs {base}/docs  OpenAPI {base}/openapi.json")
    typer.echo(f"database {settings.db_url()}  workers {settings.workers}")
    app = create_app(settings)
    # Everything imported so far lives as long as the process: keep it out of the cyclic
    # collector, whose full passes over ~100k objects stalled every request for ~100 ms.
    gc.collect()
    gc.freeze()
    uvicorn.run(app, host=host, port=port, log_level="info", access_log=access_log)


def worker(
    db: str = DB_OPT,
    lease_s: float = typer.Option(None, "--lease-s", help="lease length [s]"),
    max_jobs: int = typer.Option(None, "--max-jobs", min=1, help="exit after this many jobs"),
) -> None:
    """Run one worker in this process against a database any machine can reach."""
    from service.worker import worker_main

    s = _settings(database_url=db, lease_s=lease_s)
    worker_main(
        s.db_url(),
        lease_s=s.lease_s,
        poll_s=s.worker_poll_s,
        reaper_interval_s=s.reaper_interval_s,
        max_jobs=max_jobs,
        job_timeout_s=s.job_timeout_s,
        executor=s.executor,
    )


@db_app.command("upgrade")
def db_upgrade(db: str = DB_OPT, revision: str = typer.Option("head", help="target")) -> None:
    """Apply migrations up to a revision (default head)."""
    from service import db as dbm

    url = _settings(database_url=db).db_url()
    dbm.upgrade(url, revision)
    typer.echo(f"database at revision {dbm.current_revision(url)}")


@db_app.command("downgrade")
def db_downgrade(db: str = DB_OPT, revision: str = typer.Option("-1", help="target")) -> None:
    """Revert migrations down to a revision (default one step; 'base' removes every table)."""
    from service import db as dbm

    url = _settings(database_url=db).db_url()
    dbm.downgrade(url, revision)
    typer.echo(f"database at revision {dbm.current_revision(url)}")


@key_app.command("create")
def apikey_create(
    owner: str = typer.Option(..., "--owner", help="owner name (created if new)"), db: str = DB_OPT
) -> None:
    """Create an API key for an owner and print it (only this once: it is stored hashed)."""
    from service import db as dbm
    from service.auth import create_key

    owner = owner.strip()
    if not (1 <= len(owner) <= 200):
        typer.echo("--owner: must be 1-200 characters", err=True)
        raise typer.Exit(2)
    url = _settings(database_url=db).db_url()
    dbm.upgrade(url)
    engine = dbm.make_engine(url)
    with dbm.session_factory(engine)() as s, s.begin():
        key = create_key(s, owner)
    engine.dispose()
    typer.echo(key)


@key_app.command("revoke")
def apikey_revoke(
    key: str = typer.Argument(..., help="the key, or its key id (the part after 'exh_')"),
    db: str = DB_OPT,
) -> None:
    """Revoke an API key: every later request with it gets 401."""
    from service import db as dbm
    from service.auth import revoke_key

    url = _settings(database_url=db).db_url()
    dbm.upgrade(url)
    engine = dbm.make_engine(url)
    with dbm.session_factory(engine)() as s, s.begin():
        n = revoke_key(s, key.strip())
    engine.dispose()
    if n == 0:
        typer.echo("key: no such active key (unknown or already revoked)", err=True)
        raise typer.Exit(2)
    typer.echo("revoked")


def register(app: typer.Typer) -> None:
    app.command()(serve)
    app.command()(worker)
    app.add_typer(db_app, name="db")
    app.add_typer(key_app, name="apikey")
