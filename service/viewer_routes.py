"""Viewer routes: viser's client, the websocket relay to in-process viser servers, recordings.

One origin: the browser loads `/viewer/c/<job ids>/` and viser's client then opens a websocket
to the same path without the slash, `/viewer/c/<job ids>`; this route checks the Origin header
(same host only, or EXECHOI_VIEWER_ORIGINS) and the API key, then relays frames both ways to
the comparison's viser server on 127.0.0.1 (ephemeral port). Browsers cannot set headers on a
websocket, so the key travels in the HttpOnly, SameSite=Strict cookie `exechoi_key`, set by
`POST /ui/session` (front page form) or by opening a viewer link once with `?key=<key>`.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import html
import logging
import os
import time
from typing import Annotated, Any, Literal
from urllib.parse import parse_qs, urlsplit

import anyio
from fastapi import APIRouter, Query, Request, WebSocket
from fastapi.responses import HTMLResponse, RedirectResponse, Response

from service.deps import StateDep
from service.errors import ApiError, problem_responses
from service.viewer_data import (
    KEY_COOKIE,
    finished_jobs,
    key_from,
    load_variant,
    owner_for,
    parse_comparison_id,
)

log = logging.getLogger("exechoi.viewer")
router = APIRouter()
COOKIE_MAX_AGE_S = 8 * 3600


def registry(app: Any) -> Any:
    """The app's live comparisons (created on first use, so the API alone never loads them)."""
    reg = getattr(app.state, "viewer_registry", None)
    if reg is None:
        from planner_ui.live import LiveRegistry

        reg = app.state.viewer_registry = LiveRegistry()
    return reg


@functools.cache
def _client_html() -> str:
    from planner_ui.recording import CLIENT_HTML

    return CLIENT_HTML.read_text(encoding="utf-8")


def _set_key_cookie(resp: Response, key: str, secure: bool) -> None:
    resp.set_cookie(
        KEY_COOKIE, key, max_age=COOKIE_MAX_AGE_S, httponly=True, samesite="strict",
        secure=secure, path="/",
    )  # fmt: skip


def _login_page(next_path: str, message: str, status: int = 401) -> HTMLResponse:
    return HTMLResponse(
        "<!doctype html><meta charset='utf-8'><title>ExecHOI viewer: sign in</title>"
        f"<p>{html.escape(message)}</p><form method='post' action='/ui/session'>"
        f"<input type='hidden' name='next' value='{html.escape(next_path)}'>"
        "<label>API key <input name='api_key' type='password' size='50'></label> "
        "<button>Open</button></form>",
        status_code=status,
    )


def _load(state: Any, key: str | None, cid: str) -> tuple[Any, list, list]:
    """(owner, [(VariantData, version)], picker jobs) — blocking DB work, run in a thread."""
    ids = parse_comparison_id(cid)
    with state.factory() as s:
        owner = owner_for(s, key)
        if owner is None:
            raise ApiError(401, "missing or invalid API key (cookie exechoi_key, or ?key=)")
        variants = [load_variant(s, owner, i) for i in ids]
        return owner, variants, finished_jobs(s, owner)


def _open_live(state: Any, app: Any, key: str | None, cid: str) -> Any:
    owner, variants, picker = _load(state, key, cid)
    live = registry(app).get(cid)
    if live is not None and live.owner != owner.name:
        raise ApiError(404, "comparison not found")
    return registry(app).open(
        cid, owner.name, variants, picker_jobs=picker,
        recording_url=f"/v1/comparisons/{cid}/recording",
    )  # fmt: skip


@router.get("/viewer/", response_class=HTMLResponse, include_in_schema=False)
def viewer_client() -> HTMLResponse:
    """viser's shipped client; with `?playbackPath=<url>` it plays a .viser recording."""
    return HTMLResponse(_client_html())


@router.get("/viewer/c/{cid}/", response_class=HTMLResponse, include_in_schema=False)
async def viewer_page(cid: str, request: Request, state: StateDep) -> Response:
    """The live comparison page (the client connects back to /viewer/c/<cid>)."""
    key = key_from(request)
    try:
        await anyio.to_thread.run_sync(_load, state, key, cid)
    except ApiError as exc:
        if exc.status == 401:
            return _login_page(request.url.path, "Enter your API key to open this comparison.")
        return HTMLResponse(f"<p>{html.escape(exc.detail)}</p>", status_code=exc.status)
    if "key" in request.query_params:  # swap the link's key for the cookie, drop it from the URL
        resp = RedirectResponse(request.url.path, status_code=303)
        _set_key_cookie(resp, key or "", request.url.scheme == "https")
        return resp
    # Start building the scene now so the websocket finds it ready.
    loop = asyncio.get_running_loop()
    loop.run_in_executor(None, _warm, state, request.app, key, cid)
    return HTMLResponse(_client_html(), headers={"Cache-Control": "no-store"})


def _warm(state: Any, app: Any, key: str | None, cid: str) -> None:
    try:
        _open_live(state, app, key, cid)
    except Exception:
        log.exception("could not open comparison %s", cid)


def allowed_origin(origin: str | None, host: str | None) -> bool:
    """Same-origin websockets only (Origin host:port == Host), plus EXECHOI_VIEWER_ORIGINS."""
    if not origin or not host:
        return False
    extra = {o.strip() for o in os.environ.get("EXECHOI_VIEWER_ORIGINS", "").split(",")}
    return urlsplit(origin).netloc == host or origin in extra


@router.websocket("/viewer/c/{cid}")
async def viewer_socket(websocket: WebSocket, cid: str) -> None:
    """Relay between the browser and the comparison's loopback viser server."""
    if not allowed_origin(websocket.headers.get("origin"), websocket.headers.get("host")):
        await websocket.close(code=1008, reason="origin not allowed")
        return
    state = websocket.app.state.svc
    try:
        live = await anyio.to_thread.run_sync(
            _open_live, state, websocket.app, key_from(websocket), cid
        )
    except ApiError as exc:
        await websocket.close(code=1008, reason=exc.detail[:120])
        return
    await relay(websocket, live)


async def relay(websocket: WebSocket, live: Any) -> None:
    import websockets.asyncio.client as wsc

    offered = websocket.scope.get("subprotocols") or []
    proto = next((p for p in offered if p.startswith("viser-v")), None)
    upstream_url = f"ws://127.0.0.1:{live.port}"
    async with wsc.connect(
        upstream_url, subprotocols=[proto] if proto else None, max_size=None,
        compression=None, open_timeout=15,
    ) as up:  # fmt: skip
        await websocket.accept(subprotocol=proto)
        live.connections += 1
        try:
            await _pump(websocket, up)
        finally:
            live.connections -= 1
            live.last_used = time.monotonic()


async def _pump(websocket: WebSocket, up: Any) -> None:
    async def to_upstream() -> None:
        while True:
            msg = await websocket.receive()
            if msg["type"] == "websocket.disconnect":
                return
            data = msg.get("bytes")
            await up.send(data if data is not None else msg.get("text", ""))

    async def to_browser() -> None:
        async for data in up:
            if isinstance(data, bytes):
                await websocket.send_bytes(data)
            else:
                await websocket.send_text(data)

    tasks = [asyncio.create_task(to_upstream()), asyncio.create_task(to_browser())]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for t in tasks:
            t.cancel()
        for t in tasks:
            with contextlib.suppress(BaseException):
                await t
        with contextlib.suppress(Exception):
            await websocket.close()


SignalName = Literal["none", "slip", "effort", "penetration", "reba"]


def _record(state: Any, app: Any, key: str | None, cid: str, layout: str, signal: str) -> bytes:
    from planner_ui.recording import record

    _, variants, _ = _load(state, key, cid)
    scenes = [registry(app).scenes.get(v, ver) for v, ver in variants]
    return record(scenes, layout=layout, signal=None if signal == "none" else signal)  # type: ignore[arg-type]


@router.get(
    "/v1/comparisons/{cid}/recording",
    operation_id="get_comparison_recording",
    tags=["comparisons"],
    responses={
        200: {
            "description": "The comparison played once: a .viser recording (playable at "
            "/viewer/?playbackPath=<this url>) or a self-contained HTML player",
            "content": {"application/octet-stream": {}, "text/html": {}},
        },
        **problem_responses(401, 404, 409, 422),
    },
)
async def get_comparison_recording(
    cid: str,
    request: Request,
    state: StateDep,
    format: Annotated[Literal["viser", "html"], Query(description="viser or html")] = "viser",
    layout: Annotated[Literal["lanes", "ghost"], Query()] = "lanes",
    signal: Annotated[SignalName, Query(description="segment colouring")] = "effort",
) -> Response:
    """`cid` is the comma-separated job ids of the comparison (1–6 succeeded jobs)."""
    key = key_from(request)
    data = await anyio.to_thread.run_sync(_record, state, request.app, key, cid, layout, signal)
    if format == "html":
        from planner_ui.recording import embed_html

        return HTMLResponse(
            embed_html(data),
            headers={"Content-Disposition": 'attachment; filename="comparison.html"'},
        )
    return Response(
        data,
        media_type="application/octet-stream",
        headers={"Content-Disposition": 'attachment; filename="comparison.viser"'},
    )


@router.post("/ui/session", include_in_schema=False)
async def ui_session(request: Request, state: StateDep) -> Response:
    """Check a key (form fields api_key, next) and keep it in the HttpOnly cookie that the
    viewer's websocket and the front page's event stream send."""
    form = parse_qs((await request.body()).decode("utf-8", "replace"), max_num_fields=4)
    api_key = (form.get("api_key") or [""])[0][:500]
    next = (form.get("next") or ["/"])[0][:2000]

    def _check() -> bool:
        with state.factory() as s:
            return owner_for(s, api_key.strip()) is not None

    target = next if next.startswith("/") and not next.startswith("//") else "/"
    if not await anyio.to_thread.run_sync(_check):
        return _login_page(target, "That API key is not valid.")
    resp = RedirectResponse(target, status_code=303)
    _set_key_cookie(resp, api_key.strip(), request.url.scheme == "https")
    return resp


@router.post("/ui/logout", include_in_schema=False)
def ui_logout() -> Response:
    resp = RedirectResponse("/", status_code=303)
    resp.delete_cookie(KEY_COOKIE, path="/")
    return resp


def _include_pages() -> None:
    from service.viewer_pages import router as pages_router

    router.include_router(pages_router)


_include_pages()  # the front page's live job list rides on the same include in service/app.py
