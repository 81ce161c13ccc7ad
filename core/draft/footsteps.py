"""Footstep planning along a path of stance frames (x, y, yaw): pivot steps that turn the body
in place (each foot turning at most 2·MAX_TURN_PER_FRAME_RAD per step), then straight steps
with length and cadence from the transport speed; swing-foot paths, and a pelvis frame path
through the double-support midpoints (the root yaw follows the feet)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from core.draft.frames import point_to_world, rz
from core.draft.profiles import minjerk, via_spline

SWING_HEIGHT_M = 0.06
# the swing foot's height over its swing share s: s^2 (1-s)^3, scaled to peak at 1 (at s = 0.4).
# It lifts off faster and sets down softer than the symmetric 16 s^2 (1-s)^2: at s = 0.9 the foot
# is 1.4 mm up instead of 7.8 and descends at 0.65 instead of 2.3 swing heights per swing. The
# executed swing foot lags ~2 frames and 2 cm high, and had come down at 0.74 m/s (draft 0.06),
# 0.54 cm into the floor (s0_i0, frame 198); with this profile the eval successes' deepest floor
# contact fell from 0.54 to 0.30 cm (BENCHMARKS "Stiffer contacts", the landing)
LIFT_SHAPE = 1.0 / (0.4**2 * 0.6**3)
SWING_SHARE = 0.7  # share of each step interval spent in single support (swing)
SWAY_M = 0.02  # lateral pelvis shift toward the stance foot (mid-swing)
# share of the swing over which the foot's horizontal minimum-jerk path completes (the rest is
# pure descent onto the target); 1.0 = along and lift end together at touch-down
SWING_ALONG_SHARE = 1.0
MAX_TURN_PER_FRAME_RAD = math.radians(30.0)  # alternating steps: each foot turns <= 60 deg
TURN_STEP_S = 0.42  # duration of one pivot step
PIVOT_BACK_M = 0.15  # the pivot lies this far from the start toward the destination
RAMP_S = 0.6  # speed ramps: half at the start, half at the end of a walk


@dataclass(frozen=True)
class Swing:
    foot: int  # 0 left, 1 right
    pos: np.ndarray  # (3,) sole-site target
    yaw: float  # foot heading after the step (rad)
    period_s: float


@dataclass(frozen=True)
class StepPlan:
    start: np.ndarray  # (3,) stance frame (x, y, yaw)
    end: np.ndarray
    swings: tuple[Swing, ...]
    step_length_m: float
    cadence_steps_s: float
    n_turn_steps: int

    @property
    def duration_s(self) -> float:
        if not self.swings:
            return 0.0
        return RAMP_S + sum(s.period_s for s in self.swings)


@dataclass(frozen=True)
class Walk:
    """A planned walk sampled at the draft frames (values held before t0 and after the end).

    frame (K, 3): stance frame path (x, y, yaw, yaw unwrapped); offset (K, 3): pelvis offset
    in that frame (sway in y, drop in z); feet_pos (K, 2, 3); feet_yaw (K, 2); feet_on (K, 2)."""

    frame: np.ndarray
    offset: np.ndarray
    feet_pos: np.ndarray
    feet_yaw: np.ndarray
    feet_on: np.ndarray
    steps: list


def gait_for_speed(speed_m_s: float, stature_m: float, dist_m: float) -> tuple[float, float, int]:
    """(step length m, cadence steps/s, steps) to cover `dist_m`: preferred cadence
    ≈ 1.3 + 0.6·v steps/s, step = v / cadence; the integer number of steps nearest to
    distance / that step (at least enough for steps ≤ 0.30·stature) covers the distance exactly.
    (Rounding up instead turned a walk of 1.03 preferred steps into two half steps at twice the
    cadence: 3.5 steps/s, a 0.2 s swing, the pelvis lurching at 1.1 m/s and ±4.9 m/s².)"""
    d = abs(dist_m)
    if d < 1e-3:
        return 0.0, 0.0, 0
    cap = 0.30 * stature_m
    step_pref = min(speed_m_s / (1.3 + 0.6 * speed_m_s), cap)
    n = max(1, math.floor(d / step_pref + 0.5), math.ceil(d / cap - 1e-9))
    return d / n, speed_m_s * n / d, n


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def plan_steps(start, end, foot_local, speed_m_s: float, stature_m: float) -> StepPlan:
    """Stance frames from `start` to `end` (x, y, yaw): pivot frames turning in place (about a
    point PIVOT_BACK_M toward the destination), then straight frames; swings alternate feet,
    swing j putting its foot at its place in frame j, a last swing closing the other foot.

    foot_local (2, 3): sole sites in a stance frame (left, right). A half-turn goes CCW."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    turn = _wrap(float(end[2] - start[2]))
    if abs(turn) > math.pi - 1e-6:
        turn = math.pi
    n_turn = math.ceil(abs(turn) / MAX_TURN_PER_FRAME_RAD - 1e-9)
    travel = end[:2] - start[:2]
    dist = float(np.hypot(*travel))
    back = min(PIVOT_BACK_M, dist) if n_turn else 0.0
    pivot = start[:2] + (travel / max(dist, 1e-9)) * back
    frames = []  # (frame, period)
    for i in range(1, n_turn + 1):
        s = i / n_turn
        frames.append((np.array([*(start[:2] + s * (pivot - start[:2])), start[2] + s * turn]),
                       TURN_STEP_S))  # fmt: skip
    yaw_end = start[2] + turn
    step, cadence, n_walk = gait_for_speed(
        speed_m_s, stature_m, float(np.hypot(*(end[:2] - pivot)))
    )
    for k in range(1, n_walk + 1):
        yaw = yaw_end if n_turn else start[2] + k / n_walk * turn
        frames.append((np.array([*(pivot + k / n_walk * (end[:2] - pivot)), yaw]), 1.0 / cadence))
    swings = []
    lead = 1 if turn < -1e-6 else 0
    for j, (fr, period) in enumerate(frames):
        foot = (lead + j) % 2
        swings.append(Swing(foot, point_to_world(fr, foot_local[foot]), float(fr[2]), period))
    if frames:
        fr, period = frames[-1]
        foot = (lead + len(frames)) % 2
        swings.append(Swing(foot, point_to_world(fr, foot_local[foot]), float(fr[2]), period))
    return StepPlan(start, np.array([*end[:2], yaw_end]), tuple(swings), step, cadence, n_turn)


def _frame_of_feet(pos: np.ndarray, yaw: np.ndarray, foot_local: np.ndarray) -> np.ndarray:
    y = float(np.mean(yaw))
    xy = pos[:, :2].mean(0) - (rz(y) @ foot_local.mean(0))[:2]
    return np.array([xy[0], xy[1], y])


def sample_walk(t: np.ndarray, t0: float, plan: StepPlan, foot_local: np.ndarray,
                drop_m: float) -> Walk:  # fmt: skip
    """Sample a StepPlan starting at t0 on the frames t: swing feet (minimum-jerk along and in
    yaw, a 4s²(1-s)² lift), stance flags, the stance-frame path through the double-support
    midpoints (quintic via-point spline), sway toward the stance foot and the pelvis drop."""
    t = np.asarray(t, float)
    k = len(t)
    feet0 = point_to_world(plan.start, foot_local)
    feet = np.repeat(feet0[None], k, 0)
    fyaw = np.full((k, 2), plan.start[2])
    on = np.ones((k, 2))
    sway = np.zeros(k)
    cur_pos, cur_yaw = feet0.copy(), np.full(2, plan.start[2])
    knots_t, knots_f = [t0], [plan.start.copy()]
    ta = t0 + RAMP_S / 2
    steps = []
    for j, sw in enumerate(plan.swings):
        tb = ta + sw.period_s
        mid, half = 0.5 * (ta + tb), 0.5 * SWING_SHARE * sw.period_s
        t_off, t_on = mid - half, mid + half
        s = (t - t_off) / (t_on - t_off)
        sel = t > t_off
        prog = minjerk(s / SWING_ALONG_SHARE)[sel]
        f = sw.foot
        feet[sel, f] = cur_pos[f] + (sw.pos - cur_pos[f]) * prog[:, None]
        fyaw[sel, f] = cur_yaw[f] + (sw.yaw - cur_yaw[f]) * prog
        lift = np.where((s > 0) & (s < 1), LIFT_SHAPE * s**2 * (1 - s) ** 3, 0.0)
        feet[:, f, 2] += SWING_HEIGHT_M * lift
        on[(s > 0) & (s < 1), f] = 0.0
        sign = 1.0 if f == 1 else -1.0  # stance on the left (+y) while the right foot swings
        bump = np.where((t > ta) & (t < tb), np.sin(np.pi * (t - ta) / (tb - ta)) ** 2, 0.0)
        sway += sign * SWAY_M * bump
        steps.append([f, float(t_off), float(t_on), *map(float, sw.pos), sw.yaw])
        cur_pos[f], cur_yaw[f] = sw.pos, sw.yaw
        if j < len(plan.swings) - 1:
            knots_t.append(tb)
            knots_f.append(_frame_of_feet(cur_pos, cur_yaw, foot_local))
        ta = tb
    t_end = ta + RAMP_S / 2
    knots_t.append(t_end)
    knots_f.append(_frame_of_feet(cur_pos, cur_yaw, foot_local))
    frame = via_spline(t, np.array(knots_t), np.array(knots_f))
    ramp = minjerk((t - t0) / RAMP_S) - minjerk((t - (t_end - RAMP_S)) / RAMP_S)
    offset = np.zeros((k, 3))
    offset[:, 1] = sway
    offset[:, 2] = -drop_m * ramp
    return Walk(frame, offset, feet, fyaw, on, steps)


def walk_drop_m(leg_length_m: float, step_length_m: float) -> float:
    """Pelvis drop that keeps flat planted feet reachable: at touch-down the leading foot is
    (1 − SWING_SHARE/2)·step ahead of the pelvis (plus 2 cm so the knee stays off full
    extension)."""
    half = (1.0 - SWING_SHARE / 2) * step_length_m
    return leg_length_m - math.sqrt(max(leg_length_m**2 - half**2, 0.0)) + 0.02
