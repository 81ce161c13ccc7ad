"""A short version of bench/bench_load.py (3 s of schedule): 200 status reads/s against a real
uvicorn server on loopback with queued jobs -> 0 errors (timing is the bench's job, not a test's);
submissions beyond the per-owner cap get 429 and every job that got a 202 is still stored.
The status read's SQL stays one statement that never loads the stored spec."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest
from sqlalchemy import event

from bench.bench_load import KEY_A, KEY_B, cap_check, start_server, status_load, submit
from service import db
from service.schemas import JobPublic
from tests.reliability.procs import app_client
from tests.service.conftest import auth

pytestmark = pytest.mark.timeout(180)


def test_status_reads_at_200_per_s_zero_errors_and_cap(tmp_path: Path, small_spec_data) -> None:
    cap = 4
    env = {"EXECHOI_MAX_QUEUED_PER_OWNER": str(cap)}
    with start_server(tmp_path, None, 0, env) as (base, _):
        jobs = [submit(base, KEY_A, small_spec_data, f"load {i}").json()["id"] for i in range(3)]
        res = asyncio.run(status_load(base, KEY_A, jobs, rate_hz=200, duration_s=3))
        assert res["requests"] == 600 and res["errors"] == 0, res
        c = cap_check(base, KEY_B, small_spec_data, cap, extra=3)
        assert c["accepted_202"] == cap and c["refused_429"] == 3 and not c["other"], c
        assert c["missing_after"] == 0 and c["listed"] == cap, c


@pytest.mark.parametrize("backend", ["sqlite", "postgresql"])
def test_status_read_is_one_statement_without_the_spec(
    backend: str, tmp_path: Path, small_spec_data, request: pytest.FixtureRequest
) -> None:
    """GET /v1/jobs/{id} checks the key and reads the job in one SELECT (no BEGIN, no separate
    key lookup) that never selects the stored spec or options; its body is a JobPublic."""
    if backend == "sqlite":
        url = f"sqlite:///{tmp_path / 'status.db'}"
        db.upgrade(url)
    else:
        url = request.getfixturevalue("pg_db")
    with app_client(url, tmp_path) as client:
        body = {"kind": "execute", "method": "draft-only", "spec": small_spec_data}
        jid = client.post("/v1/jobs", json=body, headers=auth()).json()["id"]
        engine = client.app.state.svc.single  # the engine status reads run on
        seen: list[str] = []

        def record(conn, cursor, statement, params, context, many) -> None:  # type: ignore[no-untyped-def]
            seen.append(statement)

        event.listen(engine, "before_cursor_execute", record)
        try:
            r = client.get(f"/v1/jobs/{jid}", headers=auth())
        finally:
            event.remove(engine, "before_cursor_execute", record)
    assert r.status_code == 200 and r.headers["content-type"] == "application/json", r.text
    assert JobPublic.model_validate(r.json()).model_dump(mode="json") == r.json()
    assert r.json()["id"] == jid and r.json()["spec_name"] == small_spec_data["name"]
    assert len(seen) == 1, seen
    sql = " ".join(seen[0].lower().split())
    assert "api_keys" in sql and "revoked_at is null" in sql, sql
    assert "jobs.spec," not in sql and "jobs.spec " not in sql and "jobs.options" not in sql, sql
