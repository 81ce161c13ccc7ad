"""PostgreSQL faults: every connection to the job database is terminated with
pg_terminate_backend every 2 s while real jobs run; the service answers 200 or 503 (never
500) and reconnects, the worker survives and reconnects, and no job is lost: each job that got
a 202 succeeds with exactly one result."""

from __future__ import annotations

import threading
import time
from collections import Counter
from pathlib import Path

import psycopg
import pytest

from service import db
from tests.reliability.procs import (
    Worker,
    app_client,
    auth_header,
    job_row,
    result_count,
    submit,
    terminal,
    wait_for,
    workers_ctx,
)
from tests.service.conftest import PG_ADMIN_URL

pytestmark = [pytest.mark.slow, pytest.mark.timeout(2400), pytest.mark.postgres]


def _terminate_all(dbname: str) -> int:
    dsn = PG_ADMIN_URL.replace("postgresql+psycopg://", "postgresql://")
    with psycopg.connect(dsn, autocommit=True) as conn:
        row = conn.execute(
            "SELECT count(pg_terminate_backend(pid)) FROM pg_stat_activity"
            " WHERE datname = %s AND pid <> pg_backend_pid()",
            (dbname,),
        ).fetchone()
    return int(row[0])


def _retrying(fn, *args):  # this test's own reads are terminated too: retry them
    from sqlalchemy.exc import DBAPIError

    for _ in range(20):
        try:
            return fn(*args)
        except DBAPIError:
            time.sleep(0.2)
    return fn(*args)


def test_terminated_connections_reconnect_no_job_lost(
    pg_db: str, tmp_path: Path, real_spec: dict
) -> None:
    engine = db.make_engine(pg_db)
    factory = db.session_factory(engine)
    dbname = pg_db.rsplit("/", 1)[1]
    with app_client(pg_db, tmp_path) as client, workers_ctx() as ws:
        ids = [submit(client, real_spec, f"pg fault {i}") for i in range(2)]
        ws.append(w := Worker(pg_db, tmp_path / "w.log"))
        wait_for(lambda: job_row(factory, ids[0]).status == "running", 900, "the first claim")
        stop, killed = threading.Event(), []

        def terminator() -> None:
            while not stop.wait(2.0):
                killed.append(_terminate_all(dbname))

        t = threading.Thread(target=terminator, daemon=True)
        t.start()
        codes: Counter = Counter()
        try:
            deadline = time.monotonic() + 2400
            while not all(_retrying(terminal, factory, j) for j in ids):
                assert time.monotonic() < deadline and w.proc.poll() is None, w.log()[-3000:]
                for jid in ids:
                    codes[client.get(f"/v1/jobs/{jid}", headers=auth_header()).status_code] += 1
                time.sleep(0.3)
        finally:
            stop.set()
            t.join(timeout=10)
        print(f"backends terminated {sum(killed)} in {len(killed)} rounds; status codes {codes}")
        assert sum(killed) >= 10, killed  # the faults really happened (backends terminated)
        assert set(codes) <= {200, 503} and codes[200] > 0, codes
        # (every round kills the worker's pooled connections too: idle ones are replaced at
        # checkout by pool_pre_ping, in-flight ones fail and are retried: "heartbeat failed")
        for jid in ids:
            job = job_row(factory, jid)
            assert job.status == "succeeded", (job.error, w.log()[-3000:])
            assert result_count(factory, jid) == 1
        assert w.proc.poll() is None  # the worker reconnected instead of dying
        r = client.get(f"/v1/jobs/{ids[0]}/result", headers=auth_header())
        assert r.status_code == 200
    engine.dispose()
