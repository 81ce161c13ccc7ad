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
