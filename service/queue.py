"""The SQL job queue: enqueue, claim with a lease, heartbeat, fenced finish, reaper.

Every write a worker makes is fenced by (job id, attempt, lease owner, status running): a
worker whose lease expired and whose job was re-claimed matches zero rows and gets LeaseLost,
so a late or duplicate worker can never write a second result.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import uuid
import zlib
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy import select, update
from sqlalchemy.orm import Session, sessionmaker

from service.models import (
    Artifact,
    Envelope,
    Job,
    JobEvent,
    JobStatus,
    ResultRow,
    WorkerRow,
    utcnow,
)


class LeaseLost(Exception):
    """The worker no longer holds the job's lease (expired, re-claimed or cancelled)."""


@dataclass(frozen=True)
class Claim:
    job_id: uuid.UUID
    attempt: int
    worker_id: str
    kind: str
    method: str
    spec: dict[str, Any]
    options: dict[str, Any]


@dataclass(frozen=True)
class ArtifactData:
    name: str
    media_type: str
    data: bytes


@dataclass(frozen=True)
class Outcome:
    status: JobStatus
    error: str | None = None
    failure_class: str | None = None
    metrics: dict[str, Any] | None = None
    ergonomics: dict[str, Any] | None = None
    settings: dict[str, Any] | None = None
    summary: dict[str, Any] | None = None
    artifacts: tuple[ArtifactData, ...] = field(default_factory=tuple)
    envelope: dict[str, Any] | None = None


def add_event(s: Session, job_id: uuid.UUID, type_: str, data: dict[str, Any], attempt: int) -> int:
    """Append an event; its sequence number comes from the job row (row-locked increment)."""
    seq = s.execute(
        update(Job)
        .where(Job.id == job_id)
        .values(event_seq=Job.event_seq + 1)
        .returning(Job.event_seq)
    ).scalar_one()
    s.add(JobEvent(job_id=job_id, seq=seq, attempt=attempt, type=type_, data=data))
    return seq


def _fence(c: Claim) -> tuple[Any, ...]:
    return (
        Job.id == c.job_id,
        Job.attempts == c.attempt,
        Job.lease_owner == c.worker_id,
        Job.status == JobStatus.running,
    )


def claim(
    factory: sessionmaker[Session], worker_id: str, lease_s: float, now: dt.datetime | None = None
) -> Claim | None:
    """Take the oldest queued job with a lease; None when the queue is empty.

    PostgreSQL: SELECT ... FOR UPDATE SKIP LOCKED, so concurrent claimers skip each other's
    rows. SQLite: the transaction is BEGIN IMMEDIATE (see service.db), one claimer at a time.
    """
    now = now or utcnow()
    with factory() as s, s.begin():
        job_id = s.scalar(
            select(Job.id)
            .where(Job.status == JobStatus.queued)
            .order_by(Job.created_at, Job.id)
            .limit(1)
            .with_for_update(skip_locked=True)
        )
        if job_id is None:
            return None
        row = s.execute(
            update(Job)
            .where(Job.id == job_id, Job.status == JobStatus.queued)
            .values(
                status=JobStatus.running,
                attempts=Job.attempts + 1,
                lease_owner=worker_id,
                lease_expires_at=now + dt.timedelta(seconds=lease_s),
                started_at=now,
                updated_at=now,
            )
            .returning(Job.attempts, Job.kind, Job.method, Job.spec, Job.options)
        ).one_or_none()
        if row is None:
            return None
        add_event(
            s, job_id, "running", {"attempt": row.attempts, "worker": worker_id}, row.attempts
        )
        return Claim(job_id, row.attempts, worker_id, row.kind, row.method, row.spec, row.options)


def progress_fraction(progress: dict[str, Any]) -> float:
    """0..1 from a runner progress dict (iteration / iterations while optimising)."""
    it, n = progress.get("iteration"), progress.get("iterations")
    if isinstance(it, int | float) and isinstance(n, int | float) and n > 0:
        return max(0.0, min(1.0, float(it) / float(n)))
    return {"draft": 0.02, "compile": 0.05, "metrics": 0.98}.get(str(progress.get("stage")), 0.0)


def heartbeat(
    factory: sessionmaker[Session],
    c: Claim,
    lease_s: float,
    progress: dict[str, Any] | None = None,
    now: dt.datetime | None = None,
) -> bool:
    """Extend the lease (and record progress as an event); returns cancel_requested.

    Raises LeaseLost when the fence does not match."""
    now = now or utcnow()
    values: dict[str, Any] = {
        "lease_expires_at": now + dt.timedelta(seconds=lease_s),
        "updated_at": now,
    }
    if progress is not None:
        values.update(progress=progress, progress_fraction=progress_fraction(progress))
    with factory() as s, s.begin():
        cancel = s.execute(
            update(Job).where(*_fence(c)).values(**values).returning(Job.cancel_requested)
        ).scalar_one_or_none()
        if cancel is None:
            raise LeaseLost(f"job {c.job_id} attempt {c.attempt}: lease lost")
        if progress is not None:
            add_event(s, c.job_id, "progress", progress, c.attempt)
        return bool(cancel)


def _pack(data: bytes) -> tuple[bytes, str]:
    packed = zlib.compress(data, 6)
    return (packed, "zlib") if len(packed) < len(data) else (data, "identity")


def unpack(a: Artifact) -> bytes:
    return zlib.decompress(a.data) if a.compression == "zlib" else a.data


def finish(factory: sessionmaker[Session], c: Claim, out: Outcome) -> None:
    """Write the terminal status and result in one fenced transaction (LeaseLost if stale)."""
    now = utcnow()
    with factory() as s, s.begin():
        hit = s.execute(
            update(Job)
            .where(*_fence(c))
            .values(
                status=out.status,
                error=out.error,
                failure_class=out.failure_class,
                lease_owner=None,
                lease_expires_at=None,
                finished_at=now,
                updated_at=now,
                progress_fraction=1.0
                if out.status == JobStatus.succeeded
                else Job.progress_fraction,
            )
            .returning(Job.id)
        ).scalar_one_or_none()
        if hit is None:
            raise LeaseLost(f"job {c.job_id} attempt {c.attempt}: lease lost before finish")
        if out.metrics is not None:  # a diverged run keeps its (sanitised) diagnostics
            s.add(
                ResultRow(
                    job_id=c.job_id,
                    attempt=c.attempt,
                    metrics=out.metrics or {},
                    ergonomics=out.ergonomics or {},
                    settings=out.settings or {},
                    summary=out.summary or {},
                )
            )
        for a in out.artifacts:
            blob, comp = _pack(a.data)
            s.add(
                Artifact(
                    job_id=c.job_id,
                    attempt=c.attempt,
                    name=a.name,
                    media_type=a.media_type,
                    sha256=hashlib.sha256(a.data).hexdigest(),
                    size_bytes=len(a.data),
                    compression=comp,
                    data=blob,
                )
            )
        if out.envelope is not None:
            s.add(Envelope(job_id=c.job_id, attempt=c.attempt, grid=out.envelope))
        data = {"status": str(out.status), "error": out.error, "failure_class": out.failure_class}
        add_event(s, c.job_id, str(out.status), data, c.attempt)


def request_cancel(s: Session, job: Job) -> None:
    """Cancel a queued job at once; flag a running one (its worker stops at the next step)."""
    now = utcnow()
    if job.status == JobStatus.queued:
        n = s.execute(
            update(Job)
            .where(Job.id == job.id, Job.status == JobStatus.queued)
            .values(status=JobStatus.cancelled, finished_at=now, updated_at=now)
            .returning(Job.id)
        ).scalar_one_or_none()
        if n is not None:
            add_event(s, job.id, "cancelled", {"status": "cancelled"}, job.attempts)
            return
        s.refresh(job)
    if job.status == JobStatus.running and not job.cancel_requested:
        s.execute(update(Job).where(Job.id == job.id).values(cancel_requested=True))
        add_event(s, job.id, "cancel_requested", {}, job.attempts)


def reap(factory: sessionmaker[Session], now: dt.datetime | None = None) -> list[tuple[str, str]]:
    """Jobs whose lease expired: requeue, or fail (max attempts) / cancel (cancel requested)."""
    now = now or utcnow()
    done: list[tuple[str, str]] = []
    with factory() as s, s.begin():
        rows = s.execute(
            select(Job.id, Job.attempts, Job.max_attempts, Job.cancel_requested, Job.lease_owner)
            .where(Job.status == JobStatus.running, Job.lease_expires_at < now)
            .with_for_update(skip_locked=True)
        ).all()
        for r in rows:
            if r.cancel_requested:
                new, extra = JobStatus.cancelled, {}
            elif r.attempts >= r.max_attempts:
                new = JobStatus.failed
                extra = {
                    "error": f"lease expired on attempt {r.attempts} of {r.max_attempts} "
                    f"(worker {r.lease_owner} stopped heartbeating)",
                    "failure_class": "max_attempts",
                }
            else:
                new, extra = JobStatus.queued, {}
            terminal = new != JobStatus.queued
            s.execute(
                update(Job)
                .where(Job.id == r.id, Job.attempts == r.attempts, Job.status == JobStatus.running)
                .values(
                    status=new,
                    lease_owner=None,
                    lease_expires_at=None,
                    updated_at=now,
                    finished_at=now if terminal else None,
                    **extra,
                )
            )
            add_event(
                s,
                r.id,
                "requeued" if not terminal else str(new),
                {"reaped": True, **extra},
                r.attempts,
            )
            done.append((str(r.id), str(new)))
    return done


def register_worker(
    factory: sessionmaker[Session], worker_id: str, hostname: str, pid: int, caps: dict[str, Any]
) -> None:
    now = utcnow()
    with factory() as s, s.begin():
        row = s.get(WorkerRow, worker_id)
        if row is None:
            s.add(
                WorkerRow(
                    id=worker_id,
                    hostname=hostname,
                    pid=pid,
                    capabilities=caps,
                    started_at=now,
                    heartbeat_at=now,
                )
            )
        else:
            row.capabilities, row.heartbeat_at = caps, now


def worker_alive(factory: sessionmaker[Session], worker_id: str) -> None:
    with factory() as s, s.begin():
        s.execute(update(WorkerRow).where(WorkerRow.id == worker_id).values(heartbeat_at=utcnow()))


def live_workers(s: Session, within_s: float) -> list[WorkerRow]:
    since = utcnow() - dt.timedelta(seconds=within_s)
    return list(s.scalars(select(WorkerRow).where(WorkerRow.heartbeat_at >= since)))
