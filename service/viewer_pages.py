"""Front-page job list: status and progress live over SSE, result links, compare selected jobs."""

from __future__ import annotations

import html
import json
from typing import Any

import anyio
from fastapi import APIRouter, Request
from fastapi.responses import StreamingResponse
from sqlalchemy import select

from service.deps import StateDep
from service.models import Owner
from service.viewer_data import job_rows, key_from, owner_for

router = APIRouter(include_in_schema=False)
DEMO_OWNER = "demo"
STREAM_MAX_S = 300.0  # EventSource reconnects on its own; bound each connection's life

_SCRIPT = """
<script>
const tbody = document.querySelector('#myjobs tbody');
function esc(s) {
  const d = document.createElement('div'); d.textContent = s ?? ''; return d.innerHTML;
}
function row(j) {
  const ok = j.status === 'succeeded';
  const links = ok ? `<a href="/v1/jobs/${j.id}/report">report</a> · `
    + `<a href="/viewer/c/${j.id}/">view</a>` : '';
  const pct = Math.round(100 * (j.progress || 0));
  return `<tr data-id="${j.id}"><td><input type="checkbox" class="pick" value="${j.id}"`
    + ` ${ok ? '' : 'disabled'}></td><td><code>${j.id.slice(0, 8)}</code></td>`
    + `<td>${esc(j.spec_name)}</td><td>${esc(j.method)}</td><td class="${j.status}">`
    + `${j.status}</td><td><progress max="100" value="${pct}"></progress> ${pct}%`
    + ` ${esc(j.stage || '')}</td><td>${esc(j.failure_class || '')}</td><td>${links}</td></tr>`;
}
function render(jobs) {
  const picked = new Set([...document.querySelectorAll('.pick:checked')].map(c => c.value));
  tbody.innerHTML = jobs.map(row).join('') || '<tr><td colspan="8">no jobs yet</td></tr>';
  document.querySelectorAll('.pick').forEach(c => {
    c.checked = picked.has(c.value) && !c.disabled;
  });
  document.getElementById('live').textContent = 'live · ' + new Date().toLocaleTimeString();
}
render(JSON.parse(document.getElementById('jobs-data').textContent));
const es = new EventSource('/ui/jobs/events');
es.addEventListener('jobs', e => render(JSON.parse(e.data)));
document.getElementById('compare').addEventListener('click', () => {
  const ids = [...document.querySelectorAll('.pick:checked')].map(c => c.value);
  const msg = document.getElementById('compare-msg');
  if (ids.length < 1 || ids.length > 6) { msg.textContent = 'select 1 to 6 finished jobs'; return; }
  location.href = '/viewer/c/' + ids.join(',') + '/';
});
</script>"""


def _owner_ids(state: Any, request: Request) -> tuple[list[int], str | None]:
    """The signed-in owner's id (cookie/header key), else the public demo owner's."""
    with state.factory() as s:
        owner = owner_for(s, key_from(request))
        if owner is not None:
            return [owner.id], owner.name
        demo = s.scalar(select(Owner.id).where(Owner.name == DEMO_OWNER))
        return ([demo] if demo is not None else []), None


def _rows(state: Any, owner_ids: list[int]) -> list[dict[str, Any]]:
    if not owner_ids:
        return []
    with state.factory() as s:
        return job_rows(s, owner_ids)


def jobs_panel_html(state: Any, request: Request) -> str:
    """The front page's live job table with the compare button (blocking DB reads)."""
    owner_ids, name = _owner_ids(state, request)
    rows = _rows(state, owner_ids)
    who = (
        f"Signed in as <b>{html.escape(name)}</b> "
        "<form method='post' action='/ui/logout' style='display:inline'><button>sign out"
        "</button></form>"
        if name
        else "Showing the public demo jobs. <form method='post' action='/ui/session' "
        "style='display:inline'><input name='api_key' type='password' placeholder='API key' "
        "size='40'> <button>Sign in</button></form>"
    )
    data = json.dumps(rows).replace("</", "<\\/")
    return (
        f"<h2>Jobs</h2><p>{who} <span id='live' style='color:#888'></span></p>"
        "<table id='myjobs'><thead><tr><th></th><th>id</th><th>variant</th><th>method</th>"
        "<th>status</th><th>progress</th><th>failure</th><th>results</th></tr></thead>"
        "<tbody></tbody></table>"
        "<p><button id='compare'>Open comparison of selected jobs</button> "
        "<span id='compare-msg'></span></p>"
        f"<script type='application/json' id='jobs-data'>{data}</script>{_SCRIPT}"
    )


@router.get("/ui/jobs/events")
async def jobs_events(request: Request, state: StateDep) -> StreamingResponse:
    """SSE `jobs` events: the job table (status, progress, stage) whenever it changes."""
    owner_ids, _ = await anyio.to_thread.run_sync(_owner_ids, state, request)
    poll_s = state.settings.sse_poll_s

    async def gen():  # type: ignore[no-untyped-def]
        yield "retry: 2000\n\n"
        last, waited, quiet = None, 0.0, 0.0
        while waited < STREAM_MAX_S:
            rows = await anyio.to_thread.run_sync(_rows, state, owner_ids)
            text = json.dumps(rows, allow_nan=False)
            if text != last:
                last, quiet = text, 0.0
                yield f"event: jobs\ndata: {text}\n\n"
            elif quiet >= 15.0:
                quiet = 0.0
                yield ": keep-alive\n\n"
            await anyio.sleep(poll_s)
            waited += poll_s
            quiet += poll_s

    headers = {"Cache-Control": "no-cache", "X-Accel-Buffering": "no"}
    return StreamingResponse(gen(), media_type="text/event-stream", headers=headers)
