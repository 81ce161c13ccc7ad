"""The status read, GET /v1/jobs/{id}: the key check and the job's public columns in one
statement on one pooled connection, outside any transaction; the JSON is built once."""

from __future__ import annotations

import uuid

from sqlalchemy import Engine, and_, bindparam, select
from sqlalchemy.exc import DBAPIError

from service.auth import keys_match, lookup_id
from service.deps import invalid_key
from service.errors import ApiError
from service.models import ApiKey, Job
from service.views import PUBLIC_COLUMNS, job_public

# The presented key's unrevoked row, joined to the job only if that key's owner owns it:
# no row -> unknown or revoked key (401); a row without a job -> 404, like another owner's.
STATUS_READ = (
    select(ApiKey.key_hash, *PUBLIC_COLUMNS)
    .select_from(ApiKey)
    .outerjoin(Job, and_(Job.id == bindparam("job_id"), Job.owner_id == ApiKey.owner_id))
    .where(ApiKey.key_id == bindparam("key_id"), ApiKey.revoked_at.is_(None))
)


def _status_json(engine: Engine, key: str, job_id: uuid.UUID) -> str:
    with engine.connect() as conn:
        row = conn.execute(STATUS_READ, {"job_id": job_id, "key_id": lookup_id(key)}).first()
    if not keys_match(row.key_hash if row is not None else None, key):
        raise invalid_key()
    if row.id is None:  # type: ignore[union-attr]
        raise ApiError(404, f"job {job_id} not found")
    return job_public(row).model_dump_json()


def status_json(engine: Engine, key: str, job_id: uuid.UUID) -> str:
    """The job's JobPublic JSON for the key's owner; ApiError 401 (key) or 404 (job). Once
    more on a fresh connection if the first turned out dead: the read is idempotent."""
    try:
        return _status_json(engine, key, job_id)
    except DBAPIError as exc:
        if not exc.connection_invalidated:
            raise
    return _status_json(engine, key, job_id)
