"""The planner's UI in a real browser: front page (live job list, compare), the live 3D
comparison of two finished jobs run by the real core.runner (draft-only, H = 140), a timeline
scrub, a non-blank screenshot, and the exported .viser recording in viser's static client.

Skipped only when core.runner does not exist yet or Chromium/Playwright are not installed."""

from __future__ import annotations

import importlib.util
import time
import uuid
from pathlib import Path
from typing import Any

import pytest

from service.models import ResultRow
from tests.e2e import flow
from tests.e2e.browser import chromium_missing, chromium_page
from tests.planner_ui.harness import run_queued_with_runner, running_service, submit_job
from tests.service.conftest import ALICE_KEY

pytestmark = [pytest.mark.timeout(600), pytest.mark.slow]
SHOTS = Path(__file__).resolve().parents[2] / ".test_artifacts" / "e2e"


@pytest.fixture(scope="module")
def service_with_runner_jobs(tmp_path_factory, small_spec_data: dict) -> Any:
    if importlib.util.find_spec("core.runner") is None:
        pytest.skip("core.runner does not exist yet: the browser test needs real finished jobs")
    why = chromium_missing()
    if why:
        pytest.skip(why)
    tmp = tmp_path_factory.mktemp("e2e_viewer")
    with running_service(tmp) as (base, app):
        # The cheapest real run (as tests/service/test_e2e_runner.py): draft-only at the
        # coarsest step; the drafter needs >= 8.3 s for this task: H = 140 (9.3 s), dt = 1/15 s.
        base_spec = {**small_spec_data}
        base_spec["execution"] = {
            **small_spec_data["execution"], "dt_s": 1 / 15, "horizon": 140, "iterations": 0,
        }  # fmt: skip
        for mass_kg in (10.0, 20.0):  # same shapes, so the second job reuses the compile
            spec = {**base_spec, "name": f"box {mass_kg:.0f} kg"}
            spec["object"] = {**spec["object"], "mass_kg": mass_kg}
            submit_job(base, ALICE_KEY, spec, method="draft-only")
        ids = run_queued_with_runner(app.state.svc.factory, 2)
        jobs = []
        with app.state.svc.factory() as s:
            for jid in ids:
                row = s.get(ResultRow, uuid.UUID(jid))
                jobs.append({"id": jid, "metrics": {**row.metrics, **row.ergonomics}})
        yield base, app, jobs, base_spec


def test_browser_front_page_viewer_scrub_and_recording(service_with_runner_jobs, tmp_path) -> None:
    base, app, jobs, spec = service_with_runner_jobs
    SHOTS.mkdir(parents=True, exist_ok=True)
    ids = [j["id"] for j in jobs]
    t0 = time.monotonic()
    with chromium_page(tmp_path / "chromium-profile") as page:
        url = flow.sign_in_and_pick(
            page, base, ALICE_KEY, ids, lambda: submit_job(base, ALICE_KEY, spec, "draft-only")
        )
        cid = flow.cid_of(url)
        assert sorted(cid.split(",")) == sorted(ids)
        flow.check_table(flow.metric_table(page), jobs)  # both variants' metrics in the panel
        live = app.state.viewer_registry.get(cid)
        assert live is not None and live.connections >= 1
        frame, _ = flow.scrub(page, live)
        assert frame == live.gui.view.n_frames - 1 > 0
        page.wait_for_timeout(1000)
        stats = flow.screenshot_not_blank(page, SHOTS / "viewer.png")
        rec = flow.play_recording(page, base, cid, SHOTS / "recording.png")
    print(f"browser walk {time.monotonic() - t0:.1f} s; viewer {stats}; recording {rec}")
