"""The session-8 execution physics: palm-object torsional friction (execution.grip_torsion_m),
the root residual damped toward the draft's root velocity (execution.root_velocity_target), and
examples/lift_carry_place_firm_grip.yaml, the first setting whose nominal executes successfully
(BENCHMARKS "The first nominal success (session 8)")."""

from __future__ import annotations

import copy

import mujoco
import numpy as np
import pytest

from core.model import build
from core.spec import parse_spec

EXAMPLE = "lift_carry_place_firm_grip.yaml"


def _with(data: dict, **execution) -> dict:
    return {**data, "execution": {**data["execution"], **execution}}


def _palm_object_pairs(m) -> list[int]:
    names = [(m.geom(m.pair_geom1[i]).name, m.geom(m.pair_geom2[i]).name) for i in range(m.npair)]
    return [i for i, (a, b) in enumerate(names) if "palm" in a and b == "object_geom"]


def test_grip_torsion_makes_the_palm_pairs_condim_4_and_is_recorded(small_spec_data):
    sim = build(parse_spec(_with(small_spec_data, grip_torsion_m=0.08)))
    m = sim.mj_model
    grip = _palm_object_pairs(m)
    assert len(grip) == 2
    assert all(m.pair_dim[i] == 4 and m.pair_friction[i, 2] == pytest.approx(0.08) for i in grip)
    others = [i for i in range(m.npair) if i not in grip]
    assert all(m.pair_dim[i] == 3 for i in others)
    st = sim.settings
    assert (st["grip_torsion_m"], st["grip_condim"]) == (0.08, 4)
    assert st["root_velocity_target"] is False
    default = build(parse_spec(small_spec_data))
    assert all(default.mj_model.pair_dim[i] == 3 for i in range(default.mj_model.npair))
    assert default.settings["grip_condim"] == 3
    with pytest.raises(ValueError, match="grip_torsion_m"):
        parse_spec(_with(small_spec_data, grip_torsion_m=0.5))


def _box_on_table(condim: int) -> mujoco.MjModel:
    """A 15 kg 0.3 m box on a table, one explicit pair (torsion 0.08 m), the default physics."""
    s = mujoco.MjSpec()
    s.option.timestep = 1 / 240
    s.option.iterations = s.option.ls_iterations = 20
    s.option.cone, s.option.impratio = mujoco.mjtCone.mjCONE_ELLIPTIC, 2.0
    s.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    box = mujoco.mjtGeom.mjGEOM_BOX
    s.worldbody.add_geom(name="table", type=box, pos=(0, 0, 0.2), size=(0.25, 0.3, 0.2))
    b = s.worldbody.add_body(name="box", pos=(0.0, 0.0, 0.4 + 0.15 - 0.0005))
    b.add_freejoint()
    b.add_geom(name="obj", type=box, size=(0.15, 0.16, 0.15), mass=15.0)
    s.add_pair(geomname1="obj", geomname2="table", condim=condim,
               friction=[0.9, 0.9, 0.08, 1e-4, 1e-4])  # fmt: skip
    m = s.compile()
    m.geom_contype[:] = 0
    m.geom_conaffinity[:] = 0
    return m


def test_torsional_friction_holds_a_twist_in_mjx_as_in_c():
    # a 30 N·m twist for 0.25 s: with condim 3 only the 4 contact points' spread resists it and
    # the box turns ~8 deg; condim 4's torsional friction holds it (measured 0.06 deg); MJX
    # (elliptic, condim 4) agrees with MuJoCo C
    import jax
    from mujoco import mjx

    def twist(condim: int) -> tuple[float, float]:
        m = _box_on_table(condim)
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        mx, dx = mjx.put_model(m), mjx.put_data(m, d)
        step = jax.jit(
            lambda dx_: mjx.step(mx, dx_.replace(qfrc_applied=dx_.qfrc_applied.at[5].set(30.0)))
        )
        for _ in range(60):
            d.qfrc_applied[5] = 30.0
            mujoco.mj_step(m, d)
            dx = step(dx)
        yaw = lambda q: float(np.degrees(2 * np.arctan2(q[6], q[3])))  # noqa: E731
        return yaw(d.qpos), yaw(np.asarray(dx.qpos))

    (c3, j3), (c4, j4) = twist(3), twist(4)
    assert c3 > 3.0 and j3 > 3.0, (c3, j3)
    assert abs(c4) < 0.5, c4
    assert abs(j4 - c4) < 0.01, (c4, j4)


def test_root_velocity_is_the_draft_step_in_qvel_frames():
    import jax.numpy as jnp

    from core.execute.rollout import root_velocity

    dt, yaw = 1.0 / 30.0, 0.1
    q0 = np.array([0.0, 0.0, 0.9, 1.0, 0.0, 0.0, 0.0])
    q1 = np.array([0.02, -0.01, 0.9, np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    # yaw rate 3 rad/s, as the root PD's error measures rotation: 2 sin(θ/2) (≈ θ)
    want = np.array([0.6, -0.3, 0.0, 0.0, 0.0, 2.0 * np.sin(yaw / 2) / dt])
    np.testing.assert_allclose(root_velocity(q0, q1, dt, np), want, atol=1e-9)
    got = root_velocity(jnp.asarray(q0, jnp.float32), jnp.asarray(q1, jnp.float32), dt)
    np.testing.assert_allclose(np.asarray(got), want, atol=1e-5)


def test_root_pd_is_the_same_law_in_mjx_and_c(sim_small):
    # the MJX law (core.execute.rollout.root_pd) and the C reference's, on one state, with and
    # without the velocity target
    import jax.numpy as jnp

    from core.execute import c_reference, layout
    from core.execute.rollout import root_pd

    sa = layout.make_sim_arrays(sim_small)
    g = c_reference.Gains.from_sim_arrays(sa)
    d = mujoco.MjData(sim_small.mj_model)
    d.qpos[:] = sim_small.qpos_stand
    d.qvel[:6] = (0.3, -0.1, 0.05, 0.2, -0.4, 0.1)
    root_hat = np.asarray(sim_small.qpos_stand[:7], float) + np.array([0.03, 0, 0, 0, 0, 0, 0])
    vel = np.array([0.4, 0.0, 0.0, 0.0, 0.0, 0.5])

    class _D:  # the two fields root_pd reads, as MJX arrays
        qpos = jnp.asarray(d.qpos, jnp.float32)
        qvel = jnp.asarray(d.qvel, jnp.float32)

    for v in (None, vel):
        c = c_reference.root_pd(g, d, root_hat, v)
        j = root_pd(sa, _D, jnp.asarray(root_hat, jnp.float32),
                            None if v is None else jnp.asarray(v, jnp.float32))  # fmt: skip
        np.testing.assert_allclose(np.asarray(j), c, rtol=1e-4, atol=1e-3)
    moved = c_reference.root_pd(g, d, root_hat, vel) - c_reference.root_pd(g, d, root_hat)
    np.testing.assert_allclose(moved, np.asarray(sa.root_kd) * vel, rtol=1e-5)


def test_the_velocity_target_lets_a_moving_root_follow(small_spec_data):
    # the draft root glides 3 cm forward over 20 frames on planted feet: damped toward rest, the
    # residual PD spends its force holding the pelvis back; damped toward the draft's velocity
    # it pushes forward and the pelvis lags less (measured: 1.8 vs 1.3 cm, 6 vs 28 N)
    from core.execute.c_reference import Gains, rollout_c
    from core.execute.layout import make_layout

    def run(target: bool):
        sim = build(parse_spec(_with(small_spec_data, root_velocity_target=target)))
        g = Gains.from_sim(sim)
        assert g.root_velocity_target is target
        assert make_layout(sim).root_velocity_target is target  # the MJX law's static switch
        steps = 20
        q = np.repeat(np.asarray(sim.qpos_stand, float)[None], steps + 1, 0)
        q[:, 0] += np.linspace(0.0, 0.03, steps + 1)
        out = rollout_c(sim.mj_model, g, np.asarray(sim.hinge_qpos_adr), q,
                        np.zeros(sim.mj_model.nv), np.zeros((steps, sim.mj_model.nu)),
                        sim.spec.execution.substeps)  # fmt: skip
        assert np.isfinite(out["qpos"]).all()
        return float(q[-1, 0] - out["qpos"][-1, 0]), float(out["tau"][:, 29].mean())

    (lag_off, fx_off), (lag_on, fx_on) = run(False), run(True)
    assert lag_on < lag_off - 0.003, (lag_off, lag_on)
    assert fx_on > fx_off + 10.0, (fx_off, fx_on)


@pytest.mark.slow
def test_the_firm_grip_nominal_succeeds_in_mujoco_c(nominal_path):
    # the headline of session 8, on the product's law without optimisation: the draft, its
    # inverse-dynamics feed-forward and the PD/residual law, executed in MuJoCo C. It holds the
    # box 5 cm / 10 deg at the goal for 20 frames with no fall; the same law with condim-3 palm
    # contacts (no torsional friction) lets the box turn in the hands and does not succeed.
    import jax

    from core.draft import make_draft
    from core.execute.c_reference import Gains, rollout_c
    from core.execute.init_ff import inverse_dynamics_ff
    from core.execute.layout import make_draft_arrays, make_layout, make_sim_arrays, stand_data
    from core.metrics import default_outcome_config, goal_reached_frame
    from core.spec import load_spec

    spec = load_spec(nominal_path.parent / EXAMPLE)
    sim = build(spec)
    draft = make_draft(sim)
    ds = stand_data(sim)
    lay, sa = make_layout(sim, ds), make_sim_arrays(sim, ds)
    da = make_draft_arrays(sim, lay, draft)
    _, hinge, root = jax.jit(lambda s, a: inverse_dynamics_ff(lay, s, a, spec.execution.dt_s))(
        sa, da
    )
    tl, rl = np.asarray(sim.torque_limit), np.asarray(sim.residual_limit)
    tau_ff = np.concatenate(
        [np.clip(np.asarray(hinge, float), -tl, tl), np.clip(np.asarray(root, float), -rl, rl)], 1
    )
    cfg = default_outcome_config()
    oa = sim.object_qpos_adr

    def execute(m):
        out = rollout_c(m, Gains.from_sim(sim), np.asarray(sim.hinge_qpos_adr),
                        np.asarray(draft.qpos, float), np.asarray(draft.qvel[0], float), tau_ff,
                        spec.execution.substeps)  # fmt: skip
        q = out["qpos"]
        assert np.isfinite(q).all()
        pelvis_drop = np.asarray(draft.qpos)[:, 2] - q[:, 2]
        reached = goal_reached_frame(q[:, oa : oa + 7], np.asarray(draft.goal_pos),
                                     np.asarray(draft.goal_quat), cfg)  # fmt: skip
        return reached, float(pelvis_drop.max()), out

    reached, drop, out = execute(sim.mj_model)
    assert reached is not None, "no success"
    assert drop < cfg.fall_pelvis_drop_m, drop

    # the spec's solver caps converge (session 18: 8 Newton / 20 line-search iterations): 50 of
    # each give the same rollout within millimetres (measured 1.5 mm), while a line search cut to
    # 12 loses the grip (measured 1.3 m off), so this comparison sees an unconverged solve
    def capped(newton: int, line_search: int) -> np.ndarray:
        m = copy.copy(sim.mj_model)
        m.opt.iterations, m.opt.ls_iterations = newton, line_search
        return execute(m)[2]["qpos"]

    assert (sim.mj_model.opt.iterations, sim.mj_model.opt.ls_iterations) == (8, 20)
    assert np.abs(capped(50, 50) - out["qpos"]).max() < 0.005
    assert np.abs(capped(8, 12) - out["qpos"]).max() > 0.1
    res_bw = np.abs(out["tau"][:, 29:]).max(axis=1) / (sim.body_mass_kg * 9.81)
    assert res_bw.max() <= spec.execution.residual_bound_bw + 1e-9
    pivot = copy.copy(sim.mj_model)
    for i in _palm_object_pairs(pivot):
        pivot.pair_dim[i] = 3
    reached3, _, _ = execute(pivot)
    assert reached3 is None, reached3
