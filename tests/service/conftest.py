"""Service test fixtures: real SQLite files, a throwaway PostgreSQL database, ASGI clients."""

from __future__ import annotations

import os
import socket
import uuid
from collections.abc import AsyncIterator, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx
import pytest
from sqlalchemy import text

from service import db
from service.settings import Settings

PG_ADMIN_URL = os.environ.get(
    "EXECHOI_TEST_PG_ADMIN", "postgresql+psycopg://postgres@127.0.0.1:5432/postgres"
)
ALICE_KEY = "exh_alice0001_" + "a" * 32
BOB_KEY = "exh_bob00002_" + "b" * 32
KEYS = f"alice:{ALICE_KEY},bob:{BOB_KEY}"


def auth(key: str = ALICE_KEY) -> dict[str, str]:
    return {"Authorization": f"Bearer {key}"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _admin_exec(sql: str) -> None:
    import psycopg

    dsn = PG_ADMIN_URL.replace("postgresql+psycopg://", "postgresql://")
    with psycopg.connect(dsn, autocommit=True) as conn:
        conn.execute(sql)


@contextmanager
def throwaway_pg() -> Iterator[str]:
    """Create a uniquely named PostgreSQL database; drop it afterwards."""
    name = f"exechoi_test_{uuid.uuid4().hex[:10]}"
    try:
        _admin_exec(f'CREATE DATABASE "{name}"')
    except Exception as exc:  # the server is part of the test environment: fail loudly
        pytest.fail(f"PostgreSQL at 127.0.0.1:5432 not usable ({exc}); start it (see .ci/run)")
    url = PG_ADMIN_URL.rsplit("/", 1)[0] + f"/{name}"
    try:
        yield url
    finally:
        _admin_exec(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@pytest.fixture(scope="session")
def pg_database() -> Iterator[str]:
    """A throwaway PostgreSQL database for this test run, dropped at the end."""
    with throwaway_pg() as url:
        yield url


@pytest.fixture
def fresh_pg_database() -> Iterator[str]:
    """An empty throwaway PostgreSQL database for one test (migration tests)."""
    with throwaway_pg() as url:
        yield url


@pytest.fixture(scope="session")
def pg_url(pg_database: str) -> str:
    """The throwaway PostgreSQL database, migrated to head once."""
    db.upgrade(pg_database)
    return pg_database


def _truncate(url: str) -> None:
    engine = db.make_engine(url)
    with engine.begin() as conn:
        conn.execute(
            text(
                "TRUNCATE artifacts, results, envelopes, job_events, jobs, api_keys, owners,"
                " workers RESTART IDENTITY CASCADE"
            )
        )
    engine.dispose()


@pytest.fixture(params=["sqlite", "postgres"])
def db_url(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    """A migrated, empty database of each kind."""
    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path / 'q.db'}"
        db.upgrade(url)
        return url
    url = request.getfixturevalue("pg_url")
    _truncate(url)
    return url


def make_settings(tmp_path: Path, **kw: Any) -> Settings:
    base: dict[str, Any] = {
        "data_dir": tmp_path,
        "database_url": f"sqlite:///{tmp_path / 'api.db'}",
        "api_keys": KEYS,
        "workers": 0,
        "reaper_interval_s": 60.0,
        "sse_poll_s": 0.05,
    }
    base.update(kw)
    return Settings(**base)


@pytest.fixture
async def app_and_client(tmp_path: Path) -> AsyncIterator[tuple[Any, httpx.AsyncClient]]:
    """The ASGI app (lifespan entered: migrations, keys) and an httpx client on it."""
    from service.app import create_app

    app = create_app(make_settings(tmp_path))
    async with app.router.lifespan_context(app):
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
            yield app, client


@pytest.fixture
async def client(app_and_client: tuple[Any, httpx.AsyncClient]) -> httpx.AsyncClient:
    return app_and_client[1]


@pytest.fixture
def job_body(small_spec_data: dict) -> dict:
    return {"kind": "execute", "method": "pd-only", "spec": small_spec_data}


def EXAMPLES_SPEC() -> dict:
    """The nominal example at the small test shape (H 24, R 2), without pytest fixtures."""
    import yaml

    root = Path(__file__).resolve().parents[2]
    data = yaml.safe_load((root / "examples" / "lift_carry_place.yaml").read_text())
    data["execution"].update({"horizon": 24, "iterations": 2})
    return data
