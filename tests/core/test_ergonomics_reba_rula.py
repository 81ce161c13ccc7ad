"""REBA and RULA: table corners, sub-score bands, adders, min/max, action levels."""

from __future__ import annotations

import numpy as np
import pytest

from core.ergonomics import reba, rula
from core.ergonomics.angles import PostureInput, from_inputs


def _score(mod, **kw):
    pa, ad = from_inputs([PostureInput(**kw)])
    return mod.score(pa, ad)


def test_reba_table_corners():
    a, b, c = reba.TABLE_A, reba.TABLE_B, reba.TABLE_C
    assert a.shape == (3, 5, 4) and b.shape == (6, 2, 3) and c.shape == (12, 12)
    assert a[0, 0, 0] == 1 and a[2, 4, 3] == 9 and a[2, 0, 0] == 3 and a[0, 4, 0] == 4
    assert b[0, 0, 0] == 1 and b[5, 1, 2] == 9 and b[0, 1, 2] == 3 and b[5, 0, 0] == 7
    assert c[0, 0] == 1 and c[11, 11] == 12 and c[0, 11] == 7 and c[11, 0] == 12
    assert c[5, 8] == 10 and c[7, 4] == 10 and c[2, 11] == 8


@pytest.mark.parametrize("table", [reba.TABLE_A, reba.TABLE_B, reba.TABLE_C, rula.TABLE_A,
                                   rula.TABLE_B, rula.TABLE_C])  # fmt: skip
def test_tables_never_decrease_along_any_axis(table):
    # A worse body-part score never lowers the group score: catches transcription slips.
    for ax in range(table.ndim):
        assert (np.diff(table, axis=ax) >= 0).all(), ax


def test_reba_trunk_bands():
    f = np.array([0, 5, 10, 20, 21, 60, 61, -10, -20, -25])
    # upright (|f| <= 5) 1; 0-20 flex/ext 2; 20-60 flex or > 20 ext 3; > 60 flex 4
    assert reba.trunk_score(f, 0 * f, 0 * f).tolist() == [1, 1, 2, 2, 3, 3, 4, 2, 2, 3]
    assert reba.trunk_score(45, 15, 0) == 4  # side-bend +1
    assert reba.trunk_score(45, 0, -15) == 4  # twist +1


def test_reba_parts_and_adders():
    assert reba.neck_score([0, 20, 21, -10], 0, 0).tolist() == [1, 1, 2, 2]
    assert reba.neck_score(10, 0, 20) == 2
    # legs: bilateral 1 / unilateral 2, +1 knees 30-60, +2 > 60
    assert reba.legs_score([1, 1, 1, 0], [29, 30, 61, 61]).tolist() == [1, 2, 3, 4]
    ua = reba.upper_arm_score([0, 20, 21, 45, 46, 90, 91, -21], 0, 0, False, False)
    assert ua.tolist() == [1, 1, 2, 2, 3, 3, 4, 2]
    assert reba.upper_arm_score(100, 30, 0, True, False) == 6  # 4 + abducted + raised
    assert reba.upper_arm_score(0, 0, 0, False, True) == 1  # supported, but never below 1
    assert reba.lower_arm_score([59, 60, 100, 101]).tolist() == [2, 1, 1, 2]
    assert reba.wrist_score([15, 16, 10], [0, 0, 20], False).tolist() == [1, 2, 2]
    # load: < 5 kg 0; 5-10 kg +1; > 10 kg +2; shock +1
    assert reba.load_adder([4.9, 5, 10, 10.1], False).tolist() == [0, 1, 1, 2]
    assert reba.load_adder(12, True) == 3


def test_reba_minimum_is_one():
    # upright, arms hanging (elbow 0 -> lower arm 2): A = 1, B = Table B[1][2][1] = 1, C = 1
    s = _score(reba)
    assert s.trunk[0] == 1 and s.final[0] == 1
    assert reba.action_level(1) == (0, "negligible")


def test_reba_maximum_is_fifteen():
    # trunk 70 + twist = 5, neck 30 + twist = 3, unilateral + knee 70 = 4 -> Table A 9
    # + load 15 kg (+2) + shock (+1) = 12; upper arm 100 + abducted + raised = 6, elbow 120 -> 2,
    # wrist 30 + deviated = 3 -> Table B 9 + unacceptable coupling (+3) = 12;
    # Table C[12][12] = 12, + static + repeated + rapid = 15
    s = _score(
        reba, trunk_flex_deg=70, trunk_twist_deg=20, neck_flex_deg=30, neck_twist_deg=20,
        legs_bilateral=False, knee_flex_deg=70, upper_arm_flex_deg=100, upper_arm_abd_deg=30,
        shoulder_raised=True, elbow_flex_deg=120, wrist_flex_deg=30, wrist_dev_deg=20,
        load_kg=15, shock=True, coupling="unacceptable", static=True, repeated=True,
        rapid_change=True,
    )  # fmt: skip
    assert (s.score_a[0], s.score_b[0], s.score_c[0], s.final[0]) == (12, 12, 12, 15)
    assert reba.action_level(15) == (4, "very high")


def test_reba_worked_lift_posture():
    # trunk 45 -> 3, neck 0 -> 1, legs bilateral, knees 40 -> 2: Table A[n1][t3][l2] = 4,
    # + 12 kg (+2) = 6. Upper arm 50 -> 3, elbow 80 -> 1, wrist 0 -> 1: Table B = 3 + fair 1 = 4.
    # Table C[6][4] = 7, + repeated (+1) = 8 -> high
    s = _score(reba, trunk_flex_deg=45, knee_flex_deg=40, upper_arm_flex_deg=50,
               elbow_flex_deg=80, load_kg=12, coupling="fair", repeated=True)  # fmt: skip
    assert (s.score_a[0], s.score_b[0], s.score_c[0], s.final[0]) == (6, 4, 7, 8)
    assert reba.action_level(8) == (3, "high")
    assert reba.action_level(3) == (1, "low") and reba.action_level(4) == (2, "medium")


def test_reba_worse_arm_side_counts():
    pa, ad = from_inputs([PostureInput()])
    arm = pa.upper_arm_flex_deg.copy()
    arm[0, 1] = 100.0  # right arm raised above the shoulder: UA 4 -> Table B[4][2][1] = 5
    pa = type(pa)(**{**pa.__dict__, "upper_arm_flex_deg": arm})
    s = reba.score(pa, ad)
    assert s.upper_arm[0].tolist() == [1, 4] and s.score_b[0] == 5


def test_rula_table_corners():
    a, b, c = rula.TABLE_A, rula.TABLE_B, rula.TABLE_C
    assert a.shape == (6, 3, 4, 2) and b.shape == (6, 6, 2) and c.shape == (8, 7)
    assert a[0, 0, 0, 0] == 1 and a[5, 2, 3, 1] == 9 and a[0, 0, 3, 1] == 3
    assert a[2, 1, 1, 0] == 4 and a[4, 0, 3, 1] == 7 and a[5, 0, 0, 0] == 7
    assert b[0, 0, 0] == 1 and b[0, 0, 1] == 3 and b[5, 5, 1] == 9 and b[3, 0, 0] == 5
    assert c[0, 0] == 1 and c[7, 6] == 7 and c[0, 6] == 5 and c[7, 0] == 5 and c[3, 4] == 5


def test_rula_parts():
    assert rula.neck_score([0, 10, 11, 20, 21, -10], 0, 0).tolist() == [1, 1, 2, 2, 3, 4]
    assert rula.neck_score(0, 15, 15) == 3  # +1 twisted, +1 side-bent
    assert rula.trunk_score([0, 10, 30, 70, -10], 0, 0).tolist() == [1, 2, 3, 4, 2]
    assert rula.wrist_score([0, 10, 20], [0, 0, 20]).tolist() == [1, 2, 4]
    assert rula.lower_arm_score([80, 80, 30], [0, 40, 0]).tolist() == [1, 2, 2]
    # force/load: < 2 kg 0; 2-10 intermittent 1; 2-10 static/repeated 2; >= 10 intermittent 2;
    # >= 10 static/repeated 3; shock 3
    got = rula.force_score([1, 5, 5, 12, 12, 1], [0, 0, 1, 0, 1, 0], [0, 0, 0, 0, 0, 1])
    assert got.tolist() == [0, 1, 2, 2, 3, 3]


def test_rula_neutral_and_worked():
    # neutral: UA 1, LA 2 (elbow 0), wrist 1, twist 1 -> Table A 2 = C; neck 1 trunk 1 legs 1
    # -> Table B 1 = D; Table C[2][1] = 2 (acceptable)
    s = _score(rula)
    assert (s.score_c[0], s.score_d[0], s.final[0]) == (2, 1, 2)
    assert rula.action_level(2) == (1, "acceptable")
    # lift: UA 50 -> 3, LA 1, wrist 1 -> Table A 3; force 12 kg repeated 3 + muscle 1 -> C 7;
    # neck 1, trunk 45 -> 3, legs 1 -> Table B 3 + 4 = D 7; Table C[7][7] = 7
    s = _score(rula, trunk_flex_deg=45, upper_arm_flex_deg=50, elbow_flex_deg=80,
               load_kg=12, repeated=True)  # fmt: skip
    assert (s.score_c[0], s.score_d[0], s.final[0]) == (7, 7, 7)
    assert rula.action_level(7)[0] == 4
