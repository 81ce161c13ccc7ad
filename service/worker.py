"""Worker processes that claim and run jobs (spawned, never forked: JAX must not be forked).

The worker imports core.runner lazily, inside the spawned process, so the HTTP process never
loads JAX. Progress callbacks heartbeat the lease, append job events and read the cancel flag;
`should_stop` turns that flag into the runner's Cancelled at its next iteration; the job itself
is finished as `cancelled` at the first heartbeat that sees the flag (the runner may only poll
should_stop between iterations), and the run's late result is then discarded by the fence.

A database error in the loop (connection terminated, SQLite busy) is logged and retried with
backoff; it never ends the worker.

Test-only fault injection (off unless set): EXECHOI_FAULT_INJECT=
  crash_after_progress  the worker process SIGKILLs itself right after recording the first
                        progress event of a job (a worker that crashes on every attempt);
  nan_result            after a real run returns, one metric and one array of its Result are
                        set to NaN (a forced numerical divergence of a real result).
"""

from __future__ import annotations

import importlib
import logging
import multiprocessing as mp
import os
import signal
import socket
import threading
import time
import traceback
import uuid
from typing import Any

from sqlalchemy.exc import DBAPIError
from sqlalchemy.orm import Session, sessionmaker

from service.db import make_engine, session_factory
from service.models import JobStatus
from service.outcome import outcome_from_result, sanitize
from service.queue import (
    Claim,
    LeaseLost,
    Outcome,
    claim,
    finish,
    heartbeat,
    reap,
    register_worker,
    worker_alive,
)

log = logging.getLogger("exechoi.worker")
FAULT_ENV = "EXECHOI_FAULT_INJECT"
FAULTS = frozenset({"", "crash_after_progress", "nan_result"})
DB_RETRY_S = (0.5, 1.0, 2.0, 4.0, 8.0)
LOCAL_WORKER_NICE = 10  # serve's spawned workers: status reads stay fast while jobs run
EXECUTOR_ENV = "EXECHOI_EXECUTOR"  # where sweep batches run: local (default) | ray
# GPU memory policy of a worker process (the only JAX process on its GPU): allocate on demand
# (no 75 % grab at start, so a second process or Ray's object store on the host is not starved)
# up to 90 % of the card; core.evaluate.batch plans batch sizes from what is left of that.
XLA_GPU_DEFAULTS = {
    "XLA_PYTHON_CLIENT_PREALLOCATE": "false",
    "XLA_PYTHON_CLIENT_MEM_FRACTION": "0.9",
}
NVIDIA_PROC = "/proc/driver/nvidia/gpus"


def host_gpus(proc_dir: str = NVIDIA_PROC, environ: dict[str, str] | None = None) -> list[str]:
    """The GPUs a worker of this host may be pinned to: CUDA_VISIBLE_DEVICES's entries when set,
    else one index per NVIDIA device the driver lists (none without the driver)."""
    env = os.environ if environ is None else environ
    visible = env.get("CUDA_VISIBLE_DEVICES")
    if visible is not None:
        return [v.strip() for v in visible.split(",") if v.strip() and v.strip() != "-1"]
    try:
        return [str(i) for i in range(len(os.listdir(proc_dir)))]
    except OSError:
        return []


def worker_env(index: int | None, gpus: list[str]) -> dict[str, str]:
    """Environment of local worker `index`: the XLA GPU memory policy and, on a GPU host, one
    GPU per worker process (CUDA_VISIBLE_DEVICES = its GPU; workers beyond the GPU count share
    round-robin, which serve warns about)."""
    env = dict(XLA_GPU_DEFAULTS)
    if index is not None and gpus:
        env["CUDA_VISIBLE_DEVICES"] = gpus[index % len(gpus)]
    return env


def fault_injected() -> str:
    """The test-only fault named by EXECHOI_FAULT_INJECT ('' = none, the default)."""
    fault = os.environ.get(FAULT_ENV, "").strip()
    if fault not in FAULTS:
        raise ValueError(f"{FAULT_ENV}: must be one of {sorted(FAULTS - {''})} (got {fault!r})")
    return fault


def new_worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"


class _Lease:
    """Keeps the lease alive between progress events (long XLA compiles) in a thread."""

    def __init__(
        self,
        factory: sessionmaker[Session],
        c: Claim,
        lease_s: float,
        timeout_s: float | None = None,
    ):
        self.factory, self.c, self.lease_s, self.timeout_s = factory, c, lease_s, timeout_s
        self._t0 = time.monotonic()
        self.cancel = False
        self.lost = False
        self.finished = False  # the job was finished here (cancelled at a heartbeat)
        self.fault = fault_injected()
        self._last_event = 0.0
        self._last_stage: Any = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, daemon=True)

    def __enter__(self) -> _Lease:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=10)

    def _beat(self) -> None:
        while not self._stop.wait(max(self.lease_s / 3.0, 0.2)):
            if self.timeout_s is not None and time.monotonic() - self._t0 > self.timeout_s:
                self._time_out()
                return
            self._touch(None)

    def _time_out(self) -> None:
        """A run past the job timeout (e.g. a hung XLA call) fails loudly: the job is
        finished as `timeout` and this worker process exits (serve restarts local workers)."""
        msg = f"run exceeded the job timeout of {self.timeout_s:.0f} s"
        log.error("job %s: %s; worker exits", self.c.job_id, msg)
        self.lost = self.cancel = True
        try:
            finish(self.factory, self.c, Outcome(JobStatus.failed, msg, "timeout"))
        except Exception:
            log.exception("could not record the timeout of job %s", self.c.job_id)
        os._exit(70)

    def _touch(self, progress: dict[str, Any] | None) -> None:
        if self.lost or self.finished:
            return
        try:
            self.cancel = heartbeat(self.factory, self.c, self.lease_s, progress) or self.cancel
        except LeaseLost:
            self.lost = self.cancel = True
            log.warning("job %s attempt %s: lease lost (heartbeat fenced out)", self.c.job_id,
                        self.c.attempt)  # fmt: skip
        except Exception:  # a DB hiccup must not kill the run; the next beat retries
            log.exception("heartbeat failed for job %s", self.c.job_id)
        if progress is not None and self.fault == "crash_after_progress":
            log.error("%s=crash_after_progress: worker kills itself", FAULT_ENV)
            os.kill(os.getpid(), signal.SIGKILL)
        if self.cancel and not self.lost:
            self._finish_cancelled()

    def _finish_cancelled(self) -> None:
        """Cancel requested: the job ends now, at this heartbeat, whatever the runner is doing
        (it stops at its next should_stop poll; its result, if any, is discarded)."""
        try:
            finish(
                self.factory,
                self.c,
                Outcome(JobStatus.cancelled, "cancelled on request", "cancelled"),
            )
            self.finished = True
            log.info("job %s cancelled at a heartbeat", self.c.job_id)
        except LeaseLost:
            self.lost = True
        except Exception:
            log.exception("could not record the cancellation of job %s", self.c.job_id)

    def progress(self, p: dict[str, Any]) -> None:
        """The runner's progress callback: throttled to ~4 events/s, stage changes always."""
        clean, _ = sanitize(dict(p))
        now = time.monotonic()
        last_iter = clean.get("iteration") is not None and clean.get("iteration") == clean.get(
            "iterations"
        )
        if clean.get("stage") != self._last_stage or last_iter or now - self._last_event >= 0.25:
            self._last_stage, self._last_event = clean.get("stage"), now
            self._touch(clean)

    def should_stop(self) -> bool:
        return self.cancel or self.lost or self.finished


def _call_runner(runner: Any, c: Claim, lease: _Lease) -> Any:
    from core.spec import parse_spec

    spec = parse_spec(c.spec)
    kw = {"progress": lease.progress, "should_stop": lease.should_stop}
    opts = c.options or {}
    if c.kind == "execute":
        return runner.run(spec, c.method, **kw)
    if c.kind == "draft":
        if hasattr(runner, "draft"):
            return runner.draft(spec, **kw)
        return runner.run(spec, "draft-only", **kw)
    fn_name = {"eval": "evaluate", "sweep": "sweep"}[c.kind]
    if not hasattr(runner, fn_name):
        raise _Unavailable(f"kind not available yet: core.runner has no '{fn_name}'")
    if c.kind == "eval":
        return runner.evaluate(spec, c.method, trials=opts.get("trials", 1), **kw)
    return runner.sweep(
        spec, c.method, grid=opts.get("grid") or {}, trials=opts.get("trials", 1), **kw
    )


class _Unavailable(Exception):
    pass


def _poison(result: Any) -> None:
    """Test-only (EXECHOI_FAULT_INJECT=nan_result): a NaN in a real result's metrics/arrays."""
    import numpy as np

    log.error("%s=nan_result: forcing NaN into the result", FAULT_ENV)
    result.metrics["phys/work_kj"] = float("nan")
    arrays = getattr(result, "arrays", None) or {}
    for name, value in list(arrays.items()):
        a = np.array(value, dtype=float, copy=True)
        if a.size:
            a.flat[0] = np.nan
            arrays[name] = a
            break


def run_claim(
    factory: sessionmaker[Session], c: Claim, lease_s: float, timeout_s: float | None = None
) -> Outcome | None:
    """Run one claimed job and write its outcome, fenced; None if the lease was lost.

    With timeout_s, a run that takes longer ends this process (only in worker processes)."""
    with _Lease(factory, c, lease_s, timeout_s) as lease:
        out = _execute(c, lease)
    if lease.finished:
        log.info("job %s attempt %s: finished as cancelled; run output discarded", c.job_id,
                 c.attempt)  # fmt: skip
        return Outcome(JobStatus.cancelled, "cancelled on request", "cancelled")
    if lease.lost:
        log.warning("job %s attempt %s: lease lost, result discarded", c.job_id, c.attempt)
        return None
    for wait_s in (*DB_RETRY_S, None):
        try:
            finish(factory, c, out)
            return out
        except LeaseLost:
            log.warning("job %s attempt %s: lease lost at finish", c.job_id, c.attempt)
            return None
        except DBAPIError:
            if wait_s is None:
                raise
            log.exception("finish of job %s failed; retrying in %.1f s", c.job_id, wait_s)
            time.sleep(wait_s)
    return None


def _execute(c: Claim, lease: _Lease) -> Outcome:
    try:
        runner = importlib.import_module("core.runner")
    except ImportError as exc:
        return Outcome(
            JobStatus.failed, f"core.runner is not available: {exc}", "runner_unavailable"
        )
    cancelled = getattr(runner, "Cancelled", None)
    try:
        result = _call_runner(runner, c, lease)
        if lease.fault == "nan_result":
            _poison(result)
        return outcome_from_result(result)
    except _Unavailable as exc:
        return Outcome(JobStatus.failed, str(exc), "kind_unavailable")
    except Exception as exc:
        if cancelled is not None and isinstance(exc, cancelled):
            return Outcome(JobStatus.cancelled, "cancelled on request", "cancelled")
        infeasible = getattr(runner, "Infeasible", None)
        if infeasible is not None and isinstance(exc, infeasible):
            reason = getattr(exc, "reason", str(exc))
            return Outcome(JobStatus.failed, f"infeasible variant: {reason}", "infeasible")
        from core.spec import SpecError

        cls = "bad_spec" if isinstance(exc, SpecError) else "runner_error"
        tb = traceback.format_exc(limit=8)
        log.error("job %s failed: %s", c.job_id, tb)
        return Outcome(JobStatus.failed, f"{type(exc).__name__}: {exc}"[:4000], cls)


def _wait(stop_event: Any, seconds: float) -> None:
    if stop_event is not None:
        stop_event.wait(seconds)
    else:
        time.sleep(seconds)


def _probe_runner() -> dict[str, Any] | None:
    """Import core.runner; the kinds it offers, or None (logged) when it cannot be imported."""
    try:
        runner = importlib.import_module("core.runner")
    except Exception as exc:
        log.warning("core.runner cannot be imported (%s); not claiming jobs yet", exc)
        return None
    optional = (("eval", "evaluate"), ("sweep", "sweep"))
    return {"kinds": ["execute", "draft"] + [k for k, f in optional if hasattr(runner, f)]}


def worker_main(
    db_url: str,
    *,
    lease_s: float = 60.0,
    poll_s: float = 1.0,
    reaper_interval_s: float = 5.0,
    stop_event: Any = None,
    max_jobs: int | None = None,
    job_timeout_s: float | None = 3600.0,
    nice: int = 0,
    executor: str | None = None,
    env: dict[str, str] | None = None,
) -> None:
    """The worker loop: reap, claim, run, repeat until stop_event is set, SIGTERM arrives, or
    max_jobs are done. stop_event is an in-process threading.Event (a multiprocessing Event
    can deadlock its setter when a waiting process is killed, so processes get SIGTERM)."""
    stop_event = stop_event or threading.Event()
    for k, v in (env or XLA_GPU_DEFAULTS).items():  # before JAX loads (with core.runner)
        if k == "CUDA_VISIBLE_DEVICES":
            os.environ[k] = v
        else:
            os.environ.setdefault(k, v)
    if executor is not None:  # the executor hand-off: core.evaluate reads EXECHOI_EXECUTOR
        os.environ[EXECUTOR_ENV] = executor
    if nice:
        os.nice(nice)  # local workers yield the CPU to the HTTP process they share a host with
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, lambda *_: stop_event.set())
    logging.basicConfig(level=logging.INFO, format="%(asctime)s worker %(message)s")
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", os.path.abspath(".jax_cache"))
    engine = make_engine(db_url)
    factory = session_factory(engine)
    wid = new_worker_id()
    fault_injected()  # an unknown EXECHOI_FAULT_INJECT value stops the worker at start
    from core.evaluate.executors import executor_name

    ex = executor_name()  # so does an unknown EXECHOI_EXECUTOR (the message names it)
    log.info("worker %s started on %s (executor %s, GPU %s)", wid,
             engine.url.render_as_string(hide_password=True), ex,
             os.environ.get("CUDA_VISIBLE_DEVICES", "all"))  # fmt: skip
    done, backoff = 0, 0
    loop = _Loop(factory, wid, lease_s, reaper_interval_s)
    try:
        while not (stop_event is not None and stop_event.is_set()):
            try:
                c = loop.poll()
                backoff = 0
            except DBAPIError as exc:  # connection terminated, database locked: retry
                wait_s = DB_RETRY_S[min(backoff, len(DB_RETRY_S) - 1)]
                backoff += 1
                log.warning("database error in the worker loop (%s); retry in %.1f s",
                            type(exc).__name__, wait_s)  # fmt: skip
                _wait(stop_event, wait_s)
                continue
            if c is None:
                _wait(stop_event, poll_s)
                continue
            log.info("claimed job %s (%s/%s) attempt %s", c.job_id, c.kind, c.method, c.attempt)
            out = run_claim(factory, c, lease_s, job_timeout_s)
            log.info("job %s -> %s", c.job_id, out.status if out else "lease lost")
            done += 1
            if max_jobs is not None and done >= max_jobs:
                break
    finally:
        engine.dispose()


class _Loop:
    """One pass of the worker's housekeeping (probe, reap, alive) and a claim."""

    def __init__(
        self, factory: sessionmaker[Session], wid: str, lease_s: float, reaper_interval_s: float
    ):
        self.factory, self.wid = factory, wid
        self.lease_s, self.reaper_interval_s = lease_s, reaper_interval_s
        self.caps: dict[str, Any] | None = None
        self.registered = False
        self.next_reap = self.next_alive = self.next_probe = 0.0

    def poll(self) -> Claim | None:
        now = time.monotonic()
        if self.caps is None and now >= self.next_probe:
            # Import the engine before claiming: while core.runner cannot be imported no
            # job is claimed (so none is failed for it); the import is retried every 30 s.
            self.caps = _probe_runner()
            self.next_probe = now + 30.0
            self.registered = False
        if not self.registered:
            caps = self.caps or {}
            register_worker(self.factory, self.wid, socket.gethostname(), os.getpid(), caps)
            self.registered = True
        if now >= self.next_reap:
            reap(self.factory)
            self.next_reap = now + self.reaper_interval_s
        if now >= self.next_alive:
            worker_alive(self.factory, self.wid)
            self.next_alive = now + 5.0
        return claim(self.factory, self.wid, self.lease_s) if self.caps is not None else None


class LocalWorkers:
    """N spawned worker processes (spawn start method: never fork a JAX process)."""

    def __init__(self, db_url: str, n: int, **worker_kw: Any):
        self.ctx = mp.get_context("spawn")
        self.stopping = False
        self.db_url, self.worker_kw = db_url, worker_kw
        self.gpus = host_gpus()
        if self.gpus and n > len(self.gpus):
            log.warning("%d local workers on %d GPUs: workers share GPUs (one per GPU is best)",
                        n, len(self.gpus))  # fmt: skip
        self.procs: list[Any] = [self._spawn(i) for i in range(n)]

    def _spawn(self, i: int) -> Any:
        p = self.ctx.Process(
            target=worker_main,
            args=(self.db_url,),
            kwargs={"nice": LOCAL_WORKER_NICE, "env": worker_env(i, self.gpus), **self.worker_kw},
            name=f"exechoi-worker-{i}",
            daemon=True,
        )
        p.start()
        return p

    def restart_dead(self) -> int:
        """Replace workers that exited (crash, job timeout); the number restarted."""
        if self.stopping:
            return 0
        n = 0
        for i, p in enumerate(self.procs):
            if not p.is_alive():
                log.warning("local worker %s exited (code %s); restarting", p.name, p.exitcode)
                self.procs[i] = self._spawn(i)
                n += 1
        return n

    def stop(self, grace_s: float = 5.0) -> None:
        """SIGTERM every worker (each finishes its idle wait and exits); kill any still busy
        after the grace period (its lease expires and the reaper requeues the job)."""
        self.stopping = True
        for p in self.procs:
            if p.is_alive():
                p.terminate()
        deadline = time.monotonic() + grace_s
        for p in self.procs:
            p.join(timeout=max(0.0, deadline - time.monotonic()))
        for p in self.procs:
            if p.is_alive():
                p.kill()
                p.join(timeout=5)
