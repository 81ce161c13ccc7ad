"""Module A's walk timing and the place's timing: pure functions (no model, fast)."""

from __future__ import annotations

import numpy as np
import pytest

from core.draft.footsteps import gait_for_speed
from core.draft.timeline import PLACE_SETTLE_SHARE, PLACE_TIME_EXPONENT, place_shares

STATURE_M = 1.75


def test_a_walk_just_over_one_preferred_step_is_one_step_not_two_half_steps():
    """The eval family's 10.4 kg trial walks 0.478 m after its pivot at 0.843 m/s (preferred
    step 0.467 m): two 0.239 m steps at 3.5 steps/s made the drafted pelvis lurch at 1.1 m/s and
    the carried box pitch out of level (BENCHMARKS "The family trials' box landed short")."""
    step, cadence, n = gait_for_speed(0.843, STATURE_M, 0.478)
    assert n == 1
    assert step == pytest.approx(0.478)
    assert cadence == pytest.approx(0.843 / 0.478)


@pytest.mark.parametrize("speed", [0.4, 0.63, 0.84, 1.2, 1.6])
def test_gait_covers_the_distance_near_the_preferred_cadence(speed):
    cap = 0.30 * STATURE_M
    pref_step = min(speed / (1.3 + 0.6 * speed), cap)
    for dist in np.linspace(0.05, 4.0, 80):
        step, cadence, n = gait_for_speed(speed, STATURE_M, float(dist))
        assert n >= 1
        assert n * step == pytest.approx(dist)
        assert step <= cap + 1e-9
        assert step * cadence == pytest.approx(speed)  # the transport speed is kept
        n_near = max(1, int(np.floor(dist / pref_step + 0.5)))
        if dist >= pref_step and dist / n_near <= cap:  # (the cap may need more steps)
            assert n == n_near
            # at most 4/3 of the preferred cadence (rounding the step count up allowed 2x)
            assert cadence <= 4.0 / 3.0 * (speed / pref_step) + 1e-9
    assert gait_for_speed(speed, STATURE_M, 0.0) == (0.0, 0.0, 0)


# the place's box waypoints: arrival, 20 cm out over the platform, 5 cm down onto the goal
PLACE_VIA = np.array([[1.95, 0.0, 1.20], [2.15, 0.0, 1.20], [2.15, 0.0, 1.15]])


def test_place_shares_give_the_long_reach_out_more_time():
    s = place_shares(PLACE_VIA)
    assert s[0] == 0.0 and s[-1] == pytest.approx(PLACE_SETTLE_SHARE)
    assert np.all(np.diff(s) > 0)
    if PLACE_TIME_EXPONENT > 0:
        assert s[1] - s[0] > s[2] - s[1]


def test_the_set_down_lowers_the_box_no_harder_than_it_reaches_out():
    # each segment is a minimum-jerk move, peak acceleration ∝ length / time²; timed in
    # proportion to length the 5 cm lowering ran at 4x the reach-out's (~1 g in 0.17 s on the
    # family trials) and the executed hands overshot the stop, setting the box down ahead
    reach_acc, lower_acc = (
        np.linalg.norm(np.diff(PLACE_VIA, axis=0), axis=1) / np.diff(place_shares(PLACE_VIA)) ** 2
    )
    assert lower_acc <= 1.01 * reach_acc, (lower_acc, reach_acc)


def test_the_swing_foot_sets_down_softly_and_still_clears_its_height():
    # the executed swing foot lags the draft by ~2 frames; with the symmetric 16 s^2 (1-s)^2 lift
    # it was still 7.8 mm up at 90 % of the swing and came down at 0.74 m/s (0.54 cm into the
    # floor). The s^2 (1-s)^3 lift is <= 1.5 mm up over the swing's last 10 %
    from core.draft.footsteps import SWING_HEIGHT_M, plan_steps, sample_walk

    foot_local = np.array([[0.0, 0.1, 0.001], [0.0, -0.1, 0.001]])
    plan = plan_steps(np.zeros(3), np.array([1.6, 0.0, 0.0]), foot_local, 0.8, STATURE_M)
    t = np.arange(0.0, plan.duration_s + 0.2, 1e-3)
    walk = sample_walk(t, 0.0, plan, foot_local, 0.0)
    assert len(walk.steps) >= 2
    for f, t_off, t_on, *_ in walk.steps:
        z = walk.feet_pos[:, int(f), 2] - 0.001
        swing = (t > t_off) & (t < t_on)
        assert z[swing].max() == pytest.approx(SWING_HEIGHT_M, rel=0.01)
        late = (t > t_on - 0.1 * (t_on - t_off)) & (t < t_on)
        assert z[late].max() < 0.0015, z[late].max()
