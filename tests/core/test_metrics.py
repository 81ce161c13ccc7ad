"""Metrics on constructed cases with known answers (hand-worked numbers in the comments)."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from core.metrics import (
    CONTACT_DIST_TOL_M,
    RolloutFacts,
    compute_metrics,
    default_outcome_config,
    metric_settings,
)
from core.metrics.signals import (
    positive_power_w,
    quat_angle_deg,
    residual_bw,
    scheduled_slip_peak_cm_s,
    tangential_slip_speed_m_s,
    work_kj,
)

DT = 1.0 / 30.0
EVENT_W = 15  # core.metrics.EVENT_HALF_WIDTH: the centre sample of an event window
GOAL = np.array([2.2, 0.0, 1.15])
IDENT = np.array([1.0, 0.0, 0.0, 0.0])


def _facts(t: int = 60, **over) -> RolloutFacts:
    """A quiet trial: object sitting exactly on the goal the whole time, humanoid standing."""
    n = t + 1
    pose = np.tile(np.concatenate([GOAL, IDENT]), (n, 1))
    kp = np.zeros((n, 4, 3))
    kp[:, 0] = [0.0, 0.1, 0.0]
    kp[:, 1] = [0.0, -0.1, 0.0]
    kp[:, 2] = GOAL + np.array([0.0, 0.16, 0.0])
    kp[:, 3] = GOAL - np.array([0.0, 0.16, 0.0])
    normal = np.zeros((n, 4, 3))
    normal[:, 0:2] = [0.0, 0.0, -1.0]
    normal[:, 2] = [0.0, -1.0, 0.0]
    normal[:, 3] = [0.0, 1.0, 0.0]
    base = dict(
        dt_s=DT,
        finite=np.ones(n, bool),
        pelvis_z_m=np.full(n, 0.95),
        draft_pelvis_z_m=np.full(n, 0.95),
        nonfoot_floor_contact=np.zeros(n, bool),
        object_floor_contact=np.zeros(n, bool),
        object_pose=pose,
        object_size_m=(0.3, 0.32, 0.3),
        object_rest_z_m=0.55,
        goal_pos=GOAL,
        goal_quat=IDENT,
        contact_dist_m=np.full((n, 6), 0.01),
        keypoint_pos_m=kp,
        keypoint_normal=normal,
        keypoint_on_object=np.array([False, False, True, True]),
        keypoint_gap_m=np.zeros((n, 4)),
        keypoint_contact_dist_m=np.full((n, 4), -0.001),  # every pair 1 mm into its partner
        schedule=np.ones((n, 4)),
        power_pos_w=np.zeros(t),
        residual=np.zeros((t, 6)),
        joint_limit_excess_deg=np.zeros(n),
        residual_bound_bw=0.05,
        body_weight_n=86.0 * 9.81,
        platform_top_z_m=1.0,
        events={"lift_onset": 10, "placement": 40},
        stage_bound_frames=np.array([0, 10, 40, 60]),
    )
    base.update(over)
    return RolloutFacts(**base)


def test_quiet_trial_at_goal_succeeds_and_is_json_safe():
    m, ev = compute_metrics(_facts())
    assert m["phys/success"] is True and m["phys/failure_class"] == "none"
    assert m["phys/penetration_max_cm"] == 0.0 and m["phys/slip_peak_cm_s"] == 0.0
    json.dumps(m, allow_nan=False)
    assert ev["event/hand_acc_m_s2"].shape == (2, 31)  # interior boundaries 10 and 40
    assert ev["event/stance_slip_cm_s"].shape == (31,)
    # box 0.30 m high centred at 1.15 m: lowest corner 1.00 m = platform top -> 0 signed distance
    np.testing.assert_allclose(ev["event/platform_min_sd_m"], 0.0, atol=1e-9)


def test_goal_hold_needs_k_consecutive_frames():
    pose = np.tile(np.concatenate([GOAL + np.array([0.0, 0.0, 0.5]), IDENT]), (61, 1))
    pose[30:49, 0:3] = GOAL  # 19 frames at the goal: one short of K = 20
    m, _ = compute_metrics(_facts(object_pose=pose))
    assert m["phys/failure_class"] == "timeout" and not m["phys/success"]
    pose[30:50, 0:3] = GOAL + np.array([0.049, 0.0, 0.0])  # 20 frames, 4.9 cm off: within 5 cm
    m, _ = compute_metrics(_facts(object_pose=pose))
    assert m["phys/success"]
    pose[30:50, 0:3] = GOAL + np.array([0.051, 0.0, 0.0])  # 5.1 cm off: outside
    assert compute_metrics(_facts(object_pose=pose))[0]["phys/failure_class"] == "timeout"


def test_goal_orientation_tolerance_10_deg():
    pose = np.tile(np.concatenate([GOAL, IDENT]), (61, 1))
    half = math.radians(9.5) / 2  # 9.5 deg about z: inside
    pose[:, 3:7] = [math.cos(half), 0, 0, math.sin(half)]
    assert compute_metrics(_facts(object_pose=pose))[0]["phys/success"]
    half = math.radians(10.5) / 2
    pose[:, 3:7] = [math.cos(half), 0, 0, math.sin(half)]
    assert compute_metrics(_facts(object_pose=pose))[0]["phys/failure_class"] == "timeout"
    assert quat_angle_deg(pose[0, 3:7], IDENT) == pytest.approx(10.5)


def test_fall_terminates_trial_and_metrics_stop_there():
    pelvis = np.full(61, 0.95)
    pelvis[25:] = 0.60  # 0.35 m below the draft's pelvis > 0.30 m threshold, from frame 25
    dist = np.full((61, 6), 0.01)
    dist[40, 2] = -0.08  # an 8 cm penetration AFTER the fall must not be counted
    m, _ = compute_metrics(_facts(pelvis_z_m=pelvis, contact_dist_m=dist))
    assert m["phys/failure_class"] == "humanoid_fall" and m["phys/end_frame"] == 25
    assert m["phys/penetration_max_cm"] == 0.0
    floor_touch = np.zeros(61, bool)
    floor_touch[12] = True  # a knee on the floor at frame 12 is also a fall
    m, _ = compute_metrics(_facts(nonfoot_floor_contact=floor_touch))
    assert (m["phys/failure_class"], m["phys/end_frame"]) == ("humanoid_fall", 12)


def test_drop_penetration_and_divergence_classes():
    pose = np.tile(np.concatenate([GOAL, IDENT]), (61, 1))
    pose[30:, 2] = 0.3  # below the 0.55 m rest height - 0.10 m
    assert compute_metrics(_facts(object_pose=pose))[0]["phys/failure_class"] == "object_drop"
    dist = np.full((61, 6), 0.01)
    dist[20, 1] = -0.035  # 3.5 cm > 3 cm limit
    m, _ = compute_metrics(_facts(contact_dist_m=dist))
    assert m["phys/failure_class"] == "constraint_violation"
    assert m["phys/penetration_max_cm"] == pytest.approx(3.5)
    finite = np.ones(61, bool)
    finite[33:] = False
    pelvis = np.full(61, 0.95)
    pelvis[33:] = np.nan
    m, _ = compute_metrics(_facts(finite=finite, pelvis_z_m=pelvis))
    assert m["phys/failure_class"] == "diverged" and m["phys/end_frame"] == 33
    json.dumps(m, allow_nan=False)


def test_residual_over_bound_is_a_constraint_violation():
    bw = 86.0 * 9.81
    res = np.zeros((60, 6))
    res[:, 2] = 0.04 * bw  # 4 % BW vertical force everywhere
    res[10, 3] = 0.03 * bw  # and a 3 % BW·m moment once
    m, _ = compute_metrics(_facts(residual=res))
    assert m["phys/root_residual_peak_bw"] == pytest.approx(0.04)
    assert m["phys/root_residual_mean_bw"] == pytest.approx(0.04)
    res[5, 0] = 0.5 * bw  # 0.5 BW sideways: beyond the 0.05 bound
    m, _ = compute_metrics(_facts(residual=res))
    assert (m["phys/failure_class"], m["phys/end_frame"]) == ("constraint_violation", 6)
    np.testing.assert_allclose(residual_bw(res[:2], bw), [0.04, 0.04])


def test_foot_sliding_at_known_speed_gives_that_slip():
    kp = _facts().keypoint_pos_m.copy()
    kp[:, 0, 0] = np.arange(61) * 0.10 * DT  # left foot slides +x at 0.10 m/s = 10 cm/s
    kp[:, 1, 2] = np.arange(61) * 0.5 * DT  # right foot moves along its normal: not slip
    names = ("l_foot", "r_foot", "l_palm", "r_palm")
    kp[30, 0, 0] += 0.2 * DT  # one faster interval (frames 29 -> 30): 30 cm/s
    m, _ = compute_metrics(_facts(keypoint_pos_m=kp, keypoint_names=names))
    assert m["phys/slip_peak_cm_s"] == pytest.approx(30.0, rel=1e-9)
    assert (m["phys/slip_peak_frame"], m["phys/slip_peak_contact"]) == (29, "l_foot")
    kp[30, 0, 0] -= 0.2 * DT
    m, _ = compute_metrics(_facts(keypoint_pos_m=kp))
    assert m["phys/slip_peak_cm_s"] == pytest.approx(10.0, rel=1e-9)
    assert m["phys/slip_peak_contact"] == "0"  # no names given: the keypoint's index
    sched = np.ones((61, 4))
    sched[:, 0] = 0  # unscheduled contact: its slip is not counted
    m, _ = compute_metrics(_facts(keypoint_pos_m=kp, schedule=sched))
    assert m["phys/slip_peak_cm_s"] == pytest.approx(0.0, abs=1e-9)
    assert (m["phys/slip_peak_frame"], m["phys/slip_peak_contact"]) == (-1, "")


def test_contact_point_slip_counts_sliding_not_rolling():
    """With contact points recorded, slip is the motion of the body's material point under the
    contact: a palm rolling over its contact (its site sweeping round it) does not slip; a foot
    whose contact point slides does, at the slide's speed."""
    base = _facts()
    n = 61
    kp, normal = base.keypoint_pos_m.copy(), base.keypoint_normal.copy()
    rot = np.tile(np.eye(3), (n, 4, 1, 1))
    cpos = kp.copy()
    cpos[:, 0:2, 2] = 0.0
    cpos[:, 2] = kp[:, 2] + np.array([0.0, -0.05, 0.0])  # the palm's contact: 5 cm along -y
    # the left palm rolls about the x axis through its contact point at 0.5 rad/s, its site
    # (5 cm from the contact) sweeping at 2.5 cm/s; the box's face stays put under the contact
    for k in range(n):
        a = 0.5 * k * DT
        r = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
        rot[k, 2] = r
        kp[k, 2] = cpos[k, 2] + r @ (kp[0, 2] - cpos[0, 2])
        normal[k, 2] = r @ np.array([0.0, -1.0, 0.0])
    # the left foot slides +y at 0.12 m/s over frames 20-26 (site and contact point together)
    shift = np.clip(np.arange(n) - 20, 0, 6) * 0.12 * DT
    kp[:, 0, 1] += shift
    cpos[:, 0, 1] += shift
    names = ("l_foot", "r_foot", "l_palm", "r_palm")
    f = _facts(keypoint_pos_m=kp, keypoint_normal=normal, keypoint_contact_pos_m=cpos,
               keypoint_rot=rot, keypoint_names=names)  # fmt: skip
    m, _ = compute_metrics(f)
    assert m["phys/slip_peak_cm_s"] == pytest.approx(12.0, rel=1e-6)
    assert m["phys/slip_peak_contact"] == "l_foot" and 20 <= m["phys/slip_peak_frame"] < 26
    # the site-based figure counts the roll: the palm's site sweeps 2.5 cm/s
    assert m["phys/slip_site_peak_cm_s"] == pytest.approx(12.0, rel=1e-6)
    f = _facts(keypoint_pos_m=kp, keypoint_normal=normal, keypoint_contact_pos_m=cpos,
               keypoint_rot=rot, schedule=np.tile([0.0, 1, 1, 1], (n, 1)))  # fmt: skip
    m, _ = compute_metrics(f)  # the foot unscheduled: the rolling palm alone
    assert m["phys/slip_peak_cm_s"] == pytest.approx(0.0, abs=1e-9)
    assert m["phys/slip_site_peak_cm_s"] == pytest.approx(2.5, rel=1e-3)


def test_slip_gate_is_the_realised_contact_not_the_site_height():
    # The gate is the keypoint's closest MuJoCo contact distance, not its site's height.
    kp = _facts().keypoint_pos_m.copy()
    kp[:, 0, 0] = np.arange(61) * 1.5 * DT  # left foot skims +x at 1.5 m/s = 150 cm/s ...
    gap = np.zeros((61, 4))
    gap[:, 0] = 0.004  # ... its sole site 4 mm up (the old 5 mm site gate counted it) ...
    dist = np.full((61, 4), -0.001)
    dist[:, 0] = 0.004  # ... and its sole spheres 4 mm above the floor: no contact, no slip
    m, ev = compute_metrics(
        _facts(keypoint_pos_m=kp, keypoint_gap_m=gap, keypoint_contact_dist_m=dist)
    )
    assert m["phys/slip_peak_cm_s"] == pytest.approx(0.0, abs=1e-9)
    assert np.max(ev["event/stance_slip_cm_s"]) == pytest.approx(0.0, abs=1e-9)
    assert m["phys/contact_loss_share"] == pytest.approx(0.25)  # 1 of 4 scheduled contacts
    # Right foot on its heel alone, sliding +x at 0.12 m/s: its sole site is 2 cm up (toe
    # raised; the old gate missed it) while the heel sphere is 2 mm into the floor -> 12 cm/s.
    kp = _facts().keypoint_pos_m.copy()
    kp[:, 1, 0] = np.arange(61) * 0.12 * DT
    gap = np.zeros((61, 4))
    gap[:, 1] = 0.02
    dist = np.full((61, 4), -0.001)
    dist[:, 1] = -0.002
    m, ev = compute_metrics(
        _facts(keypoint_pos_m=kp, keypoint_gap_m=gap, keypoint_contact_dist_m=dist)
    )
    assert m["phys/slip_peak_cm_s"] == pytest.approx(12.0, rel=1e-9)
    assert m["phys/contact_loss_share"] == pytest.approx(0.0)
    assert ev["event/stance_slip_cm_s"][EVENT_W] == pytest.approx(12.0, rel=1e-9)
    # the solver's contact: a heel sphere 0.1 mm in counts, 0.3 mm up (no contact force) not
    for d, want in ((-1e-4, 12.0), (3e-4, 0.0)):
        dist[:, 1] = d
        m, _ = compute_metrics(_facts(keypoint_pos_m=kp, keypoint_contact_dist_m=dist))
        assert m["phys/slip_peak_cm_s"] == pytest.approx(want, abs=1e-9)
    assert metric_settings()["contact_dist_tol_m"] == CONTACT_DIST_TOL_M == 0.0
    assert metric_settings() is not metric_settings()


def test_palm_slip_is_relative_to_the_moving_object():
    n = 61
    t = np.arange(n) * DT
    pose = np.zeros((n, 7))
    pose[:, 0] = 0.8 * t  # object carried at 0.8 m/s along x
    pose[:, 2] = 1.0
    ang = 0.5 * t  # and turning about z at 0.5 rad/s
    pose[:, 3], pose[:, 6] = np.cos(ang / 2), np.sin(ang / 2)
    c, s = np.cos(ang), np.sin(ang)
    left = np.stack([-0.16 * s, 0.16 * c, np.zeros(n)], -1)  # object-frame (0, 0.16, 0)
    kp = np.zeros((n, 4, 3))
    kp[:, 2] = pose[:, 0:3] + left
    kp[:, 3] = pose[:, 0:3] - left
    normal = np.zeros((n, 4, 3))
    normal[:, 0:2, 2] = -1.0
    normal[:, 2] = -left / 0.16
    normal[:, 3] = left / 0.16
    on_obj = np.array([False, False, True, True])
    v = tangential_slip_speed_m_s(kp, normal, pose, on_obj, DT)
    np.testing.assert_allclose(v[:, 2:], 0.0, atol=1e-9)  # rigidly held: no slip
    kp[:, 2, 2] += -0.03 * t  # left palm slides down the box face at 3 cm/s
    v = tangential_slip_speed_m_s(kp, normal, pose, on_obj, DT)
    np.testing.assert_allclose(v[:, 2], 0.03, rtol=1e-6)
    gap = np.zeros((n, 4))
    gap[:, 2] = 0.02  # ... but 2 cm away from the face: not a realised contact
    assert scheduled_slip_peak_cm_s(v, np.ones((n, 4)), gap < 0.005) == pytest.approx(0.0)


def test_joint_driven_at_known_torque_and_speed_gives_known_work():
    # joint 0: τ = 10 N·m at q̇ = 2 rad/s -> 20 W; joint 1: τ = -5 N·m at q̇ = 2 rad/s is
    # negative power (braking) and adds nothing. 90 intervals of 1/30 s = 3 s -> 60 J.
    tau = np.zeros((90, 29))
    qvel = np.zeros((90, 29))
    tau[:, 0], qvel[:, 0] = 10.0, 2.0
    tau[:, 1], qvel[:, 1] = -5.0, 2.0
    power = positive_power_w(tau, qvel)
    np.testing.assert_allclose(power, 20.0)
    assert work_kj(power, DT) == pytest.approx(0.060)
    m, _ = compute_metrics(_facts(t=90, power_pos_w=power))
    assert m["phys/work_kj"] == pytest.approx(0.060)


def test_nan_metric_becomes_diverged_not_nan_in_json():
    power = np.zeros(60)
    power[3] = np.nan
    m, _ = compute_metrics(_facts(power_pos_w=power))
    assert m["phys/failure_class"] == "diverged" and m["phys/success"] is False
    json.dumps(m, allow_nan=False)


def test_config_is_a_fresh_value():
    cfg = default_outcome_config()
    assert cfg.hold_frames == 20 and cfg.goal_pos_tol_m == 0.05
    strict = replace(cfg, hold_frames=5)
    assert default_outcome_config().hold_frames == 20 and strict.hold_frames == 5
