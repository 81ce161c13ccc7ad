"""Liveness and readiness probes."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import JSONResponse
from sqlalchemy import text

from service.deps import StateDep
from service.queue import live_workers
from service.schemas import Health

router = APIRouter(tags=["health"])


@router.get(
    "/healthz",
    operation_id="healthz",
    response_model=Health,
    responses={200: {"description": "The process is up"}},
)
def healthz() -> Health:
    return Health(status="ok")


@router.get(
    "/readyz",
    operation_id="readyz",
    response_model=Health,
    responses={
        200: {"description": "DB reachable and a worker alive"},
        503: {"model": Health, "description": "Not ready (DB or workers)"},
    },
)
def readyz(state: StateDep) -> Health | JSONResponse:
    checks: dict[str, object] = {}
    try:
        with state.factory() as s:
            s.execute(text("SELECT 1"))
            seen = live_workers(s, within_s=max(15.0, 3 * state.settings.reaper_interval_s))
            # a worker that could not import core.runner registers no kinds: not ready
            alive = [w for w in seen if (w.capabilities or {}).get("kinds")]
            checks["workers_seen"] = len(seen)
        checks["database"] = "ok"
        checks["workers_alive"] = len(alive)
    except Exception as exc:  # report, never raise: this is a probe
        checks["database"] = f"error: {type(exc).__name__}"
        checks["workers_alive"] = 0
    local = [p for p in state.workers if p.is_alive()]
    checks["local_workers_running"] = len(local)
    ok = checks["database"] == "ok" and checks["workers_alive"] > 0  # type: ignore[operator]
    body = Health(status="ok" if ok else "not ready", checks=checks)
    return body if ok else JSONResponse(body.model_dump(), status_code=503)
