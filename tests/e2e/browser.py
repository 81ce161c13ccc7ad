"""Headless Chromium (Debian's, SwiftShader WebGL) driven by Playwright, and pixel checks."""

from __future__ import annotations

import io
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


def chromium_missing() -> str | None:
    """Why the browser test cannot run here, or None."""
    if not Path(CHROMIUM).exists():
        return f"{CHROMIUM} missing: apt-get install -y chromium (.ci/run does)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "python package playwright missing (dev extras)"
    return None


@contextmanager
def chromium_page(user_data_dir: Path) -> Iterator[Any]:
    """A page of a fresh persistent context (its own --user-data-dir), 1280×800."""
    from playwright.sync_api import sync_playwright

    if user_data_dir.exists():
        shutil.rmtree(user_data_dir)
    with sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            str(user_data_dir),
            executable_path=CHROMIUM,
            headless=True,
            args=CHROMIUM_ARGS,
            viewport={"width": 1024, "height": 700},
        )
        try:
            page = ctx.new_page()
            page.set_default_timeout(60_000)
            yield page
        finally:
            ctx.close()


def pixel_stats(png: bytes, box: tuple[int, int, int, int] | None = None) -> dict[str, float]:
    """Spread and distinct colours of a screenshot (optionally a (x0, y0, x1, y1) region)."""
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
    if box is not None:
        x0, y0, x1, y1 = box
        img = img[y0:y1, x0:x1]
    flat = img.reshape(-1, 3)
    colours = np.unique(flat // 8, axis=0).shape[0]  # 5-bit bins, so AA noise counts little
    return {"std": float(flat.std()), "colours": float(colours), "pixels": float(len(flat))}
