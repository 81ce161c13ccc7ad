"""Non-finite values never become invalid JSON: sanitised, flagged, or refused by the DB."""

from __future__ import annotations

import json
import math
import uuid

import numpy as np
import pytest
from sqlalchemy import select
from sqlalchemy.exc import StatementError

from service import db
from service.models import Job, JobStatus, ResultRow
from service.outcome import sanitize
from service.queue import Outcome, claim, finish
from tests.service.helpers import enqueue


def test_sanitize_names_every_non_finite_value() -> None:
    data = {
        "phys/work_kj": np.float32(1.5),
        "ergo": {"li": float("nan")},
        "series": np.array([1.0, np.inf, 2.0]),
        "ok": True,
        "n": np.int64(3),
    }
    clean, bad = sanitize(data)
    assert clean == {
        "phys/work_kj": 1.5,
        "ergo": {"li": None},
        "series": [1.0, None, 2.0],
        "ok": True,
        "n": 3,
    }
    assert bad == ["ergo.li", "series[1]"]
    json.dumps(clean, allow_nan=False)  # strict JSON now


def test_json_columns_refuse_nan(tmp_path, small_spec_data) -> None:
    url = f"sqlite:///{tmp_path / 'nan.db'}"
    db.upgrade(url)
    engine = db.make_engine(url)
    f = db.session_factory(engine)
    (jid,) = enqueue(f, small_spec_data)
    c = claim(f, "w", lease_s=30.0)
    with pytest.raises(StatementError):  # NaN would be written as invalid JSON: refused
        finish(f, c, Outcome(JobStatus.succeeded, metrics={"phys/work_kj": math.nan}))
    with f() as s:
        assert s.get(Job, uuid.UUID(jid)).status == JobStatus.running  # rolled back whole
    # the worker's path: a diverged outcome keeps sanitised diagnostics, fails the job
    clean, bad = sanitize({"phys/work_kj": math.nan, "phys/success": False})
    finish(
        f,
        c,
        Outcome(
            JobStatus.failed, error=f"diverged: {bad}", failure_class="diverged", metrics=clean
        ),
    )
    with f() as s:
        job = s.get(Job, uuid.UUID(jid))
        assert job.status == JobStatus.failed and job.failure_class == "diverged"
        r = s.scalar(select(ResultRow).where(ResultRow.job_id == job.id))
        assert r.metrics == {"phys/work_kj": None, "phys/success": False}
    engine.dispose()
