"""Row -> public model conversion shared by the routes and the front page."""

from __future__ import annotations

from service.models import Job
from service.schemas import JobPublic


def job_links(job_id: str) -> dict[str, str]:
    base = f"/v1/jobs/{job_id}"
    return {
        "self": base,
        "events": f"{base}/events",
        "cancel": f"{base}/cancel",
        "result": f"{base}/result",
        "trajectory": f"{base}/trajectory",
        "envelope": f"{base}/envelope",
        "report": f"{base}/report",
    }


def job_public(job: Job) -> JobPublic:
    return JobPublic(
        id=job.id,
        kind=job.kind,  # type: ignore[arg-type]
        method=job.method,  # type: ignore[arg-type]
        status=job.status,  # type: ignore[arg-type]
        spec_name=job.spec_name,
        spec_hash=job.spec_hash,
        cost=job.cost,
        progress=job.progress,
        progress_fraction=job.progress_fraction,
        attempts=job.attempts,
        max_attempts=job.max_attempts,
        cancel_requested=job.cancel_requested,
        error=job.error,
        failure_class=job.failure_class,
        created_at=job.created_at,
        started_at=job.started_at,
        finished_at=job.finished_at,
        links=job_links(str(job.id)),
    )
