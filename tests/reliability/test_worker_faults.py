"""Worker faults with real `exechoi worker --db URL` processes running real core.runner jobs
(draft-only, H 150 at dt 1/15 s: the cheapest run the drafter accepts), on SQLite and on a
throwaway PostgreSQL database; leases of 4 s so the faults play out in seconds.

- SIGKILL after the first progress event: re-claimed after the lease, succeeded, attempts 2,
  exactly one result (attempt 2).
- SIGSTOP past the lease, then SIGCONT: the job was re-claimed; the stopped worker's late
  heartbeat write is fenced out (no row of attempt 1 written after the requeue).
- A job that kills every worker (EXECHOI_FAULT_INJECT=crash_after_progress): failed after
  max attempts with the error stored, no result.
- Cancelling a running job: cancelled at the worker's next heartbeat (lease_s / 3), not by the
  reaper after a lease, with no result.
Every job that got a 202 ends in a terminal state."""

from __future__ import annotations

import signal
import time
import uuid
from pathlib import Path

import pytest
from sqlalchemy import select

from service.models import ResultRow
from tests.reliability.procs import (
    Worker,
    app_client,
    auth_header,
    events,
    first_progress,
    job_row,
    result_count,
    submit,
    terminal,
    utc,
    wait_for,
    workers_ctx,
)

pytestmark = [pytest.mark.slow, pytest.mark.timeout(2400)]
LEASE_S = 4.0
DRAFT_WAIT_S = 900  # worker start + build + draft on a loaded 2-core machine
RUN_WAIT_S = 1800  # a whole real run there


def test_sigkill_mid_job_is_reclaimed_and_succeeds_once(
    any_db: str, factory, tmp_path: Path, real_spec: dict
) -> None:
    with app_client(any_db, tmp_path) as client, workers_ctx() as ws:
        jid = submit(client, real_spec, "sigkill victim")
        ws.append(w1 := Worker(any_db, tmp_path / "w1.log"))
        wait_for(lambda: first_progress(factory, jid, 1), DRAFT_WAIT_S, "a progress event", 0.05)
        w1.signal(signal.SIGKILL)
        assert w1.proc.wait(timeout=30) == -signal.SIGKILL
        job = job_row(factory, jid)
        assert job.status == "running" and job.attempts == 1, (job.status, w1.log()[-2000:])
        lease_end = utc(job.lease_expires_at)
        ws.append(w2 := Worker(any_db, tmp_path / "w2.log"))
        done = wait_for(lambda: terminal(factory, jid), RUN_WAIT_S, "the re-run", 1.0)
        assert done.status == "succeeded", (done.error, w2.log()[-3000:])
        assert done.attempts == 2
        with factory() as s:
            rows = list(s.scalars(select(ResultRow).where(ResultRow.job_id == uuid.UUID(jid))))
        assert [r.attempt for r in rows] == [2]  # exactly one result, from the second attempt
        ev = events(factory, jid)
        types = [(e.type, e.attempt) for e in ev]
        assert ("requeued", 1) in types and ("running", 2) in types, types
        rerun = next(e for e in ev if e.type == "running" and e.attempt == 2)
        assert utc(rerun.created_at) >= lease_end  # re-claimed only once the lease had expired
        assert [e.seq for e in ev] == list(range(1, len(ev) + 1))
        r = client.get(f"/v1/jobs/{jid}/result", headers=auth_header())
        assert r.status_code == 200 and r.json()["attempt"] == 2


def test_sigstop_past_the_lease_late_write_is_fenced(
    any_db: str, factory, tmp_path: Path, real_spec: dict
) -> None:
    with app_client(any_db, tmp_path) as client, workers_ctx() as ws:
        jid = submit(client, real_spec, "sigstop victim")
        ws.append(w1 := Worker(any_db, tmp_path / "w1.log"))
        wait_for(lambda: first_progress(factory, jid, 1), DRAFT_WAIT_S, "a progress event", 0.05)
        w1.signal(signal.SIGSTOP)
        ws.append(w2 := Worker(any_db, tmp_path / "w2.log"))

        def reclaimed():
            j = job_row(factory, jid)
            return j if j.attempts == 2 and j.status == "running" else None

        job = wait_for(reclaimed, DRAFT_WAIT_S, "the second worker's claim", 0.2)
        assert f":{w2.pid}:" in job.lease_owner, job.lease_owner
        before = [(e.seq, e.attempt, e.type) for e in events(factory, jid)]
        w1.signal(signal.SIGCONT)
        wait_for(lambda: "heartbeat fenced out" in w1.log(), 120, "the stale heartbeat", 0.2)
        after = [(e.seq, e.attempt, e.type) for e in events(factory, jid)]
        assert [e for e in after if e[1] == 1] == [e for e in before if e[1] == 1]
        job = job_row(factory, jid)
        assert job.attempts == 2 and f":{w2.pid}:" in job.lease_owner  # still the new owner
        assert result_count(factory, jid) == 0
        # end the job: attempt 2 is cancelled at its worker's next heartbeat
        r = client.post(f"/v1/jobs/{jid}/cancel", headers=auth_header())
        assert r.status_code == 202
        done = wait_for(lambda: terminal(factory, jid), 60, "the cancellation", 0.1)
        assert done.status == "cancelled" and result_count(factory, jid) == 0


def test_job_that_crashes_every_worker_fails_after_max_attempts(
    any_db: str, factory, tmp_path: Path, real_spec: dict
) -> None:
    crash = {"EXECHOI_FAULT_INJECT": "crash_after_progress"}
    with app_client(any_db, tmp_path, max_attempts=2) as client, workers_ctx() as ws:
        jid = submit(client, real_spec, "crashes every worker")
        for attempt in (1, 2):
            ws.append(w := Worker(any_db, tmp_path / f"crash{attempt}.log", env=crash))
            rc = w.proc.wait(timeout=DRAFT_WAIT_S)
            assert rc == -signal.SIGKILL, (rc, w.log()[-2000:])
            assert first_progress(factory, jid, attempt) is not None
        # the app's reaper (every 1 s) fails it once the second lease expires
        done = wait_for(lambda: terminal(factory, jid), 60, "the reaper", 0.2)
        assert done.status == "failed" and done.failure_class == "max_attempts"
        assert done.attempts == 2 and "attempt 2 of 2" in done.error
        assert result_count(factory, jid) == 0
        public = client.get(f"/v1/jobs/{jid}", headers=auth_header()).json()
        assert public["status"] == "failed" and "stopped heartbeating" in public["error"]
        r = client.get(f"/v1/jobs/{jid}/result", headers=auth_header())
        assert r.status_code == 409 and "max_attempts" in r.json()["detail"]


def test_cancel_running_job_stops_at_next_heartbeat(
    any_db: str, factory, tmp_path: Path, real_spec: dict
) -> None:
    with app_client(any_db, tmp_path) as client, workers_ctx() as ws:
        jid = submit(client, real_spec, "cancel me")
        ws.append(w := Worker(any_db, tmp_path / "w.log"))
        wait_for(lambda: job_row(factory, jid).status == "running", DRAFT_WAIT_S, "the claim")
        time.sleep(LEASE_S / 2)  # the run is under way (building / drafting)
        t0 = time.monotonic()
        r = client.post(f"/v1/jobs/{jid}/cancel", headers=auth_header())
        assert r.status_code == 202 and r.json()["cancel_requested"] is True
        assert r.json()["status"] == "running"
        done = wait_for(lambda: terminal(factory, jid), 30, "the cancellation", 0.05)
        took_s = time.monotonic() - t0
        # a heartbeat every lease_s / 3 = 1.33 s; well before the lease (4 s) could expire
        assert done.status == "cancelled" and took_s < LEASE_S, took_s
        ev = [e for e in events(factory, jid) if e.type == "cancelled"]
        assert len(ev) == 1 and not ev[0].data.get("reaped"), ev[0].data  # the worker did it
        assert result_count(factory, jid) == 0 and w.proc.poll() is None
