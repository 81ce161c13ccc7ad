"""The execution law in MuJoCo C (core.execute.c_reference): stability of a still stand."""

from __future__ import annotations

import numpy as np


def _still(sim, steps: int, root_inertia: float | None = None):
    import dataclasses

    import jax.numpy as jnp

    from core.execute import layout
    from core.execute.c_reference import Gains, rollout_c

    sa = layout.make_sim_arrays(sim)
    if root_inertia is not None:  # the damping the root PD would get with this inertia
        bound = np.asarray(sim.residual_limit, float)
        kp = bound[3:] / layout.ROOT_HOLD_RAD
        kd = np.asarray(sa.root_kd).copy()
        kd[3:] = 2.0 * np.sqrt(kp * root_inertia)
        sa = dataclasses.replace(sa, root_kd=jnp.asarray(kd, jnp.float32))
    q = np.repeat(np.asarray(sim.qpos_stand, float)[None], steps + 1, 0)
    out = rollout_c(sim.mj_model, Gains.from_sim_arrays(sa), np.asarray(sim.hinge_qpos_adr), q,
                    np.zeros(sim.mj_model.nv), np.zeros((steps, sim.mj_model.nu)), 2)  # fmt: skip
    hv = np.asarray(sim.hinge_dof_adr)
    return np.abs(out["qvel"][:, hv]).max(axis=1), out


def test_still_stand_is_quiet_under_the_execution_law(sim_small):
    # measured on the nominal model: with the root-moment damping sized for 10 kg m^2 the residual
    # PD went bang-bang at its bound, the lumbar twist and the pelvis yaw chattered at ~1 rad/s
    # from the 12th frame on and the planted feet slid; with the pelvis-sized damping the hinges
    # stay below 0.02 rad/s for the whole 2 s
    speed, out = _still(sim_small, 60)
    assert np.isfinite(out["qpos"]).all()
    assert speed[10:].max() < 0.05, speed
    old, _ = _still(sim_small, 60, root_inertia=10.0)
    assert old[10:].max() > 0.3, old  # the old damping really was the cause


def test_c_reference_respects_the_strength_limits(sim_small):
    from core.execute import layout

    _, out = _still(sim_small, 20)
    sa = layout.make_sim_arrays(sim_small)
    assert (np.abs(out["tau"][:, :29]) <= np.asarray(sa.torque_limit) * (1 + 1e-6)).all()
    assert (np.abs(out["tau"][:, 29:]) <= np.asarray(sa.residual_limit) * (1 + 1e-6)).all()


def test_on_frame_sees_each_control_step_state(sim_small):
    from core.execute import layout
    from core.execute.c_reference import Gains, rollout_c

    sim, steps = sim_small, 5
    seen: dict[int, np.ndarray] = {}
    q = np.repeat(np.asarray(sim.qpos_stand, float)[None], steps + 1, 0)
    out = rollout_c(sim.mj_model, Gains.from_sim_arrays(layout.make_sim_arrays(sim)),
                    np.asarray(sim.hinge_qpos_adr), q, np.zeros(sim.mj_model.nv),
                    np.zeros((steps, sim.mj_model.nu)), 2,
                    on_frame=lambda k, d: seen.__setitem__(k, d.qpos.copy()))  # fmt: skip
    assert sorted(seen) == list(range(1, steps + 1))
    for k, qk in seen.items():
        np.testing.assert_array_equal(qk, out["qpos"][k])


def _mjx_frame(sim, lay, q) -> dict:
    """MJX's frame_facts of the still pose q (the layout's jitted stand-pose forward)."""
    import jax.numpy as jnp

    from core.execute import layout
    from core.execute.frames import frame_facts

    d = layout._FORWARD["fn"](sim.mjx_model, jnp.asarray(q, jnp.float32))
    return frame_facts(lay, sim.mjx_model, d)


def test_c_frames_give_mjx_keypoint_contact_distances(sim_small):
    # frames_c (MuJoCo C) must gate contacts as MJX's frame_facts does: standing (soles
    # STAND_SINK_M = 2 mm in) and the whole body raised 4 mm (soles ~2 mm up: no contact).
    from core.execute import layout
    from core.execute.c_reference import frames_c

    sim = sim_small
    lay = layout.make_layout(sim)
    stand = np.asarray(sim.qpos_stand, float)
    up = stand.copy()
    up[2] += 0.004
    qs = np.stack([stand, up])
    c = frames_c(sim, qs, np.zeros((2, sim.mj_model.nv)))
    for k, q in enumerate(qs):
        f = _mjx_frame(sim, lay, q)
        mjx_kcd = np.asarray(f["keypoint_contact_dist"])
        np.testing.assert_allclose(c["keypoint_contact_dist"][k, :2], mjx_kcd[:2], atol=2e-5)
        mjx_gap = np.asarray(f["keypoint_gap"])
        np.testing.assert_allclose(c["keypoint_gap"][k], mjx_gap, atol=1e-5)  # feet and palms
    kcd = c["keypoint_contact_dist"][:, :2]
    np.testing.assert_allclose(kcd - kcd[0], [[0, 0], [0.004, 0.004]], atol=1e-6)
    assert (kcd[0] < 0).all() and (kcd[1] > 0).all() and c["finite"].all()
    assert (c["nonfoot_floor"] == 0).all()


def test_contact_points_of_a_sliding_stand_in_mjx_and_c(sim_small):
    # the standing body (soles 2 mm in) and the same body slid 2 cm along (0.6, -0.8) in one
    # frame: MJX and C give the same sole contact points, and their slip is 0.02 m / dt
    from core.execute import layout
    from core.execute.c_reference import frames_c
    from core.metrics.signals import contact_point_slip_m_s

    sim = sim_small
    lay = layout.make_layout(sim)
    stand = np.asarray(sim.qpos_stand, float)
    slid = stand.copy()
    slid[:2] += [0.012, -0.016]
    qs = np.stack([stand, slid])
    c = frames_c(sim, qs, np.zeros((2, sim.mj_model.nv)))
    for k, q in enumerate(qs):
        mjx_cp = np.asarray(_mjx_frame(sim, lay, q)["keypoint_contact_pos"])
        np.testing.assert_allclose(c["keypoint_contact_pos"][k, :2], mjx_cp[:2], atol=2e-5)
    dt = 1 / 30
    pose = np.tile([1.0, 0, 0.5, 1, 0, 0, 0], (2, 1))  # the object (not a partner of the feet)
    v = contact_point_slip_m_s(
        c["keypoint_contact_pos"], c["keypoint_pos"], c["keypoint_mat"],
        c["keypoint_mat"][..., :, 2], pose, np.array([False, False, True, True]), dt,
    )  # fmt: skip
    np.testing.assert_allclose(v[0, :2], 0.02 / dt, rtol=1e-4)


def test_c_layout_classifies_the_same_geom_pairs_as_the_mjx_layout(sim_small):
    # the C slots are MuJoCo's explicit pairs in pair order, MJX's its contact list: the slot
    # numbers differ, the geom pairs each group names must not
    from core.execute import layout
    from core.execute.c_reference import c_layout

    sim = sim_small
    m = sim.mj_model
    mjx_lay = layout.make_layout(sim)
    c_lay = c_layout(sim)
    mjx_pairs = np.asarray(layout.stand_data(sim)._impl.contact.geom)
    c_pairs = np.stack([m.pair_geom1, m.pair_geom2], axis=1)

    def named(pairs, slots):
        return {frozenset(map(int, pairs[s])) for s in slots if s >= 0}

    assert c_lay.keypoint_on_object == mjx_lay.keypoint_on_object == (False, False, True, True)
    for field in ("nonfoot_floor_slots", "object_floor_slots", "clearance_slots",
                  "object_support_slots", "grip_slots"):  # fmt: skip
        assert named(c_pairs, getattr(c_lay, field)) == named(mjx_pairs, getattr(mjx_lay, field))
    for c_s, mjx_s in zip(c_lay.keypoint_slots, mjx_lay.keypoint_slots, strict=True):
        assert named(c_pairs, c_s) == named(mjx_pairs, mjx_s) != set()
