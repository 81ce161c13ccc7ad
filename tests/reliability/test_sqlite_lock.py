"""SQLite file locked by another writer (a separate sqlite3 connection in BEGIN EXCLUSIVE):
writes wait for the lock, or past the busy timeout answer 503 problem+json with Retry-After,
never 500; reads are not blocked at all (WAL snapshot, deferred BEGIN); nothing that got a 202
is lost."""

from __future__ import annotations

import sqlite3
import threading
import time
from pathlib import Path

import pytest

from service import db
from tests.reliability.procs import app_client, auth_header, submit

pytestmark = pytest.mark.timeout(120)
BUSY_S = 1.0  # EXECHOI_DB_BUSY_TIMEOUT_S for this app


def _lock(path: Path) -> sqlite3.Connection:
    conn = sqlite3.connect(path, isolation_level=None, timeout=5, check_same_thread=False)
    conn.execute("BEGIN EXCLUSIVE")
    return conn


def test_locked_sqlite_waits_then_503_never_500(tmp_path: Path, small_spec_data: dict) -> None:
    path = tmp_path / "locked.db"
    url = f"sqlite:///{path}"
    db.upgrade(url)
    with app_client(url, tmp_path, db_busy_timeout_s=BUSY_S) as client:
        before = submit(client, small_spec_data, "before the lock", method="pd-only")
        # 1) a lock shorter than the busy timeout: a write waits for it and succeeds
        holder = _lock(path)
        threading.Timer(0.4, holder.rollback).start()
        t0 = time.monotonic()
        r = client.post(f"/v1/jobs/{before}/cancel", headers=auth_header())
        waited_s = time.monotonic() - t0
        assert r.status_code == 202 and waited_s >= 0.3, (r.status_code, waited_s)
        assert r.json()["status"] == "cancelled"
        holder.close()
        second = submit(client, small_spec_data, "second", method="pd-only")
        # 2) a lock held past the busy timeout: writes 503 problem+json with Retry-After,
        #    reads answer at once from the WAL snapshot
        holder = _lock(path)
        try:
            body = {"kind": "execute", "method": "pd-only", "spec": small_spec_data}
            for method, url_path, js in [
                ("POST", "/v1/jobs", body),
                ("POST", f"/v1/jobs/{second}/cancel", None),
            ]:
                t0 = time.monotonic()
                r = client.request(method, url_path, json=js, headers=auth_header())
                assert r.status_code == 503, (method, url_path, r.status_code, r.text[:300])
                assert r.headers["content-type"] == "application/problem+json"
                assert int(r.headers["retry-after"]) >= 1
                assert r.json()["status"] == 503 and "retry" in r.json()["detail"]
                assert time.monotonic() - t0 >= BUSY_S * 0.9  # it waited the busy timeout
            for url_path, code in [(f"/v1/jobs/{second}", 200), ("/v1/jobs", 200),
                                   (f"/v1/jobs/{second}/result", 409)]:  # fmt: skip
                t0 = time.monotonic()
                r = client.get(url_path, headers=auth_header())
                assert r.status_code == code, (url_path, r.status_code, r.text[:300])
                assert time.monotonic() - t0 < BUSY_S  # no wait for the writer
            ready = client.get("/readyz")
            assert ready.status_code == 503  # the probe reports, never raises
        finally:
            holder.rollback()
            holder.close()
        # 3) the lock released: service back, the 202'd job intact and still queued
        r = client.get(f"/v1/jobs/{second}", headers=auth_header())
        assert r.status_code == 200 and r.json()["status"] == "queued"  # its cancel was refused
        listed = client.get("/v1/jobs", headers=auth_header()).json()
        assert {j["id"] for j in listed["items"]} == {before, second}  # the 503 POST stored none
