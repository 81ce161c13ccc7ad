"""A real service (uvicorn on 127.0.0.1 in a thread, SQLite) with stored jobs for viewer tests."""

from __future__ import annotations

import io
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import uvicorn

from service.models import JobStatus
from service.queue import ArtifactData, Outcome, claim, finish
from tests.service.conftest import KEYS, free_port, make_settings


@contextmanager
def running_service(tmp_path: Path) -> Iterator[tuple[str, Any]]:
    """(base URL, app) of a real service with the viewer routes, served by uvicorn."""
    from service.app import create_app
    from service.viewer_routes import router

    app = create_app(make_settings(tmp_path, api_keys=KEYS))
    if not any(getattr(r, "path", "") == "/viewer/" for r in app.routes):
        app.include_router(router)  # until service/app.py includes it
    port = free_port()
    cfg = uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning", ws="auto")
    server = uvicorn.Server(cfg)
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while True:
        try:
            if httpx.get(f"{base}/healthz", timeout=1.0).status_code == 200:
                break
        except httpx.HTTPError:
            pass
        assert time.monotonic() < deadline, "service did not start"
        time.sleep(0.1)
    try:
        yield base, app
    finally:
        reg = getattr(app.state, "viewer_registry", None)
        if reg is not None:
            reg.close_all()
        server.should_exit = True
        thread.join(timeout=10)


def submit_job(base: str, key: str, spec: dict, method: str = "draft-only") -> str:
    r = httpx.post(
        f"{base}/v1/jobs",
        json={"kind": "execute", "method": method, "spec": spec},
        headers={"Authorization": f"Bearer {key}"},
        timeout=30,
    )
    assert r.status_code == 202, r.text
    return str(r.json()["id"])


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def finish_with_arrays(factory: Any, arrays: dict[str, np.ndarray], metrics: dict) -> str:
    """Claim the oldest queued job and store a result with these rollout arrays through the
    queue's real fenced finish (the same write a worker makes); the job id."""
    c = claim(factory, "viewer-test-worker", 60.0)
    assert c is not None, "no queued job to finish"
    out = Outcome(
        status=JobStatus.succeeded,
        metrics={k: v for k, v in metrics.items() if k.startswith("phys/")},
        ergonomics={k: v for k, v in metrics.items() if k.startswith("ergo/")},
        settings={"dt_s": c.spec["execution"]["dt_s"], "source": "host kinematics only"},
        summary={},
        artifacts=(ArtifactData("rollout.npz", "application/x-npz", npz_bytes(arrays)),),
    )
    finish(factory, c, out)
    return str(c.job_id)


def run_queued_with_runner(factory: Any, n: int) -> list[str]:
    """Run n queued jobs in this process with the real core.runner (service.worker's path)."""
    from service.worker import run_claim

    done = []
    for _ in range(n):
        c = claim(factory, "viewer-test-worker", 600.0)
        assert c is not None, "no queued job"
        out = run_claim(factory, c, 600.0)
        assert out is not None and out.status == JobStatus.succeeded, out
        done.append(str(c.job_id))
    return done
