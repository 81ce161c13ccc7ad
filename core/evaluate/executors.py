"""Executors: where the batch tasks of a sweep or eval run (in this process, or on Ray).

A sweep's grid of cells × replays (an eval's seeds × trials) is a list of trial descriptors; a
*batch function* `fn(spec: dict, trials: list[dict], settings: dict, *extra, progress=None,
should_stop=None)` turns one slice of it into per-trial outcome rows
(core.evaluate.sweep.sweep_batch, core.evaluate.eval.eval_batch). An
executor splits the descriptors into batches, runs `fn` on each and returns the per-batch
results in descriptor order; the caller (the process that holds the job's lease) gathers the
rows and writes the result, fenced, as for any job.

- `LocalExecutor` (default): one batch with every trial, in this process (core.evaluate.batched
  still chunks it to device memory and shards it over jax.devices()).
- `RayExecutor`: one Ray actor per GPU of the cluster (`num_gpus=1`; on a cluster without GPUs
  actors of `num_cpus=1` and JAX on CPU), each a long-lived worker process that compiles the
  graphs once per job; batches of `batch_size` trials (default: the trials spread evenly over
  the actors) are handed to idle actors. `ray.init(address=$RAY_ADDRESS)`, or a local Ray
  bound to 127.0.0.1 when RAY_ADDRESS is unset. Ray has no authentication: trusted networks
  only.

Chosen by name: `get_executor(None)` reads $EXECHOI_EXECUTOR (`local` | `ray`, default local).
Nothing here imports JAX or Ray at module level.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from typing import Any

ENV = "EXECHOI_EXECUTOR"
EXECUTORS = ("local", "ray")
RAY_ADDRESS_ENV = "RAY_ADDRESS"
LOOPBACK_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"  # "0": a local Ray stays on 127.0.0.1
# env vars handed to Ray actors (runtime_env): the persistent XLA cache and GPU memory policy
PASSED_ENV = ("JAX_COMPILATION_CACHE_DIR", "EXECHOI_BATCH_TIMEOUT_S", "XLA_FLAGS")
GPU_MEM_FRACTION = "0.9"  # of one GPU, for the only JAX process on it (one actor per GPU)
POLL_S = 1.0  # how often the lease holder checks should_stop while Ray tasks run

BatchFn = Callable[..., Any]


def executor_name(value: str | None = None) -> str:
    """The executor named by `value`, else by $EXECHOI_EXECUTOR, else "local"; ValueError
    naming the variable and the allowed values otherwise."""
    raw = os.environ.get(ENV, "") if value is None else value
    name = raw.strip().lower() or "local"
    if name not in EXECUTORS:
        raise ValueError(f"{ENV}: must be one of {', '.join(EXECUTORS)} (got {raw!r})")
    return name


def get_executor(value: Any = None) -> Any:
    """An executor: an executor object as is, or one by name (None: $EXECHOI_EXECUTOR)."""
    if value is not None and not isinstance(value, str):
        return value
    return {"local": LocalExecutor, "ray": RayExecutor}[executor_name(value)]()


def init_local_ray(**kw: Any) -> Any:
    """ray, initialised (once per process) as a local Ray whose every server listens on
    127.0.0.1 only: RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0 makes Ray keep the loopback node
    address (otherwise it swaps 127.0.0.1 for the host's routable address and its servers
    listen on it). kw go to ray.init (e.g. num_cpus, object_store_memory)."""
    os.environ[LOOPBACK_ENV] = "0"
    import ray

    if not ray.is_initialized():
        from ray._private import ray_constants

        ray_constants.ENABLE_RAY_CLUSTER = False  # the same, when ray was imported before
        ray.init(_node_ip_address="127.0.0.1", include_dashboard=False, **kw)
    return ray


def split(items: Sequence[Any], size: int) -> list[list[Any]]:
    """Consecutive batches of `size` items (the last one shorter)."""
    if size < 1:
        raise ValueError(f"batch size must be >= 1 (got {size})")
    return [list(items[i : i + size]) for i in range(0, len(items), size)]


class LocalExecutor:
    """Every trial in one batch, run in this process (progress and should_stop pass through)."""

    name = "local"

    def run_batches(
        self,
        fn: BatchFn,
        spec: dict,
        trials: Sequence[dict],
        settings: dict,
        *extra: Any,
        progress: Callable[[dict], None] | None = None,
        should_stop: Callable[[], bool] | None = None,
    ) -> list[Any]:
        if not trials:
            return []
        from core.runner import configure_jax  # as a Ray worker does: compile cache, precision

        configure_jax()
        return [
            fn(spec, list(trials), settings, *extra, progress=progress, should_stop=should_stop)
        ]


class RayExecutor:
    """Batches on Ray actors: one per GPU (num_gpus=1), or CPU actors on a cluster without GPUs.

    address: the cluster (default $RAY_ADDRESS; unset: a local Ray bound to 127.0.0.1, started
    once per process and kept). An already initialised Ray (e.g. a test's ray.init) is used as
    it is. max_actors caps the actors of one job."""

    name = "ray"

    def __init__(self, address: str | None = None, max_actors: int | None = None):
        self.address = address if address is not None else os.environ.get(RAY_ADDRESS_ENV)
        self.max_actors = max_actors

    # ---- cluster ---------------------------------------------------------------------

    def _ray(self) -> Any:
        if self.address:
            import ray

            if not ray.is_initialized():
                ray.init(address=self.address, include_dashboard=False)
            return ray
        return init_local_ray()

    def _actor_options(self, ray: Any) -> tuple[dict, int]:
        """(ray.remote options of one actor, how many actors the cluster can hold)."""
        res = ray.cluster_resources()
        gpus = int(res.get("GPU", 0))
        env = {k: os.environ[k] for k in PASSED_ENV if os.environ.get(k)}
        env["XLA_PYTHON_CLIENT_PREALLOCATE"] = "false"
        if gpus >= 1:
            env["XLA_PYTHON_CLIENT_MEM_FRACTION"] = os.environ.get(
                "XLA_PYTHON_CLIENT_MEM_FRACTION", GPU_MEM_FRACTION
            )
            opts = {"num_gpus": 1, "num_cpus": 1}
            slots = gpus
        else:
            env["JAX_PLATFORMS"] = "cpu"
            opts = {"num_gpus": 0, "num_cpus": 1}
            slots = max(1, int(res.get("CPU", 1)))
        opts["runtime_env"] = {"env_vars": env}
        return opts, slots

    # ---- batches ---------------------------------------------------------------------

    def run_batches(
        self,
        fn: BatchFn,
        spec: dict,
        trials: Sequence[dict],
        settings: dict,
        *extra: Any,
        progress: Callable[[dict], None] | None = None,
        should_stop: Callable[[], bool] | None = None,
    ) -> list[Any]:
        """fn on every batch, on the actors; results in batch order. A batch's exception is
        raised here as itself (e.g. SpecError); should_stop() -> True kills the actors and
        raises core.runner.Cancelled."""
        if not trials:
            return []
        ray = self._ray()
        opts, slots = self._actor_options(ray)
        n_actors = min(slots, self.max_actors or slots, len(trials))
        size = (settings.get("batch") or {}).get("batch_size") or math.ceil(len(trials) / n_actors)
        batches = split(list(trials), int(size))
        n_actors = min(n_actors, len(batches))
        actor_cls = ray.remote(**opts)(_BatchActor)
        actors = [actor_cls.remote() for _ in range(n_actors)]
        common = [ray.put(x) for x in (spec, settings, *extra)]
        results: list[Any] = [None] * len(batches)
        running: dict[Any, tuple[int, Any]] = {}
        todo = list(range(len(batches)))
        idle = list(actors)
        done = 0
        _notify(progress, {"stage": "dispatch", "executor": "ray", "tasks": len(batches),
                           "actors": n_actors, "total": len(trials)})  # fmt: skip
        try:
            while todo or running:
                while todo and idle:
                    k, a = todo.pop(0), idle.pop(0)
                    ref = a.run.remote(fn, common[0], batches[k], common[1], *common[2:])
                    running[ref] = (k, a)
                if should_stop is not None and should_stop():
                    from core.runner import Cancelled

                    raise Cancelled(f"stopped with {len(todo) + len(running)} Ray batches left")
                ready, _ = ray.wait(list(running), num_returns=1, timeout=POLL_S)
                for ref in ready:
                    k, a = running.pop(ref)
                    results[k] = _get(ray, ref)
                    idle.append(a)
                    done += len(batches[k])
                    _notify(progress, {"stage": "batch", "executor": "ray", "task": k + 1,
                                       "tasks": len(batches), "done": done,
                                       "total": len(trials)})  # fmt: skip
        finally:
            for a in actors:
                ray.kill(a)
        return results


class _BatchActor:
    """One Ray worker process (per GPU): runs batch functions; JAX compiles stay cached in it
    for the actor's life (one job)."""

    def run(self, fn: BatchFn, spec: dict, trials: list, settings: dict, *extra: Any) -> Any:
        from core.runner import configure_jax  # the worker's compile cache and matmul precision

        configure_jax()
        t0 = time.perf_counter()
        out = fn(spec, trials, settings, *extra)
        if isinstance(out, dict):
            out = {**out, "worker": {"pid": os.getpid(), "wall_s": time.perf_counter() - t0}}
        return out


def _get(ray: Any, ref: Any) -> Any:
    """ray.get, re-raising a task's own exception (not Ray's wrapper) where there is one."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as exc:
        cause = getattr(exc, "cause", None)
        if isinstance(cause, BaseException):
            cause.add_note(f"raised in a Ray worker:\n{exc}")
            raise cause from None
        raise


def _notify(progress: Callable[[dict], None] | None, msg: dict) -> None:
    if progress is not None:
        progress(msg)
