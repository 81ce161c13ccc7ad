"""score_rollout on a constructed static rollout, worked by hand; strength; ranking gate."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml

from core.ergonomics import SimFacts, evaluate_rollout, rank_variants, score_rollout, strength
from core.spec import parse_spec
from tests.core.test_ergonomics_posture import HINGES, IDX

N = 11  # frames 0..10, H = 10 control steps
DT = 1 / 30


@pytest.fixture(scope="module")
def spec(nominal_path):
    data = yaml.safe_load(nominal_path.read_text())
    data["object"]["mass_kg"] = 10.0
    data["task"].update({"frequency_per_min": 2.0, "duration_h": 1.5, "coupling": "fair"})
    return parse_spec(data)


@pytest.fixture(scope="module")
def facts():
    return SimFacts(
        hinge_names=tuple(HINGES), torque_limit=np.full(29, 200.0), body_mass_kg=80.0,
        stature_m=1.76, dt_s=DT, sex="male",
    )  # fmt: skip


@pytest.fixture(scope="module")
def arrays():
    """Static stoop: pelvis upright at the origin facing +x, lumbar_flex 30 deg, arms at 0.
    Lumbar torque (100, 0, 0) N·m on steps 0-4, (150, 0, 80) on steps 5-9. Feet at
    (0, ±0.1, 0); hands mid-point (0.40, 0, 0.30) at frame 0, (0.30, 0.30, 1.05) at frame 10."""
    qpos = np.zeros((N, 43))
    qpos[:, 3] = 1.0
    qpos[:, 7 + IDX["lumbar_flex"]] = np.radians(30)
    qpos[:, 36:43] = [0.5, 0, 0.5, 1, 0, 0, 0]
    tau = np.zeros((N - 1, 35))
    tau[:5, IDX["lumbar_flex"]] = 100.0
    tau[5:, IDX["lumbar_flex"]] = 150.0
    tau[5:, IDX["lumbar_twist"]] = 80.0
    kp = np.zeros((N, 4, 3))
    kp[:, 0] = [0, 0.1, 0]
    kp[:, 1] = [0, -0.1, 0]
    kp[:, 2] = [0.40, 0.2, 0.30]
    kp[:, 3] = [0.40, -0.2, 0.30]
    kp[10, 2] = [0.30, 0.45, 1.05]
    kp[10, 3] = [0.30, 0.15, 1.05]
    return {"qpos": qpos, "tau": tau, "keypoint_pos": kp, "contacts": np.ones((N, 4))}


EVENTS = {"lift_onset": 0, "placement": 10}


def test_static_posture_compression_by_hand(spec, facts, arrays):
    s = score_rollout(spec, facts, arrays, EVENTS)
    # upper body = 0.4911 * 80 = 39.288 kg; + 10 kg box = 49.288 kg -> W = 483.515 N
    # trunk 30 deg from vertical: axial W cos30 = 418.737 N, shear W sin30 = 241.758 N
    # steps 0-4: |M| = 100 -> 100/0.05 = 2000 -> C = 2418.737 N
    # steps 5-9: |M| = sqrt(150^2 + 80^2) = 170 -> 3400 -> C = 3818.737 N (> 3400 AL)
    assert s["ergo/l4l5_moment_peak_nm"] == pytest.approx(170.0)
    assert s["ergo/l4l5_compression_peak_n"] == pytest.approx(3818.737, abs=0.01)
    assert s["ergo/l4l5_compression_peak_frame"] == 5
    assert s["ergo/l4l5_shear_peak_n"] == pytest.approx(241.758, abs=0.01)
    # time above AL = 5 steps * (1/30) = 0.16667 s; above 6400 N: 0
    assert s["ergo/l4l5_time_above_al_s"] == pytest.approx(5 / 30)
    assert s["ergo/l4l5_time_above_mpl_s"] == 0.0
    # dose = (5 * 2418.737 + 5 * 3818.737) / 30 = 1039.579 N·s
    assert s["ergo/l4l5_dose_n_s"] == pytest.approx(1039.579, abs=0.01)
    assert s["ergo/l4l5_band"] == "above the action limit"


def test_rollout_niosh_geometry_by_hand(spec, facts, arrays):
    s = score_rollout(spec, facts, arrays, EVENTS)
    # origin: H 40, V 30, A 0; D = 105 - 30 = 75.
    # HM 0.625, VM 0.865, DM 0.82 + 4.5/75 = 0.88, AM 1, FM(2/min, 1-2 h) 0.84, CM fair V<75 0.95
    # RWL = 23 * 0.625 * 0.865 * 0.88 * 0.84 * 0.95 = 8.73192 kg -> LI = 10/8.73192 = 1.14522
    assert s["ergo/niosh_origin_h_cm"] == pytest.approx(40.0)
    assert s["ergo/niosh_origin_v_cm"] == pytest.approx(30.0)
    assert s["ergo/niosh_origin_a_deg"] == pytest.approx(0.0)
    assert s["ergo/niosh_d_cm"] == pytest.approx(75.0)
    assert s["ergo/niosh_origin_li"] == pytest.approx(1.14522, rel=1e-4)
    # destination: hands (0.30, 0.30) -> H = 42.426 cm, A = 45 deg, V = 105:
    # HM 25/42.426 = 0.589256, VM 1 - 0.09 = 0.91, DM 0.88, AM 1 - 0.144 = 0.856, FM 0.84,
    # CM fair V>=75 1.00 -> RWL = 7.80385 kg -> LI 1.28142 (governs)
    assert s["ergo/niosh_dest_a_deg"] == pytest.approx(45.0)
    assert s["ergo/niosh_dest_rwl_kg"] == pytest.approx(7.80385, rel=1e-4)
    assert s["ergo/niosh_li"] == pytest.approx(1.28142, rel=1e-4)
    assert s["ergo/niosh_governing"] == "destination"
    assert s["ergo/niosh_two_handed_source"] == "contacts"


def test_rollout_reba_rula_and_json(spec, facts, arrays):
    rep = evaluate_rollout(spec, facts, arrays, EVENTS)
    s = rep.scores
    # REBA: trunk 30 -> 3, neck 1, legs 1 -> Table A 2 + 10 kg (+1) = 3; arms hanging:
    # UA 1, LA 2, wrist 1 -> Table B 1 + fair 1 = 2; Table C[3][2] = 3, no activity adder
    assert s["ergo/reba_peak"] == 3 and s["ergo/reba_action_level"] == 1
    assert s["ergo/reba_peak_frame"] == 0
    # RULA: Table A 2 + force 10 kg intermittent (2) = C 4; Table B[1][3][1] 3 + 2 = D 5;
    # Table C[4][5] = 5
    assert s["ergo/rula_peak"] == 5
    assert rep.series["reba"].shape == (N,) and rep.series["l4l5_compression_n"].shape == (N - 1,)
    json.dumps(s, allow_nan=False)  # the flat dict is JSON-safe


def test_one_handed_and_missing_events(spec, facts, arrays):
    a = dict(arrays, contacts=np.ones((N, 4)))
    a["contacts"][10, 3] = 0  # right palm off at placement
    s = score_rollout(spec, facts, a, EVENTS)
    assert s["ergo/niosh_li"] is None and not s["ergo/niosh_in_range"]
    assert "one-handed" in s["ergo/niosh_reason"]
    s = score_rollout(spec, facts, arrays, {})
    assert s["ergo/niosh_status"].startswith("not applicable") and s["ergo/niosh_li"] is None


def test_strength_pct_capable(spec, facts, arrays):
    s = score_rollout(spec, facts, arrays, EVENTS)
    # worst: lumbar_flex 150/200 = 0.75 -> 100 * (1 - Phi((0.75 - 1)/0.25)) = 100 * Phi(1)
    # = 84.134 %, first at step 5
    assert s["ergo/strength_pct_capable_min"] == pytest.approx(84.1345, abs=1e-3)
    assert s["ergo/strength_worst_frame"] == 5
    assert s["ergo/strength_worst_joint"] == "lumbar_flex"
    # a saturated joint (ratio 1) is 50 % capable; demand 1.5x -> Phi(-2) = 2.275 %
    assert strength.pct_capable(np.array([1.0, 1.5])) == pytest.approx([50.0, 2.275], abs=1e-3)


def test_required_strength_beyond_the_motors(spec, facts, arrays):
    """required_tau is what the draft asks before the motors clip: it may exceed the strength."""
    assert not any(k.startswith("ergo/required_strength") for k in score_rollout(
        spec, facts, arrays, EVENTS))  # fmt: skip
    req = np.zeros((N - 1, 29))
    req[:, IDX["lumbar_flex"]] = 100.0
    req[3:6, IDX["l_shoulder_abd"]] = -300.0  # 1.5 x its 200 N·m on steps 3, 4, 5
    req[6:, IDX["r_shoulder_abd"]] = 210.0  # 1.05 x on steps 6-9
    rep = evaluate_rollout(spec, facts, {**arrays, "required_tau": req}, EVENTS)
    s = rep.scores
    assert s["ergo/required_strength_demand_peak"] == pytest.approx(1.5)
    assert s["ergo/required_strength_worst_joint"] == "l_shoulder_abd"
    assert s["ergo/required_strength_worst_frame"] == 3
    assert s["ergo/required_strength_worst_t_s"] == pytest.approx(3 * DT)
    # Phi(-2) of the population is strong enough for 1.5 x the 50th-percentile strength
    assert s["ergo/required_strength_pct_capable_min"] == pytest.approx(2.275, abs=1e-3)
    assert s["ergo/required_strength_saturated_frames"] == 7
    assert s["ergo/required_strength_over_joints"] == "r_shoulder_abd 4, l_shoulder_abd 3"
    assert rep.series["required_strength_demand_max"] == pytest.approx(
        [0.5] * 3 + [1.5] * 3 + [1.05] * 4)  # fmt: skip
    # held for 0.5 s (15 frames here, more than the 10 steps: the whole rollout is the one
    # window): each joint's least demand; l_shoulder_abd is 0 on steps 0-2
    assert s["ergo/required_strength_sustained_peak"] == pytest.approx(0.5)
    assert s["ergo/required_strength_sustained_joint"] == "lumbar_flex"
    held = strength.sustained_ratio(np.abs(req) / 200.0, 3)  # windows of 3 steps
    assert held.shape == (8, 29)
    assert held[3, IDX["l_shoulder_abd"]] == pytest.approx(1.5)  # steps 3-5 all at 1.5
    assert held[4, IDX["l_shoulder_abd"]] == 0.0 and held[7, IDX["r_shoulder_abd"]] == 1.05
    # the executed demand (tau) is scored as before, beside it
    assert s["ergo/strength_worst_joint"] == "lumbar_flex"
    assert s["ergo/strength_demand_peak"] == pytest.approx(0.75)
    json.dumps(s, allow_nan=False)
    bad = req.copy()
    bad[2, 0] = np.nan
    s = score_rollout(spec, facts, {**arrays, "required_tau": bad}, EVENTS)
    assert s["ergo/required_strength_source"].startswith("not scored")
    assert "ergo/required_strength_demand_peak" not in s


def test_ranking_puts_non_executable_last():
    def v(job, ok, li, reba, comp, status="within the equation's range"):
        e = {"ergo/niosh_li": li, "ergo/niosh_status": status, "ergo/reba_peak": reba,
             "ergo/l4l5_compression_peak_n": comp}  # fmt: skip
        return {"job_id": job, "executable": ok, "ergo": e, "phys": {"phys/failure_class": "fall"}}

    ranked = rank_variants([
        v("a", True, 0.80, 6, 3000.0),
        v("fails", False, 0.20, 2, 1000.0),  # best numbers, but it did not execute
        v("b", True, 0.80, 4, 3500.0),  # same LI as a, lower REBA peak -> before a
        v("c", True, 0.30, 9, 5000.0),  # lowest LI -> first
        v("d", True, None, 3, 900.0, status="outside the equation's range"),
    ])  # fmt: skip
    assert [r["job_id"] for r in ranked] == ["c", "b", "a", "d", "fails"]
    assert ranked[-1]["status"] == "not executable" and "fall" in ranked[-1]["reason"]
    assert ranked[0]["rank"] == 1 and "acceptable" in ranked[0]["reason"]
    with pytest.raises(ValueError, match="executable"):
        rank_variants([{"job_id": "x"}])
    assert math.isclose(ranked[1]["niosh_li"], 0.80)
    # a failure whose draft asked more than the strength says which joint and by how much
    heavy = v("heavy", False, 0.9, 5, 3000.0)
    heavy["ergo"] |= {"ergo/required_strength_sustained_peak": 1.54,
                      "ergo/required_strength_sustained_joint": "r_shoulder_abd",
                      "ergo/required_strength_sustained_s": 0.5,
                      "ergo/required_strength_sustained_pct_capable": 1.5}  # fmt: skip
    (r,) = rank_variants([heavy])
    assert r["reason"] == (
        "not executable (fall): not ranked on ergonomics; the drafted motion"
        " needs 1.54 x the r_shoulder_abd's strength for 0.5 s (2 % of workers capable)"
    )
    assert "strength" not in ranked[-1]["reason"]  # no required demand recorded: nothing said


def test_activity_adders_from_the_timeline(spec, facts, arrays):
    # frequency 5/min > 4/min -> "repeated" +1 on every frame: REBA 3 -> 4 (Table C[3][2] + 1)
    data = spec.model_dump(mode="json")
    data["task"]["frequency_per_min"] = 5.0
    fast = parse_spec(data)
    assert score_rollout(fast, facts, arrays, EVENTS)["ergo/reba_peak"] == 4
    # a trunk swing of 60 deg within 3 frames (0.1 s) -> "rapid large posture change" +1
    a = dict(arrays, qpos=arrays["qpos"].copy())
    a["qpos"][6:, 7 + IDX["lumbar_flex"]] = np.radians(90)
    rep = evaluate_rollout(spec, facts, a, EVENTS)
    # frames 6..: trunk 90 -> 4: Table A[n1][t4][l1] 3 + 10 kg (+1) = 4; B 2; C[4][2] 4; + rapid
    assert rep.series["reba"][-1] == 5
    assert rep.series["reba"][0] == 4  # frame 0 (trunk 30) lies within 0.25 s of the swing


def test_diverged_rollout_is_not_scored(spec, facts, arrays):
    a = dict(arrays, qpos=arrays["qpos"].copy())
    a["qpos"][3, 10] = np.nan
    s = score_rollout(spec, facts, a, EVENTS)
    assert s["ergo/status"].startswith("not scored") and "qpos" in s["ergo/status"]
    json.dumps(s, allow_nan=False)
    assert score_rollout(spec, facts, arrays, EVENTS)["ergo/status"] == "scored"
