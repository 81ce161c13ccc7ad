"""Signed distances (m, positive outside) from body capsules to scene primitives and meshes.

JAX functions are pure and differentiable (used in clearance losses); the trimesh one runs on
the host (checks and reports)."""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

SEGMENT_SEARCH_ITERS = 24  # golden-section steps: bracket shrinks to 0.618^24 ~ 1e-5 of |ab|
_GOLD = 0.6180339887498949


def box_sdf(p, center, half, rot):
    """Signed distance of point p (3,) to an oriented box (rot (3,3): box axes as columns)."""
    q = jnp.abs(rot.T @ (p - center)) - half
    outside = jnp.linalg.norm(jnp.maximum(q, 0.0) + 1e-12)  # eps: finite grad at the surface
    inside = jnp.minimum(jnp.max(q), 0.0)
    return jnp.where(jnp.all(q <= 0), inside, outside)


def convex_sdf(p, normals, offsets):
    """Signed distance bound of p to a convex polytope {x: n_i.x <= o_i} (normals unit).

    Exact inside and where the closest feature is a face; a lower bound near edges/corners
    (conservative for clearance)."""
    return jnp.max(normals @ p - offsets)


def plane_sdf(p, normal, offset):
    return jnp.dot(normal, p) - offset


def _min_on_segment(fn, a, b):
    """argmin_t fn(a + t (b - a)) on [0, 1] for a convex fn, by golden-section search; the
    result is wrapped in stop_gradient (envelope theorem: d min / d params = d fn / d params)."""
    a_s, b_s = jax.lax.stop_gradient(a), jax.lax.stop_gradient(b)

    def f(t):
        return fn(a_s + t * (b_s - a_s))

    def body(_, lohi):
        lo, hi = lohi
        t1, t2 = hi - _GOLD * (hi - lo), lo + _GOLD * (hi - lo)
        left = f(t1) < f(t2)
        return jnp.where(left, lo, t1), jnp.where(left, t2, hi)

    lo, hi = jax.lax.fori_loop(0, SEGMENT_SEARCH_ITERS, body, (0.0, 1.0))
    cands = jnp.array([0.0, 0.5 * (lo + hi), 1.0])
    vals = jax.vmap(f)(cands)
    return jax.lax.stop_gradient(cands[jnp.argmin(vals)])


def capsule_box_sdf(a, b, radius, center, half, rot):
    """Signed distance between a capsule (segment a-b, radius) and an oriented box.

    The SDF of a convex box is convex along the segment, so the golden-section minimum is the
    global one (to ~1e-5 of the segment length)."""
    t = _min_on_segment(lambda p: box_sdf(p, center, half, rot), a, b)
    return box_sdf(a + t * (b - a), center, half, rot) - radius


def capsule_convex_sdf(a, b, radius, normals, offsets):
    """Capsule to convex polytope (same bound as convex_sdf)."""
    t = _min_on_segment(lambda p: convex_sdf(p, normals, offsets), a, b)
    return convex_sdf(a + t * (b - a), normals, offsets) - radius


def capsule_plane_sdf(a, b, radius, normal, offset):
    return jnp.minimum(plane_sdf(a, normal, offset), plane_sdf(b, normal, offset)) - radius


def capsule_endpoints(xpos, xmat, half_length):
    """World endpoints of a MuJoCo capsule geom (axis = local z, size[1] = half-length)."""
    axis = xmat.reshape(3, 3)[:, 2]
    return xpos - half_length * axis, xpos + half_length * axis


@dataclass(frozen=True)
class SceneBoxes:
    """Scene boxes (pick-up, platform, box obstacles) as arrays for vmapped clearance."""

    names: tuple[str, ...]
    center: np.ndarray  # (K, 3)
    half: np.ndarray  # (K, 3)
    rot: np.ndarray  # (K, 3, 3)


def scene_boxes(mj_model, names) -> SceneBoxes:
    """Collect static box geoms by name from a compiled MjModel (positions at qpos0)."""
    import mujoco

    d = mujoco.MjData(mj_model)
    mujoco.mj_kinematics(mj_model, d)
    ids = [mj_model.geom(n).id for n in names]
    return SceneBoxes(
        tuple(names),
        np.array([d.geom_xpos[i] for i in ids]),
        np.array([mj_model.geom_size[i] for i in ids]),
        np.array([d.geom_xmat[i].reshape(3, 3) for i in ids]),
    )


def capsules_to_boxes_sdf(a, b, radius, boxes: SceneBoxes):
    """(C, K) signed distances of C capsules (a, b: (C, 3), radius: (C,)) to K scene boxes."""
    per_box = jax.vmap(capsule_box_sdf, in_axes=(None, None, None, 0, 0, 0))
    per_capsule = jax.vmap(per_box, in_axes=(0, 0, 0, None, None, None))
    return per_capsule(a, b, radius, boxes.center, boxes.half, boxes.rot)


def mesh_signed_distance(points: np.ndarray, mesh) -> np.ndarray:
    """Host-side exact signed distance (positive outside) of points (N, 3) to a trimesh mesh."""
    import trimesh

    # trimesh's convention is positive inside
    return -np.asarray(trimesh.proximity.signed_distance(mesh, np.asarray(points, float)))


def convex_halfspaces(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(normals (F, 3), offsets (F,)) of a convex hull's faces, for convex_sdf."""
    import trimesh

    hull = trimesh.Trimesh(vertices, faces).convex_hull
    normals = np.asarray(hull.face_normals)
    offsets = np.einsum("ij,ij->i", normals, hull.vertices[hull.faces[:, 0]])
    return normals, offsets


@dataclass(frozen=True)
class CapsuleTable:
    """The humanoid's capsule geoms (ids into geom_xpos/geom_xmat) for clearance terms."""

    names: tuple[str, ...]
    geom_ids: np.ndarray  # (C,)
    radius: np.ndarray  # (C,)
    half_length: np.ndarray  # (C,)


def capsule_table(mj_model, exclude: tuple[str, ...] = ()) -> CapsuleTable:
    """Every capsule geom whose name ends with `_geom` (the humanoid's), minus `exclude`."""
    import mujoco

    ids = [
        i
        for i in range(mj_model.ngeom)
        if mj_model.geom_type[i] == mujoco.mjtGeom.mjGEOM_CAPSULE
        and (mj_model.geom(i).name or "").endswith("_geom")
        and mj_model.geom(i).name not in exclude
    ]
    return CapsuleTable(
        tuple(mj_model.geom(i).name for i in ids),
        np.array(ids, int),
        np.array([mj_model.geom_size[i][0] for i in ids]),
        np.array([mj_model.geom_size[i][1] for i in ids]),
    )


def body_clearance(table: CapsuleTable, boxes: SceneBoxes, geom_xpos, geom_xmat):
    """(C, K) signed distances of the body capsules to the scene boxes, from MJX or MuJoCo
    data's geom_xpos (ngeom, 3) and geom_xmat (ngeom, 9 or 3x3)."""
    xpos = jnp.asarray(geom_xpos)[table.geom_ids]
    xmat = jnp.asarray(geom_xmat).reshape(-1, 9)[table.geom_ids]
    a, b = jax.vmap(capsule_endpoints)(xpos, xmat, jnp.asarray(table.half_length))
    return capsules_to_boxes_sdf(a, b, jnp.asarray(table.radius), boxes)
