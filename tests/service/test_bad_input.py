"""Each bad-input case gets a problem+json error naming the field (never a 500)."""

from __future__ import annotations

import json
from pathlib import Path

import httpx
import pytest

from service.capabilities import kind_available
from tests.service.conftest import auth, make_settings

pytestmark = pytest.mark.timeout(60)
PROBLEM = "application/problem+json"


async def _post_raw(client: httpx.AsyncClient, text: str, **headers: str) -> httpx.Response:
    return await client.post(
        "/v1/jobs",
        content=text.encode(),
        headers={**auth(), "Content-Type": "application/json", **headers},
    )


def _fields(r: httpx.Response) -> list[str]:
    assert r.headers["content-type"] == PROBLEM, r.text
    return [e["field"] for e in r.json()["errors"]]


async def test_nan_literal_in_spec_is_422_naming_the_field(client, job_body) -> None:
    text = json.dumps(job_body).replace('"mass_kg": 15.0', '"mass_kg": NaN')
    assert "NaN" in text
    r = await _post_raw(client, text)
    assert r.status_code == 422
    assert "spec.object.mass_kg" in _fields(r)
    assert "finite" in r.json()["detail"]


async def test_infinity_in_options_is_422(client, job_body) -> None:
    body = json.dumps({**job_body, "kind": "sweep", "options": {"grid": {"object.mass_kg": [1.0]}}})
    r = await _post_raw(client, body.replace("[1.0]", "[Infinity]"))
    assert r.status_code == 422
    assert _fields(r)[0].startswith("options.grid")


async def test_out_of_range_names_field_and_allowed_range(client, job_body) -> None:
    body = json.loads(json.dumps(job_body))
    body["spec"]["execution"]["horizon"] = 5000
    r = await client.post("/v1/jobs", json=body, headers=auth())
    assert r.status_code == 422
    (err,) = r.json()["errors"]
    assert err["field"] == "spec.execution.horizon"
    assert "<= 3000" in err["message"] and "allowed range 4..3000" in err["message"]


async def test_unknown_field_is_422(client, job_body) -> None:
    body = json.loads(json.dumps(job_body))
    body["spec"]["object"]["colour"] = "red"
    body["priority"] = 1
    r = await client.post("/v1/jobs", json=body, headers=auth())
    assert r.status_code == 422
    assert set(_fields(r)) == {"priority"}  # envelope checked first, then the spec
    del body["priority"]
    r = await client.post("/v1/jobs", json=body, headers=auth())
    assert _fields(r) == ["spec.object.colour"] and "unknown field" in r.text


async def test_bad_kind_method_and_malformed_json(client, job_body) -> None:
    r = await client.post("/v1/jobs", json={**job_body, "kind": "train"}, headers=auth())
    assert r.status_code == 422 and _fields(r) == ["kind"]
    r = await client.post("/v1/jobs", json={**job_body, "method": "magic"}, headers=auth())
    assert r.status_code == 422 and _fields(r) == ["method"]
    r = await _post_raw(client, '{"kind": "execute", "spec": {')
    assert r.status_code == 422 and r.headers["content-type"] == PROBLEM
    r = await _post_raw(client, "[1, 2]")
    assert r.status_code == 422


async def test_body_limit_413(tmp_path: Path, job_body) -> None:
    from service.app import create_app

    app = create_app(make_settings(tmp_path, max_body_bytes=4096))
    async with (
        app.router.lifespan_context(app),
        httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://t") as c,
    ):
        big = {**job_body, "spec": {**job_body["spec"], "name": "x" * 5000}}
        r = await c.post("/v1/jobs", json=big, headers=auth())
        assert r.status_code == 413 and r.headers["content-type"] == PROBLEM

        async def chunks():  # no Content-Length: the streamed size is counted
            for _ in range(10):
                yield b" " * 1000

        r = await c.post("/v1/jobs", content=chunks(), headers=auth())
        assert r.status_code == 413
        ok = await c.post("/v1/jobs", json=job_body, headers=auth())
        assert ok.status_code == 202


async def test_cost_budget_refused_before_queueing(tmp_path: Path, job_body) -> None:
    from service.app import create_app

    # the test spec costs H 24 x R 2 = 48; a budget of 40 refuses it
    app = create_app(make_settings(tmp_path, cost_budget=40))
    async with (
        app.router.lifespan_context(app),
        httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://t") as c,
    ):
        r = await c.post("/v1/jobs", json=job_body, headers=auth())
        assert r.status_code == 422 and "cost 48" in r.json()["detail"]
        assert "budget 40" in r.json()["detail"]
        assert (await c.get("/v1/jobs", headers=auth())).json()["total"] == 0


async def test_queue_cap_429_with_retry_after(tmp_path: Path, job_body) -> None:
    from service.app import create_app

    app = create_app(make_settings(tmp_path, max_queued_per_owner=2))
    async with (
        app.router.lifespan_context(app),
        httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://t") as c,
    ):
        for i in range(2):
            body = {**job_body, "spec": {**job_body["spec"], "name": f"n{i}"}}
            assert (await c.post("/v1/jobs", json=body, headers=auth())).status_code == 202
        r = await c.post("/v1/jobs", json=job_body, headers=auth())
        assert r.status_code == 429 and int(r.headers["retry-after"]) > 0
        assert r.headers["content-type"] == PROBLEM
        # the cap is per owner: bob can still queue
        from tests.service.conftest import BOB_KEY

        assert (await c.post("/v1/jobs", json=job_body, headers=auth(BOB_KEY))).status_code == 202


@pytest.mark.parametrize("kind", ["eval", "sweep"])
async def test_eval_and_sweep_need_runner_support(client, job_body, kind) -> None:
    body = {
        **job_body,
        "kind": kind,
        "options": {"trials": 2, "grid": {"object.mass_kg": [5.0, 10.0]}},
    }
    r = await client.post("/v1/jobs", json=body, headers=auth())
    if kind_available(kind):  # core.runner defines evaluate / sweep
        assert r.status_code == 202, r.text
    else:
        assert r.status_code == 422 and "kind not available yet" in r.json()["detail"]
        assert _fields(r) == ["kind"]


async def test_sweep_cost_counts_grid_cells_and_trials(tmp_path: Path, job_body) -> None:
    from service.jobs import parse_submission

    body = {
        **job_body,
        "kind": "sweep",
        "options": {
            "trials": 3,
            "grid": {"object.mass_kg": [5.0, 10.0], "task.transport_speed_m_s": [0.6, 0.8, 1.0]},
        },
    }
    # H 24 x R 2 x trials 3 x cells (2 x 3) = 864
    assert parse_submission(json.dumps(body).encode()).cost == 864


async def test_bad_path_and_query_params_are_problem_json(client) -> None:
    r = await client.get("/v1/jobs/not-a-uuid", headers=auth())
    assert r.status_code == 422 and _fields(r) == ["job_id"]
    r = await client.get("/v1/jobs?limit=0", headers=auth())
    assert r.status_code == 422 and _fields(r) == ["limit"]
    r = await client.get("/v1/jobs?status=bogus", headers=auth())
    assert r.status_code == 422 and _fields(r) == ["status"]
    r = await client.post("/v1/comparisons", json={"job_ids": []}, headers=auth())
    assert r.status_code == 422 and _fields(r) == ["job_ids"]
    # a NaN literal in a body FastAPI validates itself: our handler, not a 500
    r = await client.post(
        "/v1/comparisons",
        content=b'{"job_ids": NaN}',
        headers={**auth(), "Content-Type": "application/json"},
    )
    assert r.status_code == 422 and _fields(r) == ["job_ids"] and "nan" in r.text.lower()
