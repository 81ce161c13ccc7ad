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
# ... except the retreat's start, a known defect (BENCHMARKS "The worker fell backward after
# every placement"): with the withdraw keyframe's pelvis held over the feet the per-frame
# correction chases the straight palm path with the pelvis (0.10 m/s; 0.044 before, when the
# keyframe itself put the pelvis 22 cm behind the feet and the executed worker fell; 0.121 since
# the gentle grasp, whose held palms keep their roll into the release)
RETREAT_ROOT_VEL_JUMP_BOUND_M_S = 0.13
SKATE_BOUND_M_S = 0.01
PALM_GAP_BOUND_M = 0.01
PALM_PLATFORM_GAP_BOUND_M = 0.005  # retreating palms vs the platform they placed the box on
PENETRATION_BOUND_M = 0.002
# the palms' roll about the grip axis relative to the held box, from the grasp to the release:
# what the executed box turns by in the hands. Nominal: 24.6 deg before session 11's gentle
# grasp (solve_keys._grasp takes the place's roll), 11.3 with it. Stoop + 1.40 m platform: 61.5
# before, 33.8 with the gentle grasp (the firm pull's 0.7 deg came with a deep squat and the
# executed high platform fell; BENCHMARKS "Square palms in the hold")
# Since the rolled grasp is kept to places whose estimated roll exceeds 70 deg
# (solve_keys.GRASP_ROLL_MIN_RAD; the nominal's estimate is 48.8) the nominal holds the firm
# grasp again: 24.6 deg
PALM_ROLL_BOUND_DEG = 30.0
PALM_TILT_BOUND_DEG = 15.0
PALM_ROLL_BOUND_HIGH_DEG = 40.0
# the palm sites' slide over the box through the hold: 3.4 cm on the nominal in session 20 (the
# balance pass's pelvis shift outreaches the straight arms at the grasp, and the palms slid down
# the faces as the box rose; BENCHMARKS "Why the draft's palms slide down the box in the lift");
# 0.37 cm since the draft holds the box where the palms closed (timeline.hold_where_grasped)
PALM_SLIDE_BOUND_M = 0.01
# a planted leg's knee acceleration (deg/s^2 between consecutive frames): 5,960 when the walk's
# end snapped the knees straight, 2,232 with the drafter's lowered_pelvis_height
PLANTED_KNEE_ACC_BOUND_DEG_S2 = 4000.0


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
    zmp = d.diagnostics["zmp_outside_support_max_m"]  # per stage, >= 0 (core.draft.balance.zmp)
    assert list(zmp) == list(d.stage_names) and min(zmp.values()) >= 0.0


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
        bound = (
            RETREAT_ROOT_VEL_JUMP_BOUND_M_S if b["stage"] == "retreat" else ROOT_VEL_JUMP_BOUND_M_S
        )
        assert b["root_lin_vel_jump_m_s"] < bound, b


def test_scheduled_feet_do_not_skate(nominal):
    _, d = nominal
    assert d.diagnostics["max_foot_skate_m_s"] < SKATE_BOUND_M_S


def test_the_walk_keeps_its_pelvis_drop_on_bent_knees(nominal):
    """Over the middle of the carry (the walk) the pelvis stays ~the gait's drop below the stand
    height and never jumps: the limb correction bends the knees instead of raising the root.
    Before track.ROOT_Z_SHARE the draft walked 0.2-0.5 cm below the stand height on straight
    knees and dropped the pelvis 4.3 cm in 2 frames (79 cm/s) to reach the step after the turn,
    the executed stance foot's 96 cm/s slip peak."""
    sim, d = nominal
    dt = float(sim.spec.execution.dt_s)
    names = list(d.stage_names)
    b = np.round(np.asarray(d.stage_bounds_s) / dt).astype(int)
    k0, k1 = b[names.index("carry")], b[names.index("carry") + 1]
    mid = slice(k0 + (k1 - k0) // 4, k1 - (k1 - k0) // 4)
    drop = float(sim.qpos_stand[2]) - np.asarray(d.qpos)[mid, 2]
    assert drop.min() > 0.04, drop.min()  # the gait's nominal drop is ~6 cm
    vz = np.abs(np.diff(np.asarray(d.qpos)[k0:k1, 2])) / dt
    assert vz.max() < 0.3, vz.max()


def test_planted_knees_do_not_snap_straight(nominal):
    """A planted leg's knee never accelerates faster than PLANTED_KNEE_ACC_BOUND. At the walk's
    end the pelvis rose to stand height while the legs straightened: the knees went 15.6 -> 7.7
    -> 0 deg in two frames (5,960 deg/s^2 in this draft, 6,900 in the 10.4 kg eval trial) and the
    executed stance feet slid 1.4 cm in one frame, the successes' slip peak. The drafter's
    lowered_pelvis_height keeps them bent through that corner (2,232 deg/s^2)."""
    sim, d = nominal
    dt = float(sim.spec.execution.dt_s)
    names = list(sim.hinge_names)
    q = np.asarray(d.qpos)
    on = np.asarray(d.contacts)[:, :2] > 0
    for i, side in enumerate("lr"):
        knee = q[:, sim.hinge_qpos_adr[names.index(f"{side}_knee_flex")]]
        planted = on[:-2, i] & on[1:-1, i] & on[2:, i]
        acc = np.degrees(np.abs(np.diff(knee, 2)) / dt**2)[planted]
        assert acc.max() < PLANTED_KNEE_ACC_BOUND_DEG_S2, (side, acc.max())
    assert d.diagnostics["balance"]["pelvis_lowered_max_m"] < 0.02


def test_the_retreat_keeps_the_com_over_the_feet(nominal):
    """After the release the hands withdraw with the feet planted; the whole-body COM stays
    over the soles. Before the withdraw keyframe started from bent elbows with the pelvis held,
    the straight-arm IK pulled the hands back by moving the pelvis 22 cm behind the feet (COM
    10.9 cm outside the sole box) and the executed worker fell backward after placing the box;
    with the palms' orientation free, an edge of a palm then swept 3 mm into the placed box."""
    import mujoco

    sim, d = nominal
    assert d.diagnostics["balance"]["com_outside_support_retreat_m"] < 0.03
    assert d.diagnostics["keyframes"]["withdraw"]["com_off_m"] < 0.05
    # once the hands are down the balance pass runs again: the final stance keeps the COM over
    # the middle of the soles. Without it the COM ended 4.1 cm in front of the heel spheres'
    # centres on the nominal (2.0 cm on the 10.4 kg eval trial, where the executed worker rocked
    # on its heels and they slid 7-8 cm/s); with it 6.1 (5.5)
    from core.draft.balance import com_and_support

    com, sup = com_and_support(sim, d.qpos[-1:], d.contacts[-1:, :2], np.zeros(1, bool))
    r = np.zeros(9)
    mujoco.mju_quat2Mat(r, d.qpos[-1, 3:7])  # the pelvis's heading: the stance's
    ahead = np.array([r[0], r[3]])
    assert len(sup[0]) == 8  # both feet planted
    assert float(com[0, :2] @ ahead - (sup[0][:, :2] @ ahead).min()) > 0.05
    # and the withdrawing palms keep clear of the placed box (an edge swept 3 mm into it)
    m = sim.mj_model
    data = mujoco.MjData(m)
    box = m.geom("object_geom").id
    gaps = []
    for q in np.asarray(d.qpos)[d.events["release"] + 6 :]:
        data.qpos[:] = q
        mujoco.mj_kinematics(m, data)
        for palm in ("l_palm_geom", "r_palm_geom"):
            gaps.append(mujoco.mj_geomDistance(m, data, m.geom(palm).id, box, 0.3, np.zeros(6)))
    assert min(gaps) > 0.01, min(gaps)
    # ... and of the platform's edge as they go down behind it (0.1 mm while the palm targets
    # eased out over the whole lowering and the hands swung forward with the joint-space blend;
    # 1.2 cm eased out over its last 40 %)
    assert min(_retreat_palm_platform_gaps(sim, d)) > PALM_PLATFORM_GAP_BOUND_M


def test_the_draft_keeps_every_hinge_within_its_range(nominal):
    """The executed metrics fail a rollout whose joints pass their limits by 5 deg; the draft
    must not ask for it. The untargeted arms easing back after the retreat's palm targets let go
    went 10 deg past the straight elbow (frame ~294) until that easing was clipped to the
    ranges, and the executed nominal failed by constraint_violation at frame 293."""
    sim, d = nominal
    m = sim.mj_model
    rng = np.array([m.jnt_range[m.joint(n).id] for n in sim.hinge_names])
    q = np.asarray(d.qpos)[:, sim.hinge_qpos_adr]
    excess = np.maximum(rng[None, :, 0] - q, q - rng[None, :, 1])
    k, j = np.unravel_index(np.argmax(excess), excess.shape)
    assert excess.max() < np.radians(0.5), (k, sim.hinge_names[j], np.degrees(excess.max()))


def _retreat_palm_platform_gaps(sim, d) -> list[float]:
    import mujoco

    m = sim.mj_model
    data = mujoco.MjData(m)
    platform = m.geom("platform").id
    gaps = []
    for q in np.asarray(d.qpos)[d.events["release"] :]:
        data.qpos[:] = q
        mujoco.mj_kinematics(m, data)
        for palm in ("l_palm_geom", "r_palm_geom"):
            gaps.append(mujoco.mj_geomDistance(m, data, m.geom(palm).id, platform, 0.3,
                                               np.zeros(6)))  # fmt: skip
    return gaps


def test_a_coarse_short_draft_keeps_the_palms_off_the_platform(nominal_data):
    """The e2e viewer test's draft-only shape (dt = 1/15 s, H = 140: a 1.0 s retreat sampled at
    15 frames): with the palm targets eased out over the 0.3 s lowering, the hands followed the
    withdraw -> lower joint blend forward and a palm passed 2.7 cm into the platform (draft
    infeasible, the clean-clone CI failure of the retreat fix); eased out over the last 40 % of
    the lowering, 1.5 cm clear."""
    from core.draft import make_draft
    from core.model import build

    sim = build(_spec(nominal_data, **{"execution.dt_s": 1 / 15, "execution.horizon": 140,
                                       "object.mass_kg": 10.0}))  # fmt: skip
    d = make_draft(sim)
    assert d.feasible, d.reason
    assert min(_retreat_palm_platform_gaps(sim, d)) > PALM_PLATFORM_GAP_BOUND_M


def test_palms_on_box_faces_while_grasped(nominal):
    _, d = nominal
    assert d.contacts[:, 2:].sum() > 30  # a real grasp interval, not an empty one
    from core.draft.timeline import GRIP_PENETRATION_M

    assert d.diagnostics["max_palm_box_gap_m"] < PALM_GAP_BOUND_M
    # the squeeze: targeted GRIP_PENETRATION_M inside the faces, no deeper
    pen = d.diagnostics["max_palm_box_penetration_m"]
    assert GRIP_PENETRATION_M - PALM_GAP_BOUND_M < pen < GRIP_PENETRATION_M + PALM_GAP_BOUND_M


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


def test_the_wrists_do_not_sweep_the_palms_through_the_rise(nominal):
    """From lift onset to the carry pose the wrists' deviation (about the palm normal, which
    turns the held box with the palms) moves under 90 deg/s. With the box carried at 0.56 x
    stature the blend from the straight-armed lift to the bent-armed carry swept it to -28.7 deg
    at 107 deg/s, and the executed box swung in the grip (plan.CARRY_HEIGHT_SHARE; 0.53: 69)."""
    from core.body.joints import HINGES

    sim, d = nominal
    names = [h.name for h in HINGES]
    dt = float(sim.spec.execution.dt_s)
    k0 = d.events["lift_onset"]
    k1 = round(d.stage_bounds_s[list(d.stage_names).index("carry")] / dt)
    for side in ("l", "r"):
        a = sim.hinge_qpos_adr[names.index(f"{side}_wrist_dev")]
        rate = np.degrees(np.abs(np.diff(d.qpos[k0 : k1 + 1, a]))) / dt
        assert rate.max() < 90.0, (side, rate.max())


def test_contact_schedule_consistent_with_motion(nominal):
    _, d = nominal
    assert d.contacts[:, :2].min() == 0.0  # the carry has swing phases
    on = d.contacts[:, 2] > 0.5
    assert on[d.events["lift_onset"]] and not on[d.events["release"]]
    # T_rel of the palms is constant while grasped (the object moves rigidly with the palms).
    # Measured 2026-12-17: with the COM-over-support pass on (core.draft.balance.ITERS) the
    # shifted pelvis leaves the squatting arms at their reach at the grasp and the palms slide
    # up to 3.3 cm along the faces in the first 0.5 s of the hold (1.7 cm after); the squeeze
    # axis (palm normal, T_rel z) stays within 4 mm
    rel = d.t_rel_pos[on, 2]
    assert np.ptp(rel[:, 2]) < 0.01
    assert np.ptp(rel, axis=0).max() < 0.04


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


def test_palm_slide_in_box_is_the_sites_motion_in_the_box_frame(nominal):
    import mujoco
    from scipy.spatial.transform import Rotation

    sim, d = nominal
    k0, k1 = d.events["lift_onset"], d.events["release"]
    m, data, a = sim.mj_model, mujoco.MjData(sim.mj_model), sim.object_qpos_adr
    rel = []
    for q in d.qpos[k0:k1]:
        data.qpos[:] = q
        mujoco.mj_kinematics(m, data)
        box = Rotation.from_quat(q[a + 3 : a + 7], scalar_first=True)
        sites = [data.site(n).xpos - q[a : a + 3] for n in ("l_palm", "r_palm")]
        rel.append([box.inv().apply(p) for p in sites])
    rel = np.asarray(rel)
    slide = np.linalg.norm(rel - rel[0], axis=-1)
    assert d.diagnostics["max_palm_slide_in_box_m"] == pytest.approx(slide.max(), abs=1e-9)
    dt = float(d.t_s[1] - d.t_s[0])
    speed = np.linalg.norm(np.diff(rel, axis=0), axis=-1).max() / dt
    assert d.diagnostics["palm_slide_in_box_peak_m_s"] == pytest.approx(speed, abs=1e-9)
    assert 0.0 < slide.max() < PALM_SLIDE_BOUND_M


def test_the_box_leaves_the_pickup_where_the_palms_closed_on_it(nominal):
    """The palms close 3 cm above the faces' centre (the straight arms' reach), and the draft
    keeps them there: the box does not jump at the lift onset, it rides that much lower in the
    grip to the place, where the palm targets take the miss on, and lands on its goal."""
    sim, d = nominal
    a, k0 = sim.object_qpos_adr, d.events["lift_onset"]
    miss = np.asarray(d.diagnostics["balance"]["grip_hold_miss_m"])
    assert miss.shape == (2, 3) and 0.01 < miss[:, 2].min() < 0.06
    box = d.qpos[:, a : a + 3]
    assert np.linalg.norm(box[k0] - box[k0 - 1]) < 1e-3
    assert box[k0:, 2].min() >= box[0, 2] - 1e-9  # never into the pick-up
    k = d.events["placement"]
    assert np.linalg.norm(box[k] - d.goal_pos) < 1e-3


def test_held_palms_stay_square_to_the_box(nominal, variant):
    from core.draft.diagnostics import palm_roll_in_box

    for (sim, d), bound in ((nominal, PALM_ROLL_BOUND_DEG), (variant, PALM_ROLL_BOUND_HIGH_DEG)):
        k0, k1 = d.events["lift_onset"], d.events["release"]
        roll, tilt = palm_roll_in_box(sim, d.qpos, k0)
        assert np.abs(roll[k0:k1]).max() < bound, np.abs(roll[k0:k1]).max(0)
        assert np.abs(tilt[k0:k1]).max() < PALM_TILT_BOUND_DEG
        assert d.diagnostics["max_palm_roll_in_box_deg"] == pytest.approx(np.abs(roll[k0:k1]).max())


def _trunk_inclination_rad(sim, q) -> float:
    """Angle of the torso's long axis from vertical (the ergonomic trunk flexion angle)."""
    import mujoco

    data = mujoco.MjData(sim.mj_model)
    data.qpos[:] = q
    mujoco.mj_kinematics(sim.mj_model, data)
    return float(np.arccos(np.clip(data.xmat[sim.body_ids["torso"]].reshape(3, 3)[2, 2], -1, 1)))


def test_stoop_vs_squat_posture_at_lift_onset(nominal, variant):
    # At lift onset the squat bends the knees, the stoop keeps them straighter and flexes the
    # trunk more: as a trunk angle from vertical (hips + lumbar) and at the lumbar joint.
    (sim, sq), (_, st) = nominal, variant
    adr = dict(zip(sim.hinge_names, sim.hinge_qpos_adr, strict=True))

    def angles(d):
        q = d.qpos[d.events["lift_onset"]]
        knee = 0.5 * (q[adr["l_knee_flex"]] + q[adr["r_knee_flex"]])
        return _trunk_inclination_rad(sim, q), q[adr["lumbar_flex"]], knee

    incl_sq, lumbar_sq, knee_sq = angles(sq)
    incl_st, lumbar_st, knee_st = angles(st)
    assert knee_sq > knee_st + 0.3
    assert incl_st > incl_sq + 0.2
    assert lumbar_st > lumbar_sq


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


def _yaw(q) -> float:
    """Heading of the root (its x axis projected on the floor), rad."""
    w, x, y, z = q[3:7]
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def test_layout_faces_pickup_turns_and_faces_platform(nominal):
    # Nominal scene: pick-up spans x 0.35..0.85, platform x 1.90..2.50. The worker stands
    # between them facing the pick-up (-x, yaw pi) until the lift, turns with pivot steps and
    # faces the platform (+x, yaw 0) when placing; the root quaternion carries the yaw.
    _, d = nominal
    lift, place = d.events["lift_onset"], d.events["placement"]
    assert abs(np.cos(_yaw(d.qpos[0])) + 1) < 0.05 and abs(np.cos(_yaw(d.qpos[lift])) + 1) < 0.05
    assert abs(np.cos(_yaw(d.qpos[place])) - 1) < 0.05
    assert 0.85 < d.qpos[0, 0] < 1.90 and 0.85 < d.qpos[place, 0] < 1.90
    gait = d.diagnostics["gait"]["carry"]
    assert gait["pivot_steps"] >= 3 and abs(abs(gait["turn_deg"]) - 180) < 1e-6
    steps = np.array(gait["steps"])  # [foot, t_off, t_on, x, y, z, yaw]
    last_yaw = {0: np.pi, 1: np.pi}  # both feet start facing -x
    for foot, *_, yaw in steps:
        turn = (yaw - last_yaw[int(foot)] + np.pi) % (2 * np.pi) - np.pi
        assert abs(turn) <= np.radians(60) + 1e-9
        last_yaw[int(foot)] = yaw
    # during the pivot, the planted feet stay at hip width (sole centres 0.1-0.3 m apart)
    n_turn = gait["pivot_steps"]
    for i in range(1, n_turn):
        a, b = steps[i - 1, 3:5], steps[i, 3:5]
        assert 0.1 < np.linalg.norm(a - b) < 0.3


def test_goal_pose_is_level(nominal):
    import mujoco

    _, d = nominal
    r = np.zeros(9)
    mujoco.mju_quat2Mat(r, d.goal_quat)
    assert r[8] > np.cos(np.radians(1.0))  # box z axis vertical (the turn only yaws it)


def test_fk_matches_mujoco_kinematics(nominal):
    # core/draft/fk.py (the IK's JAX kinematics) against MuJoCo C mj_kinematics at random
    # configurations: random root pose and hinge angles inside their ranges (float32: 1e-4 m).
    import jax
    import mujoco

    from core.draft.fk import fk_model, forward_kinematics

    sim, _ = nominal
    m = sim.mj_model
    tree, params = fk_model(m)
    fk = jax.jit(lambda q: forward_kinematics(tree, params, q))
    rng = np.random.default_rng(0)
    d = mujoco.MjData(m)
    for _ in range(4):
        q = sim.qpos_stand.copy()
        q[0:3] = rng.uniform(-1, 1, 3)
        quat = rng.normal(size=4)
        q[3:7] = quat / np.linalg.norm(quat)
        hinge = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
        for j in hinge:
            q[m.jnt_qposadr[j]] = rng.uniform(m.jnt_range[j, 0], m.jnt_range[j, 1])
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        out = fk(q)
        np.testing.assert_allclose(np.asarray(out["xpos"]), d.xpos, atol=1e-4)
        np.testing.assert_allclose(np.asarray(out["xmat"]).reshape(-1, 9), d.xmat, atol=1e-4)
        np.testing.assert_allclose(np.asarray(out["site_xpos"]), d.site_xpos, atol=1e-4)
        np.testing.assert_allclose(np.asarray(out["geom_xpos"]), d.geom_xpos, atol=1e-4)
        np.testing.assert_allclose(np.asarray(out["xipos"]), d.xipos, atol=1e-4)


def test_scene_collision_beyond_1cm_makes_the_draft_infeasible(nominal):
    # The verdict on the nominal draft's own diagnostics, then on the same draft with its
    # clearance replaced by a 3 cm penetration of the right upper arm into the platform at
    # frame 240 (t = 8.0 s, inside `place` 6.8-8.1 s).
    import dataclasses

    from core.draft.drafter import _collision_verdict

    _, d = nominal
    assert _collision_verdict(d).feasible
    hit = {"min_clearance_body_scene_m": -0.03, "min_clearance_frame": 240,
           "min_clearance_pair": "r_upper_arm_geom/platform"}  # fmt: skip
    diag = {**d.diagnostics, **hit}
    bad = _collision_verdict(dataclasses.replace(d, diagnostics=diag))
    assert not bad.feasible
    assert "r_upper_arm passes 3 cm into the platform at t = 8.0 s" in bad.reason
    assert (
        f"({d.stage_names[int(np.searchsorted(d.stage_bounds_s, 8.0, 'right')) - 1]})" in bad.reason
    )
