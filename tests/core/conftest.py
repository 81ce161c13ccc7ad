"""Shared fixtures for core tests: one built model per session."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def sim_small(small_spec_data):
    """core.model.build of the shared small test spec (built once per session)."""
    from core.model import build
    from core.spec import parse_spec

    return build(parse_spec(small_spec_data))
