"""Task-space plan of a lift-carry-place draft: stances, box waypoints, feasibility checks."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.draft.facts import BodyFacts

TOE_GAP_M = 0.05  # toes stay this far before a surface's front edge
LIFT_CLEAR_M = 0.05  # the box rises straight up this far before moving toward the body
PLACE_CLEAR_M = 0.05  # ... and passes this far above the platform before lowering
PALM_OPEN_M = 0.04  # pre-grasp / release palm offset outward from the box faces
REACH_MARGIN_M = 0.10  # hands must reach this far above the placement height


class Infeasible(ValueError):
    """The variant cannot be drafted; the message is written for a planner."""


@dataclass(frozen=True)
class TaskPlan:
    pick_feet: np.ndarray  # (2, 3) sole sites at the pick-up stance
    place_feet: np.ndarray  # (2, 3)
    box0: np.ndarray  # (3,) box centre at rest on the pick-up surface
    box_quat: np.ndarray  # (4,)
    box_half: np.ndarray  # (3,)
    carry_box: np.ndarray  # (3,) box centre while carrying, at the pick-up stance
    place_via: tuple[np.ndarray, ...]  # box waypoints from carry to goal (excl. carry pose)
    goal: np.ndarray  # (3,)

    @property
    def carry_delta(self) -> np.ndarray:
        return self.place_feet[0] - self.pick_feet[0]


def _stance_x(front_edge_x: float, target_x: float, half_depth: float, f: BodyFacts) -> float:
    """Sole-site x: toes TOE_GAP_M before the surface edge, at most ~a forearm from the box."""
    by_edge = front_edge_x - TOE_GAP_M - f.toe_ahead_m
    by_reach = target_x - half_depth - 0.25
    return min(by_edge, by_reach)


def check_reach(sim, f: BodyFacts, goal: np.ndarray, box_half: np.ndarray) -> None:
    """Quick geometric feasibility before any IK (raises Infeasible)."""
    sex = sim.spec.worker.sex
    pct = sim.spec.worker.percentile
    who = f"a {pct:g}th-percentile {sex} worker" if pct is not None else "this worker"
    h = sim.spec.scene.platform.height_m
    if goal[2] > f.max_hand_height_m - REACH_MARGIN_M:
        raise Infeasible(
            f"platform {h:.2f} m is above the reach of {who} (max hand height "
            f"{f.max_hand_height_m:.2f} m; placing a {2 * box_half[2]:.2f} m box needs the hands "
            f"at {goal[2] + REACH_MARGIN_M:.2f} m)"
        )
    width = 2 * box_half[1]
    shoulder = float(abs(f.shoulder_pos[0, 1] - f.shoulder_pos[1, 1]))
    depth = 2 * box_half[0]
    fwd = f.torso_radius_m + 0.05 + box_half[0]  # box centre ahead of the shoulders
    reach = 0.95 * f.arm_length_m
    span = shoulder + 2.0 * np.sqrt(max(reach**2 - fwd**2, 0.0))
    if width > span:
        raise Infeasible(
            f"box width {width:.2f} m (between the palms) exceeds the grip span of {who} "
            f"(max palm separation {span:.2f} m holding a {depth:.2f} m deep box)"
        )


def task_plan(sim, f: BodyFacts, box0, box_quat, goal) -> TaskPlan:
    sc = sim.spec.scene
    half = np.asarray(sim.spec.object.size_m) / 2
    pick_x = _stance_x(sc.pickup.rect()[0], box0[0], half[0], f)
    place_x = _stance_x(sc.platform.rect()[0], goal[0], half[0], f)
    pick = f.foot_pos.copy()
    pick[:, 0] = pick_x
    pick[:, 1] = f.foot_pos[:, 1] + box0[1]
    place = f.foot_pos.copy()
    place[:, 0] = place_x
    place[:, 1] = f.foot_pos[:, 1] + goal[1]
    stature = sim.stature_m
    carry = np.array(
        [pick_x + f.toe_ahead_m * 0.3 + f.torso_radius_m + 0.06 + half[0], box0[1],
         max(0.56 * stature, box0[2] + LIFT_CLEAR_M + 0.1)]
    )  # fmt: skip
    delta = place[0] - pick[0]
    carry_end = carry + delta
    above = goal[2] + PLACE_CLEAR_M
    via = []
    if carry_end[2] < above - 1e-3:
        via.append(np.array([carry_end[0], carry_end[1], above]))
    via.append(np.array([goal[0], goal[1], max(above, carry_end[2]) if not via else above]))
    via.append(goal.copy())
    return TaskPlan(pick, place, box0, box_quat, half, carry, tuple(via), goal)
