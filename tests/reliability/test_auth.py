"""Auth: no key, a wrong key and a revoked key get 401 on every authenticated operation;
another owner's job id gets 404 on every job route (events, artifacts, viewer relay too)."""

from __future__ import annotations

import subprocess
import sys
import uuid
from pathlib import Path

import pytest
from starlette.websockets import WebSocketDisconnect

from service import db
from tests.reliability.procs import ROOT, app_client
from tests.reliability.seed import succeeded_job
from tests.service.conftest import ALICE_KEY, BOB_KEY, auth

pytestmark = pytest.mark.timeout(180)
EXE = [sys.executable, "-c", "from core.cli import main; main()"]
PROBLEM = "application/problem+json"


def _operations(client) -> list[tuple[str, str]]:
    """(method, path) of every /v1 operation in the app's OpenAPI (all need a key; the
    recording route reads it from a header, cookie or ?key= and declares no scheme)."""
    doc = client.get("/openapi.json").json()
    return [
        (method.upper(), path)
        for path, item in doc["paths"].items()
        for method in item
        if path.startswith("/v1/")
    ]


def _call(client, method: str, path: str, job_id: str, headers: dict[str, str]):
    url = path.replace("{job_id}", job_id).replace("{cid}", job_id)
    url = url.replace("{name}", "rollout.npz")
    body = {"job_ids": [job_id]} if path == "/v1/comparisons" else None
    if path == "/v1/jobs" and method == "POST":
        body = {"kind": "execute", "spec": {}}
    return client.request(method, url, json=body, headers=headers)


@pytest.fixture
def served(tmp_path: Path, small_spec_data: dict):
    url = f"sqlite:///{tmp_path / 'auth.db'}"
    db.upgrade(url)
    engine = db.make_engine(url)
    factory = db.session_factory(engine)
    with app_client(url, tmp_path) as client:
        bob_job = succeeded_job(factory, small_spec_data, owner="bob")
        yield client, url, bob_job
    engine.dispose()


def test_missing_wrong_and_revoked_keys_are_401_everywhere(served) -> None:
    client, url, bob_job = served
    ops = _operations(client)
    # create/list/get/cancel/events/result/trajectory/artifact/envelope/report/compare/recording
    assert len(ops) >= 12, ops
    created = subprocess.run(
        [*EXE, "apikey", "create", "--owner", "carol", "--db", url],
        capture_output=True, text=True, cwd=ROOT, timeout=120,
    )  # fmt: skip
    assert created.returncode == 0, created.stderr
    carol = created.stdout.strip().splitlines()[-1]
    assert client.get("/v1/jobs", headers=auth(carol)).status_code == 200
    revoked = subprocess.run(
        [*EXE, "apikey", "revoke", carol, "--db", url],
        capture_output=True, text=True, cwd=ROOT, timeout=120,
    )  # fmt: skip
    assert revoked.returncode == 0 and "revoked" in revoked.stdout, revoked.stderr
    wrong = ALICE_KEY[:-4] + "zzzz"
    cases = {
        "none": {},
        "wrong bearer": auth(wrong),
        "wrong x-api-key": {"X-API-Key": wrong},
        "garbage": {"Authorization": "Bearer ../../etc/passwd"},
        "revoked": auth(carol),
    }
    for name, headers in cases.items():
        for method, path in ops:
            r = _call(client, method, path, bob_job, headers)
            assert r.status_code == 401, (name, method, path, r.status_code, r.text[:200])
            if path.startswith("/v1/jobs"):  # the recording route answers problem+json too
                assert r.headers["content-type"] == PROBLEM
    again = subprocess.run(
        [*EXE, "apikey", "revoke", carol, "--db", url],
        capture_output=True, text=True, cwd=ROOT, timeout=120,
    )  # fmt: skip
    assert again.returncode == 2 and "no such active key" in again.stderr


def test_another_owners_job_is_404_on_every_job_route(served) -> None:
    client, _, bob_job = served
    ops = [(m, p) for m, p in _operations(client) if "{job_id}" in p or "{cid}" in p]
    ops.append(("POST", "/v1/comparisons"))
    assert len(ops) >= 10, ops
    for method, path in ops:
        if "recording" in path:  # the owner's recording renders a scene (slow): 404 check only
            continue
        own = _call(client, method, path, bob_job, auth(BOB_KEY))
        # the owner gets past the ownership check (200, or 409/404 for what the job lacks)
        assert own.status_code != 401 and "not found" not in own.text.split("has no")[0], (
            method, path, own.status_code, own.text[:200],
        )  # fmt: skip
    for method, path in ops:
        other = _call(client, method, path, bob_job, auth(ALICE_KEY))
        assert other.status_code == 404, (method, path, other.status_code, other.text[:200])
        assert bob_job in other.text or "not found" in other.text
    # an unknown random id is indistinguishable from another owner's
    r = client.get(f"/v1/jobs/{uuid.uuid4()}", headers=auth(ALICE_KEY))
    mine_404 = client.get(f"/v1/jobs/{bob_job}", headers=auth(ALICE_KEY))
    assert r.status_code == mine_404.status_code == 404
    assert set(r.json()) == set(mine_404.json())


def test_viewer_page_and_relay_refuse_another_owners_job(served) -> None:
    client, _, bob_job = served
    page = client.get(f"/viewer/c/{bob_job}/", headers=auth(ALICE_KEY))
    assert page.status_code == 404 and "not found" in page.text
    client.cookies.set("exechoi_key", ALICE_KEY)
    try:
        with (
            pytest.raises(WebSocketDisconnect) as exc,
            client.websocket_connect(
                f"/viewer/c/{bob_job}", headers={"Origin": "http://testserver"}
            ) as ws,
        ):
            ws.receive_bytes()
        assert exc.value.code == 1008 and "not found" in exc.value.reason
        client.cookies.set("exechoi_key", ALICE_KEY[:-3] + "bad")
        with (
            pytest.raises(WebSocketDisconnect) as exc,
            client.websocket_connect(
                f"/viewer/c/{bob_job}", headers={"Origin": "http://testserver"}
            ) as ws,
        ):
            ws.receive_bytes()
        assert exc.value.code == 1008 and "invalid API key" in exc.value.reason
    finally:
        client.cookies.clear()
