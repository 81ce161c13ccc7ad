"""End to end with the real engine: a real `exechoi serve` with one spawned worker runs a tiny
job through core.runner (submit -> SSE progress -> result), read by a generated client.

Skipped only while core.runner cannot be imported (it is being written in parallel)."""

from __future__ import annotations

import importlib
import importlib.util
import io
import json
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from tests.service.conftest import ALICE_KEY, auth
from tests.service.gen_client import generate_client
from tests.service.serve_proc import serve

pytestmark = [pytest.mark.timeout(600), pytest.mark.slow]
HORIZON = 150


def _runner_missing() -> bool:
    # Only a missing module skips; a core.runner that exists but fails to import is an error.
    return importlib.util.find_spec("core.runner") is None


@pytest.fixture(scope="module")
def runner_server(tmp_path_factory: pytest.TempPathFactory):
    if _runner_missing():
        pytest.skip(
            "core.runner does not exist yet (written in parallel); the end-to-end "
            "job tests run against the real runner once it lands"
        )
    importlib.import_module("core.runner")  # an import error here fails the test
    data_dir = tmp_path_factory.mktemp("e2e")
    with serve(data_dir, workers=1, extra_env={"EXECHOI_LEASE_S": "120"}) as base:
        deadline = time.monotonic() + 180
        while httpx.get(f"{base}/readyz", timeout=5).status_code != 200:
            assert time.monotonic() < deadline, (data_dir / "serve.log").read_text()[-3000:]
            time.sleep(1.0)
        yield base, data_dir


def _stream_until_done(base: str, job_id: str, timeout_s: float = 540) -> list[dict]:
    events = []
    with httpx.stream(
        "GET",
        f"{base}/v1/jobs/{job_id}/events",
        headers=auth(),
        timeout=httpx.Timeout(timeout_s, connect=10),
    ) as r:
        assert r.status_code == 200
        for line in r.iter_lines():
            if line.startswith("data: "):
                events.append(json.loads(line[6:]))
    return events


def test_tiny_real_job_submit_progress_result(
    runner_server, tmp_path: Path, small_spec_data: dict
) -> None:
    base, data_dir = runner_server
    pkg = generate_client(base, tmp_path)
    models = importlib.import_module(f"{pkg.__name__}.models")
    create_job = importlib.import_module(f"{pkg.__name__}.api.jobs.create_job")
    get_job_result = importlib.import_module(f"{pkg.__name__}.api.results.get_job_result")
    client = pkg.AuthenticatedClient(base_url=base, token=ALICE_KEY, timeout=httpx.Timeout(60))
    # The cheapest real run: draft-only at the coarsest step. The drafter refuses the shared
    # H = 24 at 1/30 s (0.8 s) as too short for the nominal task (it asked for >= 8.3 s when
    # this was written), so H = 150 at dt 1/15 s = 10 s.
    spec = json.loads(json.dumps(small_spec_data))
    spec["execution"].update({"dt_s": 1 / 15, "horizon": HORIZON, "iterations": 0})
    body = models.JobCreate.from_dict({"kind": "execute", "method": "draft-only", "spec": spec})
    created = create_job.sync(client=client, body=body)
    events = _stream_until_done(base, str(created.id))
    types = [e["type"] for e in events]
    log_tail = (data_dir / "serve.log").read_text()[-3000:]
    assert types[:2] == ["queued", "running"], (types, log_tail)
    assert types[-1] == "succeeded", (events[-1], log_tail)
    assert "progress" in types  # the runner reported at least one progress event
    assert [e["seq"] for e in events] == list(range(1, len(events) + 1))
    result = get_job_result.sync(job_id=created.id, client=client)
    assert isinstance(result, models.ResultPublic), result
    metrics = result.metrics.to_dict()
    assert "phys/success" in metrics and "dt_s" in json.dumps(result.settings.to_dict())
    names = {a.name for a in result.artifacts}
    assert {"result.json", "rollout.npz"} <= names
    raw = httpx.get(f"{base}/v1/jobs/{created.id}/trajectory?format=npz", headers=auth())
    with np.load(io.BytesIO(raw.content)) as z:
        # H control steps -> H + 1 frames of nq = 43 (INTERFACES.md)
        assert z["qpos"].shape == (HORIZON + 1, 43) and np.isfinite(z["qpos"]).all()
    report = httpx.get(f"{base}/v1/jobs/{created.id}/report", headers=auth())
    assert report.status_code == 200 and "phys/success" in report.text


def test_job_timeout_fails_loudly_and_ends_the_worker(tmp_path: Path, small_spec_data) -> None:
    """A real run longer than EXECHOI_JOB_TIMEOUT_S: the job fails as `timeout` and the
    worker process exits with code 70 (serve's supervisor would restart it)."""
    import os
    import subprocess
    import sys
    import uuid

    from service import db
    from service.models import Job
    from tests.service.helpers import enqueue

    if _runner_missing():
        pytest.skip("core.runner does not exist yet (written in parallel)")
    url = f"sqlite:///{tmp_path / 'timeout.db'}"
    db.upgrade(url)
    engine = db.make_engine(url)
    factory = db.session_factory(engine)
    spec = json.loads(json.dumps(small_spec_data))
    spec["execution"].update({"dt_s": 1 / 15, "horizon": HORIZON, "iterations": 0})
    (jid,) = enqueue(factory, spec)
    # build + draft alone take > 10 s here; the timeout is checked at each lease beat (1 s)
    env = {**os.environ, "EXECHOI_JOB_TIMEOUT_S": "3", "EXECHOI_LEASE_S": "3"}
    proc = subprocess.run(
        [sys.executable, "-c", "from core.cli import main; main()", "worker", "--db", url],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        cwd=Path(__file__).resolve().parents[2],
    )
    assert proc.returncode == 70, proc.stdout[-2000:] + proc.stderr[-2000:]
    with factory() as s:
        job = s.get(Job, uuid.UUID(jid))
    engine.dispose()
    assert job.status == "failed" and job.failure_class == "timeout"
    assert "job timeout of 3 s" in job.error
