"""Executability metrics of a rollout: success/failure, penetration, slip, work, residual."""

from core.metrics.outcome import (
    FAILURE_CLASSES,
    OutcomeConfig,
    OutcomeInputs,
    classify,
    default_outcome_config,
    goal_reached_frame,
)
from core.metrics.report import (
    CONTACT_DIST_TOL_M,
    CONTACT_TOL_M,
    EVENT_HALF_WIDTH,
    RolloutFacts,
    compute_metrics,
    metric_settings,
    realised_contact,
)

__all__ = [
    "CONTACT_DIST_TOL_M",
    "CONTACT_TOL_M",
    "EVENT_HALF_WIDTH",
    "FAILURE_CLASSES",
    "OutcomeConfig",
    "OutcomeInputs",
    "RolloutFacts",
    "classify",
    "compute_metrics",
    "default_outcome_config",
    "goal_reached_frame",
    "metric_settings",
    "realised_contact",
]
