"""The scene adapter places every body exactly where MuJoCo's kinematics puts it."""

from __future__ import annotations

import mujoco
import numpy as np

from planner_ui.adapter import MjSceneAdapter


def _moved_qpos(sim) -> np.ndarray:
    """qpos_stand with a bent elbow, flexed trunk, turned root and a lifted, tilted box."""
    q = np.array(sim.qpos_stand, dtype=float)
    names = list(sim.hinge_names)
    q[sim.hinge_qpos_adr[names.index("r_elbow_flex")]] = 1.1
    q[sim.hinge_qpos_adr[names.index("lumbar_flex")]] = 0.4
    q[sim.hinge_qpos_adr[names.index("l_knee_flex")]] = 0.7
    half = 0.3
    q[3:7] = [np.cos(half), 0.0, 0.0, np.sin(half)]  # root yawed by 0.6 rad
    a = sim.object_qpos_adr
    q[a : a + 3] += [0.1, -0.05, 0.3]
    q[a + 3 : a + 7] = [np.cos(0.2), np.sin(0.2), 0.0, 0.0]
    return q


def test_body_nodes_match_mujoco_xpos_xquat(sim, viser_server) -> None:
    adapter = MjSceneAdapter(viser_server, sim.mj_model, "/variants/test_adapter")
    q = _moved_qpos(sim)
    adapter.update(q)
    d = mujoco.MjData(sim.mj_model)  # an independent reference evaluation
    d.qpos[:] = q
    mujoco.mj_forward(sim.mj_model, d)
    assert len(adapter.body_frames) == sim.mj_model.nbody - 1
    moved = 0
    for b, frame in adapter.body_frames.items():
        np.testing.assert_allclose(frame.position, d.xpos[b], atol=1e-6)
        np.testing.assert_allclose(frame.wxyz, d.xquat[b], atol=1e-6)
        moved += not np.allclose(d.xpos[b], 0.0)
    assert moved == sim.mj_model.nbody - 1
    # every geom's world pose = its body's pose composed with the geom's fixed local offset
    for n in adapter.geoms:
        if n.body_id == 0 or sim.mj_model.geom_type[n.geom_id] == mujoco.mjtGeom.mjGEOM_PLANE:
            continue
        frame = adapter.body_frames[n.body_id]
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, np.asarray(frame.wxyz))
        world = np.asarray(frame.position) + rot.reshape(3, 3) @ np.asarray(n.handle.position)
        np.testing.assert_allclose(world, d.geom_xpos[n.geom_id], atol=1e-6)
    adapter.remove()


def test_update_rejects_wrong_qpos_shape(sim, viser_server) -> None:
    adapter = MjSceneAdapter(viser_server, sim.mj_model, "/variants/test_bad", show_world=False)
    try:
        adapter.update(np.zeros(5))
        raise AssertionError("a 5-vector was accepted as qpos")
    except ValueError as exc:
        assert "qpos" in str(exc) and "(43,)" in str(exc)
    adapter.remove()


def test_body_colours_change_only_listed_bodies(sim, viser_server) -> None:
    adapter = MjSceneAdapter(viser_server, sim.mj_model, "/variants/test_col", show_world=False)
    torso = sim.body_ids["torso"]
    adapter.set_body_colors({torso: (255, 0, 0)})
    for n in adapter.geoms:
        want = (255, 0, 0) if n.body_id == torso else n.base_rgb
        assert tuple(n.handle.color) == want
    adapter.set_body_colors(None)
    assert all(tuple(n.handle.color) == n.base_rgb for n in adapter.geoms)
    adapter.remove()
