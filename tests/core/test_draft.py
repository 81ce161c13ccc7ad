"""Module A drafting: continuity, contact consistency, goal, variants, infeasibility, CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from core.spec import parse_spec

# Bound on the joint-velocity jump across a stage boundary (rad/s between consecutive frames at
# dt = 1/30 s): 1.0 rad/s = 30 rad/s² of joint acceleration over one frame, i.e. no step in
# velocity beyond what a smooth minimum-jerk move of ~1 rad in ~1 s produces (peak 5.8 rad/s²
# -> 0.2 rad/s per frame) with a 5x margin.
JOINT_VEL_JUMP_BOUND_RAD_S = 1.0
ROOT_VEL_JUMP_BOUND_M_S = 0.05  # root linear velocity change per frame at a boundary
SKATE_BOUND_M_S = 0.01
PALM_GAP_BOUND_M = 0.01
PENETRATION_BOUND_M = 0.002


def _spec(data: dict, **changes):
    d = json.loads(json.dumps(data))
    for path, v in changes.items():
        node = d
        keys = path.split(".")
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = v
    return parse_spec(d)


@pytest.fixture(scope="session")
def nominal_data(nominal_path: Path) -> dict:
    return yaml.safe_load(nominal_path.read_text())


@pytest.fixture(scope="session")
def nominal(nominal_data):
    from core.draft import make_draft
    from core.model import build

    sim = build(_spec(nominal_data))
    return sim, make_draft(sim)


@pytest.fixture(scope="session")
def variant(nominal_data):
    """Stoop technique AND a 1.40 m platform in one second draft (both checks use it)."""
    from core.draft import make_draft
    from core.model import build

    sim = build(_spec(nominal_data, **{"task.technique": "stoop", "scene.platform.height_m": 1.4}))
    return sim, make_draft(sim)


def test_draft_shapes_and_contract(nominal):
    sim, d = nominal
    h = sim.spec.execution.horizon
    m = sim.mj_model
    assert d.feasible, d.reason
    assert d.qpos.shape == (h + 1, m.nq) and d.qvel.shape == (h + 1, m.nv)
    assert d.contacts.shape == (h + 1, 4) and set(np.unique(d.contacts)) <= {0.0, 1.0}
    assert d.gates.min() >= 0.0 and d.gates.max() <= 1.0
    assert d.t_rel_pos.shape == (h + 1, 4, 3) and d.t_rel_quat.shape == (h + 1, 4, 4)
    assert np.isclose(d.stage_bounds_s[-1], h * sim.spec.execution.dt_s)
    assert np.all(np.diff(d.stage_bounds_s) > 0)
    assert 0 < d.events["lift_onset"] < d.events["placement"] <= d.events["release"] <= h
    assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))


def test_qvel_matches_differentiated_qpos(nominal):
    import mujoco

    sim, d = nominal
    dt = sim.spec.execution.dt_s
    k = 100
    v = np.zeros(sim.mj_model.nv)
    mujoco.mj_differentiatePos(sim.mj_model, v, 2 * dt, d.qpos[k - 1], d.qpos[k + 1])
    np.testing.assert_allclose(d.qvel[k], v, atol=1e-9)


def test_stage_boundaries_are_continuous(nominal):
    _, d = nominal
    for b in d.diagnostics["boundaries"]:
        assert b["joint_vel_jump_rad_s"] < JOINT_VEL_JUMP_BOUND_RAD_S, b
        assert b["root_lin_vel_jump_m_s"] < ROOT_VEL_JUMP_BOUND_M_S, b


def test_scheduled_feet_do_not_skate(nominal):
    _, d = nominal
    assert d.diagnostics["max_foot_skate_m_s"] < SKATE_BOUND_M_S


def test_palms_on_box_faces_while_grasped(nominal):
    _, d = nominal
    assert d.contacts[:, 2:].sum() > 30  # a real grasp interval, not an empty one
    assert d.diagnostics["max_palm_box_gap_m"] < PALM_GAP_BOUND_M


def test_no_scene_penetration(nominal):
    _, d = nominal
    g = d.diagnostics
    assert g["min_clearance_body_scene_m"] > -PENETRATION_BOUND_M, g["min_clearance_pair"]
    assert g["min_object_scene_distance_m"] > -PENETRATION_BOUND_M
    assert g["min_foot_floor_distance_m"] > -PENETRATION_BOUND_M


def test_object_ends_on_goal_and_stays_put_before_grasp(nominal):
    from core.draft.schedule import quat_angle_rad

    sim, d = nominal
    a = sim.object_qpos_adr
    end = d.qpos[-1, a : a + 7]
    assert np.linalg.norm(end[:3] - d.goal_pos) < 0.05
    assert np.degrees(quat_angle_rad(end[3:], d.goal_quat)) < 10.0
    # goal = platform centre (2.20, 0) at 1.00 m + half the 0.30 m box = 1.15 m
    np.testing.assert_allclose(d.goal_pos, [2.2, 0.0, 1.15], atol=1e-9)
    before = d.qpos[: d.events["lift_onset"], a : a + 3]
    assert np.ptp(before, axis=0).max() < 1e-9
    after = d.qpos[d.events["release"] :, a : a + 3]
    assert np.ptp(after, axis=0).max() < 1e-9


def test_contact_schedule_consistent_with_motion(nominal):
    _, d = nominal
    assert d.contacts[:, :2].min() == 0.0  # the carry has swing phases
    on = d.contacts[:, 2] > 0.5
    assert on[d.events["lift_onset"]] and not on[d.events["release"]]
    # T_rel of the palms is constant while grasped (the object moves rigidly with the palms)
    rel = d.t_rel_pos[on, 2]
    assert np.ptp(rel, axis=0).max() < 0.01


def _palm_height_at_placement(sim, d):
    import mujoco

    data = mujoco.MjData(sim.mj_model)
    data.qpos[:] = d.qpos[d.events["placement"]]
    mujoco.mj_kinematics(sim.mj_model, data)
    return float(np.mean([data.site(n).xpos[2] for n in ("l_palm", "r_palm")]))


def test_higher_platform_raises_hands(nominal, variant):
    # platform 1.00 -> 1.40 m: the palms at placement should rise by about 0.40 m
    z0 = _palm_height_at_placement(*nominal)
    z1 = _palm_height_at_placement(*variant)
    assert z1 - z0 > 0.3


def test_stoop_vs_squat_posture_at_lift_onset(nominal, variant):
    (sim, sq), (_, st) = nominal, variant
    names = sim.hinge_names
    adr = dict(zip(names, sim.hinge_qpos_adr, strict=True))

    def angles(d):
        q = d.qpos[d.events["lift_onset"]]
        return q[adr["lumbar_flex"]], 0.5 * (q[adr["l_knee_flex"]] + q[adr["r_knee_flex"]])

    trunk_sq, knee_sq = angles(sq)
    trunk_st, knee_st = angles(st)
    assert knee_sq > knee_st + 0.3
    assert trunk_st > trunk_sq + 0.2


def test_unreachable_platform_is_infeasible(nominal_data):
    from core.draft import make_draft
    from core.model import build

    spec = _spec(nominal_data, **{"worker.sex": "female", "worker.percentile": 5,
                                  "scene.platform.height_m": 2.2})  # fmt: skip
    d = make_draft(build(spec))
    assert not d.feasible
    assert "2.20 m is above the reach" in d.reason and "max hand height" in d.reason


def test_short_horizon_is_infeasible(nominal_data):
    from core.draft import make_draft
    from core.model import build

    d = make_draft(build(_spec(nominal_data)), horizon=60)
    assert not d.feasible and "horizon 2.00 s is too short" in d.reason


def test_cli_exit_codes_and_files(tmp_path, nominal, nominal_data):
    from core.cli import _register_all, app
    from core.cli.draft import save_draft

    _register_all()
    runner = CliRunner()
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({**nominal_data, "task": {"technique": "crouch"}}))
    r = runner.invoke(app, ["draft", str(bad), "--out", str(tmp_path / "o1")])
    assert r.exit_code == 2
    high = json.loads(json.dumps(nominal_data))
    high["worker"] = {"sex": "female", "percentile": 5}
    high["scene"]["platform"]["height_m"] = 2.2
    p = tmp_path / "high.yaml"
    p.write_text(yaml.safe_dump(high))
    r = runner.invoke(app, ["draft", str(p), "--out", str(tmp_path / "o2")])
    assert r.exit_code == 3
    doc = json.loads((tmp_path / "o2" / "draft.json").read_text())
    assert doc["feasible"] is False and "above the reach" in doc["reason"]
    save_draft(nominal[1], tmp_path / "o3")
    z = np.load(tmp_path / "o3" / "draft.npz")
    assert z["qpos"].shape == nominal[1].qpos.shape
    doc = json.loads((tmp_path / "o3" / "draft.json").read_text())
    assert doc["stages"][0]["name"] == "approach"
    assert "max_foot_skate_m_s" in doc["diagnostics"]
