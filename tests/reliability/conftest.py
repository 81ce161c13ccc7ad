"""Reliability fixtures: a migrated SQLite file or throwaway PostgreSQL database per test,
the service app in-process (TestClient, real DB) and real worker subprocesses."""

from __future__ import annotations

import copy
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from service import db
from tests.service.conftest import throwaway_pg

# The cheapest real job the engine runs (docs/INTERFACES.md, core.runner): draft-only at the
# coarsest step; the drafter needs >= ~8.3 s of task time, so H = 150 at dt 1/15 s = 10 s.
REAL_HORIZON = 150
REAL_DT_S = 1 / 15


@pytest.fixture(scope="session")
def real_spec(small_spec_data: dict) -> dict:
    spec = copy.deepcopy(small_spec_data)
    spec["execution"].update({"dt_s": REAL_DT_S, "horizon": REAL_HORIZON, "iterations": 0})
    return spec


@pytest.fixture
def pg_db() -> Iterator[str]:
    """An empty throwaway PostgreSQL database (created for this test, dropped after)."""
    with throwaway_pg() as url:
        db.upgrade(url)
        yield url


@pytest.fixture(params=["sqlite", "postgres"])
def any_db(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    """A migrated, empty database of each kind (PostgreSQL: its own throwaway database)."""
    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path / 'rel.db'}"
        db.upgrade(url)
        return url
    return request.getfixturevalue("pg_db")


@pytest.fixture
def factory(any_db: str) -> Iterator[Any]:
    engine = db.make_engine(any_db)
    yield db.session_factory(engine)
    engine.dispose()
