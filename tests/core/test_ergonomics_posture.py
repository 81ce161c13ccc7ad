"""Posture extraction from constructed joint configurations with known angles."""

from __future__ import annotations

import numpy as np
import pytest

from core.ergonomics import posture, reba, rula
from core.ergonomics.angles import TaskAdders
from core.ergonomics.anthro import DE_LEVA_PCT, upper_body_fraction, whole_body_sum_pct

_HINGE_TEXT = (
    "lumbar_flex lumbar_bend lumbar_twist neck_flex neck_twist "
    "l_shoulder_flex l_shoulder_abd l_shoulder_rot l_elbow_flex l_wrist_flex l_wrist_dev "
    "r_shoulder_flex r_shoulder_abd r_shoulder_rot r_elbow_flex r_wrist_flex r_wrist_dev "
    "l_hip_flex l_hip_abd l_hip_rot l_knee_flex l_ankle_flex l_ankle_inv "
    "r_hip_flex r_hip_abd r_hip_rot r_knee_flex r_ankle_flex r_ankle_inv"
)
HINGES = tuple(_HINGE_TEXT.split())
IDX = {n: i for i, n in enumerate(HINGES)}
UPRIGHT = np.array([1.0, 0.0, 0.0, 0.0])


def quat(axis: str, deg: float) -> np.ndarray:
    """Unit quaternion (wxyz) for a rotation of `deg` about a world axis."""
    h = np.radians(deg) / 2
    v = {"x": [1, 0, 0], "y": [0, 1, 0], "z": [0, 0, 1]}[axis]
    return np.array([np.cos(h), *(np.sin(h) * np.array(v))])


def pose(root=UPRIGHT, feet=(True, True), **deg) -> posture.PostureAngles:
    q = np.zeros((1, len(HINGES)))
    for name, val in deg.items():
        q[0, IDX[name]] = np.radians(val)
    return posture.extract(q, HINGES, root[None], np.array([feet]))


def test_quat_to_mat_matches_a_known_rotation():
    # 90 deg about z maps x -> y
    r = posture.quat_to_mat(quat("z", 90))
    assert r @ np.array([1, 0, 0]) == pytest.approx([0, 1, 0], abs=1e-12)


def test_lumbar_45_upright_pelvis_is_reba_trunk_3():
    p = pose(lumbar_flex=45)
    assert p.trunk_flex_deg[0] == pytest.approx(45.0)
    assert reba.trunk_score(p.trunk_flex_deg, p.trunk_bend_deg, p.trunk_twist_deg)[0] == 3


def test_pelvis_pitch_adds_to_trunk_flexion():
    # pelvis pitched 30 deg forward (about +y tips z towards +x) + lumbar 40 = 70 -> REBA 4
    p = pose(root=quat("y", 30), lumbar_flex=40)
    assert p.trunk_flex_deg[0] == pytest.approx(70.0)
    assert reba.trunk_score(p.trunk_flex_deg, 0, 0)[0] == 4
    # a backward-tilted pelvis (-30) cancels 30 deg of lumbar flexion: upright -> 1
    p = pose(root=quat("y", -30), lumbar_flex=30)
    assert p.trunk_flex_deg[0] == pytest.approx(0.0, abs=1e-9)


def test_heading_does_not_change_trunk_angles():
    # facing +y (yaw 90) or -x (yaw 180): flexion is measured in the pelvis heading frame
    for yaw in (90.0, 180.0, -135.0):
        p = pose(root=quat("z", yaw), lumbar_flex=45, lumbar_bend=-15)
        assert p.trunk_flex_deg[0] == pytest.approx(45.0)
        # bend after flexion: asin(sin(-15 deg)) = -15 exactly
        assert p.trunk_bend_deg[0] == pytest.approx(-15.0)


def test_side_bend_and_twist_add_one():
    p = pose(lumbar_bend=20)
    # upright flexion (1) + side-bend 20 > 10 (+1) = 2
    assert p.trunk_flex_deg[0] == pytest.approx(0.0, abs=1e-9)
    assert reba.trunk_score(p.trunk_flex_deg, p.trunk_bend_deg, p.trunk_twist_deg)[0] == 2
    p = pose(lumbar_twist=25)
    assert p.trunk_twist_deg[0] == pytest.approx(25.0)


def test_neck_is_relative_to_trunk():
    p = pose(lumbar_flex=45, neck_flex=30)
    assert p.neck_flex_deg[0] == pytest.approx(30.0)
    assert reba.neck_score(p.neck_flex_deg, p.neck_bend_deg, p.neck_twist_deg)[0] == 2


def test_upper_arm_elevation():
    # flex 0, abd 90: elevation arccos(cos0*cos90) = 90 -> REBA UA 3, +1 abducted = 4
    p = pose(l_shoulder_abd=90)
    assert p.upper_arm_flex_deg[0, 0] == pytest.approx(90.0)
    ua = reba.upper_arm_score(p.upper_arm_flex_deg, p.upper_arm_abd_deg, p.upper_arm_rot_deg,
                              p.shoulder_raised, p.arm_supported)  # fmt: skip
    assert ua[0].tolist() == [4, 1]
    # flex 60 and abd 60: arccos(0.5 * 0.5) = 75.52 deg
    p = pose(r_shoulder_flex=60, r_shoulder_abd=60)
    assert p.upper_arm_flex_deg[0, 1] == pytest.approx(75.5225, abs=1e-3)
    # extension 30 -> -30 -> REBA UA 2 (> 20 extension)
    p = pose(l_shoulder_flex=-30)
    assert p.upper_arm_flex_deg[0, 0] == pytest.approx(-30.0)
    assert reba.upper_arm_score(p.upper_arm_flex_deg, 0, 0, False, False)[0, 0] == 2


def test_legs_from_contacts_and_stance_knee():
    # left foot down (knee 20), right foot in the air (knee 70): unilateral, stance knee 20
    p = pose(feet=(True, False), l_knee_flex=20, r_knee_flex=70)
    assert not p.legs_bilateral[0] and p.knee_flex_deg[0] == pytest.approx(20.0)
    assert reba.legs_score(p.legs_bilateral, p.knee_flex_deg)[0] == 2
    # both down, squat 90/90: bilateral 1 + knees > 60 (+2) = 3
    p = pose(l_knee_flex=90, r_knee_flex=90)
    assert reba.legs_score(p.legs_bilateral, p.knee_flex_deg)[0] == 3


def test_full_pose_scores_both_methods():
    # stoop: lumbar 70, neck 0, arms 80 flexed, elbows 20, feet down, knees 10
    p = pose(lumbar_flex=70, l_shoulder_flex=80, r_shoulder_flex=80, l_elbow_flex=20,
             r_elbow_flex=20, l_knee_flex=10, r_knee_flex=10)  # fmt: skip
    t = TaskAdders(np.array([15.0]), np.zeros(1, bool), np.zeros(1, bool), np.zeros(1, bool),
                   np.zeros(1, bool), "fair")  # fmt: skip
    # REBA: trunk 4, neck 1, legs 1 -> Table A 3, + 15 kg (+2) = 5. UA 80 -> 3, LA 20 -> 2,
    # wrist 1 -> Table B 4 + fair 1 = 5. Table C[5][5] = 6
    s = reba.score(p, t)
    assert (s.score_a[0], s.score_b[0], s.final[0]) == (5, 5, 6)
    # RULA: UA 3, LA 2, wrist 1, twist 1 -> Table A 3 + force (15 kg intermittent) 2 = C 5;
    # neck 1, trunk 4, legs 1 -> Table B 5 + 2 = D 7; Table C[5][7] = 7
    r = rula.score(p, t)
    assert (r.score_c[0], r.score_d[0], r.final[0]) == (5, 7, 7)


def test_missing_hinge_is_named():
    with pytest.raises(ValueError, match="lumbar_twist"):
        posture.extract(np.zeros((1, 2)), ("lumbar_flex", "lumbar_bend"), UPRIGHT[None],
                        np.ones((1, 2), bool))  # fmt: skip


def test_rapid_change_window():
    dt = 1 / 30
    # a 60 deg ramp over 0.3 s (9 frames): the 0.5 s window spans > 45 deg around the ramp
    x = np.concatenate([np.zeros(20), np.linspace(0, 60, 10), np.full(20, 60.0)])
    flags = posture.rapid_change(x[:, None], dt)
    assert flags[24] and not flags[0] and not flags[-1]
    # the same 60 deg over 3 s never spans 45 deg in 0.5 s
    slow = np.linspace(0, 60, 91)
    assert not posture.rapid_change(slow[:, None], dt).any()


def test_de_leva_fractions_sum_to_one():
    for sex in DE_LEVA_PCT:
        assert whole_body_sum_pct(sex) == pytest.approx(100.0, abs=0.02)
    # male: 6.94 + (15.96 + 16.33) + 2 * (2.71 + 1.62 + 0.61) = 49.11 %
    assert upper_body_fraction("male") == pytest.approx(0.4911)
    # female: 6.68 + (15.45 + 14.65) + 2 * (2.55 + 1.38 + 0.56) = 45.76 %
    assert upper_body_fraction("female") == pytest.approx(0.4576)
