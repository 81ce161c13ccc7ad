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
