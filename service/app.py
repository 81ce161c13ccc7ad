"""FastAPI application factory: settings, typed lifespan (migrations, keys, workers), routes."""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import AsyncIterator
from typing import Any

import anyio
from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

from service import db
from service.auth import install_key
from service.deps import ServiceState
from service.errors import install_handlers, problem_response
from service.queue import reap
from service.schemas import JobCreate
from service.settings import Settings

log = logging.getLogger("exechoi.service")
BODY_METHODS = {"POST", "PUT", "PATCH"}
STATUS_READ_THREADS = 4


class BodyLimit:
    """Pure ASGI middleware: buffer request bodies up to max_bytes, else 413 problem+json."""

    def __init__(self, app: Any, max_bytes: int):
        self.app, self.max_bytes = app, max_bytes

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http" or scope.get("method") not in BODY_METHODS:
            return await self.app(scope, receive, send)
        headers = dict(scope.get("headers") or [])
        declared = headers.get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.max_bytes:
            return await self._too_large(scope, receive, send)
        chunks, total, more = [], 0, True
        while more:
            msg = await receive()
            if msg["type"] == "http.disconnect":
                return None
            chunk = msg.get("body", b"")
            total += len(chunk)
            if total > self.max_bytes:
                return await self._too_large(scope, receive, send)
            chunks.append(chunk)
            more = msg.get("more_body", False)
        body, sent = b"".join(chunks), False

        async def replay() -> Any:
            nonlocal sent
            if not sent:
                sent = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        return await self.app(scope, replay, send)

    async def _too_large(self, scope: Any, receive: Any, send: Any) -> None:
        resp = problem_response(
            413, f"request body exceeds {self.max_bytes} bytes", instance=scope.get("path")
        )
        await resp(scope, receive, send)


def _startup(settings: Settings) -> ServiceState:
    """Blocking start-up work: migrations, engine, bootstrap API keys."""
    url = settings.db_url()
    if settings.run_migrations:
        db.upgrade(url)
    engine = db.make_engine(url, busy_timeout_s=settings.db_busy_timeout_s)
    factory = db.session_factory(engine)
    keys = settings.bootstrap_keys()
    if keys:
        with factory() as s, s.begin():
            for owner, key in keys:
                install_key(s, owner, key)
    reader = db.read_session_factory(engine)
    single = db.single_read_engine(engine, pool_size=STATUS_READ_THREADS)
    return ServiceState(
        settings=settings, engine=engine, factory=factory, reader=reader, single=single
    )


async def _reaper(state: ServiceState) -> None:
    while True:
        await asyncio.sleep(state.settings.reaper_interval_s)
        try:
            await anyio.to_thread.run_sync(reap, state.factory)
            if state.local is not None:
                state.local.restart_dead()
        except Exception:
            log.exception("reaper pass failed")


def _openapi(app: FastAPI) -> dict[str, Any]:
    """The generated document plus JobCreate (the create_job body, read raw by the route so
    the spec's own parser reports errors) and its nested spec models as components."""
    if app.openapi_schema:
        return app.openapi_schema
    doc = get_openapi(
        title=app.title, version=app.version, routes=app.routes, description=app.description
    )
    schema = JobCreate.model_json_schema(ref_template="#/components/schemas/{model}")
    comps = doc.setdefault("components", {}).setdefault("schemas", {})
    comps.update(schema.pop("$defs", {}))
    comps["JobCreate"] = schema
    _problem_content(doc)
    app.openapi_schema = doc
    return doc


def _problem_content(doc: dict[str, Any]) -> None:
    """Error responses are application/problem+json only (FastAPI also lists application/json
    for a response `model`)."""
    for path in doc.get("paths", {}).values():
        for op in path.values():
            for resp in op.get("responses", {}).values():
                content = resp.get("content", {})
                if "application/problem+json" in content and "application/json" in content:
                    content["application/problem+json"] = content.pop("application/json")


def create_app(settings: Settings | None = None) -> FastAPI:
    """The service app; settings default to the EXECHOI_ environment."""
    settings = settings or Settings()

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        state = await anyio.to_thread.run_sync(_startup, settings)
        # status reads hold a pooled connection each: a few threads serve hundreds per second
        # (2 cores); more would only contend for the GIL and overflow the pool
        state.read_limiter = anyio.CapacityLimiter(STATUS_READ_THREADS)
        if settings.workers > 0:
            from service.worker import LocalWorkers

            state.local = LocalWorkers(
                settings.db_url(),
                settings.workers,
                lease_s=settings.lease_s,
                poll_s=settings.worker_poll_s,
                reaper_interval_s=settings.reaper_interval_s,
                job_timeout_s=settings.job_timeout_s,
                executor=settings.executor,
            )
        app.state.svc = state
        reaper = asyncio.create_task(_reaper(state))
        try:
            yield
        finally:
            reaper.cancel()
            if state.local is not None:
                await anyio.to_thread.run_sync(state.local.stop)
            if state.single is not None:
                db.dispose_single_read(state.single)
            state.engine.dispose()

    app = FastAPI(
        title="ExecHOI Planner",
        version="1.0.0",
        description="Ergonomics what-if planning jobs: submit a variant spec, follow progress, "
        "read executability and ergonomics results, compare variants.",
        lifespan=lifespan,
        # FastAPI's native OpenTelemetry wrapper ran on every request although nothing is
        # configured (it takes the logs API's deferred provider for a configured one): it
        # now runs only when a tracer or meter provider is actually set up
        telemetry={"logs": False},
    )
    install_handlers(app)
    app.state.retry_after_s = settings.retry_after_s
    from service import pages
    from service.routes import health, jobs, results

    app.include_router(health.router)
    app.include_router(jobs.router)
    app.include_router(results.router)
    app.include_router(pages.router)
    from service import viewer_routes  # planner_ui: /viewer, recordings, live job list

    app.include_router(viewer_routes.router)
    app.openapi = lambda: _openapi(app)  # type: ignore[method-assign]
    app.add_middleware(BodyLimit, max_bytes=settings.max_body_bytes)
    return app
