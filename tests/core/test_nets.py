"""Module B networks: bounds, budgets, PD inertia, exact inverse dynamics, distillation,
ablation switches and weight files (core.nets)."""

from __future__ import annotations

import dataclasses
import functools
import json
import threading

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from core.nets import (
    BSNN,
    METHODS,
    AnalyticPrior,
    LagBioPN,
    NetConfig,
    NetDims,
    StepInputs,
    Switches,
    constant_schedule,
    dataset_dist_loss,
    distill,
    init,
    load_controller,
    load_prior,
    make_feature,
    prior_filename,
    regularisers,
    save_controller,
    save_prior,
    schedule_loss,
    step,
    teacher_from_rollout,
    trainable_filter,
)
from core.nets.adapter import execute_controller, prior_context
from core.nets.lagbiopn import christoffel_cqd

DIMS = NetDims(n_q=5, n_act=5, n_gates=4, n_ctx=2, n_prior=3, n_prior_ctx=1)
CONST_W = (4.0, 2.0, 1.0, 1.0, 1.0, 1.0)
CFG = NetConfig(width=16, depth=1, d_h=8, w_tot=3.0, const_weights=CONST_W)
LIMITS_NM = jnp.array([10.0, 20.0, 50.0, 100.0, 200.0])
H = 6


def _normal(rng, shape, scale: float = 1.0, dtype=np.float32):
    """Host-side N(0, scale²) samples (numpy: no per-shape XLA compiles in the tests)."""
    return jnp.asarray((scale * rng.standard_normal(shape)).astype(dtype))


def _inputs(seed: int, dims: NetDims, scale: float = 1.0, lead: tuple[int, ...] = ()) -> StepInputs:
    """Random StepInputs (entries ~ N(0, scale²)), optionally with leading axes."""
    shapes = dict(
        q=dims.n_q,
        qdot=dims.n_q,
        object_pose=7,
        gates_chi=dims.n_gates,
        scene_context=dims.n_ctx,
        draft_q=dims.n_q,
        draft_qdot=dims.n_q,
        bio_q=dims.n_prior,
        bio_qdot=dims.n_prior,
        bio_qddot=dims.n_prior,
        bio_ctx=dims.n_prior_ctx,
    )
    rng = np.random.default_rng(seed)
    return StepInputs(**{name: _normal(rng, (*lead, n), scale) for name, n in shapes.items()})


def _perturb(tree, seed: int, scale: float):
    """Add N(0, scale²) noise to every float leaf, so zero-initialised heads do something."""
    rng = np.random.default_rng(seed)
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    new = [
        jnp.asarray(np.asarray(x) + _normal(rng, x.shape, scale, x.dtype))
        if eqx.is_inexact_array(x)
        else x
        for x in leaves
    ]
    return jax.tree_util.tree_unflatten(treedef, new)


@eqx.filter_jit
def _vcall(fn, *xs):
    """jit(vmap(fn)) over the leading axis of xs (fn: a module, bound method or closure)."""
    return jax.vmap(fn)(*xs)


def _same(a, b) -> bool:
    """Same structure and bit-identical leaves."""
    return bool(eqx.tree_equal(a, b))


@functools.cache
def _base_ctrl():
    """One initialised bundle per session (init is eager and slow on the shared CPU)."""
    limits = np.asarray(LIMITS_NM)
    return eqx.filter_jit(lambda key: init(key, DIMS, CFG, torque_limit_nm=limits))(
        jax.random.PRNGKey(0)
    )


@functools.cache
def _ctrl(switches: Switches = Switches(), perturb: float = 0.0):
    """The session's bundle with other switches and, optionally, every weight perturbed
    (ε_τ kept at 0.1·limit)."""
    c = _base_ctrl().with_switches(switches)
    if perturb:
        eps = c.pcrnn.eps_tau
        c = _perturb(c, 7, perturb)
        c = eqx.tree_at(lambda m: m.pcrnn.eps_tau, c, eps)
    return c


@eqx.filter_jit
def _rollout(ctrl, inputs):
    """Scan `step` over k = 0..H−1 from h_0 (how the execution loop will use it)."""

    def body(h, inp):
        out = step(ctrl, h, inp)
        return out.h_next, out

    _, outs = jax.lax.scan(body, ctrl.initial_memory(), inputs)
    return outs


def test_init_outputs_are_the_neutral_ones():
    outs = _rollout(_ctrl(), _inputs(1, DIMS, 3.0, (H,)))
    assert np.all(np.asarray(outs.delta_tau) == 0.0)
    np.testing.assert_allclose(outs.alpha_d, 1.0, atol=1e-6)
    # BSNN starts at the constant schedule: π = (4, 2, 1, 1, 1, 1)/10, w = 3·π.
    np.testing.assert_allclose(outs.pi, np.tile([0.4, 0.2, 0.1, 0.1, 0.1, 0.1], (H, 1)), atol=1e-6)
    np.testing.assert_allclose(outs.bio.lambda_bio, 0.5 * CFG.lambda_max, atol=1e-6)


def test_init_leaves_are_not_weakly_typed():
    # A weak-typed leaf turns strong after the first optimiser update, which would make the
    # execution loop's jitted BPTT graph recompile once (minutes on this CPU).
    weak = [
        x.shape for x in jax.tree_util.tree_leaves(_base_ctrl()) if eqx.is_array(x) and x.weak_type
    ]
    assert weak == []


def test_pcrnn_bounds_for_large_inputs():
    ctrl = _ctrl(perturb=3.0)
    zt = _normal(np.random.default_rng(2), (512, ctrl.zt_dim), 1e4)
    dtau, alpha = _vcall(ctrl.pcrnn, zt)
    eps = 0.1 * np.asarray(LIMITS_NM)  # ε_τ = eps_tau_frac · limit = 1, 2, 5, 10, 20 N·m
    assert np.all(np.abs(dtau) <= eps) and np.all(np.isfinite(dtau))
    assert np.all(alpha >= CFG.alpha_min) and np.all(alpha <= CFG.alpha_max)
    assert np.max(np.abs(dtau) / eps) > 0.9  # the bound is reached, not trivially satisfied
    assert np.ptp(alpha) > 0.5


def test_bsnn_weights_nonnegative_and_on_budget():
    ctrl = _ctrl(perturb=3.0)
    zt = _normal(np.random.default_rng(3), (512, ctrl.zt_dim), 1e3)
    pi, w = _vcall(ctrl.bsnn, zt)
    assert np.all(w >= 0) and np.all(pi >= 0)
    np.testing.assert_allclose(np.sum(w, axis=1), CFG.w_tot, rtol=1e-5)
    np.testing.assert_allclose(np.sum(pi, axis=1), 1.0, rtol=1e-5)
    hot = BSNN(ctrl.bsnn.net, temperature=10.0, w_tot=CFG.w_tot)
    pi_hot, _ = _vcall(hot, zt[:8] * 1e-3)
    pi_cold, _ = _vcall(ctrl.bsnn, zt[:8] * 1e-3)
    ent = lambda p: -np.sum(p * np.log(np.maximum(p, 1e-30)), axis=1)  # noqa: E731
    assert np.all(ent(pi_hot) > ent(pi_cold))  # higher temperature, flatter schedule


def test_schedule_loss_hand_worked():
    # π_0 uniform: H = log 6 = 1.791759; π_1 = (½, ½, 0, 0, 0, 0): H = log 2 = 0.693147.
    # ‖π_1 − π_0‖² = 2·(1/3)² + 4·(1/6)² = 1/3.
    # λ_ent = 0.1, λ_sm = 3: L = −0.1·2.484907 + 3·(1/3) = 0.7515093.
    pis = jnp.array([[1 / 6] * 6, [0.5, 0.5, 0, 0, 0, 0]])
    np.testing.assert_allclose(schedule_loss(pis, 0.1, 3.0), 0.7515093, rtol=1e-6)


def test_mass_matrix_positive_definite_humanoid_size():
    with jax.enable_x64(True):
        prior = LagBioPN.init(
            jax.random.PRNGKey(4),
            29,
            2,
            10,
            32,
            2,
            eps_m=1e-2,
            inertia_scale=2.0,
            potential_scale_j=1.0,
            lambda_max=1.0,
        )
        prior = _perturb(prior, 5, 1.0)
        rng = np.random.default_rng(6)
        q = _normal(rng, (64, 29), 3.0, np.float64)
        ctx = _normal(rng, (64, 2), 1.0, np.float64)
        m = _vcall(prior.mass_matrix, q, ctx)
        np.testing.assert_allclose(m, np.swapaxes(m, 1, 2), atol=1e-12)
        eig = np.linalg.eigvalsh(np.asarray(m))
        assert eig.min() >= 1e-2 * (1 - 1e-9)  # ≥ ε_M
        assert eig.max() > 1.0  # L Lᵀ is not negligible


# ---- 2-link planar arm, angles from the horizontal x axis, gravity −y ------------------------
# Link i: mass m_i, length l_i, COM at lc_i from its joint, inertia I_i about its COM.
#   M11 = m1 lc1² + m2 (l1² + lc2² + 2 l1 lc2 cos q2) + I1 + I2
#   M12 = M21 = m2 (lc2² + l1 lc2 cos q2) + I2,   M22 = m2 lc2² + I2
#   hc = m2 l1 lc2 sin q2:  (C q̇)_1 = −hc (2 q̇1 q̇2 + q̇2²),  (C q̇)_2 = hc q̇1²
#   V = (m1 lc1 + m2 l1) g0 sin q1 + m2 lc2 g0 sin(q1 + q2)
#   g_1 = (m1 lc1 + m2 l1) g0 cos q1 + m2 lc2 g0 cos(q1 + q2),  g_2 = m2 lc2 g0 cos(q1 + q2)
ARM = dict(m1=1.3, m2=0.8, l1=0.5, lc1=0.22, lc2=0.3, i1=0.04, i2=0.02, g0=9.81)


def _arm_m(q, xp=jnp):
    a = ARM
    c2 = xp.cos(q[1])
    m11 = (
        a["m1"] * a["lc1"] ** 2
        + a["m2"] * (a["l1"] ** 2 + a["lc2"] ** 2 + 2 * a["l1"] * a["lc2"] * c2)
        + a["i1"]
        + a["i2"]
    )
    m12 = a["m2"] * (a["lc2"] ** 2 + a["l1"] * a["lc2"] * c2) + a["i2"]
    m22 = a["m2"] * a["lc2"] ** 2 + a["i2"]
    return xp.array([[m11, m12], [m12, m22]])


def _arm_v(q):
    a = ARM
    return a["g0"] * (
        (a["m1"] * a["lc1"] + a["m2"] * a["l1"]) * jnp.sin(q[0])
        + a["m2"] * a["lc2"] * jnp.sin(q[0] + q[1])
    )


def _arm_tau(q, qd, qdd, xp=jnp):
    """Closed-form inverse dynamics M q̈ + C q̇ + g of the arm above."""
    a = ARM
    hc = a["m2"] * a["l1"] * a["lc2"] * xp.sin(q[1])
    cqd = xp.array([-hc * (2 * qd[0] * qd[1] + qd[1] ** 2), hc * qd[0] ** 2])
    k1 = (a["m1"] * a["lc1"] + a["m2"] * a["l1"]) * a["g0"]
    k2 = a["m2"] * a["lc2"] * a["g0"]
    g = xp.array([k1 * xp.cos(q[0]) + k2 * xp.cos(q[0] + q[1]), k2 * xp.cos(q[0] + q[1])])
    return _arm_m(q, xp) @ qdd + cqd + g


def test_two_link_closed_form_is_mujocos_inverse_dynamics():
    """The reference itself: MuJoCo C's mj_inverse on the same arm (hinges about z, links
    along +x at q = 0, gravity −y, COM inertia I_i about z) gives the closed form above."""
    import mujoco

    a = ARM
    links = ""
    for i, pos in ((1, "0 0 0"), (2, f"{a['l1']} 0 0")):
        links += (f'<body name="l{i}" pos="{pos}"><joint name="j{i}" axis="0 0 1"/>'
                  f'<inertial pos="{a[f"lc{i}"]} 0 0" mass="{a[f"m{i}"]}"'
                  f' diaginertia="0.03 0.03 {a[f"i{i}"]}"/>')  # fmt: skip
    xml = (f'<mujoco><option gravity="0 -{a["g0"]} 0"/><worldbody>{links}</body></body>'
           "</worldbody></mujoco>")  # fmt: skip
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(20)
    for _ in range(10):
        d.qpos[:], d.qvel[:], d.qacc[:] = (
            rng.uniform(-3, 3, 2),
            rng.normal(size=2),
            2 * rng.normal(size=2),
        )
        mujoco.mj_inverse(m, d)
        want = _arm_tau(d.qpos.copy(), d.qvel.copy(), d.qacc.copy(), xp=np)
        np.testing.assert_allclose(d.qfrc_inverse, want, rtol=1e-10, atol=1e-10)


def _arm_states(seed: int, n: int, dtype=np.float32):
    rng = np.random.default_rng(seed)
    q = jnp.asarray(rng.uniform(-np.pi, np.pi, (n, 2)).astype(dtype))
    return q, _normal(rng, (n, 2), 1.0, dtype), _normal(rng, (n, 2), 2.0, dtype)


def test_tau_bio_equals_two_link_inverse_dynamics():
    with jax.enable_x64(True):
        eps = 1e-3
        chol = lambda q: jnp.linalg.cholesky(_arm_m(q) - eps * jnp.eye(2))  # noqa: E731
        prior = AnalyticPrior(chol, _arm_v, eps_m=eps)
        q, qd, qdd = _arm_states(9, 32, np.float64)
        tau = _vcall(prior.tau_bio, q, qd, qdd)
        want = _vcall(_arm_tau, q, qd, qdd)
        assert float(jnp.max(jnp.abs(want))) > 5.0  # non-trivial torques
        np.testing.assert_allclose(tau, want, rtol=1e-10, atol=1e-10)


def test_christoffel_shortcut_matches_triple_sum():
    with jax.enable_x64(True):
        prior = LagBioPN.init(
            jax.random.PRNGKey(10),
            4,
            0,
            3,
            16,
            2,
            eps_m=1e-2,
            inertia_scale=1.0,
            potential_scale_j=1.0,
            lambda_max=1.0,
        )
        rng = np.random.default_rng(11)
        q, qd = _normal(rng, (4,), 1.0, np.float64), _normal(rng, (4,), 1.0, np.float64)
        both = eqx.filter_jit(
            lambda p, q, qd: (
                p.terms(q, qd, jnp.zeros(4))[1],
                christoffel_cqd(p.mass_matrix, q, qd),
            )
        )
        parts, ref = both(prior, q, qd)
        assert float(jnp.max(jnp.abs(ref))) > 1e-3
        np.testing.assert_allclose(parts["cqd"], ref, rtol=1e-9, atol=1e-12)


def test_distillation_lowers_dist_loss_on_toy_teacher():
    q, qd, qdd = _arm_states(13, 512)
    tau = _vcall(_arm_tau, q, qd, qdd)  # teacher: the true arm's inverse dynamics
    prior = LagBioPN.init(
        jax.random.PRNGKey(14),
        2,
        0,
        3,
        32,
        2,
        eps_m=1e-3,
        inertia_scale=1.0,
        potential_scale_j=5.0,
        lambda_max=1.0,
    )
    loss = eqx.filter_jit(dataset_dist_loss)
    before = float(loss(prior, q, qd, qdd, tau))
    fitted = distill(prior, q, qd, qdd, tau, 400, jax.random.PRNGKey(15), lr=3e-3, batch_size=128)
    after = float(loss(fitted, q, qd, qdd, tau))
    assert after < 0.1 * before, (before, after)
    assert _same(fitted.gate, prior.gate)  # distillation trains ψ only


@eqx.filter_jit
def test_teacher_from_rollout_exact_on_constant_acceleration():
    # q(t) = q0 + v0 t + ½ a t²  ->  q̇(t) = v0 + a t, so (q̇_{k+1} − q̇_k)/Δt = a exactly.
    dt, a = 0.05, np.array([2.0, -3.0])
    t = dt * np.arange(11)[:, None]
    q, qd = 0.1 + 0.5 * t + 0.5 * a * t**2, 0.5 + a * t
    tq, tqd, tqdd, ttau = teacher_from_rollout(q, qd, np.ones((10, 2)), dt)
    assert tq.shape == tqd.shape == tqdd.shape == ttau.shape == (10, 2)
    np.testing.assert_allclose(tqdd, np.tile(a, (10, 1)), rtol=1e-9)
    with pytest.raises(ValueError, match="expected"):
        teacher_from_rollout(q, qd, np.ones((11, 2)), dt)


@eqx.filter_jit
def _rollout_and_opt_step(ctrl, inputs):
    """The H-step rollout, its regularisers, and one masked AdamW step on a loss using every
    output (weight decay on, so a leaf left in the optimiser would move even at zero grad)."""
    params, static = eqx.partition(ctrl, trainable_filter(ctrl))

    def loss(p, inputs):
        c = eqx.combine(p, static)
        outs = _rollout(c, inputs)
        reg = regularisers(c, outs, outs.delta_tau[:, :3] + 1.0, inputs.bio_qdot)
        total = (
            jnp.sum(outs.delta_tau**2)
            + jnp.sum(outs.alpha_d)
            + jnp.sum(outs.weights[:, 0])
            + jnp.sum(outs.h_next**2)
            + reg["sch"]
            + reg["bio"]
            + reg["lambda"]
        )
        return total, (outs, reg)

    (grads, d_inputs), (outs, reg) = jax.grad(loss, argnums=(0, 1), has_aux=True)(params, inputs)
    opt = optax.adamw(1e-2, weight_decay=0.1)
    updates, _ = opt.update(grads, opt.init(params), params)
    return outs, reg, eqx.combine(eqx.apply_updates(params, updates), static), d_inputs


@pytest.mark.parametrize("method", METHODS)
def test_switch_disables_part_and_its_parameters(method):
    sw = Switches.for_method(method)
    ctrl = _ctrl(sw, perturb=1.0)
    inputs = _inputs(16, DIMS, 2.0, (H,))
    outs, reg, new, d_inputs = _rollout_and_opt_step(ctrl, inputs)
    _, w_c = constant_schedule(CONST_W, CFG.w_tot)
    # Each part: off -> neutral outputs exactly; on -> the outputs really move.
    assert (np.all(np.asarray(outs.delta_tau) == 0) and np.all(np.asarray(outs.alpha_d) == 1)) == (
        not sw.pcrnn
    )
    assert np.allclose(outs.weights, np.tile(w_c, (H, 1)), atol=1e-7) == (not sw.bsnn)
    assert (float(reg["sch"]) == 0.0) == (not sw.bsnn)
    assert (
        np.all(np.asarray(outs.bio.tau_bio) == 0)
        and float(reg["bio"]) == 0.0
        and float(reg["lambda"]) == 0.0
    ) == (not sw.lagbiopn)
    assert np.all(np.asarray(outs.h_next) == 0) == (not sw.limn)
    # Finite values, and finite gradients into the state (what BPTT passes back to physics).
    for v in jax.tree_util.tree_leaves((outs, reg, d_inputs)):
        assert np.all(np.isfinite(v))
    assert float(jnp.max(jnp.abs(d_inputs.q))) > 0

    parts = {
        "pcrnn": lambda c: c.pcrnn.net,
        "bsnn": lambda c: c.bsnn.net,
        "lagbiopn": lambda c: c.prior.gate,
        "limn": lambda c: c.limn,
    }
    for name, where in parts.items():
        same = _same(where(new), where(ctrl))
        assert same == (not getattr(sw, name)), name
    # ψ (frozen prior) and ε_τ are never optimised.
    assert _same(
        (new.prior.l_net, new.prior.v_net, new.pcrnn.eps_tau),
        (ctrl.prior.l_net, ctrl.prior.v_net, ctrl.pcrnn.eps_tau),
    )


def test_batch_vmap_equals_single_examples():
    ctrl = _ctrl(perturb=0.5)
    inputs = _inputs(17, DIMS, 1.0, (3,))
    h = jnp.zeros((3, CFG.d_h))
    batched = eqx.filter_jit(jax.vmap(step, in_axes=(None, 0, 0)))(ctrl, h, inputs)
    one = eqx.filter_jit(step)(ctrl, h[1], jax.tree_util.tree_map(lambda x: x[1], inputs))
    for a, b in zip(
        jax.tree_util.tree_leaves(batched), jax.tree_util.tree_leaves(one), strict=True
    ):
        np.testing.assert_allclose(a[1], b, rtol=1e-5, atol=1e-6)


def test_limn_memory_bounded_and_reset():
    ctrl = _ctrl(perturb=1.0)
    z = _normal(np.random.default_rng(18), (200, DIMS.z_dim), 1e3)

    def body(h, zk):
        h2 = ctrl.limn(h, zk)
        return h2, h2

    _, hs = jax.lax.scan(body, ctrl.initial_memory(), z)
    bound = np.abs(np.asarray(ctrl.limn.attractor))  # convex combination of h_0 = 0 and A
    assert np.all(np.abs(hs) <= bound + 1e-6)
    assert np.max(np.abs(hs)) > 0.1 * bound.max()
    assert np.all(np.asarray(ctrl.initial_memory()) == 0)


def test_feature_shape_bounds_and_errors():
    inp = _inputs(19, DIMS, 1e6)
    args = (
        inp.q,
        inp.qdot,
        inp.object_pose,
        inp.gates_chi,
        inp.scene_context,
        inp.draft_q,
        inp.draft_qdot,
    )
    z = make_feature(*args)
    assert z.shape == (DIMS.z_dim,) and np.all(np.abs(z) <= 5.0)
    # q and −q are one rotation: the feature sees the same quaternion.
    flip = inp.object_pose.at[3:].multiply(-1.0)
    z_flip = make_feature(args[0], args[1], flip, *args[3:])
    np.testing.assert_allclose(z, z_flip, atol=1e-6)
    with pytest.raises(ValueError, match="object_pose has shape"):
        make_feature(args[0], args[1], jnp.zeros(6), *args[3:])
    bad = StepInputs(**{**vars(inp), "bio_q": jnp.zeros(DIMS.n_prior + 1)})
    with pytest.raises(ValueError, match=r"inputs\.bio_q has shape"):
        step(_base_ctrl(), jnp.zeros(CFG.d_h), bad)


def test_switches_from_method_and_spec():
    from core.spec import ModuleSwitches

    assert Switches.for_method("exechoi") == Switches()
    assert Switches.for_method("no-limn") == Switches(limn=False)
    assert Switches.from_spec(ModuleSwitches(bsnn=False)) == Switches.for_method("no-bsnn")


def test_config_rejects_bad_values_naming_field():
    with pytest.raises(ValueError, match=r"config\.alpha_min"):
        NetConfig(alpha_min=1.2)
    with pytest.raises(ValueError, match=r"config\.tau_min_s"):
        NetConfig(dt_s=0.05, tau_min_s=0.01)
    with pytest.raises(ValueError, match=r"config\.const_weights"):
        NetConfig(const_weights=(1.0, 2.0))
    with pytest.raises(ValueError, match=r"config\.net_dtype"):
        NetConfig(net_dtype="float16")
    with pytest.raises(ValueError, match="method"):
        Switches.for_method("no-everything")
    with pytest.raises(ValueError, match="torque_limit_nm"):
        init(jax.random.PRNGKey(0), DIMS, CFG, torque_limit_nm=jnp.ones(3))


def test_serialise_round_trip(tmp_path):
    ctrl = _ctrl(Switches.for_method("no-bsnn"), perturb=0.5)
    # A distilled prior may be sized differently from the other nets (width 8, depth 1).
    small = dict(eps_m=1e-2, inertia_scale=1.0, potential_scale_j=1.0, lambda_max=1.0)
    prior = LagBioPN.init(jax.random.PRNGKey(21), 3, 1, ctrl.zt_dim, 8, 1, **small)
    ctrl = ctrl.with_prior(prior)
    with pytest.raises(ValueError, match="with_prior"):
        ctrl.with_prior(LagBioPN.init(jax.random.PRNGKey(21), 4, 1, ctrl.zt_dim, 8, 1, **small))
    spec_hash = "ab12" * 16
    path = save_controller(tmp_path / "ctrl.eqx", ctrl, spec_hash)
    back = load_controller(path, expected_spec_hash=spec_hash)
    assert _same(back, ctrl) and back.switches == ctrl.switches
    with pytest.raises(ValueError, match="spec_hash"):
        load_controller(path, expected_spec_hash="00" * 32)

    ppath = save_prior(tmp_path, ctrl.prior, spec_hash, meta={"teacher": "toy"})
    assert ppath.name == prior_filename(spec_hash) == f"lagbiopn-v1-{spec_hash[:16]}.eqx"
    prior = load_prior(ppath, expected_spec_hash=spec_hash)
    assert _same(prior, ctrl.prior)
    with pytest.raises(ValueError, match="spec_hash"):
        load_prior(ppath, expected_spec_hash="ff" * 32)
    # the files are renamed into place whole: no temporaries are left, and a reader that
    # polls while writers rewrite the same prior (workers sharing one cache) reads it whole
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["ctrl.eqx", "ctrl.json", ppath.name, ppath.with_suffix(".json").name]
    )
    errors: list[BaseException] = []
    stop = threading.Event()

    def read_loop():
        while not stop.is_set():
            try:
                assert _same(load_prior(ppath, expected_spec_hash=spec_hash), ctrl.prior)
            except BaseException as exc:  # collected and asserted below
                errors.append(exc)
                return

    reader = threading.Thread(target=read_loop)
    reader.start()
    for _ in range(30):
        save_prior(tmp_path, ctrl.prior, spec_hash, meta={"teacher": "toy"})
    stop.set()
    reader.join()
    assert not errors, errors[:1]
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    header = json.loads(ppath.with_suffix(".json").read_text())
    ppath.with_suffix(".json").write_text(json.dumps({**header, "format_version": 99}))
    with pytest.raises(ValueError, match="format_version"):
        load_prior(ppath)


def test_adapter_humanoid_shapes_and_prior_context():
    # Pitch 90° about y: R_y = [[0,0,1],[0,1,0],[−1,0,0]], so R_yᵀ (0, 0, −1) = (1, 0, 0);
    # palms gated (1, ½) with load ratio 0.2 -> (0.2, 0.1).
    half = np.pi / 4
    ctx = prior_context(jnp.array([np.cos(half), 0.0, np.sin(half), 0.0]),
                        jnp.array([0.0, 0.0, 1.0, 0.5]), 0.2)  # fmt: skip
    np.testing.assert_allclose(ctx, [1.0, 0.0, 0.0, 0.2, 0.1], atol=1e-6)

    dims = NetDims(n_q=29, n_act=29, n_gates=4, n_ctx=4, n_prior=29, n_prior_ctx=5)
    limits = np.full(29, 100.0)
    make = eqx.filter_jit(lambda k: init(k, dims, NetConfig(width=16, depth=1),
                                         torque_limit_nm=limits))  # fmt: skip
    ctrl = _perturb(make(jax.random.PRNGKey(22)), 23, 0.3)
    fn, params, state0 = execute_controller(ctrl, nu=35, scene_context=jnp.zeros(4))
    rng = np.random.default_rng(24)
    obs = {
        k: _normal(rng, (n,))
        for k, n in (("q", 29), ("qd", 29), ("q_hat", 29), ("gates", 4), ("root", 7), ("object", 7))
    }
    dtau, alpha, state1 = eqx.filter_jit(fn)(params, state0, obs)
    assert dtau.shape == (35,) and alpha.shape == (29,) and state1.h.shape == (16,)
    assert np.all(np.asarray(dtau[29:]) == 0)  # no PCRNN residual on the root's 6 dofs
    np.testing.assert_allclose(dtau[:29], state1.last.delta_tau, atol=0)
    assert np.all(np.abs(dtau[:29]) <= 0.1 * limits) and float(jnp.max(jnp.abs(dtau))) > 0
    assert np.all(np.isfinite(state1.last.bio.tau_bio)) and state1.last.bio.tau_bio.shape == (29,)


# ---- mixed precision (spec execution.precision: mixed -> NetConfig.net_dtype bfloat16) -------


def _mixed(ctrl):
    """The same parameters with PCRNN's and BSNN's MLPs computing in bfloat16."""
    return dataclasses.replace(ctrl, config=ctrl.config.replace(net_dtype="bfloat16"))


def test_mixed_precision_keeps_bounds_init_and_float32_outputs():
    inputs = _inputs(11, DIMS, 3.0, (H,))
    init_outs = _rollout(_mixed(_ctrl()), inputs)
    # a zero last layer still gives exactly its float32 bias: Δτ = 0, α_d = 1, the constants
    assert np.all(np.asarray(init_outs.delta_tau) == 0.0)
    np.testing.assert_allclose(init_outs.pi, np.tile(np.array(CONST_W) / 10.0, (H, 1)), atol=1e-6)
    f32, bf16 = _rollout(_ctrl(perturb=0.3), inputs), _rollout(_mixed(_ctrl(perturb=0.3)), inputs)
    for name in ("delta_tau", "alpha_d", "pi", "weights"):
        a, b = np.asarray(getattr(f32, name)), np.asarray(getattr(bf16, name))
        assert b.dtype == np.float32, name
        scale = np.max(np.abs(a))
        # bfloat16 keeps 8 bits of mantissa: close to float32, but really computed in bf16
        assert np.max(np.abs(a - b)) <= 0.03 * scale, name
        assert np.max(np.abs(a - b)) > 0.0, name
    big = _mixed(_ctrl(perturb=3.0))
    zt = _normal(np.random.default_rng(12), (256, big.zt_dim), 1e4)
    dtau, alpha = _vcall(lambda z: big.pcrnn(z, "bfloat16"), zt)
    assert np.all(np.abs(dtau) <= 0.1 * np.asarray(LIMITS_NM))
    assert np.all(alpha >= CFG.alpha_min) and np.all(alpha <= CFG.alpha_max)
    pi_b, w = _vcall(lambda z: big.bsnn(z, "bfloat16"), zt)
    assert np.all(pi_b >= 0)
    np.testing.assert_allclose(np.sum(w, axis=1), CFG.w_tot, rtol=1e-5)


def test_mixed_precision_gradients_are_float32_and_finite():
    ctrl = _mixed(_ctrl(perturb=0.3))
    params, static = eqx.partition(ctrl, trainable_filter(ctrl))
    inputs = _inputs(13, DIMS, 1.0, (H,))

    def loss(p):
        outs = _rollout(eqx.combine(p, static), inputs)
        return jnp.sum(outs.delta_tau**2) + jnp.sum(outs.alpha_d) + jnp.sum(outs.weights[:, 0])

    g = jax.grad(loss)(params)
    leaves = [x for x in jax.tree_util.tree_leaves(g) if eqx.is_array(x)]
    assert leaves and all(x.dtype == jnp.float32 for x in leaves)
    assert all(np.all(np.isfinite(np.asarray(x))) for x in leaves)
    assert max(float(jnp.max(jnp.abs(x))) for x in leaves) > 0.0
