"""Revised NIOSH lifting equation: multipliers at their range edges, FM table, RWL/LI, CLI."""

from __future__ import annotations

import pytest

from core.ergonomics import niosh
from core.ergonomics.niosh import Location, am, cm, dm, evaluate, evaluate_task, fm, hm, vm


@pytest.mark.parametrize(
    ("h_cm", "expected"),
    [
        (10.0, 1.0),  # H < 25 -> HM = 1
        (25.0, 1.0),  # 25/25 = 1
        (50.0, 0.5),  # 25/50
        (63.0, 25.0 / 63.0),  # 0.39683, last value in range
        (64.0, 0.0),  # H > 63 -> 0
    ],
)
def test_hm_edges(h_cm, expected):
    assert hm(h_cm) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize(
    ("v_cm", "expected"),
    [
        (0.0, 0.775),  # 1 - 0.003*75 = 0.775 (the manual's table rounds to 0.78)
        (75.0, 1.0),  # 1 - 0
        (175.0, 0.70),  # 1 - 0.003*100
        (176.0, 0.0),  # V > 175 -> 0
    ],
)
def test_vm_edges(v_cm, expected):
    assert vm(v_cm) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize(
    ("d_cm", "expected"),
    [
        (10.0, 1.0),  # D < 25 -> 1
        (25.0, 1.0),  # 0.82 + 4.5/25 = 0.82 + 0.18
        (175.0, 0.82 + 4.5 / 175.0),  # 0.845714
        (176.0, 0.0),  # D > 175 -> 0
    ],
)
def test_dm_edges(d_cm, expected):
    assert dm(d_cm) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize(
    ("a_deg", "expected"),
    [
        (0.0, 1.0),
        (90.0, 0.712),  # 1 - 0.288
        (135.0, 0.568),  # 1 - 0.0032*135 = 1 - 0.432
        (136.0, 0.0),  # A > 135 -> 0
    ],
)
def test_am_edges(a_deg, expected):
    assert am(a_deg) == pytest.approx(expected, abs=1e-12)


def test_negative_inputs_name_the_field():
    for fn, name in ((hm, "h_cm"), (vm, "v_cm"), (dm, "d_cm"), (am, "a_deg")):
        with pytest.raises(ValueError, match=name):
            fn(-1.0)
    with pytest.raises(ValueError, match="duration_h"):
        fm(1.0, 9.0, 75.0)
    with pytest.raises(ValueError, match="coupling"):
        cm("excellent", 75.0)


def test_fm_v_split_and_rows():
    # F = 9, 2-8 h: V < 75 -> 0.00, V >= 75 -> 0.15 (table row 9)
    assert fm(9, 4.0, 74.9) == 0.0
    assert fm(9, 4.0, 75.0) == pytest.approx(0.15)
    # F = 11, 1-2 h: V < 75 -> 0.00, V >= 75 -> 0.23
    assert fm(11, 1.5, 50.0) == 0.0
    assert fm(11, 1.5, 100.0) == pytest.approx(0.23)
    # F = 13, <=1 h: V < 75 -> 0.00, V >= 75 -> 0.34; F = 15 -> 0.28; F > 15 -> 0
    assert fm(13, 1.0, 50.0) == 0.0
    assert fm(13, 1.0, 80.0) == pytest.approx(0.34)
    assert fm(15, 1.0, 80.0) == pytest.approx(0.28)
    assert fm(15.5, 1.0, 80.0) == 0.0
    # F < 0.2 uses the 0.2 row; F = 0 (occasional) too: 1.00 / 0.95 / 0.85
    assert [fm(0.0, d, 75) for d in (1.0, 2.0, 8.0)] == pytest.approx([1.0, 0.95, 0.85])
    # duration columns: exactly 1 h is "<= 1 h", 1.01 h is "1-2 h", 2.01 h is "2-8 h"
    assert fm(4, 1.0, 75) == pytest.approx(0.84)
    assert fm(4, 1.01, 75) == pytest.approx(0.72)
    assert fm(4, 2.01, 75) == pytest.approx(0.45)


def test_fm_interpolation_rule():
    # between rows 2 (0.91) and 3 (0.88), <= 1 h: F = 2.5 -> 0.895
    assert fm(2.5, 1.0, 75) == pytest.approx(0.895)
    # between 0.2 (1.00) and 0.5 (0.97): F = 0.35 -> 0.985
    assert fm(0.35, 1.0, 75) == pytest.approx(0.985)
    # interval whose upper row is 0.00: F = 8.5, 2-8 h, V < 75 -> 0 (conservative rule)
    assert fm(8.5, 8.0, 50) == 0.0
    # but at V >= 75 both rows non-zero: (0.18 + 0.15) / 2 = 0.165
    assert fm(8.5, 8.0, 80) == pytest.approx(0.165)


def test_cm_by_v_split():
    assert cm("good", 50) == 1.0 and cm("good", 100) == 1.0
    assert cm("fair", 74.9) == 0.95 and cm("fair", 75) == 1.0
    assert cm("poor", 50) == 0.90 and cm("poor", 100) == 0.90


def test_rwl_li_worked_example():
    # 15 kg, H 40, V 30, D 80, A 30, 2 lifts/min for 1.5 h, fair coupling:
    # HM = 25/40 = 0.625; VM = 1 - 0.003*45 = 0.865; DM = 0.82 + 4.5/80 = 0.87625;
    # AM = 1 - 0.096 = 0.904; FM (F=2, 1-2 h) = 0.84; CM (fair, V<75) = 0.95
    # RWL = 23 * 0.625 * 0.865 * 0.87625 * 0.904 * 0.84 * 0.95
    #     = 14.375 * 0.865 = 12.43438; * 0.87625 = 10.89562; * 0.904 = 9.84964;
    #       * 0.84 = 8.27370; * 0.95 = 7.86001 kg;  LI = 15 / 7.86001 = 1.90839
    r = evaluate(15.0, Location(40, 30, 30), 80, 2, 1.5, "fair")
    assert r.in_range
    assert r.rwl_kg == pytest.approx(7.86001, rel=1e-5)
    assert r.li == pytest.approx(1.90839, rel=1e-5)
    assert niosh.risk_band(r.li) == "increased risk"


@pytest.mark.parametrize(
    ("loc", "d_cm", "f", "two", "reason"),
    [
        (Location(64, 75, 0), 25, 1, True, "H = 64.0 cm > 63"),
        (Location(30, 176, 0), 25, 1, True, "V = 176.0 cm > 175"),
        (Location(30, 75, 0), 176, 1, True, "D = 176.0 cm > 175"),
        (Location(30, 75, 136), 25, 1, True, "A = 136.0 deg > 135"),
        (Location(30, 50, 0), 25, 9, True, "FM = 0"),
        (Location(30, 75, 0), 25, 1, False, "one-handed"),
    ],
)
def test_out_of_range_is_not_a_number(loc, d_cm, f, two, reason):
    r = evaluate(10.0, loc, d_cm, f, 4.0, "good", two_handed=two)
    assert not r.in_range
    assert r.li is None and r.rwl_kg is None
    assert r.status == "outside the equation's range"
    assert any(reason in x for x in r.reasons), r.reasons


def test_edges_stay_in_range():
    # H 63, V 175, D 175, A 135 all exactly at their limits: a (small) number, not a flag.
    # RWL = 23 * (25/63) * 0.70 * 0.845714 * 0.568 * FM(1, <=1h)=0.94 * CM(good)=1
    #     = 9.12698 * 0.70 = 6.38889; * 0.845714 = 5.40317; * 0.568 = 3.06900; * 0.94 = 2.88486
    r = evaluate(2.0, Location(63, 175, 135), 175, 1, 1.0, "good")
    assert r.in_range
    assert r.rwl_kg == pytest.approx(2.88486, rel=1e-4)


def test_task_li_is_the_larger_end():
    # origin H 25 V 75 -> RWL 23*FM(1)=0.94 -> 21.62; destination H 50 V 150 D 75:
    # DM = 0.82 + 0.06 = 0.88 at both ends. Origin RWL = 23*0.88*0.94 = 19.0256 -> LI 10/.. = 0.5256
    # dest: HM 0.5, VM 1 - 0.225 = 0.775 -> RWL = 23*0.5*0.775*0.88*0.94 = 7.37242 -> LI 1.3564
    t = evaluate_task(10.0, Location(25, 75, 0), Location(50, 150, 0), 75, 1, 1.0, "good")
    assert t.origin.li == pytest.approx(10 / 19.0256, rel=1e-4)
    assert t.destination.li == pytest.approx(10 / 7.37242, rel=1e-4)
    assert t.governing.location == "destination"
    assert t.li == pytest.approx(1.35641, rel=1e-4)


def test_composite_li_two_tasks():
    # Task 0: 10 kg, H 25 V 75 D 25 A 0 good, F 1/min, <=1 h: FIRWL = 23, FM(1) = 0.94,
    #   STRWL = 21.62, STLI = 0.46253, FILI = 10/23 = 0.43478.
    # Task 1: 8 kg, H 50 (HM 0.5) otherwise the same, F 2/min: FIRWL = 11.5, FM(2) = 0.91,
    #   STRWL = 10.465, STLI = 0.76445.
    # Sorted by STLI: task 1 first. CLI = STLI_1 + FILI_0 * (1/FM(1+2) - 1/FM(2))
    #   = 0.76445 + 0.43478 * (1/0.88 - 1/0.91) = 0.76445 + 0.43478 * 0.037463 = 0.78074
    t0 = evaluate_task(10.0, Location(25, 75, 0), None, 25, 1, 1.0, "good")
    t1 = evaluate_task(8.0, Location(50, 75, 0), None, 25, 2, 1.0, "good")
    c = niosh.composite_li([t0, t1])
    assert c.order == (1, 0)
    assert c.stli == pytest.approx((0.462535, 0.764453), rel=1e-5)
    assert c.delta_li[1] == pytest.approx(0.016288, rel=1e-3)
    assert c.cli == pytest.approx(0.78074, rel=1e-4)
    # one task outside the range -> no composite number, with the reason
    bad = evaluate_task(8.0, Location(70, 75, 0), None, 25, 2, 1.0, "good")
    c2 = niosh.composite_li([t0, bad])
    assert c2.cli is None and any("H = 70.0" in r for r in c2.reasons)
