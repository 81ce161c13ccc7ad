"""SSE progress (ids, Last-Event-ID resume) and stored-result reads over ASGI.

A job is driven through claim -> heartbeat(progress) -> fenced finish with the queue functions
a worker uses; the stored outcome below is written by the test, not produced by physics (the
real-runner path is tests/service/test_e2e_runner.py)."""

from __future__ import annotations

import csv
import io
import json
import uuid

import numpy as np
import pytest

from service.models import JobStatus
from service.queue import ArtifactData, Outcome, claim, finish, heartbeat
from tests.service.conftest import auth

pytestmark = pytest.mark.timeout(60)


def _npz(**arrays: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


async def _run_job(app, client, job_body, name: str, metrics: dict, ergo: dict) -> str:
    body = {**job_body, "spec": {**job_body["spec"], "name": name}}
    jid = (await client.post("/v1/jobs", json=body, headers=auth())).json()["id"]
    f = app.state.svc.factory
    c = claim(f, "test-worker", lease_s=30.0)
    assert str(c.job_id) == jid
    for it in range(1, 3):
        heartbeat(
            f, c, 30.0, {"stage": "optimise", "iteration": it, "iterations": 2, "loss": 1.0 / it}
        )
    qpos = np.arange(12, dtype=np.float32).reshape(3, 4)
    qpos[2, 3] = np.nan  # a non-finite sample must come back as null, never NaN
    finish(
        f,
        c,
        Outcome(
            JobStatus.succeeded,
            metrics=metrics,
            ergonomics=ergo,
            settings={"dt_s": 1 / 30},
            summary={"note": "written by the test"},
            artifacts=(
                ArtifactData("rollout.npz", "application/x-npz", _npz(qpos=qpos)),
                ArtifactData("result.json", "application/json", b'{"a": 1}'),
            ),
        ),
    )
    return jid


def _parse_sse(text: str) -> list[dict]:
    events = []
    for block in text.strip().split("\n\n"):
        fields = dict(
            line.split(": ", 1)
            for line in block.splitlines()
            if ": " in line and not line.startswith(":")
        )
        if "id" in fields:
            events.append(
                {
                    "id": int(fields["id"]),
                    "event": fields["event"],
                    "data": json.loads(fields["data"]),
                }
            )
    return events


async def test_sse_stream_and_resume(app_and_client, job_body) -> None:
    app, client = app_and_client
    jid = await _run_job(app, client, job_body, "sse", {"phys/success": True}, {})
    r = await client.get(f"/v1/jobs/{jid}/events", headers=auth())
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/event-stream")
    events = _parse_sse(r.text)
    assert [e["event"] for e in events] == [
        "queued",
        "running",
        "progress",
        "progress",
        "succeeded",
    ]
    assert [e["id"] for e in events] == [1, 2, 3, 4, 5]
    assert events[3]["data"]["iteration"] == 2 and events[3]["data"]["loss"] == 0.5
    resumed = await client.get(f"/v1/jobs/{jid}/events", headers={**auth(), "Last-Event-ID": "3"})
    assert [e["id"] for e in _parse_sse(resumed.text)] == [4, 5]
    job = (await client.get(f"/v1/jobs/{jid}", headers=auth())).json()
    assert job["status"] == "succeeded" and job["progress_fraction"] == 1.0
    assert job["progress"]["iteration"] == 2


async def test_result_trajectory_report(app_and_client, job_body) -> None:
    app, client = app_and_client
    jid = await _run_job(
        app,
        client,
        job_body,
        "res",
        {"phys/success": True, "phys/work_kj": 1.5},
        {"ergo/lifting_index": 0.8},
    )
    res = (await client.get(f"/v1/jobs/{jid}/result", headers=auth())).json()
    assert res["metrics"]["phys/work_kj"] == 1.5 and res["ergonomics"] == {
        "ergo/lifting_index": 0.8
    }
    arts = {a["name"]: a for a in res["artifacts"]}
    import hashlib

    assert arts["result.json"]["sha256"] == hashlib.sha256(b'{"a": 1}').hexdigest()
    tj = (await client.get(f"/v1/jobs/{jid}/trajectory", headers=auth())).json()
    q = tj["arrays"]["qpos"]
    assert q["shape"] == [3, 4] and q["data"][0] == [0.0, 1.0, 2.0, 3.0] and q["data"][2][3] is None
    raw = await client.get(f"/v1/jobs/{jid}/trajectory?format=npz", headers=auth())
    assert raw.headers["content-type"] == "application/x-npz"
    with np.load(io.BytesIO(raw.content)) as z:
        assert z["qpos"].shape == (3, 4) and np.isnan(z["qpos"][2, 3])
    assert raw.headers["etag"].strip('"') == arts["rollout.npz"]["sha256"]
    rep = await client.get(f"/v1/jobs/{jid}/report", headers=auth())
    assert (
        rep.status_code == 200 and "phys/work_kj" in rep.text and "ergo/lifting_index" in rep.text
    )
    env = await client.get(f"/v1/jobs/{jid}/envelope", headers=auth())
    assert env.status_code == 404 and "sweeps do" in env.json()["detail"]


async def test_comparison_ranks_executable_first(app_and_client, job_body) -> None:
    app, client = app_and_client
    # lowest LI but not executable -> ranked after every executable variant
    a = await _run_job(
        app, client, job_body, "a-fails", {"phys/success": False}, {"ergo/niosh_li": 0.5}
    )
    b = await _run_job(
        app,
        client,
        job_body,
        "b-li-1.2",
        {"phys/success": True},
        {"ergo/niosh_li": 1.2, "ergo/reba_peak": 3},
    )
    # c and d tie on LI at 0.01 (0.904 -> 0.90, 0.899 -> 0.90): REBA peak decides, d first
    c = await _run_job(
        app,
        client,
        job_body,
        "c-li-0.9",
        {"phys/success": True},
        {"ergo/niosh_li": 0.904, "ergo/reba_peak": 6},
    )
    d = await _run_job(
        app,
        client,
        job_body,
        "d-li-0.9",
        {"phys/success": True},
        {"ergo/niosh_li": 0.899, "ergo/reba_peak": 4},
    )
    # no lift: LI null, 'not applicable' -> after every numeric LI, before none
    e = await _run_job(
        app,
        client,
        job_body,
        "e-no-lift",
        {"phys/success": True},
        {
            "ergo/niosh_li": None,
            "ergo/niosh_status": "not applicable (no lift)",
            "ergo/reba_peak": 1,
        },
    )
    ids = [a, b, c, d, e]
    r = await client.post("/v1/comparisons", json={"job_ids": ids}, headers=auth())
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["ranking"] == [d, c, b, e, a]
    assert [row["executable"] for row in doc["rows"]] == [True, True, True, True, False]
    assert [row["rank"] for row in doc["rows"]] == [1, 2, 3, 4, 5]
    csv_r = await client.post("/v1/comparisons?format=csv", json={"job_ids": ids}, headers=auth())
    assert csv_r.headers["content-type"].startswith("text/csv")
    rows = list(csv.DictReader(io.StringIO(csv_r.text)))
    assert [r_["job_id"] for r_ in rows] == [d, c, b, e, a]
    assert rows[0]["ergo/niosh_li"] == "0.899" and rows[0]["ergo/reba_peak"] == "4"
    by_reba = await client.post(
        "/v1/comparisons", json={"job_ids": ids, "rank_by": ["ergo/reba_peak"]}, headers=auth()
    )
    assert by_reba.json()["ranking"] == [e, b, d, c, a]  # REBA 1, 3, 4, 6; a still last
    queued = (await client.post("/v1/jobs", json=job_body, headers=auth())).json()["id"]
    r = await client.post("/v1/comparisons", json={"job_ids": [a, queued]}, headers=auth())
    assert r.status_code == 409
    r = await client.post("/v1/comparisons", json={"job_ids": [str(uuid.uuid4())]}, headers=auth())
    assert r.status_code == 404
