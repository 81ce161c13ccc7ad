"""The Draft dataclass (docs/INTERFACES.md, core.draft)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Draft:
    """Kinematic draft D̂ = {q̂(t), ξ̂(t), c(t)} on frames k = 0..H (t_k = k·dt).

    Shapes: t_s (H+1,); qpos (H+1, nq) humanoid and object pose; qvel (H+1, nv) from
    mj_differentiatePos (central differences); contacts/gates (H+1, M) in KEYPOINTS order;
    t_rel_pos (H+1, M, 3), t_rel_quat (H+1, M, 4) wxyz object pose in each keypoint frame."""

    t_s: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    contacts: np.ndarray
    gates: np.ndarray
    t_rel_pos: np.ndarray
    t_rel_quat: np.ndarray
    stage_names: tuple[str, ...]
    stage_bounds_s: np.ndarray
    events: dict[str, int]
    goal_pos: np.ndarray
    goal_quat: np.ndarray
    feasible: bool
    reason: str
    diagnostics: dict

    def with_diagnostics(self, diag: dict) -> Draft:
        return dataclasses.replace(self, diagnostics=diag)
