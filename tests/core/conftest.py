"""Shared fixtures for core tests: one built model per session."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def sim_small(small_spec_data):
    """core.model.build of the shared small test spec (built once per session)."""
    from core.model import build
    from core.spec import parse_spec

    return build(parse_spec(small_spec_data))


@pytest.fixture(scope="session")
def nominal_sim_draft(nominal_path):
    """(SimModel, Draft) of the nominal example at its full horizon (drafted once per session)."""
    from core.draft import make_draft
    from core.model import build
    from core.spec import load_spec

    sim = build(load_spec(nominal_path))
    return sim, make_draft(sim)
