"""planner_ui fixtures: one built nominal model and one loopback viser server per session."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest


@pytest.fixture(scope="session")
def small_spec(small_spec_data: dict) -> Any:
    from core.spec import parse_spec

    return parse_spec(small_spec_data)


@pytest.fixture(scope="session")
def sim(small_spec: Any) -> Any:
    from core.model import build

    return build(small_spec)


@pytest.fixture(scope="session")
def viser_server() -> Iterator[Any]:
    import viser

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield server
    server.stop()
