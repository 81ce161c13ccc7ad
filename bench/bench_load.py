"""Bounded loopback load test: open-loop status reads at a fixed rate while real jobs run.

A real `exechoi serve` (uvicorn, SQLite by default or --db) with local workers on 127.0.0.1;
real draft-only jobs are submitted first, then GET /v1/jobs/{id} is sent at --rate requests/s
for --duration s (at most 60) from an httpx async client; then submissions beyond the
per-owner queue cap must get 429 and every job that got a 202 must still be stored.

    .venv/bin/python bench/bench_load.py --rate 200 --duration 30 --workers 1

The status reads go over a minimal keep-alive HTTP/1.1 client (`RawHTTP`, uvloop): httpx spent
~3 ms of CPU per request, more than the server, on the same 2 cores (`--client httpx` still
measures with it). Prints one JSON object: p50/p95/p99/max latency [ms] (from send, and from the
scheduled send time, which also counts client lag), error count and rate, achieved rate, the API
process's and the client's CPU time per request (independent of what else loads the machine),
the load average before and after, cap results.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parents[1]
KEY_A = "exh_loada001_" + "a" * 32
KEY_B = "exh_loadb002_" + "b" * 32
MAX_DURATION_S = 60.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def start_server(
    data_dir: Path, db_url: str | None = None, workers: int = 0, env: dict[str, str] | None = None
) -> Iterator[tuple[str, int]]:
    """`exechoi serve` on a free loopback port; yields (base URL, pid) once /healthz answers."""
    port = free_port()
    full_env = {
        **os.environ,
        "EXECHOI_API_KEYS": f"alice:{KEY_A},bob:{KEY_B}",
        "EXECHOI_WORKER_POLL_S": "0.3",
        **(env or {}),
    }
    cmd = [sys.executable, "-c", "from core.cli import main; main()", "serve", "--host",
           "127.0.0.1", "--port", str(port), "--workers", str(workers), "--data-dir",
           str(data_dir), "--no-demo"] + (["--db", db_url] if db_url else [])  # fmt: skip
    log = (data_dir / "serve.log").open("w")
    proc = subprocess.Popen(cmd, cwd=ROOT, env=full_env, stdout=log, stderr=subprocess.STDOUT)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 90
        while True:
            if proc.poll() is not None:
                raise RuntimeError((data_dir / "serve.log").read_text()[-2000:])
            try:
                if httpx.get(f"{base}/healthz", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError("serve did not answer /healthz within 90 s")
            time.sleep(0.2)
        yield base, proc.pid
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
        log.close()


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process (all its threads) from /proc."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class RawHTTP:
    """One keep-alive HTTP/1.1 connection that speaks just enough for GET with a
    Content-Length answer. Any other answer, a closed or reset connection or a timeout raises
    (the caller counts an error; the next request opens a new connection)."""

    def __init__(self, base: str, headers: dict[str, str]):
        url = httpx.URL(base)
        self.host, self.port = url.host, url.port or 80
        lines = [f"Host: {self.host}:{self.port}", *(f"{k}: {v}" for k, v in headers.items())]
        self.head = ("\r\n".join(lines) + "\r\n\r\n").encode()
        self.reader: asyncio.StreamReader | None = None
        self.writer: asyncio.StreamWriter | None = None

    async def get(self, path: str) -> tuple[int, bytes]:
        try:
            if self.writer is None:
                self.reader, self.writer = await asyncio.open_connection(self.host, self.port)
            assert self.reader is not None
            self.writer.write(b"GET " + path.encode() + b" HTTP/1.1\r\n" + self.head)
            head = (await self.reader.readuntil(b"\r\n\r\n")).lower()
            status = int(head[9:12])
            at = head.find(b"\r\ncontent-length:")
            if at < 0:
                raise ValueError("no content-length")
            n = int(head[at + 17 : head.index(b"\r\n", at + 2)])
            body = await self.reader.readexactly(n)
            if b"\r\nconnection: close" in head:
                await self.close()
            return status, body
        except BaseException:
            await self.close()
            raise

    async def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = self.reader = None


def _pct(xs: list[float], q: float) -> float | None:
    if not xs:
        return None
    xs = sorted(xs)
    return round(xs[min(len(xs) - 1, int(q * len(xs)))], 2)


async def status_load(
    base: str,
    key: str,
    job_ids: list[str],
    rate_hz: float,
    duration_s: float,
    max_in_flight: int = 16,
    client_kind: str = "raw",
) -> dict[str, Any]:
    """Open loop: request i is due at t0 + i / rate, sent by one of `max_in_flight` client
    connections (more only thrash a 2-core box). A request that cannot be sent on time waits
    for a connection: `p99_from_schedule_ms` counts that lag, `p99_ms` only the exchange.
    A read counts as an error unless it is a 200 whose JSON is the job asked for.
    client_kind: 'raw' (one RawHTTP per sender) or 'httpx' (one pooled AsyncClient)."""
    duration_s = min(duration_s, MAX_DURATION_S)
    n = int(rate_hz * duration_s)
    lat_ms: list[float] = []
    sched_ms: list[float] = []
    errors: dict[str, int] = {}
    headers = {"Authorization": f"Bearer {key}"}
    limits = httpx.Limits(max_connections=max_in_flight, max_keepalive_connections=max_in_flight)
    timeout = httpx.Timeout(10.0, pool=None)  # waiting for a free connection is not an error
    queue: asyncio.Queue[tuple[int, float]] = asyncio.Queue()
    unsent = 0
    async with httpx.AsyncClient(base_url=base, headers=headers, limits=limits,
                                 timeout=timeout) as client:  # fmt: skip

        async def exchange(raw: RawHTTP | None, job_id: str) -> tuple[bool, str]:
            try:
                if raw is None:
                    r = await client.get(f"/v1/jobs/{job_id}")
                    status, body = r.status_code, r.content
                else:
                    async with asyncio.timeout(10.0):
                        status, body = await raw.get(f"/v1/jobs/{job_id}")
            except (httpx.HTTPError, OSError, TimeoutError, ValueError,
                    asyncio.IncompleteReadError, asyncio.LimitOverrunError) as exc:  # fmt: skip
                return False, type(exc).__name__
            if status != 200:
                return False, str(status)
            try:
                return json.loads(body)["id"] == job_id, "wrong body"
            except (ValueError, KeyError, TypeError):
                return False, "bad body"

        async def sender() -> None:
            nonlocal unsent
            raw = RawHTTP(base, headers) if client_kind == "raw" else None
            while True:
                i, due = await queue.get()
                if i < 0:
                    if raw is not None:
                        await raw.close()
                    return
                if time.perf_counter() > hard_stop:  # the run is bounded: skip, count it
                    unsent += 1
                    continue
                await asyncio.sleep(max(0.0, due - time.perf_counter()))
                t = time.perf_counter()
                ok, code = await exchange(raw, job_ids[i % len(job_ids)])
                end = time.perf_counter()
                if ok:
                    lat_ms.append((end - t) * 1000)
                    sched_ms.append((end - due) * 1000)
                else:
                    errors[code] = errors.get(code, 0) + 1

        cpu0 = time.process_time()
        t0 = time.perf_counter() + 0.2
        hard_stop = t0 + MAX_DURATION_S
        for i in range(n):
            queue.put_nowait((i, t0 + i / rate_hz))
        for _ in range(max_in_flight):
            queue.put_nowait((-1, 0.0))
        await asyncio.gather(*(sender() for _ in range(max_in_flight)))
        wall = time.perf_counter() - t0
        client_cpu_ms = (time.process_time() - cpu0) / max(n - unsent, 1) * 1e3
    n_err = sum(errors.values())
    return {
        "requests": n - unsent, "unsent_at_60s": unsent, "rate_target_hz": rate_hz,
        "rate_achieved_hz": round((n - unsent) / wall, 1),
        "duration_s": round(wall, 2), "in_flight_max": max_in_flight, "errors": n_err,
        "error_rate": round(n_err / max(n, 1), 5), "error_kinds": errors,
        "p50_ms": _pct(lat_ms, 0.50), "p95_ms": _pct(lat_ms, 0.95), "p99_ms": _pct(lat_ms, 0.99),
        "max_ms": _pct(lat_ms, 1.0), "p99_from_schedule_ms": _pct(sched_ms, 0.99),
        "client": client_kind, "client_cpu_ms_per_request": round(client_cpu_ms, 2),
    }  # fmt: skip


def submit(base: str, key: str, spec: dict[str, Any], name: str) -> httpx.Response:
    body = {"kind": "execute", "method": "draft-only", "spec": {**spec, "name": name}}
    return httpx.post(f"{base}/v1/jobs", json=body, headers={"Authorization": f"Bearer {key}"})


def cap_check(base: str, key: str, spec: dict[str, Any], cap: int, extra: int) -> dict[str, Any]:
    """Submit cap + extra jobs: beyond the cap -> 429; every 202'd job is still stored."""
    codes, accepted = [], []
    for i in range(cap + extra):
        r = submit(base, key, spec, f"cap {i}")
        codes.append(r.status_code)
        if r.status_code == 202:
            accepted.append(r.json()["id"])
    auth = {"Authorization": f"Bearer {key}"}
    missing = [j for j in accepted if httpx.get(f"{base}/v1/jobs/{j}", headers=auth).status_code
               != 200]  # fmt: skip
    listed = httpx.get(f"{base}/v1/jobs?limit=200", headers=auth).json()["total"]
    for j in accepted:  # leave nothing queued behind
        httpx.post(f"{base}/v1/jobs/{j}/cancel", headers=auth)
    return {
        "cap": cap, "submitted": cap + extra, "accepted_202": len(accepted),
        "refused_429": codes.count(429), "other": [c for c in codes if c not in (202, 429)],
        "missing_after": len(missing), "listed": listed,
    }  # fmt: skip


def real_spec() -> dict[str, Any]:
    import yaml

    data = yaml.safe_load((ROOT / "examples" / "lift_carry_place.yaml").read_text())
    data["execution"].update({"dt_s": 1 / 15, "horizon": 150, "iterations": 0})
    return data


def _run_async(coro: Any) -> Any:
    """asyncio.run on uvloop when it is installed (the client's own CPU per request halves)."""
    try:
        import uvloop
    except ImportError:
        return asyncio.run(coro)
    with asyncio.Runner(loop_factory=uvloop.new_event_loop) as runner:
        return runner.run(coro)


def run_bench(
    rate: float, duration: float, workers: int, db_url: str | None, client_kind: str = "raw"
) -> dict[str, Any]:
    spec = real_spec()
    cap = 5
    with tempfile.TemporaryDirectory(prefix="bench-load-") as d:
        env = {"EXECHOI_MAX_QUEUED_PER_OWNER": str(cap)}
        with start_server(Path(d), db_url, workers, env) as (base, pid):
            jobs = [submit(base, KEY_A, spec, f"load {i}").json()["id"] for i in range(3)]
            if workers:  # wait until a real job is running
                deadline = time.monotonic() + 300
                while time.monotonic() < deadline and not any(
                    httpx.get(f"{base}/v1/jobs/{j}", headers={"Authorization": f"Bearer {KEY_A}"})
                    .json()["status"] == "running" for j in jobs
                ):  # fmt: skip
                    time.sleep(1)
            cpu0, load0 = cpu_s(pid), os.getloadavg()
            reads = status_load(base, KEY_A, jobs, rate, duration, client_kind=client_kind)
            load = _run_async(reads)
            load["loadavg_1_5_15_before"] = [round(x, 2) for x in load0]
            load["loadavg_1_5_15_after"] = [round(x, 2) for x in os.getloadavg()]
            # what one status read costs the API process, whatever else loads the machine
            cpu_ms = (cpu_s(pid) - cpu0) / max(load["requests"], 1) * 1e3
            load["server_cpu_ms_per_request"] = round(cpu_ms, 2)
            auth = {"Authorization": f"Bearer {KEY_A}"}
            states = [httpx.get(f"{base}/v1/jobs/{j}", headers=auth).json()["status"] for j in jobs]
            cap_res = cap_check(base, KEY_B, spec, cap, extra=3)
            for j in jobs:
                httpx.post(f"{base}/v1/jobs/{j}/cancel", headers=auth)
    return {"load": load, "job_states_during": states, "cap": cap_res, "workers": workers,
            "db": "postgresql" if db_url else "sqlite"}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=200.0, help="status reads per second")
    ap.add_argument("--duration", type=float, default=30.0, help="seconds (at most 60)")
    ap.add_argument("--workers", type=int, default=1, help="local workers running real jobs")
    ap.add_argument("--db", default=None, help="database URL (default SQLite in a temp dir)")
    ap.add_argument("--client", choices=["raw", "httpx"], default="raw", help="status client")
    a = ap.parse_args()
    res = run_bench(a.rate, min(a.duration, MAX_DURATION_S), a.workers, a.db, a.client)
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
