"""The worker's progress callback and should_stop against the real DB (no physics needed)."""

from __future__ import annotations

import datetime as dt
import uuid

import pytest
from sqlalchemy import select

from service import db
from service.models import Job, JobEvent
from service.queue import claim, reap, request_cancel
from service.worker import _Lease
from tests.service.helpers import enqueue

pytestmark = pytest.mark.timeout(60)


@pytest.fixture
def factory(tmp_path):
    url = f"sqlite:///{tmp_path / 'lease.db'}"
    db.upgrade(url)
    engine = db.make_engine(url)
    yield db.session_factory(engine)
    engine.dispose()


def test_progress_records_events_and_cancel_reaches_should_stop(factory, small_spec_data):
    (jid,) = enqueue(factory, small_spec_data)
    c = claim(factory, "w", lease_s=30.0)
    lease = _Lease(factory, c, lease_s=30.0)
    lease.progress({"stage": "optimise", "iteration": 1, "iterations": 2, "loss": float("nan")})
    assert lease.should_stop() is False
    with factory() as s:
        ev = s.scalars(select(JobEvent).where(JobEvent.type == "progress")).one()
        assert ev.data["loss"] is None  # NaN from the runner is stored as null, never NaN
    with factory() as s, s.begin():
        request_cancel(s, s.get(Job, uuid.UUID(jid)))
    lease.progress({"stage": "optimise", "iteration": 2, "iterations": 2})
    assert lease.should_stop() is True and lease.lost is False


def test_lost_lease_stops_the_run_and_blocks_writes(factory, small_spec_data):
    enqueue(factory, small_spec_data)
    c = claim(factory, "w-old", lease_s=1.0)
    reap(factory, now=dt.datetime.now(dt.UTC) + dt.timedelta(seconds=5))  # requeued
    assert claim(factory, "w-new", lease_s=30.0).attempt == 2
    lease = _Lease(factory, c, lease_s=1.0)
    lease.progress({"stage": "optimise", "iteration": 1, "iterations": 2})
    assert lease.lost is True and lease.should_stop() is True
    with factory() as s:  # the stale worker's progress wrote no event for attempt 1
        types = [e.type for e in s.scalars(select(JobEvent).where(JobEvent.attempt == 1))]
    assert "progress" not in types
