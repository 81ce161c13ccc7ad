"""Start a real `exechoi serve` subprocess on a free 127.0.0.1 port and wait until it answers."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx

from tests.service.conftest import KEYS, free_port

ROOT = Path(__file__).resolve().parents[2]


@contextmanager
def serve(
    data_dir: Path,
    workers: int = 0,
    extra_env: dict[str, str] | None = None,
    ready_timeout_s: float = 60.0,
) -> Iterator[str]:
    port = free_port()
    env = {
        **os.environ,
        "EXECHOI_API_KEYS": KEYS,
        "EXECHOI_SSE_POLL_S": "0.1",
        "EXECHOI_WORKER_POLL_S": "0.2",
        **(extra_env or {}),
    }
    env.pop("EXECHOI_DATABASE_URL", None)
    log = (data_dir / "serve.log").open("w")
    cmd = [
        sys.executable,
        "-c",
        "from core.cli import main; main()",
        "serve",
        "--host",
        "127.0.0.1",
        "--port",
        str(port),
        "--workers",
        str(workers),
        "--data-dir",
        str(data_dir),
        "--no-demo",
    ]
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + ready_timeout_s
        while True:
            if proc.poll() is not None:
                raise RuntimeError(f"serve exited: {(data_dir / 'serve.log').read_text()[-2000:]}")
            try:
                if httpx.get(f"{base}/healthz", timeout=1.0).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError("serve did not answer /healthz in time")
            time.sleep(0.2)
        yield base
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)
        log.close()
