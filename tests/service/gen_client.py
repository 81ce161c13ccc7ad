"""Generate a Python client from the service's own OpenAPI document (openapi-python-client)."""

from __future__ import annotations

import importlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import httpx


def generate_client(
    base_url: str, out_dir: Path, package: str = "exechoi_api_client"
) -> ModuleType:
    """Fetch /openapi.json from a running server, generate a client package, import it."""
    doc = httpx.get(f"{base_url}/openapi.json", timeout=10).json()
    spec_path = out_dir / "openapi.json"
    spec_path.write_text(json.dumps(doc))
    exe = shutil.which("openapi-python-client", path=str(Path(sys.executable).parent))
    assert exe, "openapi-python-client is a dev dependency (pyproject [dev])"
    config = out_dir / "config.json"
    config.write_text(json.dumps({"package_name_override": package, "post_hooks": []}))
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}:{os.environ.get('PATH', '')}"}
    r = subprocess.run(
        [
            exe,
            "generate",
            "--path",
            str(spec_path),
            "--meta",
            "none",
            "--config",
            str(config),
            "--output-path",
            str(out_dir / package),
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    sys.path.insert(0, str(out_dir))
    importlib.invalidate_caches()
    return importlib.import_module(package)
