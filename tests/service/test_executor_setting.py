"""The executor setting (EXECHOI_EXECUTOR) and the worker's GPU environment (host only)."""

from __future__ import annotations

import subprocess
import sys

import pytest
from pydantic import ValidationError


def test_executor_setting_defaults_to_local_and_names_the_variable(monkeypatch):
    from service.settings import Settings

    monkeypatch.delenv("EXECHOI_EXECUTOR", raising=False)
    assert Settings().executor == "local"
    monkeypatch.setenv("EXECHOI_EXECUTOR", "ray")
    assert Settings().executor == "ray"
    monkeypatch.setenv("EXECHOI_EXECUTOR", "spark")
    msg = r"EXECHOI_EXECUTOR: must be one of local, ray \(got 'spark'\)"
    with pytest.raises(ValidationError, match=msg):
        Settings()


def test_worker_with_an_unknown_executor_stops_at_start(tmp_path):
    code = (
        "from service.worker import worker_main; "
        f"worker_main('sqlite:///{tmp_path / 'w.db'}', executor='dask', max_jobs=1)"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode != 0
    assert "EXECHOI_EXECUTOR: must be one of local, ray (got 'dask')" in p.stderr


def test_one_worker_per_gpu_and_the_xla_memory_policy(tmp_path):
    from service.worker import XLA_GPU_DEFAULTS, host_gpus, worker_env

    assert XLA_GPU_DEFAULTS == {
        "XLA_PYTHON_CLIENT_PREALLOCATE": "false",
        "XLA_PYTHON_CLIENT_MEM_FRACTION": "0.9",
    }
    gpus = tmp_path / "gpus"  # the layout of /proc/driver/nvidia/gpus: one entry per device
    gpus.mkdir()
    for bus in ("0000:17:00.0", "0000:65:00.0"):
        (gpus / bus).mkdir()
    assert host_gpus(str(gpus), environ={}) == ["0", "1"]
    assert host_gpus(str(tmp_path / "absent"), environ={}) == []
    assert host_gpus(str(gpus), environ={"CUDA_VISIBLE_DEVICES": "3,5"}) == ["3", "5"]
    assert [worker_env(i, ["0", "1"])["CUDA_VISIBLE_DEVICES"] for i in range(3)] == ["0", "1", "0"]
    assert worker_env(1, ["3", "5"])["CUDA_VISIBLE_DEVICES"] == "5"
    assert worker_env(0, []) == XLA_GPU_DEFAULTS  # CPU host: no pinning


def test_docker_worker_is_pinned_to_one_gpu_with_the_same_memory_policy():
    from pathlib import Path

    import yaml

    docker = Path(__file__).resolve().parents[2] / "docker"
    worker = yaml.safe_load((docker / "compose.yml").read_text())["services"]["worker"]
    (dev,) = worker["deploy"]["resources"]["reservations"]["devices"]
    assert dev["device_ids"] == ["0"] and "count" not in dev
    env_line = next(
        ln for ln in (docker / "worker.Dockerfile").read_text().splitlines() if "XLA_" in ln
    )
    assert "XLA_PYTHON_CLIENT_PREALLOCATE=false" in env_line
    assert "XLA_PYTHON_CLIENT_MEM_FRACTION=0.9" in env_line
