"""A real `exechoi serve` on 127.0.0.1: HTTP, SSE streaming, and a generated client."""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import httpx
import pytest

from tests.service.conftest import ALICE_KEY, auth
from tests.service.gen_client import generate_client
from tests.service.serve_proc import serve

pytestmark = pytest.mark.timeout(180)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory):
    with serve(tmp_path_factory.mktemp("serve"), workers=0) as base:
        yield base


async def test_real_server_submit_stream_cancel(server: str, small_spec_data: dict) -> None:
    async with httpx.AsyncClient(base_url=server, timeout=30) as c:
        assert (await c.get("/healthz")).status_code == 200
        ready = await c.get("/readyz")
        assert ready.status_code == 503  # started with --workers 0
        body = {"kind": "execute", "method": "pd-only", "spec": small_spec_data}
        r = await c.post("/v1/jobs", json=body, headers=auth())
        assert r.status_code == 202 and r.headers["location"].startswith("/v1/jobs/")
        loc = r.headers["location"]
        seen: list[tuple[str, str]] = []
        async with c.stream("GET", f"{loc}/events", headers=auth()) as stream:
            assert stream.headers["content-type"].startswith("text/event-stream")
            lines = stream.aiter_lines()
            async for line in lines:
                if line.startswith("id: "):
                    ev_id = line[4:]
                if line.startswith("event: "):
                    seen.append((ev_id, line[7:]))
                    if line == "event: queued":
                        # the stream is live: cancel from another connection
                        cr = await c.post(f"{loc}/cancel", headers=auth())
                        assert cr.status_code == 202
        # the stream ended by itself after the terminal event
        assert seen == [("1", "queued"), ("2", "cancelled")]
        job = (await c.get(loc, headers={"X-API-Key": ALICE_KEY})).json()
        assert job["status"] == "cancelled"
        bad = await c.post(
            "/v1/jobs",
            content=json.dumps(body).replace("15.0", "NaN"),
            headers={**auth(), "Content-Type": "application/json"},
        )
        assert bad.status_code == 422 and bad.json()["errors"][0]["field"] == "spec.object.mass_kg"


def test_generated_client_submits_and_reads_back(
    server: str, tmp_path: Path, small_spec_data: dict
) -> None:
    pkg = generate_client(server, tmp_path)
    models = importlib.import_module(f"{pkg.__name__}.models")
    create_job = importlib.import_module(f"{pkg.__name__}.api.jobs.create_job")
    get_job = importlib.import_module(f"{pkg.__name__}.api.jobs.get_job")
    list_jobs = importlib.import_module(f"{pkg.__name__}.api.jobs.list_jobs")
    client = pkg.AuthenticatedClient(base_url=server, token=ALICE_KEY)
    body = models.JobCreate.from_dict(
        {"kind": "execute", "method": "draft-only", "spec": small_spec_data}
    )
    resp = create_job.sync_detailed(client=client, body=body, idempotency_key="gen-1")
    assert resp.status_code == 202, resp.content
    created = resp.parsed
    assert isinstance(created, models.JobPublic) and created.status == "queued"
    again = get_job.sync(job_id=created.id, client=client)
    assert again.id == created.id and again.spec_name == small_spec_data["name"]
    assert again.method == "draft-only"
    listed = list_jobs.sync(client=client, status="queued")
    assert created.id in [j.id for j in listed.items]
    # an unauthenticated generated client gets the documented 401 problem
    anon = pkg.Client(base_url=server)
    r401 = get_job.sync_detailed(job_id=created.id, client=anon)
    assert r401.status_code == 401 and r401.parsed.status == 401
