"""The drafted motion's zero-moment point (core.draft.balance.zmp): the dynamic counterpart of
the COM-over-support check, reported per stage in the draft's diagnostics."""

from __future__ import annotations

import numpy as np

DT = 1 / 30


def _translated(sim, accel_xy, frames=12):
    """The standing pose, its root carried at a constant horizontal acceleration."""
    t = np.arange(frames) * DT
    q = np.repeat(np.asarray(sim.qpos_stand, float)[None], frames, 0)
    q[:, 0:2] += 0.5 * np.outer(t**2, accel_xy)
    return q


def _com(sim, q):
    from core.draft.balance import com_and_support

    com, _ = com_and_support(sim, q, np.ones((len(q), 2)), np.zeros(len(q), bool))
    return com


def test_a_still_pose_has_its_zmp_under_its_com(sim_small):
    from core.draft.balance import zmp

    q = _translated(sim_small, [0.0, 0.0])
    p = zmp(sim_small, q, np.zeros(len(q), bool), DT)
    np.testing.assert_allclose(p[1:-1], _com(sim_small, q)[1:-1, :2], atol=1e-9)


def test_an_accelerating_body_moves_its_zmp_back_by_height_over_g(sim_small):
    """A body accelerated forward at a pushes on the ground behind its COM: p = c - c_z a / g
    (every body shares the acceleration, so the per-body sum is the COM's)."""
    from core.draft.balance import G_M_S2, zmp

    a = np.array([2.0, -1.0])
    q = _translated(sim_small, a)
    p = zmp(sim_small, q, np.zeros(len(q), bool), DT)
    com = _com(sim_small, q)
    want = com[:, :2] - com[:, 2:3] * a / G_M_S2
    np.testing.assert_allclose(p[1:-1], want[1:-1], atol=1e-6)
    assert np.linalg.norm(p[5] - com[5, :2]) > 0.15  # ~1 m COM height at 2.2 m/s²


def test_the_zmp_leaves_the_soles_only_when_the_motion_is_too_fast(sim_small):
    from core.draft.balance import zmp_outside_support

    feet = np.ones((12, 2))
    yaw = np.zeros(12)
    held = np.zeros(12, bool)
    still = zmp_outside_support(sim_small, _translated(sim_small, [0.0, 0.0]), feet, held, yaw, DT)
    fast = zmp_outside_support(sim_small, _translated(sim_small, [3.0, 0.0]), feet, held, yaw, DT)
    assert np.all(still[1:-1] == 0.0)
    assert np.all(fast[1:-1] > 0.1)
    in_flight = zmp_outside_support(sim_small, _translated(sim_small, [0.0, 0.0]),
                                    np.zeros((12, 2)), held, yaw, DT)  # fmt: skip
    assert np.all(np.isnan(in_flight))
