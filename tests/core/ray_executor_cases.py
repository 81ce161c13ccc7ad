"""core.evaluate.executors: the executor is chosen from EXECHOI_EXECUTOR; a tiny sweep run by
the local executor and by Ray (a local Ray on this machine, CPU only, every server on
127.0.0.1) gives a complete grid and the same per-replay rows on the same seeds.

The sweep: 2 masses × 1 friction × 1 replay of the pd-only method (the forward physics graph:
an exechoi R = 0 sweep compiles the BPTT step once per process, 10+ min on the shared 2-core
CPU), an 8-frame window of the nominal draft (drafted once per session by the shared fixture),
batch size 1, so the Ray run is split into 2 batch tasks. Ray's worker process compiles its
own graphs (JAX_COMPILATION_CACHE_DIR is passed to it through runtime_env). Same seeds, same
graphs, same CPU: the rows are identical exactly.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import pytest

WINDOW = ("grasp", 8)
MASSES = [8.0, 16.0]


# ---- host only -------------------------------------------------------------------------


def test_executor_is_chosen_from_the_environment(monkeypatch):
    from core.evaluate.executors import (
        LocalExecutor,
        RayExecutor,
        executor_name,
        get_executor,
    )

    monkeypatch.delenv("EXECHOI_EXECUTOR", raising=False)
    assert executor_name() == "local"
    assert isinstance(get_executor(None), LocalExecutor)
    monkeypatch.setenv("EXECHOI_EXECUTOR", "")
    assert executor_name() == "local"
    monkeypatch.setenv("EXECHOI_EXECUTOR", " Ray ")
    assert executor_name() == "ray"
    assert isinstance(get_executor(None), RayExecutor)
    assert isinstance(get_executor("local"), LocalExecutor)  # an explicit name wins
    monkeypatch.setenv("EXECHOI_EXECUTOR", "dask")
    msg = r"^EXECHOI_EXECUTOR: must be one of local, ray \(got 'dask'\)$"
    with pytest.raises(ValueError, match=msg):
        get_executor(None)
    ex = LocalExecutor()
    assert get_executor(ex) is ex  # an executor object is used as it is


def test_ray_address_comes_from_the_environment(monkeypatch):
    from core.evaluate.executors import RayExecutor, split

    monkeypatch.setenv("RAY_ADDRESS", "10.9.8.7:6379")  # never contacted: nothing is run
    assert RayExecutor().address == "10.9.8.7:6379"
    monkeypatch.delenv("RAY_ADDRESS")
    assert RayExecutor().address is None
    assert split(list(range(5)), 2) == [[0, 1], [2, 3], [4]]
    with pytest.raises(ValueError, match="batch size must be >= 1"):
        split([1], 0)


# ---- a tiny sweep, local and on Ray ---------------------------------------------------


def _listening_sockets() -> dict[int, str]:
    """inode -> local address of every listening TCP socket on this machine."""
    out = {}
    for name in ("tcp", "tcp6"):
        for line in Path(f"/proc/net/{name}").read_text().splitlines()[1:]:
            f = line.split()
            if f[3] == "0A":  # LISTEN
                out[int(f[9])] = f[1].split(":")[0]
    return out


def _ray_socket_inodes() -> set[int]:
    """Socket inodes held by Ray's processes (gcs_server, raylet, ray:: workers, ...)."""
    inodes = set()
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
            if pid == str(os.getpid()) or not (
                "site-packages/ray/" in cmd or cmd.startswith("ray::")
            ):
                continue
            for fd in os.listdir(f"/proc/{pid}/fd"):
                link = os.readlink(f"/proc/{pid}/fd/{fd}")
                if link.startswith("socket:["):
                    inodes.add(int(link[8:-1]))
        except OSError:
            continue
    return inodes


def _is_loopback(hex_addr: str) -> bool:
    if len(hex_addr) == 8:  # IPv4, little-endian: 0100007F = 127.0.0.1
        return hex_addr.endswith("7F")
    v4mapped = hex_addr[:24] == "0000000000000000FFFF0000"
    return hex_addr == "00000000000000000000000001000000" or (v4mapped and hex_addr.endswith("7F"))


@pytest.fixture(scope="module")
def local_ray():
    """A local Ray for this module: 1 CPU, no dashboard, every server on 127.0.0.1."""
    from core.evaluate.executors import init_local_ray

    ray = init_local_ray(num_cpus=1, object_store_memory=200 * 2**20)
    yield ray
    ray.shutdown()


@pytest.fixture(scope="module")
def tiny_sweep(nominal_path, nominal_sim_draft):
    from core.evaluate.batch import BatchSettings
    from core.spec import load_spec

    spec = load_spec(nominal_path).with_execution(iterations=0)
    _, draft = nominal_sim_draft

    def run(executor, **kw):
        t = time.perf_counter()
        doc = _sweep(spec, draft, executor, BatchSettings(batch_size=1), **kw)
        return doc, time.perf_counter() - t

    return run


def _sweep(spec, draft, executor, batch, **kw):
    from core.evaluate.sweep import run_sweep

    return run_sweep(
        spec,
        mass_kg=MASSES,
        friction=[0.8],
        replays=1,
        method="pd-only",
        window=WINDOW,
        batch=batch,
        draft_fn=lambda sim: draft,
        executor=executor,
        keep_rows=True,
        **kw,
    )


def _assert_rows_match(a: list[dict], b: list[dict]) -> None:
    """Rows identical, every value of every row, exactly (no tolerance). Both runs are written
    to $TMPDIR/exechoi_executor_rows.json for a failure's reader, and the largest float
    difference is printed. (In a shared working tree, a core/ file edited while the test runs
    makes the Ray worker, which imports the code later, run other code: that fails here.)"""
    import json
    import tempfile

    dump = Path(tempfile.gettempdir()) / "exechoi_executor_rows.json"
    dump.write_text(json.dumps({"local": a, "ray": b}, indent=1, default=repr))
    worst = max(
        (
            abs(va - rb[k])
            for ra, rb in zip(a, b, strict=True)
            for k, va in ra.items()
            if isinstance(va, float) and isinstance(rb.get(k), float)
        ),
        default=0.0,
    )
    print(f"\nlargest float difference local vs ray: {worst:.3g}")
    same = json.dumps(a, sort_keys=True, default=repr) == json.dumps(
        b, sort_keys=True, default=repr
    )
    assert same, f"local and Ray rows differ: see {dump}"


@pytest.mark.timeout(1500)
def test_ray_sweep_matches_the_local_one_and_stays_on_loopback(local_ray, tiny_sweep, tmp_path):
    bad = [
        a
        for ino, a in _listening_sockets().items()
        if ino in _ray_socket_inodes() and not _is_loopback(a)
    ]
    assert not bad, f"Ray listens on non-loopback addresses: {bad}"
    assert local_ray.cluster_resources().get("GPU", 0) == 0

    local, t_local = tiny_sweep("local", out_dir=tmp_path)
    events: list[dict] = []
    remote, t_ray = tiny_sweep("ray", progress=events.append)
    print(f"\ntiny sweep wall time: local {t_local:.1f} s, ray {t_ray:.1f} s")

    for doc in (local, remote):
        env = doc["envelope"]
        assert env["complete"] is True
        assert [c["mass_kg"] for c in env["cells"]] == MASSES
        assert [c["replays"] for c in env["cells"]] == [1, 1]
        assert [(r["cell"], r["replay"]) for r in doc["rows"]] == [(0, 0), (1, 0)]
        assert all(r["phys/failure_class"] is not None for r in doc["rows"])
    _assert_rows_match(local["rows"], remote["rows"])
    for k in ("axes", "feasibility_rate", "required_strength_held", "cells"):
        assert remote["envelope"][k] == local["envelope"][k]
    # each cell records what the fixed draft asks of the worker there, held 0.5 s: the squeeze
    # grows with the mass at the same friction, so the 16 kg cell needs more than the 8 kg one
    env = local["envelope"]
    need = [c["required_strength_held"] for c in env["cells"]]
    assert all(math.isfinite(n) and n > 0 for n in need) and need[1] > need[0]
    assert env["required_strength_held"] == [[[need[0]], [need[1]]]]  # [clearance][mass][friction]
    assert all(c["required_strength_joint"] for c in env["cells"])
    assert all(r["ergo/required_strength_sustained_peak"] == need[r["cell"]] for r in local["rows"])
    # the sweep's files: envelope.json as returned, the Fig. 5 heatmap
    assert local["files"] == ["envelope.json", "fig5_heatmap.png"]
    assert json.loads((tmp_path / "envelope.json").read_text()) == env
    png = tmp_path / "fig5_heatmap.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 2000
    b_local = local["envelope"]["settings"]["batch"]
    b_ray = remote["envelope"]["settings"]["batch"]
    assert (b_local["executor"], b_local["tasks"], b_local["chunks"]) == ("local", 1, 2)
    assert (b_ray["executor"], b_ray["tasks"], b_ray["chunks"]) == ("ray", 2, 2)
    pids = {w["pid"] for w in b_ray["workers"]}
    assert len(pids) == 1 and os.getpid() not in pids  # one actor (1 CPU), not this process
    stages = [e["stage"] for e in events]
    assert stages[0] == "dispatch" and stages.count("batch") == 2
    assert events[-1]["done"] == events[-1]["total"] == 2


def test_ray_sweep_stops_on_request(local_ray, tiny_sweep):
    from core.runner import Cancelled

    t = time.perf_counter()
    with pytest.raises(Cancelled, match="stopped with 2 Ray batches left"):
        tiny_sweep("ray", should_stop=lambda: True)
    assert time.perf_counter() - t < 120  # the actors are killed, nothing is waited for
    deadline = time.monotonic() + 30
    while local_ray.available_resources().get("CPU", 0) < 1 and time.monotonic() < deadline:
        time.sleep(0.5)
    assert local_ray.available_resources().get("CPU", 0) == 1  # the killed actor's CPU is back


@pytest.mark.timeout(1500)
def test_ray_eval_matches_the_local_one(local_ray, nominal_path, tmp_path):
    """An eval split into 2 Ray batch tasks (trials sampled, built and drafted on the Ray
    worker): the same per-trial records as in this process, exactly (draft-only, 2 trials)."""
    import numpy as np

    from core.draft import make_draft
    from core.evaluate.batch import BatchSettings
    from core.evaluate.eval import run_eval
    from core.spec import load_spec

    spec = load_spec(nominal_path)
    # make_draft itself, not the draft cache: the Ray worker drafts, it does not read the
    # drafts the local run stored
    kw = dict(trials=2, seeds=1, methods=["draft-only"], window=WINDOW,
              batch=BatchSettings(batch_size=1), keep_arrays=True, draft_fn=make_draft)  # fmt: skip
    t = time.perf_counter()
    local = run_eval(spec, executor="local", out_dir=tmp_path, **kw)
    t_local = time.perf_counter() - t
    t = time.perf_counter()
    remote = run_eval(spec, executor="ray", **kw)
    print(f"\ntiny eval wall time: local {t_local:.1f} s, ray {time.perf_counter() - t:.1f} s")

    def plain(doc):
        return [{k: v for k, v in r.items() if k != "arrays"} for r in doc["records"]["draft-only"]]

    assert sorted(r["trial"] for r in plain(local)) == [0, 1]
    _assert_rows_match(plain(local), plain(remote))
    for a, b in zip(local["records"]["draft-only"], remote["records"]["draft-only"], strict=True):
        if "arrays" in a:
            np.testing.assert_array_equal(a["arrays"]["qpos"], b["arrays"]["qpos"])
    b = remote["settings"]["batch"]["draft-only"]
    assert (b["executor"], b["tasks"]) == ("ray", 2)
    # each record carries its draft's required strength: for a replay, its tau is the same
    # inverse dynamics, so the instantaneous peak is tau's over the strength
    for r in local["records"]["draft-only"]:
        lim = np.asarray(r["arrays"]["job"].sim.torque_limit)
        peak = float((np.abs(r["arrays"]["tau"][:, :29]) / lim).max())
        assert r["ergo/required_strength_demand_peak"] == pytest.approx(peak, rel=1e-5)
        held = r["ergo/required_strength_sustained_peak"]
        assert 0.0 < held <= r["ergo/required_strength_demand_peak"]
        assert r["ergo/required_strength_sustained_joint"] in r["arrays"]["job"].sim.hinge_names
    need = local["table"]["required_strength"]["draft-only"]
    assert {c: v["n"] for c, v in need.items()} == {
        c: n for c, n in local["table"]["failures"]["draft-only"].items() if n
    }
    # the eval's files: Table 3 as markdown and JSON, the event-aligned figures 2-4
    from core.evaluate.figures import EVENT_FIGURES

    figs = [f[0] for f in EVENT_FIGURES]
    assert local["files"] == ["table.md", "table.json", *figs]
    assert json.loads((tmp_path / "table.json").read_text())["table"] == local["table"]
    assert "| Draft-only (A) |" in (tmp_path / "table.md").read_text()
    for name in figs:
        png = tmp_path / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 2000
