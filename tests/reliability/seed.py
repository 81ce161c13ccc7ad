"""Jobs in every state written through the real queue (claim + fenced finish), for the
auth, input and durability tests that need stored results without running physics."""

from __future__ import annotations

import io
import json
import uuid
from typing import Any

import numpy as np

from service.models import JobStatus
from service.queue import ArtifactData, Outcome, claim, finish
from tests.service.helpers import enqueue


def tiny_npz() -> bytes:
    """A rollout-shaped .npz: 3 frames of nq = 43 (docs/INTERFACES.md)."""
    buf = io.BytesIO()
    np.savez_compressed(buf, qpos=np.zeros((3, 43)), t_s=np.array([0.0, 0.1, 0.2]))
    return buf.getvalue()


def succeeded_job(factory: Any, spec: dict[str, Any], owner: str) -> str:
    """A job queued by `owner`, claimed and finished as succeeded with two artifacts."""
    (jid,) = enqueue(factory, spec, owner=owner)
    c = claim(factory, f"seed-{uuid.uuid4().hex[:6]}", lease_s=60.0)
    assert c is not None and str(c.job_id) == jid
    metrics = {"phys/success": True, "phys/failure_class": "none", "phys/work_kj": 1.5}
    doc = {"metrics": metrics, "ergonomics": {}, "settings": {"dt_s": 1 / 30}}
    finish(
        factory,
        c,
        Outcome(
            JobStatus.succeeded,
            metrics=metrics,
            ergonomics={"ergo/reba_peak": 4.0},
            settings={"dt_s": 1 / 30},
            summary=doc,
            artifacts=(
                ArtifactData("result.json", "application/json", json.dumps(doc).encode()),
                ArtifactData("rollout.npz", "application/x-npz", tiny_npz()),
            ),
        ),
    )
    return jid
