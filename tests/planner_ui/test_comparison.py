"""Comparison view on a real model: lanes vs ghosts, shared time across dt, signal colours."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planner_ui.comparison import GHOST_OPACITY, LANE_GAP_M, ComparisonView
from planner_ui.data import VariantData
from planner_ui.panels import quantised_rgb
from planner_ui.synthetic import sway_rollout
from planner_ui.variant import SIGNALS, derive


@pytest.fixture(scope="module")
def scenes(sim, small_spec_data):
    out = []
    for i, amp in enumerate((0.3, 0.8)):
        vd = VariantData(
            job_id=f"{i}" * 8 + "-0000-0000-0000-000000000000",
            spec=small_spec_data, method="pd-only", kind="execute", spec_name=f"v{i}",
            metrics={"phys/success": True}, arrays=sway_rollout(sim, 9, amplitude_rad=amp),
        )  # fmt: skip
        out.append(derive(sim, vd))
    return out


def test_lanes_then_ghosts(viser_server, scenes) -> None:
    view = ComparisonView(viser_server, scenes, layout="lanes")
    assert [tuple(a.root_frame.position) for a in view.adapters] == [
        (0.0, 0.0, 0.0), (0.0, -LANE_GAP_M, 0.0),
    ]  # fmt: skip
    view.set_layout("ghost")
    assert all(tuple(a.root_frame.position) == (0.0, 0.0, 0.0) for a in view.adapters)
    assert {n.handle.opacity for n in view.adapters[1].geoms} == {GHOST_OPACITY}
    assert {n.handle.opacity for n in view.adapters[0].geoms} == {None}  # the selected one
    view.set_selected(1)
    assert {n.handle.opacity for n in view.adapters[0].geoms} == {GHOST_OPACITY}
    with pytest.raises(ValueError, match="layout"):
        view.set_layout("grid")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="signal"):
        view.set_signal("heat")
    for a in view.adapters:
        a.remove()


def test_shared_time_maps_coarser_variant_frames(viser_server, scenes) -> None:
    # the second variant at twice the step: shared frame k shows its frame floor(k / 2)
    coarse = dataclasses.replace(scenes[1], dt_s=2 * scenes[0].dt_s)
    view = ComparisonView(viser_server, [scenes[0], coarse], signal="effort")
    assert view.n_frames == 2 * (coarse.frames - 1) + 1  # 9 coarse frames span 16 fine steps
    assert [view.variant_frame(1, k) for k in (0, 1, 2, 3, 16, 99)] == [0, 0, 1, 1, 8, 8]
    assert view.variant_frame(0, 12) == 8  # the shorter variant holds its last frame
    view.show_frame(6)
    torso = scenes[0].mj_model.body("torso").id
    lo, hi = SIGNALS["effort"][2:]
    want = quantised_rgb(float(scenes[0].body_signal["effort"][6, torso]), lo, hi)
    got = {tuple(n.handle.color) for n in view.adapters[0].geoms if n.body_id == torso}
    assert got == {want}
    np.testing.assert_allclose(
        view.adapters[1].body_frames[torso].position, _xpos(coarse, 3, torso), atol=1e-6
    )
    for a in view.adapters:
        a.remove()


def _xpos(sc, k: int, body: int) -> np.ndarray:
    import mujoco

    d = mujoco.MjData(sc.mj_model)
    d.qpos[:] = sc.qpos[k]
    mujoco.mj_kinematics(sc.mj_model, d)
    return d.xpos[body].copy()


def test_effort_signal_is_torque_over_strength(sim, scenes) -> None:
    # sway_rollout: tau[k] = 0.3 × strength × sin(pi (k+1)/8) for 9 frames; frame k shows
    # tau[k], so the elbow's body (forearm) is at 30 % at frame 3 (sin(pi/2) = 1) and
    # 30 × sin(5 pi/8) = 27.7 % at frame 4
    sc = scenes[0]
    forearm = sim.mj_model.body("l_forearm").id
    assert sc.body_signal["effort"][3, forearm] == pytest.approx(30.0, rel=1e-6)
    assert sc.body_signal["effort"][4, forearm] == pytest.approx(27.716, rel=1e-4)
    assert sc.body_signal["effort"][0, forearm] == pytest.approx(0.3 * 100 * np.sin(np.pi / 8))


def test_slip_signal_is_the_planted_feet_sliding_speed(sim, small_spec_data) -> None:
    """The whole worker slides 1 cm per frame over the floor on its planted feet: the feet
    bodies light up at 1 cm / dt (the contact point's slide relative to the floor), standing
    still they read 0, and a body off the floor (the head) reads 0 either way."""
    dt = float(sim.spec.execution.dt_s)
    m = sim.mj_model
    feet = [int(m.site_bodyid[sim.keypoint_site_ids[j]]) for j in (0, 1)]
    head = m.body("head").id

    def slip(step_m: float) -> np.ndarray:
        q = np.tile(np.asarray(sim.qpos_stand, float), (5, 1))
        q[:, 0] += step_m * np.arange(5)
        vd = VariantData(
            job_id="7" * 8 + "-0000-0000-0000-000000000000", spec=small_spec_data,
            method="draft-only", kind="execute", spec_name="slide", metrics={},
            arrays={"qpos": q},
        )  # fmt: skip
        return derive(sim, vd).body_signal["slip"]

    moving, still = slip(0.01), slip(0.0)
    for b in feet:
        np.testing.assert_allclose(moving[1:, b], 1.0 / dt, rtol=1e-6)
        np.testing.assert_allclose(still[:, b], 0.0, atol=1e-9)
    assert moving[:, head].max() == 0.0


def test_slip_signal_ignores_a_foot_turning_on_its_contact(sim, small_spec_data) -> None:
    """The worker turns about a vertical axis through the left sole's contact point: the left
    foot's site moves, but the sole's material point on the floor does not, so its slip reads
    ~0 (the site-based figure read the site's speed); the right foot slides and lights up."""
    from scipy.spatial.transform import Rotation

    from planner_ui.variant import _host_pass

    dt = float(sim.spec.execution.dt_s)
    m = sim.mj_model
    q0 = np.asarray(sim.qpos_stand, float)
    p = _host_pass(sim, {}, q0[None])["kp_contact"][0, 0]
    q = np.tile(q0, (5, 1))
    for k in range(5):
        r = Rotation.from_rotvec([0.0, 0.0, 0.02 * k])
        q[k, 0:3] = p + r.apply(q0[0:3] - p)
        w, x, y, z = q0[3:7]
        q[k, 3:7] = np.roll((r * Rotation.from_quat([x, y, z, w])).as_quat(), 1)
    vd = VariantData(
        job_id="8" * 8 + "-0000-0000-0000-000000000000", spec=small_spec_data,
        method="draft-only", kind="execute", spec_name="turn", metrics={}, arrays={"qpos": q},
    )  # fmt: skip
    sc = derive(sim, vd)
    left, right = (int(m.site_bodyid[sim.keypoint_site_ids[j]]) for j in (0, 1))
    host = _host_pass(sim, {}, q)
    site_speed = np.linalg.norm(np.diff(host["kp_pos"][:, 0], axis=0), axis=-1) / dt * 100
    assert site_speed.min() > 0.5  # the left foot's site moves (cm/s) ...
    assert sc.body_signal["slip"][1:, left].max() < 0.05  # ... its contact does not slide
    assert sc.body_signal["slip"][1:, right].min() > 1.0


def test_hand_holds_are_drawn_where_the_run_placed_them(viser_server, small_spec_data) -> None:
    """A task.coupling "good" result's lips are drawn at its recorded box-frame centres (the
    run fitted them over the palms' grip), not where the built model puts them (the top rim)."""
    from core.model import HANDLE_GEOMS, build
    from core.spec import parse_spec
    from planner_ui.adapter import MjSceneAdapter
    from planner_ui.variant import build_scene

    spec = {**small_spec_data, "task": {**small_spec_data.get("task", {}), "coupling": "good"}}
    built = build(parse_spec(spec))
    lips = {HANDLE_GEOMS[0]: [0.01, -0.21, 0.04], HANDLE_GEOMS[1]: [-0.02, 0.21, 0.05]}
    vd = VariantData(
        job_id="9" * 8 + "-0000-0000-0000-000000000000", spec=spec, method="pd-only",
        kind="execute", spec_name="handles", metrics={"phys/success": True},
        settings={"hand_hold_pos_m": lips}, arrays=sway_rollout(built, 5, amplitude_rad=0.3),
    )  # fmt: skip
    sc = build_scene(vd)
    m = sc.mj_model
    ad = MjSceneAdapter(viser_server, m, "/test_lips")
    ad.update(sc.qpos[0])
    for name, centre in lips.items():
        h = built.geom_ids[name]
        np.testing.assert_allclose(m.geom_pos[h], centre)
        assert not np.allclose(built.mj_model.geom_pos[h], centre)
        node = next(n for n in ad.geoms if n.geom_id == h)
        np.testing.assert_allclose(node.handle.position, centre)  # the lip's node, in the box
    # a result without hand-holds draws the built model's geoms as they are
    plain = build_scene(dataclasses.replace(vd, settings={}))
    np.testing.assert_allclose(plain.mj_model.geom_pos, built.mj_model.geom_pos)
    ad.remove()
