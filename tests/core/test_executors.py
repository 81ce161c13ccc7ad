"""Runs tests/core/ray_executor_cases.py (the executor tests with a real local Ray) in a pytest
process of its own, so the suite's main process never loads Ray.

Why: in the full clean-clone suite the pytest process aborted (SIGABRT, no message) two tests
after the Ray cases had run in it (in tests/core/test_mjx_patches.py); the same files alone
passed. Ray's in-process driver is the one component of that process we cannot reason about.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

CASES = Path(__file__).with_name("ray_executor_cases.py")


def test_ray_executor_cases_pass_in_their_own_process():
    root = Path(__file__).resolve().parents[2]
    r = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(CASES)],
        cwd=root, capture_output=True, text=True, timeout=1800, env=dict(os.environ),
    )  # fmt: skip
    tail = (r.stdout + r.stderr)[-4000:]
    assert r.returncode == 0, tail
    m = re.search(r"(\d+) passed", tail)
    assert m and int(m.group(1)) >= 5 and "skipped" not in tail and "error" not in tail, tail
