"""Helpers for service tests that drive the queue directly (no physics involved)."""

from __future__ import annotations

import json
from typing import Any

from sqlalchemy.orm import Session, sessionmaker

from service.auth import get_or_create_owner
from service.jobs import parse_submission, submit
from service.settings import Settings


def enqueue(
    factory: sessionmaker[Session],
    spec_data: dict[str, Any],
    n: int = 1,
    owner: str = "alice",
    **settings_kw: Any,
) -> list[str]:
    """Queue n jobs through the same submit path the API uses; their ids (oldest first)."""
    settings = Settings(max_queued_per_owner=10_000, **settings_kw)
    with factory() as s, s.begin():
        o = get_or_create_owner(s, owner)
    ids = []
    for i in range(n):
        data = {**spec_data, "name": f"{spec_data['name']} #{i}"}
        body = json.dumps({"kind": "execute", "method": "pd-only", "spec": data}).encode()
        job, _ = submit(factory, o, parse_submission(body), None, settings)
        ids.append(str(job.id))
    return ids
