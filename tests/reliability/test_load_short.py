"""A short version of bench/bench_load.py (3 s of schedule): 200 status reads/s against a real
uvicorn server on loopback with queued jobs -> 0 errors (timing is the bench's job, not a test's);
submissions beyond the per-owner cap get 429 and every job that got a 202 is still stored."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from bench.bench_load import KEY_A, KEY_B, cap_check, start_server, status_load, submit

pytestmark = pytest.mark.timeout(180)


def test_status_reads_at_200_per_s_zero_errors_and_cap(tmp_path: Path, small_spec_data) -> None:
    cap = 4
    env = {"EXECHOI_MAX_QUEUED_PER_OWNER": str(cap)}
    with start_server(tmp_path, None, 0, env) as (base, _):
        jobs = [submit(base, KEY_A, small_spec_data, f"load {i}").json()["id"] for i in range(3)]
        res = asyncio.run(status_load(base, KEY_A, jobs, rate_hz=200, duration_s=3))
        assert res["requests"] == 600 and res["errors"] == 0, res
        c = cap_check(base, KEY_B, small_spec_data, cap, extra=3)
        assert c["accepted_202"] == cap and c["refused_429"] == 3 and not c["other"], c
        assert c["missing_after"] == 0 and c["listed"] == cap, c
