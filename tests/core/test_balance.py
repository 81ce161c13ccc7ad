"""Stance-leg balance (core.execute.balance): the feet in contact carry the root PD's demand."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

WANT = np.array([60.0, -25.0, 10.0, 4.0, -6.0, 2.0])  # root generalised force: N, N·m


def _stand(sim, lift_m: float = 0.0):
    d = mujoco.MjData(sim.mj_model)
    d.qpos[:] = sim.qpos_stand
    d.qpos[2] += lift_m
    mujoco.mj_forward(sim.mj_model, d)
    return d


@pytest.fixture(scope="module")
def mjx_torques(sim_small):
    import jax
    import jax.numpy as jnp
    from mujoco import mjx

    from core.execute.balance import foot_torques
    from core.execute.layout import make_layout, make_sim_arrays, stand_data

    ds = stand_data(sim_small)
    lay, sa = make_layout(sim_small, ds), make_sim_arrays(sim_small, ds)

    @jax.jit
    def fn(qpos, want):
        d = mjx.forward(sa.m, mjx.make_data(sa.m).replace(qpos=qpos))
        return foot_torques(lay, sa, sa.m, d, want)

    return lambda q, w: fn(jnp.asarray(q, jnp.float32), jnp.asarray(w, jnp.float32)), fn, lay


def test_mjx_and_c_give_the_same_foot_torques(sim_small, mjx_torques):
    from core.execute.balance import foot_torques_c

    call, _, lay = mjx_torques
    d = _stand(sim_small)
    feet = tuple(int(i) for i in sim_small.keypoint_site_ids[:2])
    hv = np.asarray(lay.hinge_dof_adr)
    c = foot_torques_c(sim_small.mj_model, d, feet, hv, WANT)
    j = np.asarray(call(sim_small.qpos_stand, WANT))
    assert np.abs(c).max() > 5.0  # the legs really work (N·m)
    np.testing.assert_allclose(j, c, rtol=2e-3, atol=2e-2)
    # only leg hinges: arms, neck and lumbar do not push on the floor
    legs = np.array(["hip" in n or "knee" in n or "ankle" in n for n in sim_small.hinge_names])
    assert np.abs(c[~legs]).max() < 1e-9
    # the demand is linear in the want
    np.testing.assert_allclose(foot_torques_c(sim_small.mj_model, d, feet, hv, 2 * WANT), 2 * c)


def test_no_foot_in_contact_gives_no_torque(sim_small, mjx_torques):
    from core.execute.balance import foot_torques_c

    call, _, lay = mjx_torques
    q = np.asarray(sim_small.qpos_stand, float).copy()
    q[2] += 0.3  # the whole body 30 cm above the floor
    d = _stand(sim_small, 0.3)
    feet = tuple(int(i) for i in sim_small.keypoint_site_ids[:2])
    c = foot_torques_c(sim_small.mj_model, d, feet, np.asarray(lay.hinge_dof_adr), WANT)
    assert np.abs(c).max() == 0.0
    assert np.abs(np.asarray(call(q, WANT))).max() == 0.0


def test_foot_torques_gradient_is_finite(sim_small, mjx_torques):
    import jax
    import jax.numpy as jnp

    _, fn, _ = mjx_torques
    q = jnp.asarray(sim_small.qpos_stand, jnp.float32)
    g_q, g_w = jax.grad(lambda q_, w_: jnp.sum(fn(q_, w_) ** 2), argnums=(0, 1))(
        q, jnp.asarray(WANT, jnp.float32)
    )
    assert np.isfinite(np.asarray(g_q)).all() and np.isfinite(np.asarray(g_w)).all()
    assert np.abs(np.asarray(g_w)).max() > 0


def test_balance_moves_the_root_where_the_residual_alone_cannot(small_spec_data):
    # a still stand whose draft root is 6 cm ahead: the 5 % BW residual saturates at 2 cm error;
    # with balance the stance legs push the body toward the target as well
    from core.execute.c_reference import Gains, rollout_c
    from core.model import build
    from core.spec import parse_spec

    def run(gain: float) -> float:
        ex = {**small_spec_data["execution"], "balance_gain": gain}
        sim = build(parse_spec({**small_spec_data, "execution": ex}))
        steps = 20
        q = np.repeat(np.asarray(sim.qpos_stand, float)[None], steps + 1, 0)
        q[1:, 0] += 0.06
        g = Gains.from_sim(sim)
        assert g.balance_gain == gain
        out = rollout_c(sim.mj_model, g, np.asarray(sim.hinge_qpos_adr), q,
                        np.zeros(sim.mj_model.nv), np.zeros((steps, sim.mj_model.nu)),
                        sim.spec.execution.substeps)  # fmt: skip
        assert np.isfinite(out["qpos"]).all()
        return float(out["qpos"][-1, 0] - q[0, 0])

    off, on = run(0.0), run(6.0)
    assert on > off + 0.005, (off, on)
