"""The batched CPU hang (DESIGN.md pitfalls; core/__init__.py): a vmapped batch of 4 of the
nominal's inverse-dynamics graph at the full horizon, run in a fresh process (a hung XLA call
cannot be cancelled, so the process is the unit a timeout can stop). With XLA's
concurrency-optimised scheduler on, this call hung on the 2-core CPU every time tried (0 % CPU,
every thread waiting); `import core` turns it off. The check is that the call returns, three
times, within the timeout, and that the flag is what `import core` set."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

PROBE = """
import os, sys, jax
import numpy as np
from core.spec import load_spec
from core.model import build
from core.draft import make_draft
from core.evaluate import batch as B
from core.evaluate.prep import model_arrays
from core.execute.layout import make_draft_arrays
from core.runner import compiled_for

print("XLA_FLAGS", os.environ.get("XLA_FLAGS"), flush=True)
sim = build(load_spec(sys.argv[1]))
draft = make_draft(sim)
lay, sa = model_arrays(sim)
da = make_draft_arrays(sim, lay, draft)
ex = sim.spec.execution
fns = compiled_for(lay, int(da.qpos.shape[0]) - 1, ex.substeps, ex.dt_s, "draft-only")
n = 4
sab = B.stack([sa] * n, [0] * len(jax.tree.leaves(sa)), n)
dab = B.stack([da] * n, [0] * len(jax.tree.leaves(da)), n)
exe = jax.jit(jax.vmap(fns.init_ff)).lower(sab, dab).compile()
for i in range(3):
    units, hinge, root = jax.block_until_ready(exe(sab, dab))
    print("call", i, flush=True)
print("finite", bool(np.all(np.isfinite(np.asarray(hinge)))), "shape", np.asarray(hinge).shape)
"""


def test_vmapped_batch_of_four_full_horizon_returns(nominal_path):
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    env["JAX_COMPILATION_CACHE_DIR"] = ""  # a cached executable must not stand in for the call
    proc = subprocess.run(
        [sys.executable, "-c", PROBE, str(nominal_path)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=420,  # hung (and killed) if exceeded: subprocess.TimeoutExpired fails the test
    )
    out = proc.stdout
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "--xla_cpu_enable_concurrency_optimized_scheduler=false" in out
    assert "call 2" in out and "finite True" in out, out
    assert "shape (4, 300, 29)" in out, out
