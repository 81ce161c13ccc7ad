"""serve's local workers: spawned (never forked) processes that register and are restarted."""

from __future__ import annotations

import asyncio
import time

import pytest

from tests.service.conftest import make_settings

pytestmark = pytest.mark.timeout(120)


async def _wait_for(pred, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not await pred():
        assert time.monotonic() < deadline, "condition not reached in time"
        await asyncio.sleep(0.2)


async def test_local_workers_are_spawned_register_and_restart(tmp_path) -> None:
    import httpx

    from service.app import create_app

    app = create_app(make_settings(tmp_path, workers=1, reaper_interval_s=0.5))
    async with app.router.lifespan_context(app):
        local = app.state.svc.local
        assert local.ctx.get_start_method() == "spawn"
        first = local.procs[0]
        async with httpx.AsyncClient(
            transport=httpx.ASGITransport(app=app), base_url="http://t"
        ) as c:

            async def registered(n: int):
                async def check() -> bool:
                    r = await c.get("/readyz")
                    return r.json()["checks"].get("workers_seen", 0) >= n

                return check

            await _wait_for(await registered(1))
            checks = (await c.get("/readyz")).json()["checks"]
            assert checks["local_workers_running"] == 1
            first.terminate()  # the process this test's app started
            first.join(timeout=10)

            async def replaced() -> bool:
                return local.procs[0] is not first and local.procs[0].is_alive()

            await _wait_for(replaced, 30)  # the lifespan's supervisor pass restarted it
            await _wait_for(await registered(2))  # the new process registered itself
    assert not any(p.is_alive() for p in local.procs)  # stopped with the app
