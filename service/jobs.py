"""Job submission (validation, idempotency, cost budget, queue cap) and owner-scoped reads."""

from __future__ import annotations

import hashlib
import json
import uuid
from dataclasses import dataclass

from pydantic import ValidationError
from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from core.spec import SpecError, VariantSpec, parse_spec_json
from service.capabilities import kind_available
from service.errors import ApiError, spec_lines_to_errors, validation_errors
from service.models import Job, JobStatus, Owner
from service.queue import add_event
from service.schemas import JobEnvelope
from service.settings import Settings


@dataclass(frozen=True)
class Submission:
    envelope: JobEnvelope
    spec: VariantSpec
    fingerprint: str
    cost: int


def parse_submission(body: bytes) -> Submission:
    """Validate a POST /v1/jobs body; ApiError(422) naming every bad field."""
    try:
        env = JobEnvelope.model_validate_json(body)
    except ValidationError as err:
        errs = validation_errors(err.errors(include_url=False))
        raise ApiError(422, "; ".join(f"{f}: {m}" for f, m in errs), errors=errs) from None
    try:
        # allow_nan so a NaN literal reaches the spec parser, which names its field
        spec = parse_spec_json(json.dumps(env.spec, allow_nan=True))
    except SpecError as err:
        errs = spec_lines_to_errors(err.problems, prefix="spec.")
        raise ApiError(422, "; ".join(f"{f}: {m}" for f, m in errs), errors=errs) from None
    request = {
        "kind": env.kind,
        "method": env.method,
        "options": env.options.model_dump(mode="json"),
        "spec_hash": spec.content_hash(),
    }
    fingerprint = hashlib.sha256(
        json.dumps(request, sort_keys=True, separators=(",", ":")).encode()
    ).hexdigest()
    ex = spec.execution
    trials = env.options.trials if env.kind in ("eval", "sweep") else 1
    cells = env.options.grid_cells() if env.kind == "sweep" else 1
    cost = ex.horizon * max(ex.iterations, 1) * trials * cells
    return Submission(env, spec, fingerprint, cost)


def check_request(sub: Submission, settings: Settings) -> None:
    """Refusals that depend on the request only (422 before anything is queued)."""
    kind = sub.envelope.kind
    if not kind_available(kind):
        raise ApiError(
            422,
            f"kind not available yet: core.runner has no '{'evaluate' if kind == 'eval' else kind}'"
            " function",
            errors=[("kind", f"'{kind}' is not available yet; use execute or draft")],
        )
    if kind == "sweep" and not sub.envelope.options.grid:
        raise ApiError(
            422,
            "options.grid: a sweep needs a grid",
            errors=[("options.grid", "required for kind sweep")],
        )
    if sub.cost > settings.cost_budget:
        ex = sub.spec.execution
        msg = (
            f"cost {sub.cost} = H {ex.horizon} x R {max(ex.iterations, 1)} x trials x grid cells "
            f"exceeds the budget {settings.cost_budget}"
        )
        raise ApiError(422, msg, errors=[("spec.execution.horizon", msg)])


def _existing(s: Session, owner_id: int, key: str) -> Job | None:
    return s.scalar(select(Job).where(Job.owner_id == owner_id, Job.idempotency_key == key))


def _replay(job: Job, sub: Submission) -> Job:
    if job.request_fingerprint != sub.fingerprint:
        raise ApiError(
            422,
            "Idempotency-Key was already used with a different request body",
            errors=[("Idempotency-Key", "reused with a different request")],
        )
    return job


def submit(
    factory: sessionmaker[Session],
    owner: Owner,
    sub: Submission,
    idem_key: str | None,
    settings: Settings,
) -> tuple[Job, bool]:
    """Create the job row and its first event in one transaction; (job, replayed)."""
    if idem_key is not None and not (1 <= len(idem_key) <= 255):
        raise ApiError(
            422,
            "Idempotency-Key must be 1-255 characters",
            errors=[("Idempotency-Key", "length must be 1..255")],
        )
    try:
        with factory() as s, s.begin():
            if idem_key is not None and (job := _existing(s, owner.id, idem_key)) is not None:
                return _replay(job, sub), True
            check_request(sub, settings)
            queued = s.scalar(
                select(func.count())
                .select_from(Job)
                .where(Job.owner_id == owner.id, Job.status == JobStatus.queued)
            )
            if queued >= settings.max_queued_per_owner:
                raise ApiError(
                    429,
                    f"{queued} jobs already queued for this owner (cap "
                    f"{settings.max_queued_per_owner}); retry later",
                    headers={"Retry-After": str(settings.retry_after_s * 5)},
                )
            job = Job(
                id=uuid.uuid4(),
                owner_id=owner.id,
                kind=sub.envelope.kind,
                method=sub.envelope.method,
                status=JobStatus.queued,
                spec=sub.spec.model_dump(mode="json"),
                options=sub.envelope.options.model_dump(mode="json"),
                spec_hash=sub.spec.content_hash(),
                spec_name=sub.spec.name,
                idempotency_key=idem_key,
                request_fingerprint=sub.fingerprint,
                cost=sub.cost,
                attempts=0,
                max_attempts=settings.max_attempts,
                cancel_requested=False,
                progress_fraction=0.0,
                event_seq=0,
            )
            s.add(job)
            s.flush()
            add_event(s, job.id, "queued", {"status": "queued"}, 0)
        return job, False
    except IntegrityError:
        # A concurrent request with the same Idempotency-Key won the insert.
        with factory() as s:
            job = _existing(s, owner.id, idem_key) if idem_key else None
            if job is None:
                raise
            return _replay(job, sub), True


def get_owned(s: Session, owner: Owner, job_id: uuid.UUID) -> Job:
    """The owner's job, or 404 (another owner's job is indistinguishable from none)."""
    job = s.get(Job, job_id)
    if job is None or job.owner_id != owner.id:
        raise ApiError(404, f"job {job_id} not found")
    return job
