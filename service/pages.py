"""The HTML front page: what the service is and the demo jobs (a UI engineer extends this)."""

from __future__ import annotations

import html

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse
from sqlalchemy import func, select

from service.deps import StateDep
from service.models import Job, Owner
from service.viewer_pages import jobs_panel_html

router = APIRouter(include_in_schema=False)
DEMO_OWNER = "demo"


def _row(j: Job) -> str:
    pct = f"{100 * j.progress_fraction:.0f}%"
    return (
        f"<tr><td><code>{j.id}</code></td><td>{html.escape(j.spec_name)}</td>"
        f"<td>{j.kind}</td><td>{j.method}</td><td class='{j.status}'>{j.status}</td>"
        f"<td>{pct}</td><td>{html.escape(j.failure_class or '')}</td></tr>"
    )


@router.get("/", response_class=HTMLResponse)
def index(state: StateDep, request: Request) -> str:
    """Counts of all jobs by status, and the public demo owner's jobs (others stay private)."""
    with state.factory() as s:
        counts = dict(s.execute(select(Job.status, func.count()).group_by(Job.status)).all())
        demo = s.scalars(
            select(Job)
            .join(Owner, Owner.id == Job.owner_id)
            .where(Owner.name == DEMO_OWNER)
            .order_by(Job.created_at.desc())
            .limit(100)
        ).all()
    count_s = ", ".join(f"{k}: {v}" for k, v in sorted(counts.items())) or "no jobs yet"
    rows = "".join(_row(j) for j in demo) or "<tr><td colspan='7'>no demo jobs</td></tr>"
    return (
        "<!doctype html><html><head><meta charset='utf-8'><title>ExecHOI Planner</title>"
        "<style>body{font-family:sans-serif;margin:2em}td,th{padding:4px 8px}"
        ".succeeded{color:green}.failed{color:#b00}.running{color:#06c}</style></head><body>"
        "<h1>ExecHOI Planner</h1><p>Ergonomics what-if planning: each task variant is simulated "
        "as a physically executed human-object interaction, then scored.</p>"
        "<p><a href='/docs'>API docs</a> · <a href='/openapi.json'>OpenAPI</a> · "
        "<a href='/readyz'>readiness</a></p>"
        f"<p>Jobs: {html.escape(count_s)}</p><h2>Demo jobs</h2>"
        "<table id='jobs'><tr><th>id</th><th>variant</th><th>kind</th><th>method</th>"
        f"<th>status</th><th>progress</th><th>failure</th></tr>{rows}</table>"
        f"{jobs_panel_html(state, request)}</body></html>"
    )
