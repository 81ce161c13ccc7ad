"""RFC 9457 problem+json errors and the exception handlers that never echo raw input."""

from __future__ import annotations

import json
import logging
import math
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import DBAPIError
from sqlalchemy.exc import TimeoutError as PoolTimeout
from starlette.exceptions import HTTPException as StarletteHTTPException

from service.schemas import Problem

log = logging.getLogger("exechoi.service")
PROBLEM = "application/problem+json"
TITLES = {
    400: "Bad request",
    401: "Unauthorized",
    404: "Not found",
    405: "Method not allowed",
    409: "Conflict",
    413: "Request body too large",
    415: "Unsupported media type",
    422: "Unprocessable content",
    429: "Too many requests",
    500: "Internal server error",
    503: "Service unavailable",
}


class ApiError(Exception):
    """An error that becomes a problem+json response."""

    def __init__(
        self,
        status: int,
        detail: str,
        *,
        errors: list[tuple[str, str]] | None = None,
        headers: dict[str, str] | None = None,
        type_: str = "about:blank",
    ):
        super().__init__(detail)
        self.status, self.detail, self.errors = status, detail, errors
        self.headers, self.type_ = headers or {}, type_


def problem_response(
    status: int,
    detail: str | None,
    *,
    instance: str | None = None,
    errors: list[tuple[str, str]] | None = None,
    headers: dict[str, str] | None = None,
    type_: str = "about:blank",
) -> JSONResponse:
    p = Problem(
        type=type_,
        title=TITLES.get(status, "Error"),
        status=status,
        detail=detail,
        instance=instance,
        errors=[{"field": f, "message": m} for f, m in errors] if errors else None,  # type: ignore[misc]
    )
    return JSONResponse(
        p.model_dump(exclude_none=True), status_code=status, media_type=PROBLEM, headers=headers
    )


def spec_lines_to_errors(lines: list[str], prefix: str = "") -> list[tuple[str, str]]:
    """'path: message' lines (core.spec.format_errors) -> (field, message) pairs."""
    out = []
    for line in lines:
        path, sep, msg = line.partition(": ")
        field = path if sep else "(spec)"
        out.append(
            (
                f"{prefix}{field}" if field != "(spec)" else prefix.rstrip(".") or field,
                msg if sep else line,
            )
        )
    return out


def _safe(value: Any) -> str:
    """A short JSON rendering of an input value that never fails on NaN/Inf or odd types."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    try:
        return json.dumps(value, default=str, allow_nan=True)[:60]
    except (TypeError, ValueError):
        return "<unprintable>"


def validation_errors(
    errs: list[dict[str, Any]], skip_first: bool = False
) -> list[tuple[str, str]]:
    out = []
    for e in errs:
        loc = list(e.get("loc", ()))
        if skip_first and loc and loc[0] in ("body", "query", "path", "header"):
            loc = loc[1:]
        field = ".".join(str(p) for p in loc) or "(body)"
        msg = str(e.get("msg", "invalid")).lower()
        if "input" in e and e.get("type") not in ("missing", "extra_forbidden"):
            msg += f" (got {_safe(e['input'])})"
        out.append((field, msg))
    return out


def install_handlers(app: FastAPI) -> None:
    @app.exception_handler(ApiError)
    async def _api(request: Request, exc: ApiError) -> JSONResponse:
        return problem_response(
            exc.status,
            exc.detail,
            instance=request.url.path,
            errors=exc.errors,
            headers=exc.headers,
            type_=exc.type_,
        )

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        return problem_response(
            exc.status_code,
            str(exc.detail),
            instance=request.url.path,
            headers=dict(exc.headers or {}),
        )

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
        errs = validation_errors(list(exc.errors()), skip_first=True)
        detail = "; ".join(f"{f}: {m}" for f, m in errs)
        return problem_response(422, detail, instance=request.url.path, errors=errs)

    @app.exception_handler(DBAPIError)
    @app.exception_handler(PoolTimeout)
    async def _database(request: Request, exc: Exception) -> JSONResponse:
        # A terminated connection (invalidated; the pool reconnects on the next checkout),
        # a locked SQLite file past its busy timeout or an exhausted pool: retry, not a 500.
        log.warning("database unavailable on %s: %s", request.url.path, str(exc)[:200])
        retry_s = str(getattr(request.app.state, "retry_after_s", 2))
        return problem_response(
            503,
            "database temporarily unavailable (busy or reconnecting); retry",
            instance=request.url.path,
            headers={"Retry-After": retry_s},
        )

    @app.exception_handler(Exception)
    async def _unhandled(request: Request, exc: Exception) -> JSONResponse:
        log.exception("unhandled error on %s", request.url.path)
        return problem_response(
            500, "internal error (see the server log)", instance=request.url.path
        )


def problem_responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI `responses` entries for the given problem status codes."""
    return {
        c: {"model": Problem, "description": TITLES.get(c, "Error"), "content": {PROBLEM: {}}}
        for c in codes
    }
