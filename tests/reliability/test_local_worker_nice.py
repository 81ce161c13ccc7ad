"""serve's spawned local workers run at a lower CPU priority (nice 10) than the HTTP process,
so status reads stay fast while jobs compute on the same host (bench/bench_load.py: p99 at
50 reads/s with a job running fell from 884 ms to 195 ms on the loaded 2-core machine)."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from service import db
from service.worker import LOCAL_WORKER_NICE, LocalWorkers

pytestmark = pytest.mark.timeout(120)


def _nice(pid: int) -> int:
    with open(f"/proc/{pid}/stat") as f:
        return int(f.read().rsplit(")", 1)[1].split()[16])  # field 19: nice


def test_local_workers_are_niced(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'n.db'}"
    db.upgrade(url)
    lw = LocalWorkers(url, 1, poll_s=0.2)
    try:
        pid = lw.procs[0].pid
        mine = os.nice(0)
        deadline = time.monotonic() + 60
        while _nice(pid) != mine + LOCAL_WORKER_NICE:
            assert time.monotonic() < deadline and lw.procs[0].is_alive(), _nice(pid)
            time.sleep(0.2)
    finally:
        lw.stop()
