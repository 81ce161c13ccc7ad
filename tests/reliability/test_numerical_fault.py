"""Numerical fault: a real run whose result is forced to NaN (test-only worker setting
EXECHOI_FAULT_INJECT=nan_result) ends `failed` with failure class `diverged`, and every
JSON the service keeps or serves (job, events, stored result columns) is strict JSON."""

from __future__ import annotations

from pathlib import Path

import pytest

from service import db
from tests.reliability.procs import (
    Worker,
    app_client,
    auth_header,
    strict_json,
    submit,
    terminal,
    wait_for,
    workers_ctx,
)

pytestmark = [pytest.mark.slow, pytest.mark.timeout(2400)]


def test_forced_nan_is_failed_diverged_with_valid_json(tmp_path: Path, real_spec: dict) -> None:
    url = f"sqlite:///{tmp_path / 'nan.db'}"
    db.upgrade(url)
    engine = db.make_engine(url)
    factory = db.session_factory(engine)
    nan = {"EXECHOI_FAULT_INJECT": "nan_result"}
    with app_client(url, tmp_path) as client, workers_ctx() as ws:
        jid = submit(client, real_spec, "forced NaN")
        ws.append(w := Worker(url, tmp_path / "w.log", env=nan))
        done = wait_for(lambda: terminal(factory, jid), 1800, "the run", 1.0)
        assert done.status == "failed" and done.failure_class == "diverged", (
            done.error, w.log()[-3000:],
        )  # fmt: skip
        assert "phys/work_kj" in done.error and "non-finite" in done.error
        job = strict_json(client.get(f"/v1/jobs/{jid}", headers=auth_header()).text)
        assert job["status"] == "failed" and job["failure_class"] == "diverged"
        with client.stream("GET", f"/v1/jobs/{jid}/events", headers=auth_header()) as r:
            data = [strict_json(line[6:]) for line in r.iter_lines() if line.startswith("data: ")]
        assert data[-1]["type"] == "failed" and data[-1]["failure_class"] == "diverged"
        assert any(d["type"] == "progress" for d in data)
        r = client.get(f"/v1/jobs/{jid}/result", headers=auth_header())
        assert r.status_code == 409 and "diverged" in r.json()["detail"]
    with engine.connect() as conn:  # the raw stored text, parsed strictly
        (row,) = conn.exec_driver_sql(
            "SELECT metrics, ergonomics, settings, summary, attempt FROM results"
        ).all()
        cols = [strict_json(c) for c in row[:4]]
        stored_json = [c for (c,) in conn.exec_driver_sql("SELECT data FROM job_events").all()]
        stored_json += [c for (c,) in conn.exec_driver_sql("SELECT progress FROM jobs").all()]
    engine.dispose()
    metrics, _, settings, summary = cols
    assert metrics["phys/work_kj"] is None  # the NaN is stored as null, named in the error
    assert summary["metrics"]["phys/failure_class"] == "diverged"
    assert "dt_s" in str(settings)  # the settings that produced it are kept
    for text in stored_json:
        strict_json(text)
