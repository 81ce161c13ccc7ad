"""Trial outcome: success, the first failure and its frame (the trial terminates there)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.metrics.signals import quat_angle_deg

FAILURE_CLASSES = (
    "none",
    "object_drop",
    "humanoid_fall",
    "constraint_violation",
    "timeout",
    "diverged",
)


@dataclass(frozen=True)
class OutcomeConfig:
    """Thresholds of the success/failure criteria (paper §3.1 plus our fall/drop detectors)."""

    goal_pos_tol_m: float = 0.05
    goal_ang_tol_deg: float = 10.0
    hold_frames: int = 20  # K consecutive frames within tolerance
    fall_pelvis_drop_m: float = 0.30  # pelvis this far below the draft's pelvis height = fall
    drop_below_support_m: float = 0.10  # object centre this far below its lowest resting height
    penetration_limit_cm: float = 3.0
    joint_limit_tol_deg: float = 5.0
    residual_tol_bw: float = 1e-3


def default_outcome_config() -> OutcomeConfig:
    """A fresh default outcome configuration."""
    return OutcomeConfig()


@dataclass(frozen=True)
class OutcomeInputs:
    """Per-frame facts (T+1 frames) the outcome is judged on.

    finite: (T+1,) bool, state finite; pelvis_z_m / draft_pelvis_z_m: (T+1,);
    nonfoot_floor_contact, object_floor_contact: (T+1,) bool; object_pose: (T+1, 7);
    object_rest_z_m: the lowest height the object's centre rests at on a support;
    penetration_cm: (T+1,) deepest penetration per frame; joint_limit_excess_deg: (T+1,);
    residual_bw: (T+1,) root residual as fraction of body weight; residual_bound_bw: bound.
    """

    finite: np.ndarray
    pelvis_z_m: np.ndarray
    draft_pelvis_z_m: np.ndarray
    nonfoot_floor_contact: np.ndarray
    object_floor_contact: np.ndarray
    object_pose: np.ndarray
    object_rest_z_m: float
    goal_pos: np.ndarray
    goal_quat: np.ndarray
    penetration_cm: np.ndarray
    joint_limit_excess_deg: np.ndarray
    residual_bw: np.ndarray
    residual_bound_bw: float


def _first(mask: np.ndarray) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if idx.size else None


def goal_reached_frame(
    object_pose: np.ndarray, goal_pos: np.ndarray, goal_quat: np.ndarray, cfg: OutcomeConfig
) -> int | None:
    """First frame that completes K consecutive frames within the goal tolerance, or None."""
    dist = np.linalg.norm(object_pose[:, 0:3] - goal_pos[None], axis=-1)
    ang = quat_angle_deg(object_pose[:, 3:7], np.broadcast_to(goal_quat, object_pose[:, 3:7].shape))
    ok = (dist <= cfg.goal_pos_tol_m) & (ang <= cfg.goal_ang_tol_deg)
    run = 0
    for k, v in enumerate(ok):
        run = run + 1 if v else 0
        if run >= cfg.hold_frames:
            return k
    return None


def classify(inp: OutcomeInputs, cfg: OutcomeConfig) -> tuple[bool, str, int]:
    """(success, failure_class, end_frame): the earliest failure terminates the trial.

    end_frame is the last frame the metrics cover (the failure frame, or T).
    """
    n = len(inp.pelvis_z_m)
    checks = {
        "diverged": ~np.asarray(inp.finite, bool),
        "humanoid_fall": (inp.pelvis_z_m < inp.draft_pelvis_z_m - cfg.fall_pelvis_drop_m)
        | np.asarray(inp.nonfoot_floor_contact, bool),
        "object_drop": (inp.object_pose[:, 2] < inp.object_rest_z_m - cfg.drop_below_support_m)
        | np.asarray(inp.object_floor_contact, bool),
        "constraint_violation": (inp.penetration_cm > cfg.penetration_limit_cm)
        | (inp.joint_limit_excess_deg > cfg.joint_limit_tol_deg)
        | (inp.residual_bw > inp.residual_bound_bw + cfg.residual_tol_bw),
    }
    first = {name: _first(mask) for name, mask in checks.items()}
    hits = [(k, name) for name, k in first.items() if k is not None]
    if hits:
        # order of the dict above breaks ties: divergence explains everything after it
        k_fail, name = min(hits, key=lambda h: (h[0], list(checks).index(h[1])))
        return False, name, k_fail
    reached = goal_reached_frame(inp.object_pose, inp.goal_pos, inp.goal_quat, cfg)
    if reached is None:
        return False, "timeout", n - 1
    return True, "none", n - 1
