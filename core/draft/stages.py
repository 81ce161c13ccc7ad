"""Stage decomposition of a lift-carry-place intent: stage names and times fitting T = H·dt."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

STAGES = ("approach", "reach", "grasp_lift", "carry", "place", "release", "retreat")
WALK_STAGES = ("approach", "carry")
# nominal durations of the manipulation stages (s), scaled together to fill the horizon. Reach and
# grasp_lift slowed (were 1.0 / 1.6 s, retreat 1.6, place 1.4, release 0.4): the 0.93 s squat-reach
# drove the executed COM past the toes (C reference: fall at frame 52 -> 78 with 1.8 / 2.2 s)
MANIP_NOMINAL_S = {"reach": 1.8, "grasp_lift": 2.2, "place": 1.3, "release": 0.5, "retreat": 1.5}
MANIP_SCALE_RANGE = (0.6, 1.6)
MIN_WALK_S = 0.3  # a walk stage shorter than this (no steps needed) is a pause


@dataclass(frozen=True)
class StagePlan:
    """Stage names and boundaries 0 = t0 < ... < tN = T (s)."""

    names: tuple[str, ...]
    bounds_s: np.ndarray
    manip_scale: float

    def span(self, name: str) -> tuple[float, float]:
        i = self.names.index(name)
        return float(self.bounds_s[i]), float(self.bounds_s[i + 1])


class HorizonTooShort(ValueError):
    """The task does not fit the horizon at the requested transport speed."""


def plan_stages(
    approach_s: float, carry_s: float, horizon_s: float, carry_what: str = ""
) -> StagePlan:
    """Walk stages last as long as their footstep plans (steps from distance, turn and speed;
    at least MIN_WALK_S); the manipulation stages share the rest of the horizon (nominal times
    scaled by one factor within MANIP_SCALE_RANGE); time left after the largest scale is a
    hold in `retreat`.

    Raises HorizonTooShort with a planner-readable reason (`carry_what` describes the walk)."""
    walk = {"approach": max(approach_s, MIN_WALK_S), "carry": max(carry_s, MIN_WALK_S)}
    manip_total = sum(MANIP_NOMINAL_S.values())
    free_s = horizon_s - sum(walk.values())
    scale = free_s / manip_total
    lo, hi = MANIP_SCALE_RANGE
    if scale < lo:
        need = sum(walk.values()) + lo * manip_total
        raise HorizonTooShort(
            f"horizon {horizon_s:.2f} s is too short for this task: {carry_what} ({carry_s:.1f} s) "
            f"plus grasp, lift and placement needs at least {need:.1f} s "
            f"(raise execution.horizon or task.transport_speed_m_s)"
        )
    scale = min(scale, hi)
    durations = []
    for name in STAGES:
        durations.append(walk[name] if name in walk else MANIP_NOMINAL_S[name] * scale)
    durations[-1] += horizon_s - sum(durations)  # hold at the end
    bounds = np.concatenate([[0.0], np.cumsum(durations)])
    bounds[-1] = horizon_s
    return StagePlan(STAGES, bounds, scale)
