"""REST API over ASGI: submit, read, list, cancel, idempotency, auth and owner scoping."""

from __future__ import annotations

import asyncio
import uuid

import httpx
import pytest

from tests.service.conftest import ALICE_KEY, BOB_KEY, auth

pytestmark = pytest.mark.timeout(60)


async def _submit(client: httpx.AsyncClient, body: dict, key: str = ALICE_KEY, **headers: str):
    return await client.post("/v1/jobs", json=body, headers={**auth(key), **headers})


async def test_submit_returns_202_location_and_the_queued_job(client, job_body) -> None:
    r = await _submit(client, job_body)
    assert r.status_code == 202, r.text
    job = r.json()
    assert r.headers["location"] == f"/v1/jobs/{job['id']}"
    assert int(r.headers["retry-after"]) >= 1
    assert job["status"] == "queued" and job["kind"] == "execute" and job["method"] == "pd-only"
    assert job["attempts"] == 0 and job["max_attempts"] == 3
    # cost = H 24 x R 2 x trials 1 x cells 1 = 48
    assert job["cost"] == 48
    got = await client.get(r.headers["location"], headers=auth())
    assert got.status_code == 200 and got.json()["id"] == job["id"]
    assert got.json()["spec_name"] == job_body["spec"]["name"]


async def test_list_filter_and_paginate(client, job_body) -> None:
    ids = []
    for i in range(5):
        body = {**job_body, "spec": {**job_body["spec"], "name": f"v{i}"}}
        ids.append((await _submit(client, body)).json()["id"])
    await client.post(f"/v1/jobs/{ids[0]}/cancel", headers=auth())
    page1 = (await client.get("/v1/jobs?limit=2", headers=auth())).json()
    assert page1["total"] == 5 and len(page1["items"]) == 2
    assert page1["next"] == "/v1/jobs?limit=2&offset=2"
    seen = [j["id"] for j in page1["items"]]
    nxt = page1["next"]
    while nxt:
        page = (await client.get(nxt, headers=auth())).json()
        seen += [j["id"] for j in page["items"]]
        nxt = page["next"]
    assert seen == ids[::-1]  # newest first, every job once
    queued = (await client.get("/v1/jobs?status=queued", headers=auth())).json()
    assert queued["total"] == 4 and ids[0] not in [j["id"] for j in queued["items"]]
    cancelled = (await client.get("/v1/jobs?status=cancelled", headers=auth())).json()
    assert [j["id"] for j in cancelled["items"]] == [ids[0]]


async def test_list_reads_only_the_public_columns(app_and_client, job_body) -> None:
    # a page of up to 200 jobs must not load 200 specs (the spec JSON is the big column)
    from sqlalchemy import event

    app, client = app_and_client
    for _ in range(3):
        assert (await _submit(client, job_body)).status_code == 202
    statements: list[str] = []

    def seen(_conn, _cursor, statement, *_a) -> None:
        statements.append(" ".join(statement.split()).lower())

    engine = app.state.svc.engine
    event.listen(engine, "before_cursor_execute", seen)
    try:
        page = (await client.get("/v1/jobs?limit=200", headers=auth())).json()
    finally:
        event.remove(engine, "before_cursor_execute", seen)
    assert page["total"] == 3 and len(page["items"]) == 3
    listing = [q for q in statements if "from jobs" in q and "order by" in q]
    assert listing, statements
    assert all("jobs.spec," not in q and "jobs.spec " not in q for q in listing), listing


async def test_cancel_queued_job(client, job_body) -> None:
    jid = (await _submit(client, job_body)).json()["id"]
    r = await client.post(f"/v1/jobs/{jid}/cancel", headers=auth())
    assert r.status_code == 202 and r.json()["status"] == "cancelled"
    res = await client.get(f"/v1/jobs/{jid}/result", headers=auth())
    assert res.status_code == 409 and "cancelled" in res.json()["detail"]


async def test_result_of_queued_job_is_409_with_retry_after(client, job_body) -> None:
    jid = (await _submit(client, job_body)).json()["id"]
    for path in ("result", "trajectory", "envelope", "report"):
        r = await client.get(f"/v1/jobs/{jid}/{path}", headers=auth())
        assert r.status_code == 409, path
        assert r.headers["content-type"] == "application/problem+json"
        assert "retry-after" in r.headers


async def test_idempotency_same_body_same_job(client, job_body) -> None:
    a = await _submit(client, job_body, **{"Idempotency-Key": "k-1"})
    b = await _submit(client, job_body, **{"Idempotency-Key": "k-1"})
    assert a.status_code == b.status_code == 202
    assert a.json()["id"] == b.json()["id"] and b.headers["idempotent-replayed"] == "true"
    assert b.headers["location"] == a.headers["location"]
    assert (await client.get("/v1/jobs", headers=auth())).json()["total"] == 1


async def test_idempotency_same_key_different_body_is_422(client, job_body) -> None:
    await _submit(client, job_body, **{"Idempotency-Key": "k-2"})
    other = {**job_body, "method": "draft-only"}
    r = await _submit(client, other, **{"Idempotency-Key": "k-2"})
    assert r.status_code == 422
    assert r.json()["errors"][0]["field"] == "Idempotency-Key"


async def test_idempotency_keys_are_per_owner(client, job_body) -> None:
    a = await _submit(client, job_body, ALICE_KEY, **{"Idempotency-Key": "shared"})
    b = await _submit(client, job_body, BOB_KEY, **{"Idempotency-Key": "shared"})
    assert a.status_code == b.status_code == 202 and a.json()["id"] != b.json()["id"]


async def test_idempotency_concurrent_replays_make_one_job(client, job_body) -> None:
    rs = await asyncio.gather(
        *[_submit(client, job_body, **{"Idempotency-Key": "race"}) for _ in range(6)]
    )
    assert {r.status_code for r in rs} == {202}
    assert len({r.json()["id"] for r in rs}) == 1
    assert (await client.get("/v1/jobs", headers=auth())).json()["total"] == 1


async def test_missing_and_invalid_keys_are_401(client, job_body) -> None:
    for headers in ({}, auth("exh_nope_" + "x" * 30), auth("not-a-key"), {"X-API-Key": "bad"}):
        r = await client.post("/v1/jobs", json=job_body, headers=headers)
        assert r.status_code == 401, headers
        assert r.headers["www-authenticate"].startswith("Bearer")
        assert r.headers["content-type"] == "application/problem+json"
    r = await client.get("/v1/jobs", headers={"X-API-Key": ALICE_KEY})
    assert r.status_code == 200  # X-API-Key is accepted as well as Bearer


async def test_other_owners_job_is_404_everywhere(client, job_body) -> None:
    jid = (await _submit(client, job_body, ALICE_KEY)).json()["id"]
    for method, path in [
        ("GET", ""),
        ("POST", "/cancel"),
        ("GET", "/events"),
        ("GET", "/result"),
        ("GET", "/trajectory"),
        ("GET", "/report"),
    ]:
        r = await client.request(method, f"/v1/jobs/{jid}{path}", headers=auth(BOB_KEY))
        assert r.status_code == 404, path
    assert (await client.get("/v1/jobs", headers=auth(BOB_KEY))).json()["total"] == 0
    unknown = await client.get(f"/v1/jobs/{uuid.uuid4()}", headers=auth())
    assert unknown.status_code == 404
    # bob's cancel attempt must not have touched alice's job
    assert (await client.get(f"/v1/jobs/{jid}", headers=auth())).json()["status"] == "queued"


async def test_health_probes(client) -> None:
    assert (await client.get("/healthz")).json() == {"status": "ok", "checks": {}}
    r = await client.get("/readyz")
    # no worker runs in this app (workers=0): DB fine, not ready
    assert r.status_code == 503
    assert r.json()["checks"]["database"] == "ok" and r.json()["checks"]["workers_alive"] == 0


async def test_front_page_lists_demo_jobs_only(app_and_client, job_body) -> None:
    app, client = app_and_client
    from service.demo import demo_key

    key = demo_key(app.state.svc.factory, app.state.svc.settings.data_dir)
    demo_body = {**job_body, "spec": {**job_body["spec"], "name": "demo-visible"}}
    await _submit(client, demo_body, key)
    await _submit(client, {**job_body, "spec": {**job_body["spec"], "name": "alice-private"}})
    page = await client.get("/")
    assert page.status_code == 200 and "text/html" in page.headers["content-type"]
    assert "demo-visible" in page.text and "alice-private" not in page.text
    assert "queued: 2" in page.text


async def test_openapi_has_stable_operation_ids_and_documented_codes(client) -> None:
    doc = (await client.get("/openapi.json")).json()
    ops = {op["operationId"]: op for path in doc["paths"].values() for op in path.values()}
    assert {
        "create_job",
        "list_jobs",
        "get_job",
        "cancel_job",
        "stream_job_events",
        "get_job_result",
        "get_job_trajectory",
        "get_job_envelope",
        "get_job_report",
        "create_comparison",
        "healthz",
        "readyz",
    } <= set(ops)
    assert {"202", "401", "413", "422", "429"} <= set(ops["create_job"]["responses"])
    assert {"200", "401", "404", "409"} <= set(ops["get_job_result"]["responses"])
    body = ops["create_job"]["requestBody"]["content"]["application/json"]["schema"]
    assert body == {"$ref": "#/components/schemas/JobCreate"}
    assert "VariantSpec" in doc["components"]["schemas"]


@pytest.mark.postgres
async def test_postgres_backed_api_idempotency_race_and_scoping(tmp_path, pg_url, job_body) -> None:
    """The same API on PostgreSQL, where concurrent requests really run in parallel."""
    from service.app import create_app
    from tests.service.conftest import _truncate, make_settings

    _truncate(pg_url)
    app = create_app(make_settings(tmp_path, database_url=pg_url))
    async with app.router.lifespan_context(app):
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://t") as c:
            rs = await asyncio.gather(
                *[_submit(c, job_body, **{"Idempotency-Key": "pg-race"}) for _ in range(8)]
            )
            assert {r.status_code for r in rs} == {202}
            assert len({r.json()["id"] for r in rs}) == 1
            jid = rs[0].json()["id"]
            assert (await c.get(f"/v1/jobs/{jid}", headers=auth(BOB_KEY))).status_code == 404
            got = await c.get(f"/v1/jobs/{jid}", headers=auth())
            assert got.status_code == 200 and got.json()["status"] == "queued"
