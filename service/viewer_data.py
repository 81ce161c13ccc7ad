"""The UI's read API: the owner from a key (header, cookie or query), variants from the DB."""

from __future__ import annotations

import uuid
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session
from starlette.requests import HTTPConnection

from service.auth import authenticate
from service.errors import ApiError
from service.jobs import get_owned
from service.models import Artifact, Envelope, Job, JobStatus, Owner, ResultRow
from service.queue import unpack

KEY_COOKIE = "exechoi_key"
MAX_VARIANTS = 6


def key_from(conn: HTTPConnection) -> str | None:
    """The API key of a request or websocket: `Authorization: Bearer`, `X-API-Key`, the
    `exechoi_key` cookie (browsers cannot set headers on websockets or EventSource), or a
    `key` query parameter (only for opening a link; the page swaps it for the cookie)."""
    auth = conn.headers.get("authorization", "")
    if auth.lower().startswith("bearer ") and auth[7:].strip():
        return auth[7:].strip()
    return (
        conn.headers.get("x-api-key")
        or conn.cookies.get(KEY_COOKIE)
        or conn.query_params.get("key")
        or None
    )


def owner_for(s: Session, key: str | None) -> Owner | None:
    return authenticate(s, key) if key else None


def parse_comparison_id(comparison_id: str) -> list[uuid.UUID]:
    """A comparison id is its job ids joined by commas (lane order), 1 to 6 distinct jobs."""
    parts = [p.strip() for p in comparison_id.split(",") if p.strip()]
    if not 1 <= len(parts) <= MAX_VARIANTS:
        raise ApiError(
            422,
            f"comparison id: 1 to {MAX_VARIANTS} comma-separated job ids allowed, got {len(parts)}",
        )
    ids = []
    for p in parts:
        try:
            ids.append(uuid.UUID(p))
        except ValueError:
            raise ApiError(422, f"comparison id: {p[:60]!r} is not a job id (UUID)") from None
    if len(set(ids)) != len(ids):
        raise ApiError(422, "comparison id: a job id is listed twice")
    return ids


def comparison_id_of(ids: list[uuid.UUID]) -> str:
    return ",".join(str(i) for i in ids)


def load_variant(s: Session, owner: Owner, job_id: uuid.UUID) -> tuple[Any, str]:
    """(VariantData, version) of one succeeded job; 404 if not the owner's, 409 if unfinished
    or without a stored rollout. The version is the rollout's sha256 (a scene cache key)."""
    from planner_ui.data import VariantData, load_npz

    job = get_owned(s, owner, job_id)
    if job.status != JobStatus.succeeded:
        raise ApiError(409, f"job {job_id} is {job.status}; only succeeded jobs can be viewed")
    row = s.get(ResultRow, job_id)
    art = s.scalars(
        select(Artifact).where(Artifact.job_id == job_id, Artifact.name.endswith(".npz"))
    ).first()
    if row is None or art is None:
        raise ApiError(409, f"job {job_id} stored no rollout (.npz) to show")
    env = s.get(Envelope, job_id)
    data = VariantData(
        job_id=str(job.id),
        spec=dict(job.spec),
        method=job.method,
        kind=job.kind,
        spec_name=job.spec_name,
        metrics={**(row.metrics or {}), **(row.ergonomics or {})},
        settings=dict(row.settings or {}),
        summary=dict(row.summary or {}),
        arrays=load_npz(unpack(art)),
        envelope=dict(env.grid) if env is not None else None,
    )
    return data, art.sha256


def finished_jobs(s: Session, owner: Owner, limit: int = 30) -> list[dict[str, Any]]:
    """The owner's succeeded jobs, newest first (the job picker's list)."""
    rows = s.scalars(
        select(Job)
        .where(Job.owner_id == owner.id, Job.status == JobStatus.succeeded)
        .order_by(Job.created_at.desc())
        .limit(limit)
    ).all()
    return [{"id": str(j.id), "spec_name": j.spec_name, "method": j.method} for j in rows]


def job_rows(s: Session, owner_ids: list[int], limit: int = 100) -> list[dict[str, Any]]:
    """Status and progress of the listed owners' newest jobs (front page and its SSE)."""
    rows = s.scalars(
        select(Job).where(Job.owner_id.in_(owner_ids)).order_by(Job.created_at.desc()).limit(limit)
    ).all()
    return [
        {
            "id": str(j.id),
            "spec_name": j.spec_name,
            "kind": j.kind,
            "method": j.method,
            "status": j.status,
            "progress": round(float(j.progress_fraction or 0.0), 3),
            "stage": (j.progress or {}).get("stage") if isinstance(j.progress, dict) else None,
            "failure_class": j.failure_class,
        }
        for j in rows
    ]
