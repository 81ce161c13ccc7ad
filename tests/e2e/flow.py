"""The browser walk of the planner's UI: front page, live comparison, recording playback."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from tests.e2e.browser import pixel_stats

TABLE_JS = """() => [...document.querySelectorAll('table.metrics tr')].map(
  r => [...r.children].map(c => c.textContent.trim()))"""


def sign_in_and_pick(page: Any, base: str, key: str, ids: list[str], submit_one: Any) -> str:
    """Sign in on the front page, see a newly submitted job appear live (SSE), tick the given
    finished jobs and open their comparison; returns the viewer URL."""
    page.goto(f"{base}/")
    page.fill("input[name=api_key]", key)
    page.click("form[action='/ui/session'] button")
    page.wait_for_selector("text=Signed in as")
    for jid in ids:
        page.wait_for_selector(f"#myjobs tr[data-id='{jid}'] td.succeeded")
    new_id = submit_one()  # appears without a reload: pushed by /ui/jobs/events
    page.wait_for_selector(f"#myjobs tr[data-id='{new_id}']", timeout=30_000)
    for jid in ids:
        page.check(f"#myjobs input.pick[value='{jid}']")
    page.click("#compare")
    page.wait_for_url("**/viewer/c/**")
    return page.url


def metric_table(page: Any) -> list[list[str]]:
    page.wait_for_selector("table.metrics", timeout=90_000)
    return page.evaluate(TABLE_JS)


def check_table(table: list[list[str]], jobs: list[dict[str, Any]]) -> None:
    """Header names every job; SR and REBA cells hold each job's stored values."""
    head = table[0]
    rows = {r[0]: r[1:] for r in table[1:]}
    for j in jobs:
        short = j["id"].replace("-", "")[:8]
        cols = [c for c, h in enumerate(head[1:]) if short in h]
        assert len(cols) == 1, (short, head)
        i = cols[0]
        success = j["metrics"].get("phys/success")
        if isinstance(success, bool) and "phys/success_rate" not in j["metrics"]:
            assert rows["SR / executable"][i].startswith("yes" if success else "no"), rows
        reba = j["metrics"].get("ergo/reba_peak")
        if isinstance(reba, int | float):
            assert rows["REBA peak [-]"][i].startswith(f"{reba:.3g}"), (reba, rows)
        need = j["metrics"].get("ergo/required_strength_sustained_peak")
        if isinstance(need, int | float):
            assert rows["strength needed, held [× 50th pct]"][i].startswith(f"{need:.3g}"), rows


def scrub(page: Any, live: Any) -> tuple[int, str]:
    """Drag the Frame slider to its end with the keyboard; the server's frame follows."""
    slider = page.get_by_role("slider").first
    slider.focus()
    slider.press("End")
    view = live.gui.view
    deadline = time.monotonic() + 30
    while view.frame != view.n_frames - 1:
        assert time.monotonic() < deadline, f"frame stayed at {view.frame} of {view.n_frames}"
        time.sleep(0.05)
    end_s = f"t = {(view.n_frames - 1) * view.dt_s:.2f} s of"
    page.wait_for_selector(f"text={end_s}", timeout=30_000)  # the panel shows the new time
    return view.frame, end_s


def screenshot_not_blank(page: Any, path: Path, min_colours: int = 40) -> dict[str, float]:
    """Save a screenshot; the 3D viewport (left of the control panel) must hold an image."""
    png = page.screenshot(path=str(path))
    vp = page.viewport_size
    stats = pixel_stats(png, (0, 0, int(vp["width"] * 0.6), vp["height"]))
    assert stats["std"] > 10.0 and stats["colours"] >= min_colours, stats
    return stats


def play_recording(page: Any, base: str, cid: str, path: Path) -> dict[str, float]:
    """viser's static client plays the exported .viser (fetched with the session cookie)."""
    page.goto(f"{base}/viewer/?playbackPath=/v1/comparisons/{cid}/recording")
    page.wait_for_selector("canvas", timeout=60_000)
    page.wait_for_timeout(4000)  # decode + first frames
    return screenshot_not_blank(page, path, min_colours=20)


def cid_of(url: str) -> str:
    return url.split("/viewer/c/", 1)[1].split("?")[0].strip("/")
