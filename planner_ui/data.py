"""What the service hands the UI for one finished job (plain values and numpy; no engine)."""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class VariantData:
    """One succeeded job as read through the service's read API (DB rows + rollout.npz)."""

    job_id: str
    spec: dict[str, Any]
    method: str
    kind: str
    spec_name: str
    metrics: dict[str, Any]  # phys/... and ergo/... merged
    settings: dict[str, Any] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    envelope: dict[str, Any] | None = None

    @property
    def short_id(self) -> str:
        return self.job_id.replace("-", "")[:8]


def load_npz(data: bytes) -> dict[str, np.ndarray]:
    """The arrays of a rollout.npz blob (no pickles)."""
    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        return {k: np.asarray(z[k]) for k in z.files}
