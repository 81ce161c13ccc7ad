"""HTTP handlers never import JAX: app import, start-up and requests leave jax unloaded."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

PROBE = r"""
import asyncio, sys, json, pathlib
import httpx
from service.app import create_app
from service.settings import Settings
from tests.service.conftest import KEYS, ALICE_KEY, EXAMPLES_SPEC

async def main():
    tmp = pathlib.Path(sys.argv[1])
    app = create_app(Settings(data_dir=tmp, database_url=f"sqlite:///{tmp/'nj.db'}",
                              api_keys=KEYS, workers=0))
    async with app.router.lifespan_context(app):
        t = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=t, base_url="http://t") as c:
            h = {"Authorization": f"Bearer {ALICE_KEY}"}
            for kind in ("execute", "eval", "sweep"):
                r = await c.post("/v1/jobs", json={"kind": kind, "spec": EXAMPLES_SPEC(),
                                 "options": {"grid": {"object.mass_kg": [5.0]}}}, headers=h)
                assert r.status_code in (202, 422), r.text
            assert (await c.get("/v1/jobs", headers=h)).status_code == 200
            assert (await c.get("/openapi.json")).status_code == 200
            assert (await c.get("/")).status_code == 200
            await c.get("/readyz")
    loaded = sorted(m for m in sys.modules if m == "jax" or m.startswith(("jax.", "jaxlib",
                    "mujoco", "core.runner")))
    print(json.dumps(loaded))

asyncio.run(main())
"""


def test_service_app_never_loads_jax(tmp_path: Path) -> None:
    root = Path(__file__).resolve().parents[2]
    r = subprocess.run(
        [sys.executable, "-c", PROBE, str(tmp_path)],
        capture_output=True,
        text=True,
        cwd=root,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.strip().splitlines()[-1] == "[]"  # no jax, jaxlib, mujoco, core.runner
