"""Durability without physics: results are written at most once per job (the database
refuses a second row), a stale worker's finish is fenced, and under concurrent claimers every
job that got a 202 ends terminal with exactly one result. SQLite and PostgreSQL."""

from __future__ import annotations

import datetime as dt
import threading
import uuid
from pathlib import Path

import pytest
from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError

from service.models import Job, ResultRow
from service.queue import LeaseLost, Outcome, claim, finish, reap
from tests.reliability.procs import app_client, auth_header, submit
from tests.reliability.seed import succeeded_job

pytestmark = pytest.mark.timeout(180)


def test_database_refuses_a_second_result_row(factory, small_spec_data: dict) -> None:
    jid = uuid.UUID(succeeded_job(factory, small_spec_data, owner="alice"))
    with pytest.raises(IntegrityError), factory() as s, s.begin():
        s.add(ResultRow(job_id=jid, attempt=9, metrics={}, ergonomics={}, settings={}, summary={}))
    with factory() as s:
        assert s.scalar(select(func.count()).select_from(ResultRow)) == 1


def test_stale_finish_after_reclaim_is_fenced(factory, small_spec_data: dict) -> None:
    from tests.service.helpers import enqueue

    (jid,) = enqueue(factory, small_spec_data)
    old = claim(factory, "w-old", lease_s=1.0)
    reap(factory, now=dt.datetime.now(dt.UTC) + dt.timedelta(seconds=5))
    new = claim(factory, "w-new", lease_s=60.0)
    assert (old.attempt, new.attempt) == (1, 2)
    ok = Outcome(  # the shape a real run stores; metrics present -> a result row
        "succeeded", metrics={"phys/success": True}, ergonomics={}, settings={}, summary={}
    )
    finish(factory, new, ok)
    with pytest.raises(LeaseLost):
        finish(factory, old, ok)
    with factory() as s:
        rows = s.scalars(select(ResultRow).where(ResultRow.job_id == uuid.UUID(jid))).all()
    assert [r.attempt for r in rows] == [2]


def test_concurrent_claimers_every_202_job_done_once(
    any_db: str, factory, tmp_path: Path, small_spec_data: dict
) -> None:
    n_jobs, n_claimers = 24, 4
    with app_client(any_db, tmp_path) as client:
        ids = [submit(client, small_spec_data, f"d{i}", method="pd-only") for i in range(n_jobs)]
        done: dict[str, list[str]] = {}
        lock = threading.Lock()

        def claimer(name: str) -> None:
            while (c := claim(factory, name, lease_s=30.0)) is not None:
                finish(factory, c, Outcome(
                    "succeeded", metrics={"phys/success": True}, ergonomics={}, settings={},
                    summary={},
                ))  # fmt: skip
                with lock:
                    done.setdefault(str(c.job_id), []).append(name)

        threads = [threading.Thread(target=claimer, args=(f"c{i}",)) for i in range(n_claimers)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=120)
        assert sorted(done) == sorted(ids) and all(len(v) == 1 for v in done.values()), done
        with factory() as s:
            jobs = s.scalars(select(Job)).all()
            n_results = s.scalar(select(func.count()).select_from(ResultRow))
        assert {str(j.id) for j in jobs} == set(ids) and n_results == n_jobs
        assert all(j.status == "succeeded" and j.attempts == 1 for j in jobs)
        for jid in ids[:3]:
            assert client.get(f"/v1/jobs/{jid}/result", headers=auth_header()).status_code == 200
