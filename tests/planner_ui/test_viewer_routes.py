"""Viewer routes over real HTTP and websockets: key cookie, Origin check, relay, recordings.

The rollouts here are real-model kinematics (qpos_stand plus a smooth joint motion, see
planner_ui.synthetic) stored through the queue's real finish; no physics is stepped."""

from __future__ import annotations

import asyncio
from typing import Any

import httpx
import msgspec
import pytest
import zstandard
from websockets.asyncio.client import connect
from websockets.exceptions import InvalidStatus

from planner_ui.synthetic import sway_rollout
from tests.planner_ui.harness import finish_with_arrays, running_service, submit_job
from tests.service.conftest import ALICE_KEY, BOB_KEY

pytestmark = pytest.mark.timeout(300)
FRAMES = 13


@pytest.fixture(scope="module")
def service_with_jobs(tmp_path_factory, small_spec_data: dict, sim) -> Any:
    tmp = tmp_path_factory.mktemp("viewer")
    with running_service(tmp) as (base, app):
        ids = []
        for i, amp in enumerate((0.3, 0.7)):
            spec = {**small_spec_data, "name": f"sway {i}"}
            submit_job(base, ALICE_KEY, spec)
            metrics = {"phys/success": i == 0, "ergo/reba_peak": 4 + 2 * i, "phys/work_kj": 0.5}
            ids.append(
                finish_with_arrays(
                    app.state.svc.factory, sway_rollout(sim, FRAMES, amplitude_rad=amp), metrics
                )
            )
        yield base, app, ids


def _cid(ids: list[str]) -> str:
    return ",".join(ids)


def test_viewer_page_swaps_key_for_cookie(service_with_jobs) -> None:
    base, _, ids = service_with_jobs
    page = f"{base}/viewer/c/{_cid(ids)}/"
    r = httpx.get(page)
    assert r.status_code == 401 and "API key" in r.text
    r = httpx.get(page, params={"key": ALICE_KEY})
    assert r.status_code == 303 and r.headers["location"] == f"/viewer/c/{_cid(ids)}/"
    cookie = r.headers["set-cookie"]
    assert "exechoi_key=" in cookie and "HttpOnly" in cookie and "SameSite=strict" in cookie
    r = httpx.get(page, cookies={"exechoi_key": ALICE_KEY})
    assert r.status_code == 200 and "<title>Viser</title>" in r.text
    # bob does not own alice's jobs: indistinguishable from missing
    assert httpx.get(page, cookies={"exechoi_key": BOB_KEY}).status_code == 404
    bad = httpx.get(f"{base}/viewer/c/not-a-uuid/", cookies={"exechoi_key": ALICE_KEY})
    assert bad.status_code == 422 and "not a job id" in bad.text


async def _first_messages(url: str, headers: dict[str, str], n: int = 3) -> list[bytes]:
    async with connect(url, additional_headers=headers, subprotocols=["viser-v1.1.1"]) as ws:
        assert ws.subprotocol == "viser-v1.1.1"
        return [await asyncio.wait_for(ws.recv(), 60) for _ in range(n)]


def test_websocket_relay_checks_origin_and_key(service_with_jobs) -> None:
    base, app, ids = service_with_jobs
    url = base.replace("http://", "ws://") + f"/viewer/c/{_cid(ids)}"
    good = {"Origin": base, "Cookie": f"exechoi_key={ALICE_KEY}"}
    for headers in (
        {"Origin": "http://evil.example", "Cookie": f"exechoi_key={ALICE_KEY}"},
        {"Cookie": f"exechoi_key={ALICE_KEY}"},  # no Origin at all
        {"Origin": base},  # no key
        {"Origin": base, "Cookie": f"exechoi_key={BOB_KEY}"},
    ):
        with pytest.raises(InvalidStatus):
            asyncio.run(_first_messages(url, headers))
    msgs = asyncio.run(_first_messages(url, good))
    assert all(isinstance(m, bytes) and len(m) > 0 for m in msgs)
    live = app.state.viewer_registry.get(_cid(ids))
    assert live is not None and live.owner == "alice" and len(live.scenes) == 2


def _decode(recording: bytes) -> dict:
    inner_size = int.from_bytes(recording[:8], "little")
    inner = zstandard.ZstdDecompressor().decompress(recording[8:], max_output_size=inner_size)
    n = int.from_bytes(inner[:8], "little")
    return msgspec.msgpack.decode(inner[8 : 8 + n])


def test_recording_export_viser_and_html(service_with_jobs, sim) -> None:
    base, _, ids = service_with_jobs
    url = f"{base}/v1/comparisons/{_cid(ids)}/recording"
    assert httpx.get(url, timeout=60).status_code == 401
    r = httpx.get(url, headers={"X-API-Key": ALICE_KEY}, timeout=120)
    assert r.status_code == 200, r.text
    doc = _decode(r.content)
    # FRAMES frames at the spec's dt_s = 0.033333 s: FRAMES sleeps of one dt each
    assert doc["durationSeconds"] == pytest.approx(FRAMES * 0.033333, rel=1e-4)
    names = {m[1].get("name", "") for m in doc["messages"] if isinstance(m[1], dict)}
    for jid in ids:
        short = jid.replace("-", "")[:8]
        assert f"/variants/{short}/body/pelvis" in names
        assert f"/variants/{short}/goal/tolerance" in names
    # per-frame pose updates for the pelvis of each lane: one per frame after the first
    times = sorted({t for t, m in doc["messages"]})
    assert len(times) >= FRAMES - 1
    h = httpx.get(url, params={"format": "html"}, cookies={"exechoi_key": ALICE_KEY}, timeout=120)
    assert h.status_code == 200 and "window.__VISER_EMBED_DATA__=" in h.text
    assert h.headers["content-disposition"].endswith('comparison.html"')
