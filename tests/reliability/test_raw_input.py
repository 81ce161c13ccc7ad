"""Raw request bodies no JSON encoder would write: NaN/Infinity/1e400 literals, huge numbers,
deep nesting, wrong types, broken encodings -> 4xx problem+json only, never 5xx; bodies over
the limit -> 413 on every body route; path traversal on artifact and viewer routes -> 404."""

from __future__ import annotations

import json
import socket
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from service import db
from tests.reliability.procs import app_client
from tests.reliability.seed import succeeded_job
from tests.service.conftest import auth

pytestmark = pytest.mark.timeout(300)
PROBLEM = "application/problem+json"
POISON = [
    "NaN", "-NaN", "Infinity", "-Infinity", "1e400", "-1e400", "1" + "0" * 400,
    "-" + "9" * 5000, '"' + "\\ud800" + '"', '"\\u0000"',
]  # fmt: skip


def _deep(n: int, kind: str) -> str:
    return ("[" * n + "]" * n) if kind == "list" else ('{"a":' * n + "1" + "}" * n)


def _wrong_type(value: Any) -> list[str]:
    """JSON literals of another type than `value` (never null: optional fields take it)."""
    pool = {"str": '"x"', "num": "12.5", "bool": "true", "obj": '{"k": 1}', "list": "[1, 2]"}
    mine = (
        "bool" if isinstance(value, bool)
        else "num" if isinstance(value, int | float)
        else "str" if isinstance(value, str)
        else "obj" if isinstance(value, dict)
        else "list"
    )  # fmt: skip
    return [v for k, v in pool.items() if k != mine]


def _paths(obj: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix] if prefix else []
    if isinstance(obj, dict):
        for k, v in obj.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            out += _paths(v, (*prefix, i))
    return out


def _get(obj: Any, path: tuple) -> Any:
    for p in path:
        obj = obj[p]
    return obj


def _with_literal(body: dict, path: tuple, literal: str) -> str:
    """The body as JSON text with the value at `path` replaced by a raw literal."""
    marker = "__POISON_7f3a__"
    data = json.loads(json.dumps(body))
    parent = _get(data, path[:-1])
    parent[path[-1]] = marker
    return json.dumps(data).replace(f'"{marker}"', literal)


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory, small_spec_data: dict):
    tmp: Path = tmp_path_factory.mktemp("raw")
    url = f"sqlite:///{tmp / 'raw.db'}"
    db.upgrade(url)
    engine = db.make_engine(url)
    with app_client(url, tmp, max_body_bytes=64_000, max_queued_per_owner=10_000) as client:
        job = succeeded_job(db.session_factory(engine), small_spec_data, owner="alice")
        yield client, job
    engine.dispose()


def _check_4xx(r, where: str) -> None:
    assert 400 <= r.status_code < 500, (where, r.status_code, r.text[:300])
    assert r.headers["content-type"] == PROBLEM, (where, r.headers["content-type"])
    json.loads(r.text)  # the error itself is valid JSON


@settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck))
@given(data=st.data())
def test_poisoned_job_bodies_are_4xx(served, small_spec_data: dict, data) -> None:
    client, _ = served
    body = {"kind": "execute", "method": "draft-only", "spec": small_spec_data}
    leaf_paths = [p for p in _paths(body) if not isinstance(_get(body, p), dict | list)]
    path = data.draw(st.sampled_from([*leaf_paths, ("spec",), ("spec", "object")]))
    original = _get(body, path)
    choices = [*POISON, _deep(data.draw(st.integers(200, 5000)), "list"), _deep(300, "obj")]
    if path != ("kind",) and path != ("method",):
        choices += _wrong_type(original)
    literal = data.draw(st.sampled_from(choices))
    text = _with_literal(body, path, literal)
    r = client.post(
        "/v1/jobs", content=text.encode(), headers={**auth(), "Content-Type": "application/json"}
    )
    _check_4xx(r, f"{'.'.join(map(str, path))} = {literal[:40]}")


def test_a_nul_or_control_character_in_the_spec_name_is_422_naming_the_field(
    served, small_spec_data
):
    # found by the fuzz test above (CI, session 17): "\u0000" in spec.name was accepted (202);
    # PostgreSQL text cannot store NUL
    client, _ = served
    for literal in ('"\\u0000"', '"box\\u0000"', '"a\\nb"', '"\\u007f"'):
        body = {"kind": "execute", "method": "draft-only", "spec": small_spec_data}
        text = _with_literal(body, ("spec", "name"), literal)
        r = client.post(
            "/v1/jobs",
            content=text.encode(),
            headers={**auth(), "Content-Type": "application/json"},
        )
        _check_4xx(r, literal)
        assert r.status_code == 422, (literal, r.status_code)
        assert "name" in r.text and "control characters" in r.text, r.text[:300]


GARBAGE = [*POISON, "", "{", "[]", "null", '"x"', '{"job_ids": [NaN]}',
           '{"job_ids": ["../../etc/passwd"]}', _deep(3000, "list")]  # fmt: skip


@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
@given(raw=st.one_of(st.binary(max_size=300), st.sampled_from(GARBAGE)))
def test_garbage_bodies_on_every_body_route_are_4xx(served, raw) -> None:
    client, _ = served
    content = raw if isinstance(raw, bytes) else raw.encode()
    for path in ("/v1/jobs", "/v1/comparisons"):
        r = client.post(
            path, content=content, headers={**auth(), "Content-Type": "application/json"}
        )
        _check_4xx(r, f"{path} <- {content[:40]!r}")


def test_over_the_limit_is_413_on_every_body_route(served) -> None:
    client, job = served
    big = b'{"pad": "' + b"x" * 70_000 + b'"}'
    routes = ["/v1/jobs", "/v1/comparisons", f"/v1/jobs/{job}/cancel", "/ui/session"]
    for path in routes:
        r = client.post(path, content=big, headers={**auth(), "Content-Type": "application/json"})
        assert r.status_code == 413 and r.headers["content-type"] == PROBLEM, (path, r.text)

        def chunks():  # no Content-Length: the streamed size is what counts
            for _ in range(80):
                yield b" " * 1000

        r = client.post(path, content=chunks(), headers=auth())
        assert r.status_code == 413, path


TRAVERSAL = [
    "../../../../etc/passwd", "..%2F..%2F..%2Fetc%2Fpasswd", "%2e%2e%2f%2e%2e%2fetc%2fpasswd",
    "..%252f..%252fetc%252fpasswd", "....//....//etc/passwd", "..\\..\\etc\\passwd",
    "%2e%2e/%2e%2e/service/settings.py", "/etc/passwd", "rollout.npz/../result.json",
    "..", ".", "%00rollout.npz", "rollout.npz%00.txt",
]  # fmt: skip


def _raw_get(base_host: str, port: int, target: str, key: str) -> int:
    """A request line sent byte for byte (clients normalise `..`), the status code back."""
    with socket.create_connection((base_host, port), timeout=10) as s:
        req = f"GET {target} HTTP/1.1\r\nHost: {base_host}:{port}\r\nAuthorization: Bearer {key}"
        s.sendall((req + "\r\nConnection: close\r\n\r\n").encode())
        head = s.recv(200).decode("latin-1")
    return int(head.split(" ", 2)[1])


def test_path_traversal_on_artifact_and_viewer_routes_is_404(tmp_path: Path, small_spec_data):
    from tests.reliability.procs import served_http
    from tests.service.conftest import ALICE_KEY

    with served_http(tmp_path) as (host, port, factory):
        job = succeeded_job(factory, small_spec_data, owner="alice")
        assert _raw_get(host, port, f"/v1/jobs/{job}/artifacts/rollout.npz", ALICE_KEY) == 200
        targets = [
            f"{prefix}{t}"
            for prefix in (f"/v1/jobs/{job}/artifacts/", f"/v1/jobs/{job}/trajectory/",
                           f"/v1/jobs/{job}/report/", "/viewer/", f"/viewer/c/{job}/", "/")
            for t in TRAVERSAL
        ] + [f"/v1/jobs/{job}/{t}" for t in TRAVERSAL]  # fmt: skip
        codes = {t: _raw_get(host, port, t, ALICE_KEY) for t in targets}
        bad = {k: v for k, v in codes.items() if v != 404}
        assert not bad, bad
        # the recording route takes job ids: a traversal is a bad id (422) or no route (404)
        rec = {t: _raw_get(host, port, f"/v1/comparisons/{t}/recording", ALICE_KEY)
               for t in TRAVERSAL}  # fmt: skip
        assert all(v in (404, 422) for v in rec.values()), rec
