"""Shared test fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


@pytest.fixture(scope="session")
def nominal_path() -> Path:
    return EXAMPLES / "lift_carry_place.yaml"


def pytest_configure(config: pytest.Config) -> None:
    # One persistent XLA cache for every test process, so each JAX graph compiles once.
    import os

    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(ROOT / ".jax_cache"))


@pytest.fixture(scope="session")
def small_spec_data(nominal_path: Path) -> dict:
    """The nominal example at the one small test shape every physics test shares
    (H = 24 control steps, R = 2 iterations), so each graph compiles once per session."""
    import yaml

    data = yaml.safe_load(nominal_path.read_text())
    data["execution"].update({"horizon": 24, "iterations": 2})
    return data
