"""Job routes: submit, list, read, cancel, and the SSE progress stream."""

from __future__ import annotations

import json
import uuid
from typing import Annotated

import anyio
from fastapi import APIRouter, Header, Query, Request, Response
from fastapi.responses import StreamingResponse
from sqlalchemy import func, select
from sqlalchemy.exc import DBAPIError

from service.deps import KeyDep, OwnerDep, StateDep
from service.errors import problem_responses
from service.jobs import get_owned, parse_submission, submit
from service.models import TERMINAL, Job, JobEvent
from service.queue import request_cancel
from service.schemas import JobCreate, JobList, JobPublic, StatusName
from service.status import status_json
from service.views import PUBLIC_COLUMNS, job_public

router = APIRouter(prefix="/v1/jobs", tags=["jobs"])

_create_body = {
    "requestBody": {
        "required": True,
        "content": {"application/json": {"schema": {"$ref": "#/components/schemas/JobCreate"}}},
    }
}


@router.post(
    "",
    operation_id="create_job",
    status_code=202,
    response_model=JobPublic,
    openapi_extra=_create_body,
    responses={
        202: {"description": "Accepted (or an Idempotency-Key replay of the same request)"},
        **problem_responses(400, 401, 413, 422, 429),
    },
)
async def create_job(
    request: Request,
    response: Response,
    state: StateDep,
    owner: OwnerDep,
    idempotency_key: Annotated[str | None, Header(alias="Idempotency-Key")] = None,
) -> JobPublic:
    """Queue a job. The row is committed before the 202; poll `Location` or stream `events`."""
    body = await request.body()
    sub = parse_submission(body)
    job, replayed = await anyio.to_thread.run_sync(
        lambda: submit(state.factory, owner, sub, idempotency_key, state.settings)
    )
    response.headers["Location"] = f"/v1/jobs/{job.id}"
    response.headers["Retry-After"] = str(state.settings.retry_after_s)
    if replayed:
        response.headers["Idempotent-Replayed"] = "true"
    return job_public(job)


@router.get(
    "",
    operation_id="list_jobs",
    response_model=JobList,
    responses={
        200: {"description": "The owner's jobs, newest first"},
        **problem_responses(401, 422),
    },
)
def list_jobs(
    state: StateDep,
    owner: OwnerDep,
    status: Annotated[StatusName | None, Query(description="only jobs in this status")] = None,
    limit: Annotated[int, Query(ge=1, le=200)] = 50,
    offset: Annotated[int, Query(ge=0, le=1_000_000)] = 0,
) -> JobList:
    with state.read() as s:
        where = [Job.owner_id == owner.id] + ([Job.status == status] if status else [])
        total = s.scalar(select(func.count()).select_from(Job).where(*where)) or 0
        # only the public columns: a page of 200 jobs must not load 200 specs
        rows = s.execute(
            select(*PUBLIC_COLUMNS)
            .where(*where)
            .order_by(Job.created_at.desc(), Job.id)
            .limit(limit)
            .offset(offset)
        ).all()
    nxt = None
    if offset + len(rows) < total:
        q = f"limit={limit}&offset={offset + limit}" + (f"&status={status}" if status else "")
        nxt = f"/v1/jobs?{q}"
    return JobList(
        items=[job_public(j) for j in rows], total=total, limit=limit, offset=offset, next=nxt
    )


@router.get(
    "/{job_id}",
    operation_id="get_job",
    response_model=JobPublic,
    responses={200: {"description": "The job"}, **problem_responses(401, 404, 422)},
)
async def get_job(job_id: uuid.UUID, state: StateDep, key: KeyDep) -> Response:
    # The hot polling route: key check and job columns in one statement, one thread hop,
    # no spec loaded, the JSON built once (service.status); the same body as JobPublic.
    body = await anyio.to_thread.run_sync(
        status_json, state.single or state.engine, key, job_id, limiter=state.read_limiter
    )
    return Response(body, media_type="application/json")


@router.post(
    "/{job_id}/cancel",
    operation_id="cancel_job",
    status_code=202,
    response_model=JobPublic,
    responses={
        202: {"description": "Cancelled (queued job) or cancellation requested (running job)"},
        **problem_responses(401, 404, 422),
    },
)
def cancel_job(job_id: uuid.UUID, state: StateDep, owner: OwnerDep) -> JobPublic:
    with state.factory() as s, s.begin():
        job = get_owned(s, owner, job_id)
        if job.status not in TERMINAL:
            request_cancel(s, job)
    with state.factory() as s:
        return job_public(get_owned(s, owner, job_id))


SSE_EVENT = {
    "type": "object",
    "description": "One server-sent event (the stream is a sequence of these)",
    "properties": {
        "id": {"type": "string", "description": "event sequence number"},
        "event": {"type": "string", "description": "queued, running, progress, ... succeeded"},
        "data": {"type": "string", "description": "JSON: the event data, job_id, seq, type"},
        "retry": {"type": "integer"},
    },
}


def _sse(seq: int, type_: str, data: dict) -> str:
    return f"id: {seq}\nevent: {type_}\ndata: {json.dumps(data, allow_nan=False)}\n\n"


@router.get(
    "/{job_id}/events",
    operation_id="stream_job_events",
    response_class=StreamingResponse,
    responses={
        200: {
            "description": "Server-sent events: `id` is the event sequence number; the stream "
            "ends after the job's terminal event. Resume with Last-Event-ID.",
            "content": {"text/event-stream": {"schema": SSE_EVENT}},
        },
        **problem_responses(401, 404, 422),
    },
)
async def stream_job_events(
    job_id: uuid.UUID,
    state: StateDep,
    owner: OwnerDep,
    last_event_id: Annotated[int | None, Header(alias="Last-Event-ID", ge=0)] = None,
    after: Annotated[int | None, Query(ge=0, description="same as Last-Event-ID")] = None,
) -> StreamingResponse:
    def _check() -> None:
        with state.read() as s:
            get_owned(s, owner, job_id)

    await anyio.to_thread.run_sync(_check)
    start = last_event_id if last_event_id is not None else (after or 0)

    def _fetch(since: int) -> tuple[list[tuple[int, str, dict]], bool]:
        with state.read() as s:
            status = s.scalar(select(Job.status).where(Job.id == job_id))
            rows = s.execute(
                select(JobEvent.seq, JobEvent.type, JobEvent.data)
                .where(JobEvent.job_id == job_id, JobEvent.seq > since)
                .order_by(JobEvent.seq)
                .limit(500)
            ).all()
        return [tuple(r) for r in rows], status in TERMINAL  # type: ignore[misc]

    async def gen():  # type: ignore[no-untyped-def]
        since, quiet_s = start, 0.0
        yield "retry: 1000\n\n"
        while True:
            try:
                rows, done = await anyio.to_thread.run_sync(_fetch, since)
            except DBAPIError:  # connection terminated / DB busy: the stream waits and retries
                await anyio.sleep(max(state.settings.sse_poll_s, 0.5))
                continue
            for seq, type_, data in rows:
                yield _sse(seq, type_, {**data, "job_id": str(job_id), "seq": seq, "type": type_})
                since = seq
            if done and len(rows) < 500:
                return
            if not rows:
                quiet_s += state.settings.sse_poll_s
                if quiet_s >= 15.0:
                    quiet_s = 0.0
                    yield ": keep-alive\n\n"
                await anyio.sleep(state.settings.sse_poll_s)

    headers = {"Cache-Control": "no-cache", "X-Accel-Buffering": "no"}
    return StreamingResponse(gen(), media_type="text/event-stream", headers=headers)


JOB_CREATE_MODEL = JobCreate
