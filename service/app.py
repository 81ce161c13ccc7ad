"""FastAPI application factory (placeholder front page until the service issue lands)."""

from __future__ import annotations

from fastapi import FastAPI
from fastapi.responses import HTMLResponse


def create_app() -> FastAPI:
    app = FastAPI(title="ExecHOI Planner")

    @app.get("/healthz")
    def healthz() -> dict[str, str]:
        return {"status": "ok"}

    @app.get("/", response_class=HTMLResponse)
    def index() -> str:
        return "<h1>ExecHOI Planner</h1><p>The planning API is being built.</p>"

    return app
