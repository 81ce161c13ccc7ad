"""Alembic migrations go up and down on SQLite and PostgreSQL and match the models."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import inspect

from service import db
from service.models import Base

TABLES = {
    "owners",
    "api_keys",
    "jobs",
    "job_events",
    "results",
    "artifacts",
    "envelopes",
    "workers",
}


def _tables(url: str) -> set[str]:
    engine = db.make_engine(url)
    try:
        return set(inspect(engine).get_table_names()) - {"alembic_version"}
    finally:
        engine.dispose()


def _diff(url: str) -> list:
    engine = db.make_engine(url)
    try:
        with engine.connect() as conn:
            ctx = MigrationContext.configure(conn, opts={"compare_type": True})
            return compare_metadata(ctx, Base.metadata)
    finally:
        engine.dispose()


def _up_down_up(url: str) -> None:
    db.upgrade(url)
    assert db.current_revision(url) == "0001"
    assert _tables(url) == TABLES
    assert _diff(url) == []  # the migration builds exactly the models' schema
    db.downgrade(url, "base")
    assert db.current_revision(url) is None
    assert _tables(url) == set()
    db.upgrade(url)
    assert _tables(url) == TABLES


def test_sqlite_upgrade_downgrade(tmp_path: Path) -> None:
    _up_down_up(f"sqlite:///{tmp_path / 'm.db'}")


@pytest.mark.postgres
def test_postgres_upgrade_downgrade(fresh_pg_database: str) -> None:
    # a fresh throwaway database of its own (dropped after the test)
    _up_down_up(fresh_pg_database)
    db.downgrade(fresh_pg_database, "base")
    assert _tables(fresh_pg_database) == set()


def test_cli_db_upgrade_downgrade(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'cli.db'}"
    exe = [sys.executable, "-c", "from core.cli import main; main()"]
    up = subprocess.run([*exe, "db", "upgrade", "--db", url], capture_output=True, text=True)
    assert up.returncode == 0, up.stderr
    assert "revision 0001" in up.stdout
    assert _tables(url) == TABLES
    down = subprocess.run(
        [*exe, "db", "downgrade", "--db", url, "--revision", "base"], capture_output=True, text=True
    )
    assert down.returncode == 0, down.stderr
    assert _tables(url) == set()
