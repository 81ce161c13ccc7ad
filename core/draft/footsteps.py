"""Footstep planning for straight walks: step length and cadence from speed, swing-foot paths,
and a pelvis path consistent with them (the pelvis passes over the stance foot mid-swing)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from core.draft.profiles import minjerk, ramp_profile

SWING_HEIGHT_M = 0.06
SWING_SHARE = 0.7  # share of each step interval spent in single support (swing)
SWAY_M = 0.02  # lateral pelvis shift toward the stance foot (mid-swing)


def gait_for_speed(speed_m_s: float, stature_m: float, dist_m: float) -> tuple[float, float, int]:
    """(step length m, cadence steps/s, number of foot swings) for a walk of `dist_m`.

    Preferred cadence rises with speed (≈ 1.3 + 0.6·v steps/s, carrying loads shortens steps);
    step length = v / cadence, capped at 0.30·stature, then shortened so an integer number of
    steps covers the distance exactly. Feet start and end side by side, so the last swing brings
    the trailing foot level with the leading one: swings = steps + 1."""
    d = abs(dist_m)
    if d < 1e-3:
        return 0.0, 0.0, 0
    cadence_pref = 1.3 + 0.6 * speed_m_s
    step_pref = min(speed_m_s / cadence_pref, 0.30 * stature_m)
    n_steps = max(1, math.ceil(d / step_pref - 1e-9))
    step = d / n_steps
    return step, speed_m_s / step, n_steps + 1


@dataclass(frozen=True)
class Walk:
    """A planned straight walk sampled at the draft frames.

    pelvis_offset (K, 3): displacement of the pelvis from its start (x progress, sway, drop);
    feet_pos (K, 2, 3): left/right sole-site positions; feet_on (K, 2) 0/1 stance flags;
    steps (S, 5): per swing [foot index, t_off, t_on, x_from, x_to]."""

    pelvis_offset: np.ndarray
    feet_pos: np.ndarray
    feet_on: np.ndarray
    steps: np.ndarray
    step_length_m: float
    cadence_steps_s: float


def walk_duration_s(dist_m: float, speed_m_s: float) -> float:
    """Time for a walk: cruise time plus one ramp (half a step period at each end)."""
    d = abs(dist_m)
    if d < 1e-3:
        return 0.0
    return d / speed_m_s + ramp_time_s(speed_m_s)


def ramp_time_s(speed_m_s: float) -> float:
    return 0.6


def plan_walk(
    t: np.ndarray,
    t0: float,
    t1: float,
    feet_start: np.ndarray,
    delta_xy: np.ndarray,
    speed_m_s: float,
    stature_m: float,
    drop_m: float,
) -> Walk:
    """Plan a walk on [t0, t1] moving both feet by `delta_xy` (feet_start (2, 3) left/right).

    Args:
      t: (K,) frame times; feet_start: (2, 3) sole-site positions; delta_xy: (2,) m.
      drop_m: how far the pelvis lowers while walking (so the stance leg reaches the floor).
    Returns a Walk sampled at t (values held before t0 and after t1)."""
    t = np.asarray(t, float)
    dist = float(np.hypot(*delta_xy))
    direction = np.asarray(delta_xy, float) / max(dist, 1e-9)
    k = len(t)
    feet = np.repeat(feet_start[None].astype(float), k, axis=0)
    on = np.ones((k, 2))
    offset = np.zeros((k, 3))
    step, cadence, n_swing = gait_for_speed(speed_m_s, stature_m, dist)
    if n_swing == 0:
        return Walk(offset, feet, on, np.zeros((0, 5)), 0.0, 0.0)
    prog = ramp_profile(t, t0, t1, dist, ramp_time_s(speed_m_s))
    # double-support instants: pelvis progress equals the midpoint of the planted feet
    mids = [0.0] + [(i - 0.5) * step for i in range(1, n_swing)] + [dist]
    fine_t = np.linspace(t0, t1, 2001)
    fine_p = ramp_profile(fine_t, t0, t1, dist, ramp_time_s(speed_m_s))
    ds_t = np.interp(mids, fine_p + np.arange(len(fine_p)) * 1e-12, fine_t)
    ds_t[0], ds_t[-1] = t0, t1
    # lead with the foot on the side we are not shifting toward (left by default)
    first = 0
    pos_along = [0.0, 0.0]
    steps = []
    sway = np.zeros(k)
    for i in range(n_swing):
        foot = (first + i) % 2
        ta, tb = ds_t[i], ds_t[i + 1]
        mid, half = 0.5 * (ta + tb), 0.5 * SWING_SHARE * (tb - ta)
        t_off, t_on = mid - half, mid + half
        x_from = pos_along[foot]
        x_to = dist if i == n_swing - 1 else min((i + 1) * step, dist)
        pos_along[foot] = x_to
        steps.append([foot, t_off, t_on, x_from, x_to])
        s = (t - t_off) / (t_on - t_off)
        sel = t > t_off
        along = x_from + (x_to - x_from) * minjerk(s)
        feet[sel, foot, :2] = feet_start[foot, :2] + direction * along[sel, None]
        lift = np.where((s > 0) & (s < 1), 16.0 * s**2 * (1 - s) ** 2, 0.0)
        feet[:, foot, 2] += SWING_HEIGHT_M * lift
        on[(s > 0) & (s < 1), foot] = 0.0
        # sway toward the stance foot (the other one): +y for left stance
        stance_sign = 1.0 if foot == 1 else -1.0
        sway += (
            stance_sign
            * SWAY_M
            * np.where((t > ta) & (t < tb), np.sin(np.pi * (t - ta) / (tb - ta)) ** 2, 0.0)
        )
    ramp = minjerk((t - t0) / ramp_time_s(speed_m_s)) - minjerk(
        (t - (t1 - ramp_time_s(speed_m_s))) / ramp_time_s(speed_m_s)
    )
    offset[:, :2] = direction[None] * prog[:, None]
    offset[:, 1] += sway
    offset[:, 2] = -drop_m * ramp
    return Walk(offset, feet, on, np.asarray(steps), step, cadence)


def walk_drop_m(leg_length_m: float, step_length_m: float) -> float:
    """Pelvis drop that keeps flat planted feet reachable: at touch-down the leading foot is
    (1 − SWING_SHARE/2)·step ahead of the pelvis (plus 2 cm so the knee stays off full
    extension)."""
    half = (1.0 - SWING_SHARE / 2) * step_length_m
    return leg_length_m - math.sqrt(max(leg_length_m**2 - half**2, 0.0)) + 0.02
