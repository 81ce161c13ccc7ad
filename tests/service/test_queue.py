"""Queue semantics on the real databases: claim with lease, heartbeat, fencing, reaper."""

from __future__ import annotations

import datetime as dt
import threading
import uuid
from collections import Counter

import pytest
from sqlalchemy import func, select

from service import db
from service.models import Job, JobEvent, JobStatus, ResultRow, utcnow
from service.queue import (
    LeaseLost,
    Outcome,
    claim,
    finish,
    heartbeat,
    reap,
    request_cancel,
)
from tests.service.helpers import enqueue

pytestmark = pytest.mark.timeout(120)


@pytest.fixture
def factory(db_url: str):
    engine = db.make_engine(db_url)
    yield db.session_factory(engine)
    engine.dispose()


def _job(factory, job_id) -> Job:
    with factory() as s:
        return s.get(Job, uuid.UUID(str(job_id)))


def _events(factory, job_id) -> list[tuple[int, str]]:
    with factory() as s:
        rows = s.execute(
            select(JobEvent.seq, JobEvent.type)
            .where(JobEvent.job_id == uuid.UUID(str(job_id)))
            .order_by(JobEvent.seq)
        ).all()
    return [tuple(r) for r in rows]


def test_claim_oldest_first_with_lease(factory, small_spec_data) -> None:
    first, second = enqueue(factory, small_spec_data, n=2)
    t0 = utcnow()
    c = claim(factory, "w1", lease_s=30.0, now=t0)
    assert c is not None and str(c.job_id) == first and c.attempt == 1
    job = _job(factory, first)
    assert job.status == JobStatus.running and job.lease_owner == "w1"
    # lease expiry = claim time + 30 s
    assert abs((job.lease_expires_at - t0).total_seconds() - 30.0) < 1e-3
    c2 = claim(factory, "w2", lease_s=30.0)
    assert c2 is not None and str(c2.job_id) == second
    assert claim(factory, "w3", lease_s=30.0) is None  # queue empty


def test_heartbeat_progress_events_and_cancel_flag(factory, small_spec_data) -> None:
    (jid,) = enqueue(factory, small_spec_data)
    c = claim(factory, "w1", lease_s=5.0)
    p = {"stage": "optimise", "iteration": 1, "iterations": 4, "loss": 2.5}
    assert heartbeat(factory, c, 60.0, p) is False
    job = _job(factory, jid)
    assert job.progress == p and job.progress_fraction == pytest.approx(0.25)  # 1 / 4
    assert job.lease_expires_at > utcnow() + dt.timedelta(seconds=50)
    with factory() as s, s.begin():
        request_cancel(s, s.get(Job, c.job_id))
    assert heartbeat(factory, c, 60.0) is True  # the worker now sees the cancel request
    # sequence numbers are contiguous from 1: queued, running, progress, cancel_requested
    assert _events(factory, jid) == [
        (1, "queued"),
        (2, "running"),
        (3, "progress"),
        (4, "cancel_requested"),
    ]


def test_fenced_finish_rejects_a_stale_worker(factory, small_spec_data) -> None:
    (jid,) = enqueue(factory, small_spec_data)
    t0 = utcnow()
    stale = claim(factory, "w-old", lease_s=1.0, now=t0)
    # the old worker stops heartbeating; after expiry the reaper requeues (attempt 1 < 3)
    assert reap(factory, now=t0 + dt.timedelta(seconds=2)) == [(jid, "queued")]
    fresh = claim(factory, "w-new", lease_s=60.0)
    assert fresh is not None and fresh.attempt == 2
    with pytest.raises(LeaseLost):
        heartbeat(factory, stale, 60.0, {"stage": "optimise"})
    with pytest.raises(LeaseLost):
        finish(factory, stale, Outcome(JobStatus.succeeded, metrics={"phys/success": True}))
    with factory() as s:
        assert s.get(ResultRow, stale.job_id) is None  # the stale write left nothing
    finish(factory, fresh, Outcome(JobStatus.succeeded, metrics={"phys/success": False}))
    with pytest.raises(LeaseLost):  # a duplicate finish by the same worker is refused too
        finish(factory, fresh, Outcome(JobStatus.succeeded, metrics={"phys/success": True}))
    with factory() as s:
        r = s.get(ResultRow, fresh.job_id)
        assert r.attempt == 2 and r.metrics == {"phys/success": False}
    assert _job(factory, jid).status == JobStatus.succeeded


def test_reaper_fails_after_max_attempts(factory, small_spec_data) -> None:
    (jid,) = enqueue(factory, small_spec_data, max_attempts=2)
    t = utcnow()
    for attempt in (1, 2):
        c = claim(factory, f"w{attempt}", lease_s=1.0, now=t)
        assert c.attempt == attempt
        t += dt.timedelta(seconds=5)
        expected = "queued" if attempt < 2 else "failed"
        assert reap(factory, now=t) == [(jid, expected)]
    job = _job(factory, jid)
    assert job.status == JobStatus.failed and job.failure_class == "max_attempts"
    assert "attempt 2 of 2" in job.error
    assert claim(factory, "w3", lease_s=1.0) is None


def test_cancel_queued_and_expired_cancelled(factory, small_spec_data) -> None:
    a, b = enqueue(factory, small_spec_data, n=2)
    with factory() as s, s.begin():
        request_cancel(s, s.get(Job, uuid.UUID(a)))
    assert _job(factory, a).status == JobStatus.cancelled
    t0 = utcnow()
    c = claim(factory, "w1", lease_s=1.0, now=t0)
    assert str(c.job_id) == b  # the cancelled job is never claimed
    with factory() as s, s.begin():
        request_cancel(s, s.get(Job, c.job_id))
    # the worker dies before it sees the flag: the reaper cancels instead of requeueing
    assert reap(factory, now=t0 + dt.timedelta(seconds=3)) == [(b, "cancelled")]


def test_concurrent_claimers_never_share_a_job(factory, small_spec_data, db_url) -> None:
    n_jobs, n_workers = 24, 4
    ids = set(enqueue(factory, small_spec_data, n=n_jobs))
    claimed: list[tuple[str, str]] = []
    lock, barrier = threading.Lock(), threading.Barrier(n_workers)
    errors: list[BaseException] = []

    def work(wid: str) -> None:
        engine = db.make_engine(db_url)  # each worker its own connection pool
        f = db.session_factory(engine)
        try:
            barrier.wait()
            while (c := claim(f, wid, lease_s=60.0)) is not None:
                with lock:
                    claimed.append((str(c.job_id), wid))
                finish(f, c, Outcome(JobStatus.succeeded, metrics={"by": wid}))
        except BaseException as exc:
            errors.append(exc)
        finally:
            engine.dispose()

    threads = [threading.Thread(target=work, args=(f"w{i}",)) for i in range(n_workers)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=90)
    assert not errors, errors
    counts = Counter(j for j, _ in claimed)
    assert set(counts) == ids and max(counts.values()) == 1  # every job exactly once
    with factory() as s:
        assert s.scalar(select(func.count()).select_from(ResultRow)) == n_jobs
        by = dict(s.execute(select(ResultRow.job_id, ResultRow.metrics)).all())
    # each stored result was written by the worker that claimed it
    assert {str(k): v["by"] for k, v in by.items()} == dict(claimed)
