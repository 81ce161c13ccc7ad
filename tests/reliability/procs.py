"""Real worker subprocesses (`exechoi worker --db URL`), the app in-process, DB inspection."""

from __future__ import annotations

import datetime as dt
import json
import os
import signal
import subprocess
import sys
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sqlalchemy import func, select

from service.models import TERMINAL, Job, JobEvent, ResultRow
from tests.service.conftest import KEYS, make_settings

ROOT = Path(__file__).resolve().parents[2]
FAST = {  # short leases so the faults play out in seconds
    "EXECHOI_LEASE_S": "4",
    "EXECHOI_REAPER_INTERVAL_S": "1",
    "EXECHOI_WORKER_POLL_S": "0.3",
}


class Worker:
    """One `exechoi worker --db URL` process with its log file."""

    def __init__(self, url: str, log_path: Path, env: dict[str, str] | None = None):
        self.log_path = log_path
        self._log = log_path.open("w")
        inherited = {k: v for k, v in os.environ.items() if k != "EXECHOI_FAULT_INJECT"}
        full_env = {**inherited, **FAST, **(env or {})}
        cmd = [sys.executable, "-c", "from core.cli import main; main()", "worker", "--db", url]
        self.proc = subprocess.Popen(
            cmd, cwd=ROOT, env=full_env, stdout=self._log, stderr=subprocess.STDOUT
        )

    @property
    def pid(self) -> int:
        return self.proc.pid

    def signal(self, sig: int) -> None:
        os.kill(self.proc.pid, sig)

    def log(self) -> str:
        self._log.flush()
        return self.log_path.read_text(errors="replace")

    def stop(self) -> None:
        """SIGCONT (in case it is stopped), SIGTERM, then SIGKILL after a grace period."""
        if self.proc.poll() is None:
            for sig in (signal.SIGCONT, signal.SIGTERM):
                try:
                    self.signal(sig)
                except ProcessLookupError:
                    break
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        self._log.close()


@contextmanager
def workers_ctx() -> Iterator[list[Worker]]:
    started: list[Worker] = []
    try:
        yield started
    finally:
        for w in started:
            w.stop()


@contextmanager
def app_client(url: str, tmp_path: Path, **settings_kw: Any) -> Iterator[Any]:
    """The service app (no local workers, reaper every second) on `url`, via TestClient."""
    from fastapi.testclient import TestClient

    from service.app import create_app

    kw = {"database_url": url, "reaper_interval_s": 1.0, "lease_s": 4.0, **settings_kw}
    app = create_app(make_settings(tmp_path, **kw))
    with TestClient(app, base_url="http://127.0.0.1") as client:
        yield client


def wait_for(pred: Callable[[], Any], timeout_s: float, what: str, poll_s: float = 0.1) -> Any:
    deadline = time.monotonic() + timeout_s
    while True:
        value = pred()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:.0f} s waiting for {what}")
        time.sleep(poll_s)


def job_row(factory: Any, job_id: str) -> Job:
    with factory() as s:
        return s.get(Job, uuid.UUID(job_id))


def events(factory: Any, job_id: str) -> list[JobEvent]:
    with factory() as s:
        return list(
            s.scalars(
                select(JobEvent).where(JobEvent.job_id == uuid.UUID(job_id)).order_by(JobEvent.seq)
            )
        )


def first_progress(factory: Any, job_id: str, attempt: int) -> JobEvent | None:
    return next(
        (e for e in events(factory, job_id) if e.type == "progress" and e.attempt == attempt),
        None,
    )


def result_count(factory: Any, job_id: str) -> int:
    with factory() as s:
        return s.scalar(
            select(func.count()).select_from(ResultRow).where(ResultRow.job_id == uuid.UUID(job_id))
        )


def terminal(factory: Any, job_id: str) -> Job | None:
    job = job_row(factory, job_id)
    return job if job.status in TERMINAL else None


def strict_json(text: str) -> Any:
    """json.loads that refuses NaN/Infinity (Python's default accepts them)."""

    def bad(name: str) -> Any:
        raise ValueError(f"non-finite JSON constant {name}")

    return json.loads(text, parse_constant=bad)


def utc(t: dt.datetime) -> dt.datetime:
    return t if t.tzinfo else t.replace(tzinfo=dt.UTC)


def submit(client: Any, spec: dict[str, Any], name: str, method: str = "draft-only") -> str:
    body = {"kind": "execute", "method": method, "spec": {**spec, "name": name}}
    r = client.post("/v1/jobs", json=body, headers=auth_header())
    assert r.status_code == 202, r.text
    return r.json()["id"]


def auth_header() -> dict[str, str]:
    from tests.service.conftest import ALICE_KEY

    return {"Authorization": f"Bearer {ALICE_KEY}"}


@contextmanager
def served_http(tmp_path: Path, **env: str) -> Iterator[tuple[str, int, Any]]:
    """A real `exechoi serve` (uvicorn, no workers) on loopback over a SQLite file:
    (host, port, session factory on the same file)."""
    from bench.bench_load import start_server
    from service import db

    url = f"sqlite:///{tmp_path / 'http.db'}"
    db.upgrade(url)
    engine = db.make_engine(url)
    keys = {"EXECHOI_API_KEYS": KEYS, **env}
    try:
        with start_server(tmp_path, url, 0, keys) as (base, _):
            host, port = base.removeprefix("http://").split(":")
            yield host, int(port), db.session_factory(engine)
    finally:
        engine.dispose()
