"""ExecHOI core package.

Importing it sets one XLA CPU flag (before any JAX backend starts, so in every process that
runs the engine: CLI, service workers, Ray actors, tests): XLA's concurrency-optimised HLO
scheduler off. With it on, on the 2-core CPU, a vmapped batch of 4 of the nominal's
inverse-dynamics graph (`jit(vmap(init_ff))`, H = 300) hangs on its first call, every thread
waiting at 0 % CPU — the JAX/XLA CPU hang DESIGN.md's pitfalls describe for vmapped MJX — in
3 of 3 tries on two physics settings (batch 2 and a process pinned to one core do not hang);
with it off, 3 of 3 calls return (batches 4 and 8; BENCHMARKS "The batched CPU hang").
`--xla_cpu_multi_thread_eigen=false` and `--xla_cpu_use_xnnpack=false` did not help. A flag
already in XLA_FLAGS is left as it is (set it to true there to opt out).
"""

import os

_SCHEDULER_FLAG = "xla_cpu_enable_concurrency_optimized_scheduler"


def _set_xla_cpu_flags() -> None:
    flags = os.environ.get("XLA_FLAGS", "")
    if _SCHEDULER_FLAG not in flags:
        os.environ["XLA_FLAGS"] = f"{flags} --{_SCHEDULER_FLAG}=false".strip()


_set_xla_cpu_flags()
