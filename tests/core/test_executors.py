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


def test_the_local_executor_configures_jax_as_a_ray_worker_does(monkeypatch):
    # `exechoi eval` and `exechoi sweep` run their batches here: the product's matmul precision
    # (EXECHOI_MATMUL_PRECISION; "highest" off the CPU) and compile cache must hold as they do on
    # a Ray worker (session 18: on a GPU the plain CLI ran at JAX's TF32 default)
    import jax

    from core.evaluate.executors import LocalExecutor

    before = jax.config.jax_default_matmul_precision
    monkeypatch.setenv("EXECHOI_MATMUL_PRECISION", "highest")
    seen = []

    def fn(spec, trials, settings, progress=None, should_stop=None):
        seen.append(jax.config.jax_default_matmul_precision)
        return len(trials)

    try:
        jax.config.update("jax_default_matmul_precision", None)
        assert LocalExecutor().run_batches(fn, {}, [{"seed": 0, "index": 0}], {}) == [1]
    finally:
        jax.config.update("jax_default_matmul_precision", before)
    assert seen == ["highest"]
