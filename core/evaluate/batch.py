"""Batching: stack per-trial arrays, size chunks to device memory, shard, fail loudly on hangs."""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import jax
import numpy as np

BATCH_AXIS = "batch"
DEFAULT_CPU_TIMEOUT_S = 1800.0  # first call compiles (≈ 100–200 s on the 2-core CPU)
MAX_BATCH = 4096
CPU_MAX_BATCH = 64  # a 2-core CPU gains nothing from wider batches
STEP_WORK_FACTOR = 24  # solver/remat temporaries per physics step, in units of one MJX Data


class BatchTimeout(RuntimeError):
    """A batched call did not return in time (see DESIGN.md: vmapped MJX hang on CPU)."""


@dataclass(frozen=True)
class BatchSettings:
    """How trials are grouped into compiled calls.

    batch_size: trials per call (None: estimated from device memory); shard: split each call's
    batch over jax.devices() when there are several; timeout_s: per-call limit (None: the
    default on CPU, none on accelerators; <= 0: never); memory_fraction: share of free device
    memory a call may plan for.
    """

    batch_size: int | None = None
    shard: bool = True
    timeout_s: float | None = None
    memory_fraction: float = 0.5

    def __post_init__(self) -> None:
        if self.batch_size is not None and not 1 <= self.batch_size <= MAX_BATCH:
            raise ValueError(f"batch_size: must be 1..{MAX_BATCH} (got {self.batch_size})")
        if not 0.0 < self.memory_fraction <= 1.0:
            raise ValueError(f"memory_fraction: must be in (0, 1] (got {self.memory_fraction})")


def on_cpu() -> bool:
    return jax.default_backend() == "cpu"


def call_timeout_s(settings: BatchSettings) -> float | None:
    """The per-call timeout: explicit, else $EXECHOI_BATCH_TIMEOUT_S, else 1800 s on CPU."""
    t = settings.timeout_s
    if t is None:
        env = os.environ.get("EXECHOI_BATCH_TIMEOUT_S")
        t = float(env) if env else (DEFAULT_CPU_TIMEOUT_S if on_cpu() else None)
    return None if t is None or t <= 0 else float(t)


def call_with_timeout(fn: Callable[[], Any], timeout_s: float | None, what: str) -> Any:
    """fn() with its result ready, or BatchTimeout after timeout_s (the call's thread is left
    behind: a hung XLA call cannot be cancelled, so the caller should exit the process)."""
    if timeout_s is None:
        return jax.block_until_ready(fn())
    box: dict[str, Any] = {}

    def target() -> None:
        try:
            box["out"] = jax.block_until_ready(fn())
        except BaseException as exc:
            box["err"] = exc

    th = threading.Thread(target=target, name=f"exechoi-batch-{what}", daemon=True)
    th.start()
    th.join(timeout_s)
    if th.is_alive():
        raise BatchTimeout(
            f"{what}: batched call did not return within {timeout_s:g} s on "
            f"{jax.default_backend()} (known JAX 0.10.2 CPU hang of vmapped MJX, DESIGN.md "
            "pitfalls); rerun pinned to one core (taskset -c 0) or with a smaller batch"
        )
    if "err" in box:
        raise box["err"]
    return box["out"]


# ---- stacking ---------------------------------------------------------------------------


def batch_axes(trees: Sequence[Any]) -> list[int | None]:
    """Per leaf (flattened order): 0 where trials differ, None where every trial shares it."""
    flat = [jax.tree.leaves(t) for t in trees]
    n = len(flat[0])
    if any(len(f) != n for f in flat):
        raise ValueError("trials do not share one model family (different pytree structure)")
    axes: list[int | None] = []
    for i in range(n):
        first = np.asarray(flat[0][i])
        same = all(
            np.asarray(f[i]).shape == first.shape and np.array_equal(np.asarray(f[i]), first)
            for f in flat[1:]
        )
        axes.append(None if same else 0)
    return axes


def stack(trees: Sequence[Any], axes: list[int | None], size: int) -> Any:
    """One pytree: leaves with axis 0 stacked over the trials (padded to `size` by repeating
    the last trial), shared leaves taken from the first trial."""
    if not 1 <= len(trees) <= size:
        raise ValueError(f"stack: {len(trees)} trials for a batch of {size}")
    treedef = jax.tree.structure(trees[0])
    flat = [jax.tree.leaves(t) for t in trees]
    pad = [flat[-1]] * (size - len(flat))
    rows = flat + pad
    leaves = [
        np.stack([np.asarray(r[i]) for r in rows]) if ax == 0 else flat[0][i]
        for i, ax in enumerate(axes)
    ]
    return jax.tree.unflatten(treedef, leaves)


def axes_tree(tree: Any, axes: list[int | None]) -> Any:
    """The vmap in_axes pytree of `tree` (None leaves broadcast)."""
    return jax.tree.unflatten(jax.tree.structure(tree), axes)


def unstack(tree: Any, n: int) -> list[Any]:
    """The first n trials of a batched pytree (every leaf has the batch axis first)."""
    host = jax.tree.map(np.asarray, tree)
    return [jax.tree.map(lambda x, i=i: x[i], host) for i in range(n)]


# ---- devices, memory, sharding ---------------------------------------------------------


def devices() -> list[Any]:
    return list(jax.devices())


def free_device_bytes(device: Any) -> int:
    """Free memory of a device: allocator stats on accelerators, MemAvailable on CPU."""
    stats = None
    try:
        stats = device.memory_stats()
    except Exception:
        stats = None
    if stats and "bytes_limit" in stats:
        return int(stats["bytes_limit"]) - int(stats.get("bytes_in_use", 0))
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 4 << 30


def tree_bytes(tree: Any) -> int:
    return int(
        sum(np.dtype(x.dtype).itemsize * int(np.prod(x.shape)) for x in jax.tree.leaves(tree))
    )


def per_trial_bytes(
    data_bytes: int, frame_bytes: int, horizon: int, substeps: int, grad: bool
) -> int:
    """Planning estimate of one trial's device memory for a batched call.

    Checkpointed BPTT keeps one MJX Data per control step plus the stacked frames (values,
    cotangents) and the work of one rematerialised step; forward-only keeps the frames.
    """
    work = STEP_WORK_FACTOR * substeps * data_bytes
    if grad:
        return (horizon + 1) * (data_bytes + 3 * frame_bytes) + 2 * work
    return (horizon + 1) * frame_bytes + work


def choose_batch_size(n_trials: int, trial_bytes: int, settings: BatchSettings) -> int:
    """Trials per call: the option, else what fits memory_fraction of the free memory of one
    device times the device count (capped; CPU at 64); a multiple of the device count."""
    devs = devices() if settings.shard else devices()[:1]
    n_dev = len(devs)
    if settings.batch_size is not None:
        b = settings.batch_size
    else:
        per_dev = int(settings.memory_fraction * free_device_bytes(devs[0]) // max(trial_bytes, 1))
        cap = CPU_MAX_BATCH if on_cpu() else MAX_BATCH
        b = max(1, min(cap, per_dev * n_dev, n_trials))
    b = min(b, max(n_trials, 1))
    return int(-(-b // n_dev) * n_dev)  # round up to a multiple of the device count


def mesh_for(settings: BatchSettings, batch_size: int) -> Any:
    """A 1-D device mesh over the batch axis, or None for one device / no sharding."""
    devs = devices()
    if not settings.shard or len(devs) < 2 or batch_size % len(devs):
        return None
    from jax.sharding import Mesh

    return Mesh(np.asarray(devs), (BATCH_AXIS,))


def place(tree: Any, axes: list[int | None], mesh: Any) -> Any:
    """device_put each leaf: batched leaves split on the batch axis, shared ones replicated."""
    from jax.sharding import NamedSharding
    from jax.sharding import PartitionSpec as P

    if mesh is None:
        return jax.tree.map(jax.numpy.asarray, tree)
    leaves = jax.tree.leaves(tree)
    put = [
        jax.device_put(x, NamedSharding(mesh, P(BATCH_AXIS) if ax == 0 else P()))
        for x, ax in zip(leaves, axes, strict=True)
    ]
    return jax.tree.unflatten(jax.tree.structure(tree), put)


def chunks(n: int, size: int) -> list[range]:
    return [range(i, min(i + size, n)) for i in range(0, n, size)]
