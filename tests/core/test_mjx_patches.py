"""core.mjx_patches: each patch is in place, fixes what it claims, and is needed."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx
from mujoco.mjx._src import collision_convex, solver

import core.model  # noqa: F401  (applies the patches)
from core import mjx_patches

H_STEPS = 30


def test_patches_applied_to_pinned_version():
    assert collision_convex._closest_segment_point_plane is mjx_patches.closest_segment_point_plane
    assert solver.solve is mjx_patches.solve
    assert mjx_patches._mjx_version() == mjx_patches.PINNED_MJX_VERSION
    # the originals we replaced are the ones we read (source fingerprints)
    assert mjx_patches.upstream_fingerprints() == mjx_patches._UPSTREAM_SHA


def _segment_grad(fn, denom: float):
    # segment a-b almost parallel to the plane z = 0.5 (b - a has z-component `denom`):
    # t = (0.5 - 0) / denom is far outside [0, 1] and is clipped to 1.
    def f(bz):
        a = jnp.zeros(3, jnp.float32)
        b = jnp.array([1.0, 0.0, 0.0], jnp.float32).at[2].set(bz)
        p0 = jnp.array([0.0, 0.0, 0.5], jnp.float32)
        n = jnp.array([0.0, 0.0, 1.0], jnp.float32)
        return jnp.sum(fn(a, b, p0, n))

    return jax.grad(f)(jnp.float32(denom))


def test_segment_plane_guard_removes_nan():
    # float32: d t / d denom = -0.5 / denom^2 overflows to inf for denom = 1e-20; times the
    # clip's zero cotangent that is 0 * inf = NaN upstream.
    assert np.isnan(_segment_grad(mjx_patches._ORIG_CSPP, 1e-20))
    assert np.isfinite(_segment_grad(mjx_patches.closest_segment_point_plane, 1e-20))
    # forward values agree away from the degenerate case
    a, b = jnp.zeros(3), jnp.array([1.0, 0.0, 1.0])
    p0, n = jnp.array([0.0, 0.0, 0.25]), jnp.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(
        mjx_patches.closest_segment_point_plane(a, b, p0, n), [0.25, 0.0, 0.25]
    )
    np.testing.assert_allclose(mjx_patches._ORIG_CSPP(a, b, p0, n), [0.25, 0.0, 0.25])


def _box_on_box(iterations: int) -> mujoco.MjModel:
    """A 15 kg 0.3 m box resting on a box table (the pitfall's configuration), Newton."""
    s = mujoco.MjSpec()
    s.option.timestep = 1 / 60
    s.option.iterations = iterations
    s.option.ls_iterations = 8
    s.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    s.worldbody.add_geom(
        name="table", type=mujoco.mjtGeom.mjGEOM_BOX, pos=(0, 0, 0.2), size=(0.25, 0.3, 0.2)
    )
    b = s.worldbody.add_body(name="box", pos=(0.02, 0.01, 0.4 + 0.15 - 0.0005))
    b.add_freejoint()
    b.add_geom(name="obj", type=mujoco.mjtGeom.mjGEOM_BOX, size=(0.15, 0.16, 0.15), mass=15.0)
    s.add_pair(geomname1="obj", geomname2="table", condim=3, friction=[0.9, 0.9, 0.005, 1e-4, 1e-4])
    m = s.compile()
    m.geom_contype[:] = 0
    m.geom_conaffinity[:] = 0
    return m


def _rollout_grad(m: mujoco.MjModel):
    """d(final box position) / d(per-step applied force) through H_STEPS steps."""
    mx = mjx.put_model(m)
    d0 = mjx.make_data(mx)

    def loss(force):
        def f(d, u):
            d = mjx.step(mx, d.replace(qfrc_applied=d.qfrc_applied.at[:3].set(u)))
            return d, None

        d, _ = jax.lax.scan(f, d0, force)
        return jnp.sum(d.qpos[:3] ** 2) + jnp.sum(d.qpos[3:7] * jnp.arange(4.0))

    force = jnp.zeros((H_STEPS, 3)).at[:, 0].set(20.0)  # 20 N push, below friction (132 N)
    return np.asarray(jax.jit(jax.grad(loss))(force))


@pytest.fixture(scope="module")
def box_model():
    return _box_on_box(iterations=4)


def test_grad_through_resting_box_contacts_is_finite(box_model):
    g = _rollout_grad(box_model)
    assert g.shape == (H_STEPS, 3)
    assert np.isfinite(g).all()
    assert np.abs(g).max() > 0  # the push does move the loss


def test_fixed_scan_needed_for_reverse_mode(box_model):
    mjx_patches.revert()
    try:
        with pytest.raises(ValueError, match="while_loop"):
            _rollout_grad(box_model)
    finally:
        mjx_patches.apply()
    assert solver.solve is mjx_patches.solve


@pytest.mark.slow
def test_resting_box_gradient_is_nan_without_the_guard(box_model):
    # measured: 42 of the 90 gradient entries are non-finite with the upstream function
    collision_convex._closest_segment_point_plane = mjx_patches._ORIG_CSPP
    try:
        g = _rollout_grad(box_model)
    finally:
        collision_convex._closest_segment_point_plane = mjx_patches.closest_segment_point_plane
    assert not np.isfinite(g).all()


def test_vmapped_solver_gradient_with_an_early_converged_element_is_per_element(box_model):
    """Batched BPTT (core.evaluate.batched) vmaps the patched solver. Under vmap the scan's
    lax.cond becomes a select, so the Newton body also runs on elements that have converged;
    JAX gates the cond's operands (select(pred, x, stop_gradient(x)), jax#1052), so that body's
    derivatives must not reach the gradient. Batch: a box resting on the table (contact: the
    solver iterates) and the same box 0.3 m higher (contact-free: converged before the first
    iteration, so its unbatched scan never runs the body, the vmapped one runs it 4 times)."""
    mx = mjx.put_model(box_model)
    q = np.stack([box_model.qpos0, box_model.qpos0]).astype(np.float32)
    q[1, 2] += 0.3
    d0 = mjx.make_data(mx)
    ds = jax.jit(jax.vmap(lambda qp: mjx.forward(mx, d0.replace(qpos=qp))))(jnp.asarray(q))

    def initial_gradient(d):  # the scan's stopping test before iteration 1 (mjx_patches.solve)
        warm = solver.Context.create(mx, d.replace(qacc=d.qacc_warmstart), grad=False)
        smth = solver.Context.create(mx, d.replace(qacc=d.qacc_smooth), grad=False)
        qacc = jnp.where(warm.cost < smth.cost, d.qacc_warmstart, d.qacc_smooth)
        ctx = solver.Context.create(mx, d.replace(qacc=qacc))
        return solver._rescale(mx, d, solver.math.norm(ctx.grad))

    g0 = np.asarray(jax.vmap(initial_gradient)(ds))
    tol = box_model.opt.tolerance
    assert g0[0] >= tol > g0[1], g0  # the resting box iterates, the falling one is converged

    def loss(x, d):
        out = solver.solve(mx, d.replace(qfrc_smooth=x))
        return jnp.dot(out.qacc, jnp.arange(1.0, 7.0)) + jnp.sum(out._impl.efc_force)

    batched = np.asarray(jax.jit(jax.vmap(jax.grad(loss)))(ds.qfrc_smooth, ds))
    one = jax.jit(jax.grad(loss))
    lane = lambda t, i: jax.tree.map(lambda a: a[i], t)  # noqa: E731
    each = np.stack([np.asarray(one(*lane((ds.qfrc_smooth, ds), i))) for i in range(2)])
    assert np.isfinite(each).all() and np.abs(each[0]).max() > 0
    assert np.isfinite(batched).all()
    np.testing.assert_allclose(batched, each, rtol=1e-5, atol=1e-7)

    # the mechanism on its own: a body whose derivative is infinite at the converged state
    # (sqrt at 0) runs there only under vmap; the gated select keeps it out of the gradient
    def f(x):
        return solver._while_loop_scan(lambda v: v > 1.5, lambda v: jnp.sqrt(v - 1.0), x, 3)

    xs = jnp.array([5.0, 1.0])
    np.testing.assert_allclose(jax.vmap(jax.grad(f))(xs), [jax.grad(f)(x) for x in xs])
    np.testing.assert_allclose(jax.vmap(jax.grad(f))(xs), [0.125, 1.0])


def _elliptic_step_value_and_grad(small_spec_data):
    from core.model import build
    from core.spec import parse_spec

    ex = {**small_spec_data["execution"], "cone": "elliptic", "impratio": 2.0,
          "solver_iterations": 4, "ls_iterations": 4}  # fmt: skip
    sim = build(parse_spec({**small_spec_data, "execution": ex}))
    m = sim.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = sim.qpos_stand
    mujoco.mj_forward(m, d)
    d0 = mjx.put_data(m, d)
    z_obj = sim.object_qpos_adr + 2

    def f(u):
        dd = mjx.step(sim.mjx_model, d0.replace(ctrl=u))
        return dd.qpos[2] + dd.qpos[z_obj]

    v, g = jax.jit(jax.value_and_grad(f))(jnp.zeros(m.nu, jnp.float32))
    return float(v), np.asarray(g)


def test_elliptic_line_search_gradient_is_finite_and_needs_the_patch(small_spec_data):
    # feet and box at rest: upstream's line search evaluates its middle-zone terms with t and
    # tsqr bumped to 1e-15 and masks them afterwards; the backward pass then overflows
    # (measured: 0 % finite entries through one step; bench/diag_elliptic_grad.py)
    assert solver._LSPoint.__dict__["create"].__func__ is mjx_patches.ls_point_create
    v, g = _elliptic_step_value_and_grad(small_spec_data)
    assert np.isfinite(g).all() and np.abs(g).max() > 0
    solver._LSPoint.create = mjx_patches._ORIG_LSP_CREATE
    try:
        v_up, g_up = _elliptic_step_value_and_grad(small_spec_data)
    finally:
        solver._LSPoint.create = classmethod(mjx_patches.ls_point_create)
    assert not np.isfinite(g_up).all()
    assert v == pytest.approx(v_up, abs=1e-6)  # the same forward pass
