"""docker/: the compose file wires PostgreSQL, the migrations, the API and a GPU worker, and
every command it runs exists in the project (no Docker engine here, so this is the lint)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
DOCKER = ROOT / "docker"


def compose() -> dict:
    return yaml.safe_load((DOCKER / "compose.yml").read_text())


def exechoi_help(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", "from core.cli import main; main()", *args, "--help"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )


def test_services_and_order() -> None:
    services = compose()["services"]
    assert {"db", "prestart", "api", "worker"} <= set(services)
    assert services["prestart"]["command"] == ["exechoi", "db", "upgrade"]
    for name in ("api", "worker"):
        dep = services[name]["depends_on"]["prestart"]["condition"]
        assert dep == "service_completed_successfully"
    assert services["prestart"]["depends_on"]["db"]["condition"] == "service_healthy"
    url = services["api"]["environment"]["EXECHOI_DATABASE_URL"]
    assert url.startswith("postgresql+psycopg://") and "@db:5432/" in url


def test_dockerfiles_reference_existing_paths_and_commands() -> None:
    for f in ("api.Dockerfile", "worker.Dockerfile"):
        text = (DOCKER / f).read_text()
        for src in re.findall(r"^COPY (\S+) ", text, flags=re.M):
            assert (ROOT / src).exists(), f"{f}: COPY {src} does not exist"
    api = (DOCKER / "api.Dockerfile").read_text()
    assert "--no-demo" in api
    worker = (DOCKER / "worker.Dockerfile").read_text()
    assert "XLA_PYTHON_CLIENT_PREALLOCATE=false" in worker


def test_commands_used_by_compose_exist() -> None:
    for args in (("db", "upgrade"), ("serve",), ("worker",)):
        r = exechoi_help(*args)
        assert r.returncode == 0, (args, r.stderr[-500:])
    serve = exechoi_help("serve").stdout
    for opt in ("--host", "--port", "--workers", "--no-demo"):
        assert opt in serve
