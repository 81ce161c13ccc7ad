"""Result routes: metrics, trajectory (JSON or .npz), sweep envelope, report, comparisons."""

from __future__ import annotations

import base64
import re
import uuid
from typing import Annotated, Literal

from fastapi import APIRouter, Path, Query, Request
from fastapi.responses import HTMLResponse, JSONResponse, Response
from sqlalchemy import select
from sqlalchemy.orm import Session

from service.deps import OwnerDep, StateDep
from service.errors import ApiError, problem_responses
from service.jobs import get_owned
from service.models import Artifact, Envelope, Job, JobStatus, Owner, ResultRow
from service.queue import unpack
from service.results import comparison_csv, executable, npz_to_json, rank_rows, report_html
from service.schemas import (
    ArtifactPublic,
    ComparisonCreate,
    ComparisonPublic,
    ComparisonRow,
    EnvelopePublic,
    ResultPublic,
)

router = APIRouter(prefix="/v1", tags=["results"])
NOT_READY = problem_responses(401, 404, 409, 422)


def _finished(s: Session, owner: Owner, job_id: uuid.UUID, retry_after: int) -> Job:
    job = get_owned(s, owner, job_id)
    if job.status != JobStatus.succeeded:
        detail = f"job {job_id} is {job.status}; no result"
        if job.failure_class:
            detail += f" (failure {job.failure_class}: {job.error})"
        headers = {"Retry-After": str(retry_after)} if job.status in ("queued", "running") else {}
        raise ApiError(409, detail, headers=headers)
    return job


@router.get(
    "/jobs/{job_id}/result",
    operation_id="get_job_result",
    response_model=ResultPublic,
    responses={200: {"description": "Metrics and ergonomics"}, **NOT_READY},
    tags=["jobs"],
)
def get_job_result(job_id: uuid.UUID, state: StateDep, owner: OwnerDep) -> ResultPublic:
    with state.read() as s:
        _finished(s, owner, job_id, state.settings.retry_after_s)
        r = s.get(ResultRow, job_id)
        arts = s.scalars(select(Artifact).where(Artifact.job_id == job_id)).all()
        if r is None:
            raise ApiError(409, f"job {job_id} has no stored result")
        return ResultPublic(
            job_id=job_id,
            attempt=r.attempt,
            metrics=r.metrics,
            ergonomics=r.ergonomics,
            settings=r.settings,
            summary=r.summary,
            artifacts=[
                ArtifactPublic(
                    name=a.name, media_type=a.media_type, sha256=a.sha256, size_bytes=a.size_bytes
                )
                for a in arts
            ],
        )


def _artifact(s: Session, job_id: uuid.UUID, suffix: str) -> Artifact:
    a = s.scalars(
        select(Artifact).where(Artifact.job_id == job_id, Artifact.name.endswith(suffix))
    ).first()
    if a is None:
        raise ApiError(404, f"job {job_id} stored no {suffix} artifact")
    return a


@router.get(
    "/jobs/{job_id}/trajectory",
    operation_id="get_job_trajectory",
    tags=["jobs"],
    responses={
        200: {
            "description": "Rollout arrays",
            "content": {"application/json": {}, "application/x-npz": {}},
        },
        **NOT_READY,
    },
)
def get_job_trajectory(
    job_id: uuid.UUID,
    state: StateDep,
    owner: OwnerDep,
    format: Annotated[Literal["json", "npz"], Query(description="json or npz")] = "json",
) -> Response:
    with state.read() as s:
        _finished(s, owner, job_id, state.settings.retry_after_s)
        a = _artifact(s, job_id, ".npz")
        data = unpack(a)
    if format == "npz":
        return Response(
            data,
            media_type="application/x-npz",
            headers={
                "Content-Disposition": f'attachment; filename="{job_id}.npz"',
                "ETag": f'"{a.sha256}"',
            },
        )
    return JSONResponse({"job_id": str(job_id), "sha256": a.sha256, "arrays": npz_to_json(data)})


ARTIFACT_TYPES = ("application/json", "application/x-npz", "image/png", "image/svg+xml",
                  "text/html", "application/octet-stream")  # fmt: skip


@router.get(
    "/jobs/{job_id}/artifacts/{name}",
    operation_id="get_job_artifact",
    tags=["jobs"],
    responses={
        200: {
            "description": "One stored artifact by its exact name (as listed in the result); "
            "always sent as an attachment",
            "content": {t: {} for t in ARTIFACT_TYPES},
        },
        **problem_responses(401, 404, 422),
    },
)
def get_job_artifact(
    job_id: uuid.UUID,
    name: Annotated[str, Path(min_length=1, max_length=255)],
    state: StateDep,
    owner: OwnerDep,
) -> Response:
    """Names are looked up in the database (no file system is involved), so `..` and
    separators can only miss: 404."""
    with state.read() as s:
        get_owned(s, owner, job_id)
        a = s.scalars(
            select(Artifact).where(Artifact.job_id == job_id, Artifact.name == name)
        ).first()
        if a is None:
            raise ApiError(404, f"job {job_id} has no artifact named {name[:80]!r}")
        data, media_type, sha = unpack(a), a.media_type, a.sha256
    filename = re.sub(r"[^A-Za-z0-9._-]", "_", name)
    return Response(
        data,
        media_type=media_type,
        headers={
            "Content-Disposition": f'attachment; filename="{filename}"',
            "X-Content-Type-Options": "nosniff",
            "ETag": f'"{sha}"',
        },
    )


@router.get(
    "/jobs/{job_id}/envelope",
    operation_id="get_job_envelope",
    tags=["jobs"],
    response_model=EnvelopePublic,
    responses={200: {"description": "Sweep feasibility grid"}, **NOT_READY},
)
def get_job_envelope(job_id: uuid.UUID, state: StateDep, owner: OwnerDep) -> EnvelopePublic:
    with state.read() as s:
        job = _finished(s, owner, job_id, state.settings.retry_after_s)
        env = s.get(Envelope, job_id)
        if env is None:
            raise ApiError(404, f"job {job_id} (kind {job.kind}) has no envelope; sweeps do")
        return EnvelopePublic(job_id=job_id, grid=env.grid)


@router.get(
    "/jobs/{job_id}/report",
    operation_id="get_job_report",
    tags=["jobs"],
    response_class=HTMLResponse,
    responses={200: {"description": "HTML report with the figures"}, **NOT_READY},
)
def get_job_report(job_id: uuid.UUID, state: StateDep, owner: OwnerDep) -> HTMLResponse:
    with state.read() as s:
        job = _finished(s, owner, job_id, state.settings.retry_after_s)
        r = s.get(ResultRow, job_id)
        figs = s.scalars(
            select(Artifact).where(
                Artifact.job_id == job_id, Artifact.media_type.in_(["image/png", "image/svg+xml"])
            )
        ).all()
        figures = [
            (f.name, f"data:{f.media_type};base64," + base64.b64encode(unpack(f)).decode())
            for f in figs
        ]
        title = f"{job.spec_name} — {job.method} ({job.kind})"
        return HTMLResponse(
            report_html(
                title,
                r.metrics if r else {},
                r.ergonomics if r else {},
                r.settings if r else {},
                figures,
            )
        )


@router.post(
    "/comparisons",
    operation_id="create_comparison",
    response_model=ComparisonPublic,
    tags=["comparisons"],
    responses={
        200: {
            "description": "Side-by-side table and ranking (JSON, or CSV with "
            "format=csv / Accept: text/csv)",
            "content": {"text/csv": {}},
        },
        **problem_responses(400, 401, 404, 409, 413, 422),
    },
)
def create_comparison(
    body: ComparisonCreate,
    request: Request,
    state: StateDep,
    owner: OwnerDep,
    format: Annotated[Literal["json", "csv"] | None, Query()] = None,
) -> Response | ComparisonPublic:
    raw: list[dict] = []
    with state.read() as s:
        for jid in dict.fromkeys(body.job_ids):
            job = _finished(s, owner, jid, state.settings.retry_after_s)
            r = s.get(ResultRow, jid)
            metrics = {**(r.metrics if r else {}), **(r.ergonomics if r else {})}
            raw.append(
                {
                    "job_id": jid,
                    "spec_name": job.spec_name,
                    "method": job.method,
                    "executable": executable(metrics),
                    "metrics": metrics,
                }
            )
    ordered, keys = rank_rows(raw, body.rank_by)
    columns = sorted({k for r in ordered for k in r["metrics"]})
    rows = [ComparisonRow(**r) for r in ordered]
    want_csv = format == "csv" or (
        format is None and "text/csv" in request.headers.get("accept", "")
    )
    if want_csv:
        return Response(comparison_csv(columns, rows), media_type="text/csv")
    return ComparisonPublic(
        columns=columns,
        rows=rows,
        ranking=[r.job_id for r in rows],
        rank_by=keys,
        gate="phys/success is true (executable first)",
    )
