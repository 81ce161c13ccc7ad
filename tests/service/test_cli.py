"""The service CLI: `apikey create` prints a working key once; `worker --db` registers."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
from sqlalchemy import select

from service import db
from service.models import ApiKey, WorkerRow

EXE = [sys.executable, "-c", "from core.cli import main; main()"]
ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.timeout(120)


async def test_apikey_create_prints_a_key_stored_hashed(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'k.db'}"
    r = subprocess.run(
        [*EXE, "apikey", "create", "--owner", "carol", "--db", url],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    key = r.stdout.strip().splitlines()[-1]
    assert key.startswith("exh_") and len(key) > 40
    engine = db.make_engine(url)
    with db.session_factory(engine)() as s:
        stored = s.scalars(select(ApiKey)).all()
    engine.dispose()
    assert len(stored) == 1 and key not in stored[0].key_hash  # only the hash is kept
    from service.app import create_app
    from tests.service.conftest import make_settings

    app = create_app(make_settings(tmp_path, database_url=url, api_keys=""))
    async with (
        app.router.lifespan_context(app),
        httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://t") as c,
    ):
        ok = await c.get("/v1/jobs", headers={"Authorization": f"Bearer {key}"})
        assert ok.status_code == 200 and ok.json()["total"] == 0
    bad = subprocess.run(
        [*EXE, "apikey", "create", "--owner", "  ", "--db", url],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert bad.returncode == 2 and "--owner" in bad.stderr


def test_worker_command_registers_and_stops_on_sigterm(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'w.db'}"
    db.upgrade(url)
    proc = subprocess.Popen(
        [*EXE, "worker", "--db", url],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    engine = db.make_engine(url)
    try:
        deadline = time.monotonic() + 90
        rows: list[WorkerRow] = []
        while not rows:
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.3)
            with db.session_factory(engine)() as s:
                rows = list(s.scalars(select(WorkerRow)))
        assert rows[0].pid == proc.pid
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0  # a clean exit after its idle wait
    finally:
        if proc.poll() is None:
            proc.kill()
        engine.dispose()
