"""Keyframe IK: one jitted Levenberg-Marquardt solver on JAX kinematics, data as arrays.

The decision vector is x = [root position (3), root rotation vector (3), 29 hinges]. The loss
adds keypoint-site position/orientation targets, centre of mass over the support polygon (with
the held load), a posture prior, trunk/pelvis orientation priors and a signed-distance clearance
penalty between the humanoid's geoms and the scene boxes/floor; joint limits are kept by
projection after every step. (Adam via optax was tried first: 400 steps left the palms 11-23
cm off their targets; LM converges to millimetres in a few tens of iterations.)
Everything variant-specific (model, targets, obstacles) is an
array argument, so the graph compiles once per process for every variant of the same shape."""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from core.draft.fk import FkParams, FkTree, forward_kinematics

N_X = 35
MAX_OBSTACLES = 8
POINTS_PER_GEOM = 9


class IkGeometry(NamedTuple):
    """Humanoid collision proxies as sample points + radius, and index tables."""

    geom_id: jnp.ndarray  # (G,) humanoid geom ids
    local_pts: jnp.ndarray  # (G, P, 3) points in the geom frame
    radius: jnp.ndarray  # (G,) inflation radius of the points
    site_id: jnp.ndarray  # (4,) keypoint sites
    body_mass: jnp.ndarray  # (nbody,) humanoid masses (0 elsewhere)
    torso_body: jnp.ndarray  # () body id of the torso
    pelvis_body: jnp.ndarray
    hinge_qadr: jnp.ndarray  # (29,)
    qpos_base: jnp.ndarray  # (nq,) object pose and anything not optimised


class IkProblem(NamedTuple):
    """One keyframe's targets and weights (fixed shapes; zero weight switches a term off)."""

    pos_target: jnp.ndarray  # (4, 3)
    pos_w: jnp.ndarray  # (4,)
    rot_target: jnp.ndarray  # (4, 3, 3) target site rotation matrices
    rot_w: jnp.ndarray  # (4, 3) weight per target column (x, y, z axes of the site)
    com_target: jnp.ndarray  # (2,) support-polygon centre
    com_tol: jnp.ndarray  # () radius inside which the COM is free
    com_w: jnp.ndarray
    load_mass: jnp.ndarray  # () kg held between the palms
    posture_target: jnp.ndarray  # (29,)
    posture_w: jnp.ndarray  # (29,)
    torso_up_w: jnp.ndarray  # () keep the torso z axis vertical
    pelvis_rot_target: jnp.ndarray  # (3, 3)
    pelvis_rot_w: jnp.ndarray  # (3,)
    obs_center: jnp.ndarray  # (K, 3) obstacle boxes
    obs_rot: jnp.ndarray  # (K, 3, 3)
    obs_half: jnp.ndarray  # (K, 3)
    obs_mask: jnp.ndarray  # (G, K) which humanoid geom is kept clear of which box
    floor_mask: jnp.ndarray  # (G,)
    clear_margin: jnp.ndarray  # () m
    clear_w: jnp.ndarray
    lo: jnp.ndarray  # (35,) bounds of x
    hi: jnp.ndarray


def geom_points(m: mujoco.MjModel, gid: int) -> tuple[np.ndarray, float]:
    """Sample points (P, 3) in the geom frame and the radius they are inflated by."""
    size = m.geom_size[gid]
    t = m.geom_type[gid]
    if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
        z = np.linspace(-size[1], size[1], POINTS_PER_GEOM)
        return np.stack([np.zeros_like(z), np.zeros_like(z), z], 1), float(size[0])
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
        return np.zeros((POINTS_PER_GEOM, 3)), float(size[0])
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        # a box as a capsule-chain along its longest axis, radius = the smaller half extents
        ax = int(np.argmax(size))
        r = float(np.min(size))
        others = [i for i in range(3) if i != ax]
        pts = np.zeros((POINTS_PER_GEOM, 3))
        pts[:, ax] = np.linspace(-size[ax] + r, size[ax] - r, POINTS_PER_GEOM)
        # the corners along the second axis matter for feet/palms: alternate its sign
        o = others[int(np.argmax(size[others]))]
        pts[:, o] = (size[o] - r) * np.where(np.arange(POINTS_PER_GEOM) % 2 == 0, 1.0, -1.0)
        return pts, r
    raise ValueError(f"geom {gid}: unsupported humanoid geom type {t}")


def rotvec_to_quat(v: jnp.ndarray) -> jnp.ndarray:
    th = jnp.sqrt(jnp.sum(v * v) + 1e-12)
    return jnp.concatenate([jnp.cos(th / 2)[None], jnp.sin(th / 2) / th * v])


def _qpos(geo: IkGeometry, x: jnp.ndarray) -> jnp.ndarray:
    q = geo.qpos_base.at[0:3].set(x[0:3]).at[3:7].set(rotvec_to_quat(x[3:6]))
    return q.at[geo.hinge_qadr].set(x[6:])


def box_sdf(p: jnp.ndarray, center, rot, half) -> jnp.ndarray:
    """Signed distance of points p (..., 3) to a box (centre, world rotation, half extents)."""
    local = (p - center) @ rot
    q = jnp.abs(local) - half
    outside = jnp.sqrt(jnp.sum(jnp.maximum(q, 0.0) ** 2, -1) + 1e-12)
    inside = jnp.minimum(jnp.max(q, -1), 0.0)
    return jnp.where(jnp.max(q, -1) > 0, outside, inside)


def _kin(tree: FkTree, fkp: FkParams, geo: IkGeometry, x: jnp.ndarray) -> dict:
    return forward_kinematics(tree, fkp, _qpos(geo, x))


def _residuals(x, tree, fkp, geo: IkGeometry, pb: IkProblem) -> tuple[jnp.ndarray, dict]:
    """Weighted residual vector r (loss = |r|²) and readable diagnostics."""
    d = _kin(tree, fkp, geo, x)
    sp = d["site_xpos"][geo.site_id]
    sr = d["site_xmat"][geo.site_id]
    r_pos = jnp.sqrt(pb.pos_w)[:, None] * (sp - pb.pos_target)
    r_rot = jnp.sqrt(pb.rot_w)[:, None, :] * (sr - pb.rot_target)
    mass = geo.body_mass
    com_h = jnp.sum(mass[:, None] * d["xipos"], 0) / jnp.sum(mass)
    mid = 0.5 * (sp[2] + sp[3])
    com = (jnp.sum(mass) * com_h + pb.load_mass * mid) / (jnp.sum(mass) + pb.load_mass)
    off = jnp.sqrt(jnp.sum((com[:2] - pb.com_target) ** 2) + 1e-12)
    r_com = jnp.sqrt(pb.com_w) * jnp.maximum(off - pb.com_tol, 0.0)
    r_post = jnp.sqrt(pb.posture_w) * (x[6:] - pb.posture_target)
    torso_z = d["xmat"][geo.torso_body][:, 2]
    r_up = jnp.sqrt(pb.torso_up_w) * (torso_z - jnp.array([0.0, 0.0, 1.0]))
    pel = d["xmat"][geo.pelvis_body]
    r_pel = jnp.sqrt(pb.pelvis_rot_w)[None, :] * (pel - pb.pelvis_rot_target)
    pts = d["geom_xpos"][geo.geom_id][:, None, :] + jnp.einsum(
        "gij,gpj->gpi", d["geom_xmat"][geo.geom_id], geo.local_pts
    )
    dist = jax.vmap(lambda c, r, h: box_sdf(pts, c, r, h), out_axes=-1)(
        pb.obs_center, pb.obs_rot, pb.obs_half
    )  # (G, P, K)
    dist = dist - geo.radius[:, None, None]
    r_obs = jnp.sqrt(pb.clear_w) * jnp.maximum(pb.clear_margin - dist, 0.0) * pb.obs_mask[:, None]
    fdist = pts[..., 2] - geo.radius[:, None]
    r_floor = (
        jnp.sqrt(pb.clear_w) * jnp.maximum(pb.clear_margin - fdist, 0.0) * pb.floor_mask[:, None]
    )
    r = jnp.concatenate([a.ravel() for a in (r_pos, r_rot, r_com[None], r_post, r_up, r_pel,
                                             r_obs, r_floor)])  # fmt: skip
    info = {
        "site_err_m": jnp.sqrt(jnp.sum((sp - pb.pos_target) ** 2, -1)),
        "site_axis_err": jnp.sqrt(jnp.sum((sr - pb.rot_target) ** 2, -2)),
        "com_off_m": off,
        "min_clear_m": jnp.min(jnp.where(pb.obs_mask[:, None, :] > 0, dist, 1e3)),
    }
    return r, info


# XLA backend optimisation level 0, measured on the shared 2-core CPU (load ~9.5): compile
# 19 s vs 34 s at the default level, one 40-iteration solve 1.06 s vs 0.62 s; a draft runs
# ~12 solves, so a cold draft is ~10 s faster and a warm-cache one ~5 s slower.
IK_COMPILER_OPTIONS = {"xla_backend_optimization_level": 0}


@partial(jax.jit, static_argnames=("tree", "n_iter"), compiler_options=IK_COMPILER_OPTIONS)
def solve_ik(
    tree: FkTree, fkp: FkParams, geo: IkGeometry, pb: IkProblem, x0: jnp.ndarray, n_iter: int = 40
) -> tuple[jnp.ndarray, dict]:
    """Levenberg-Marquardt on the residuals (forward-mode Jacobian), bounds by projection.

    Returns (x (35,), info dict with the final cost and per-term diagnostics)."""

    def res(x):
        return _residuals(x, tree, fkp, geo, pb)[0]

    def step(carry, _):
        x, lam, cost = carry
        r = res(x)
        jac = jax.jacfwd(res)(x)
        h = jac.T @ jac
        g = jac.T @ r
        dx = -jnp.linalg.solve(h + lam * (jnp.diag(jnp.diag(h)) + 1e-4 * jnp.eye(N_X)), g)
        xn = jnp.clip(x + dx, pb.lo, pb.hi)
        cn = jnp.sum(res(xn) ** 2)
        ok = jnp.isfinite(cn) & (cn < cost)
        x = jnp.where(ok, xn, x)
        return (x, jnp.where(ok, lam * 0.3, lam * 5.0), jnp.where(ok, cn, cost)), None

    x0 = jnp.clip(x0, pb.lo, pb.hi)
    init = (x0, jnp.asarray(1e-2, x0.dtype), jnp.sum(res(x0) ** 2))
    (x, _, cost), _ = jax.lax.scan(step, init, None, length=n_iter)
    info = _residuals(x, tree, fkp, geo, pb)[1]
    info["cost"] = cost
    return x, info
