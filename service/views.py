"""Row -> public model conversion shared by the routes and the front page."""

from __future__ import annotations

from typing import Any

from service.models import Job
from service.schemas import JobPublic

# The columns job_public reads: a status read selects these and never the spec or options.
PUBLIC_COLUMNS = (
    Job.id,
    Job.kind,
    Job.method,
    Job.status,
    Job.spec_name,
    Job.spec_hash,
    Job.cost,
    Job.progress,
    Job.progress_fraction,
    Job.attempts,
    Job.max_attempts,
    Job.cancel_requested,
    Job.error,
    Job.failure_class,
    Job.created_at,
    Job.started_at,
    Job.finished_at,
)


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


def job_public(job: Job | Any) -> JobPublic:
    """From a Job, or a row of PUBLIC_COLUMNS."""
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
