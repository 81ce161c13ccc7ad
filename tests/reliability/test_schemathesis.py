"""schemathesis against the app's own OpenAPI, in-process (ASGI), over every operation:
positive and negative generated cases, >= 500 in total; no 5xx, no status code, content type,
header or body that the document does not declare, and schema-invalid input refused (4xx).

Not checked: positive_data_acceptance (cross-field rules of the spec, e.g. "exactly one of
mass_kg or density_kg_m3", cannot be written in JSON Schema, so schema-valid specs get 422)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis import GenerationMode, checks

from service.app import _startup, create_app
from tests.reliability.seed import succeeded_job
from tests.service.conftest import ALICE_KEY, make_settings

pytestmark = [pytest.mark.timeout(600)]
CASES_PER_OP_MODE = 30  # x 2 modes x 15 operations (some have no negative cases) >= 500
CHECKS = [
    checks.not_a_server_error,
    checks.status_code_conformance,
    checks.content_type_conformance,
    checks.response_headers_conformance,
    checks.response_schema_conformance,
    checks.negative_data_rejection,
]


@pytest.fixture(scope="module")
def schema_and_app(tmp_path_factory: pytest.TempPathFactory, small_spec_data: dict):
    tmp: Path = tmp_path_factory.mktemp("st")
    # a small queue cap so generated submissions also reach the 429 path
    s = make_settings(tmp, max_queued_per_owner=5)
    app = create_app(s)
    app.state.svc = _startup(s)  # what the lifespan does (no workers, no reaper task)
    job_id = succeeded_job(app.state.svc.factory, small_spec_data, owner="alice")
    yield schemathesis.openapi.from_asgi("/openapi.json", app), job_id
    app.state.svc.engine.dispose()


def _run(op, mode: GenerationMode, job_id: str | None, seen: Counter) -> None:
    path_params = {"job_id": job_id} if job_id and "{job_id}" in op.path else None
    strategy = op.as_strategy(generation_mode=mode, path_parameters=path_params)

    @settings(
        max_examples=CASES_PER_OP_MODE,
        deadline=None,
        suppress_health_check=list(HealthCheck),
        database=None,
        derandomize=True,
    )
    @given(case=strategy)
    def run(case) -> None:
        seen[(op.method.upper(), op.path)] += 1
        headers = {"Authorization": f"Bearer {ALICE_KEY}", **(case.headers or {})}
        resp = case.call(headers=headers)
        use = CHECKS
        if op.path == "/readyz":  # 503 "not ready" (no worker here) is its documented answer
            assert resp.status_code in (200, 503)
            use = CHECKS[1:]
        else:
            assert resp.status_code < 500, (case.method, case.formatted_path, resp.text[:500])
        case.validate_response(resp, checks=use, headers=headers)

    try:
        run()
    except Unsatisfiable:
        # nothing to make invalid (no parameters, e.g. /healthz): no negative cases exist
        assert mode is GenerationMode.NEGATIVE, (op.method, op.path)


def test_every_operation_conforms(schema_and_app) -> None:
    schema, job_id = schema_and_app
    ops = [r.ok() for r in schema.get_all_operations()]
    assert len(ops) >= 11, [(o.method, o.path) for o in ops]
    seen: Counter = Counter()
    for op in ops:
        for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):
            # half of the id-based cases use the stored job (200/409 paths), half random ids
            use_job = job_id if mode is GenerationMode.POSITIVE else None
            _run(op, mode, use_job, seen)
    total = sum(seen.values())
    assert total >= 500, (total, seen)
    assert all(seen[(o.method.upper(), o.path)] > 0 for o in ops), seen
