"""Scene: surfaces, object, mesh obstacles, contact pairs, signed-distance helpers."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
import trimesh

from core.model import BuildError, build
from core.scene import sdf
from core.scene.scene import solid_box_inertia
from core.spec import parse_spec


def test_surfaces_and_object(sim_small):
    m = sim_small.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = sim_small.qpos_stand
    mujoco.mj_forward(m, d)
    pk = d.geom("pickup")
    # pickup top at 0.40 m: centre z + half height
    assert pk.xpos[2] + m.geom("pickup").size[2] == pytest.approx(0.40)
    pf = d.geom("platform")
    assert pf.xpos[2] + m.geom("platform").size[2] == pytest.approx(1.00)
    assert m.body("object").mass[0] == pytest.approx(15.0)
    # 15 kg, 0.30 x 0.32 x 0.30 m: Ixx = 15 (0.32^2 + 0.30^2) / 12 = 0.2405 kg m^2
    np.testing.assert_allclose(m.body("object").inertia, [0.2405, 0.225, 0.2405], rtol=1e-9)
    assert solid_box_inertia(12.0, (1.0, 1.0, 1.0)) == pytest.approx((2.0, 2.0, 2.0))
    # object resting on the pickup, 0.5 mm in (STAND_SINK_M / 4)
    obj_bottom = d.body("object").xpos[2] - 0.15
    assert obj_bottom == pytest.approx(0.40 - 0.0005, abs=1e-9)


def test_contact_pairs_and_friction(sim_small):
    pairs = {(g1, g2): mu for g1, g2, mu, _ in sim_small.contact_pairs}
    assert pairs[("l_palm_geom", "object_geom")] == 0.9  # object.friction
    assert pairs[("object_geom", "pickup")] == 0.9
    assert ("pelvis_geom", "floor") in pairs and ("l_shank_geom", "floor") in pairs
    assert ("l_palm_geom", "floor") in pairs
    m = sim_small.mj_model
    assert m.npair == len(pairs)
    assert (m.pair_friction[:, 0] == [p[2] for p in sim_small.contact_pairs]).all()


def test_wet_floor_friction_reaches_the_pairs(small_spec_data):
    data = {**small_spec_data, "scene": {**small_spec_data["scene"], "floor_friction": 0.3}}
    sim = build(parse_spec(data))
    pairs = {(g1, g2): mu for g1, g2, mu, _ in sim.contact_pairs}
    assert pairs[("l_sole0_geom", "floor")] == 0.3
    assert pairs[("object_geom", "floor")] == 0.3  # min(0.9 object, 0.3 floor)
    assert pairs[("l_palm_geom", "object_geom")] == 0.9


def test_mesh_obstacle_becomes_convex_pieces(small_spec_data, tmp_path):
    two = trimesh.util.concatenate(
        [
            trimesh.creation.box((0.2, 0.2, 0.2)),
            trimesh.creation.box((0.2, 0.2, 0.2)).apply_translation((0.5, 0, 0)),
        ]
    )
    path = tmp_path / "two_boxes.stl"
    two.export(path)
    data = {**small_spec_data, "scene": dict(small_spec_data["scene"])}
    data["scene"]["obstacles"] = [
        {"kind": "mesh", "mesh": str(path), "position_m": [1.4, 1.0, 0.1]}
    ]
    sim = build(parse_spec(data))
    assert "obstacle_0_0" in sim.geom_ids and "obstacle_0_1" in sim.geom_ids
    assert sim.mj_model.nmesh == 2
    bad = tmp_path / "bad.stl"
    bad.write_text("not a mesh")
    data["scene"]["obstacles"] = [{"kind": "mesh", "mesh": str(bad), "position_m": [1.4, 1.0, 0.1]}]
    with pytest.raises(BuildError) as exc:
        build(parse_spec(data))
    assert exc.value.problems[0].startswith("scene.obstacles.0.mesh:")


def test_start_area_must_be_free(small_spec_data):
    data = {**small_spec_data, "scene": dict(small_spec_data["scene"])}
    data["scene"]["obstacles"] = [
        {"kind": "box", "size_m": [0.2, 0.2, 0.5], "position_m": [0.1, 0.0, 0.25]}
    ]
    with pytest.raises(BuildError) as exc:
        build(parse_spec(data))
    assert "scene.obstacles.0.position_m" in exc.value.problems[0]


def test_box_sdf_hand_values():
    c, h, r = jnp.zeros(3), jnp.array([0.5, 0.5, 0.5]), jnp.eye(3)
    assert float(sdf.box_sdf(jnp.array([1.5, 0.0, 0.0]), c, h, r)) == pytest.approx(1.0)
    # corner region: distance to (0.5, 0.5, 0.5) from (1.5, 1.5, 0.5) = sqrt(2)
    assert float(sdf.box_sdf(jnp.array([1.5, 1.5, 0.5]), c, h, r)) == pytest.approx(2**0.5)
    assert float(sdf.box_sdf(jnp.array([0.0, 0.0, 0.2]), c, h, r)) == pytest.approx(-0.3)


def test_capsule_box_sdf_and_gradient():
    c, h = jnp.array([0.0, 0.0, 0.5]), jnp.array([0.5, 0.5, 0.5])
    yaw = jnp.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90 deg about z
    # horizontal capsule 0.3 m above the box top, radius 0.1 -> clearance 0.2 m
    a, b = jnp.array([-2.0, 0.1, 1.3]), jnp.array([2.0, 0.1, 1.3])
    d = sdf.capsule_box_sdf(a, b, 0.1, c, h, yaw)
    assert float(d) == pytest.approx(0.2, abs=1e-5)
    g = jax.grad(lambda z: sdf.capsule_box_sdf(a.at[2].set(z), b.at[2].set(z), 0.1, c, h, yaw))(1.3)
    assert float(g) == pytest.approx(1.0, abs=1e-4)  # moving up by dz adds dz of clearance


def test_convex_sdf_matches_trimesh_outside_faces():
    box = trimesh.creation.box((1.0, 1.0, 1.0))
    n, o = sdf.convex_halfspaces(np.asarray(box.vertices), np.asarray(box.faces))
    pts = np.array([[1.2, 0.0, 0.1], [0.0, -0.9, 0.0], [0.1, 0.2, 0.3]])
    ours = np.array([float(sdf.convex_sdf(jnp.asarray(p), n, o)) for p in pts])
    exact = sdf.mesh_signed_distance(pts, box)
    np.testing.assert_allclose(ours, exact, atol=1e-6)  # 0.7, 0.4, -0.2 by hand
    np.testing.assert_allclose(exact, [0.7, 0.4, -0.2], atol=1e-6)


def test_body_clearance_at_stand_and_inside_an_obstacle(sim_small):
    m = sim_small.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = sim_small.qpos_stand
    mujoco.mj_forward(m, d)
    table = sdf.capsule_table(m)
    assert "pelvis_geom" in table.names and "l_shank_geom" in table.names
    boxes = sdf.scene_boxes(m, ("pickup", "platform"))
    dist = np.asarray(sdf.body_clearance(table, boxes, d.geom_xpos, d.geom_xmat))
    assert dist.shape == (len(table.names), 2)
    # standing at the origin: the pickup's near face is at x = 0.35 m, nothing touches it
    assert dist.min() > 0.05
    # shank vs pickup against dense sampling in numpy (pickup: x 0.35..0.85, |y| <= 0.3,
    # z 0..0.40; an axis-aligned box, so the distance is the norm of the clipped offset)
    i = table.names.index("l_shank_geom")
    gid = table.geom_ids[i]
    axis = d.geom_xmat[gid].reshape(3, 3)[:, 2]
    ts = np.linspace(-1.0, 1.0, 20001)[:, None]
    pts = d.geom_xpos[gid] + ts * table.half_length[i] * axis
    lo, hi = np.array([0.35, -0.3, 0.0]), np.array([0.85, 0.3, 0.40])
    ref = np.linalg.norm(np.maximum(np.maximum(lo - pts, pts - hi), 0.0), axis=1).min()
    assert dist[i, 0] == pytest.approx(ref - table.radius[i], abs=1e-4)
    # the same shank moved 0.4 m forward sits 0.05 m inside the pickup (0.40 m tall)
    xpos = d.geom_xpos.copy()
    xpos[table.geom_ids[i], 0] += 0.4
    dist2 = np.asarray(sdf.body_clearance(table, boxes, xpos, d.geom_xmat))
    assert dist2[i, 0] < 0


def test_mesh_obstacle_inside_the_platform_is_a_build_error(small_spec_data, tmp_path):
    path = tmp_path / "crate.stl"
    trimesh.creation.box((0.3, 0.3, 0.3)).export(path)
    data = {**small_spec_data, "scene": dict(small_spec_data["scene"])}
    # platform top at 1.00 m around x = 2.2: a crate centred at (2.2, 0, 0.9) is inside it
    data["scene"]["obstacles"] = [
        {"kind": "mesh", "mesh": str(path), "position_m": [2.2, 0.0, 0.9]}
    ]
    with pytest.raises(BuildError) as exc:
        build(parse_spec(data))
    assert exc.value.problems[0].startswith("scene.platform: intersects scene.obstacles.0")
