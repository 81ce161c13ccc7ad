"""Task-space plan of a lift-carry-place draft: stances, box waypoints, feasibility checks."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from core.draft.facts import BodyFacts
from core.draft.frames import mat_quat, point_to_world, rz

TOE_GAP_M = 0.08  # toes stay this far before a surface's front edge (room for the knees)
LIFT_CLEAR_M = 0.05  # the box rises straight up this far before moving toward the body
PLACE_CLEAR_M = 0.05  # ... and passes this far above the platform before lowering
PALM_OPEN_M = 0.04  # pre-grasp / release palm offset outward from the box faces
REACH_MARGIN_M = 0.10  # hands must reach this far above the placement height
CARRY_GAP_M = 0.06  # carried box: gap between its near face and the chest
# carried box centre height as a share of stature. 0.56 put it at the chest: from the lift's
# straight arms to the carry's bent ones the wrists rolled the palms 27 deg in the box (l_wrist_dev
# -2 -> -26 deg at up to -146 deg/s in the rise, the elbow snapping off full extension at the
# end), and the executed box swung in the grip (slip peaks 74-102 cm/s at the end of the rise on
# the light trials). 0.53: the six lighter eval trials hold on C with slip peaks 20-42 cm/s
# (main 24-102) and 4.6-7.8 deg of tilt in the lift (4.3-15.3); 0.50 broke five draft checks
# (BENCHMARKS "The light box's swing in the grip is the draft's wrist roll", session 13)
CARRY_HEIGHT_SHARE = 0.53
FOOT_LIFT_M = 0.001  # planted soles 1 mm into the floor (the stand pose has them 2 mm in)


class Infeasible(ValueError):
    """The variant cannot be drafted; the message is written for a planner."""


@dataclass(frozen=True)
class TaskPlan:
    """Where the worker stands and where the box goes. Stance frames are (x, y, yaw) of the
    pelvis's floor projection and heading; the worker faces the pick-up from its side toward
    the platform, turns with pivot steps, walks and faces the platform to place."""

    pick_frame: np.ndarray  # (3,)
    place_frame: np.ndarray  # (3,) yaw unwrapped relative to pick_frame (turn = difference)
    foot_local: np.ndarray  # (2, 3) sole-site targets in a stance frame (left, right)
    box0: np.ndarray  # (3,) box centre at rest on the pick-up surface
    box_quat: np.ndarray  # (4,)
    box_half: np.ndarray  # (3,)
    carry_local: np.ndarray  # (3,) box centre in the stance frame while carrying
    raise_m: float  # the box rises this much during the walk (to pass above the platform)
    place_via: tuple[np.ndarray, ...]  # box waypoints (world) from arrival to goal (incl.)
    goal: np.ndarray  # (3,)
    goal_quat: np.ndarray  # (4,) the box's orientation after the turn

    @property
    def turn_rad(self) -> float:
        return float(self.place_frame[2] - self.pick_frame[2])

    def feet(self, frame: np.ndarray) -> np.ndarray:
        return point_to_world(frame, self.foot_local)

    @property
    def pick_feet(self) -> np.ndarray:
        return self.feet(self.pick_frame)

    @property
    def place_feet(self) -> np.ndarray:
        return self.feet(self.place_frame)


def _ray_exit_m(rect, p: np.ndarray, d: np.ndarray) -> float:
    """Distance from p along unit d to the boundary of rect (x0, x1, y0, y1); 0 if outside."""
    x0, x1, y0, y1 = rect
    s = np.inf
    for lo, hi, pi, di in ((x0, x1, p[0], d[0]), (y0, y1, p[1], d[1])):
        if abs(di) > 1e-9:
            s = min(s, ((hi if di > 0 else lo) - pi) / di)
    return float(max(s, 0.0)) if np.isfinite(s) else 0.0


def _stance(rect, target_xy, toward_xy, half, foot_local, f: BodyFacts) -> np.ndarray:
    """Stance frame facing `target_xy` square to the side of the (axis-aligned) `rect` that
    faces `toward_xy`: toes TOE_GAP_M before the edge, sole centre at least a forearm from the
    box centre."""
    d = np.asarray(toward_xy, float) - target_xy
    d = d / max(float(np.hypot(*d)), 1e-9)
    # stand square to the surface: approach along its axis nearest to the wanted direction
    axes = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    d = axes[int(np.argmax(axes @ d))]
    half_depth = abs(d[0]) * half[0] + abs(d[1]) * half[1]
    s = max(_ray_exit_m(rect, target_xy, d) + TOE_GAP_M + f.toe_ahead_m, half_depth + 0.25)
    sole = np.asarray(target_xy, float) + s * d
    yaw = float(np.arctan2(-d[1], -d[0]))
    origin = sole - (rz(yaw) @ foot_local.mean(0))[:2]
    return np.array([origin[0], origin[1], yaw])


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
    foot_local = f.foot_pos - np.array([f.pelvis_pos[0], f.pelvis_pos[1], 0.0])
    foot_local[:, 2] += FOOT_LIFT_M
    pick = _stance(sc.pickup.rect(), box0[:2], goal[:2], half, foot_local, f)
    sole_pick = point_to_world(pick, foot_local.mean(0))[:2]
    place = _stance(sc.platform.rect(), goal[:2], sole_pick, half, foot_local, f)
    turn = (place[2] - pick[2] + np.pi) % (2 * np.pi) - np.pi
    if abs(turn) > np.pi - 1e-6:
        turn = np.pi  # a half-turn goes CCW (as footsteps.plan_steps does)
    place[2] = pick[2] + turn
    ahead = f.torso_radius_m + CARRY_GAP_M + half[0]  # box near face CARRY_GAP_M off the chest
    carry_z = max(CARRY_HEIGHT_SHARE * sim.stature_m, box0[2] + LIFT_CLEAR_M + 0.1)
    carry_local = np.array([ahead, 0.0, carry_z])
    above = goal[2] + PLACE_CLEAR_M
    raise_m = max(0.0, above - carry_z)
    arrive = point_to_world(place, carry_local + np.array([0.0, 0.0, raise_m]))
    via = (arrive, np.array([goal[0], goal[1], max(above, arrive[2])]), goal.copy())
    box_rot = np.zeros(9)
    mujoco.mju_quat2Mat(box_rot, box_quat)
    goal_quat = mat_quat(rz(turn) @ box_rot.reshape(3, 3))
    return TaskPlan(pick, place, foot_local, box0, box_quat, half, carry_local, raise_m, via,
                    goal, goal_quat)  # fmt: skip
