"""What one MJX Data says about a frame: keypoints, object pose, contact gaps and forces."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from mujoco.mjx._src import support

from core.execute.layout import Layout

BIG_GAP_M = 1.0  # gap reported for a keypoint with no contact slot


def contact_dist(d: Any) -> jax.Array:
    """(ncon,) signed contact distances (m); negative is penetration."""
    return d._impl.contact.dist


def contact_forces(m: Any, d: Any) -> jax.Array:
    """(ncon, 6) contact force/torque in each contact's frame (normal first), 0 where inactive."""
    con = d._impl.contact
    ncon = con.dist.shape[0]
    out = jnp.zeros((ncon, 6), dtype=con.dist.dtype)
    for dim in np.unique(np.asarray(con.dim)):
        f, idx = support.contact_force_dim(m, d, int(dim))
        if len(idx):
            out = out.at[np.asarray(idx)].set(f.astype(out.dtype))
    return out


def _slot_min(values: jax.Array, slots: tuple[int, ...], fill: float) -> jax.Array:
    if not slots:
        return jnp.asarray(fill, values.dtype)
    return jnp.min(values[np.asarray(slots)])


def box_sdf(p_local: jax.Array, half: jax.Array) -> jax.Array:
    """Signed distance (m) of points (..., 3) in a box's frame to the box (half sizes (3,))."""
    q = jnp.abs(p_local) - half
    outside = jnp.sqrt(jnp.sum(jnp.maximum(q, 0.0) ** 2, -1) + 1e-12) - 1e-6
    return jnp.where(jnp.all(q <= 0, -1), jnp.max(q, -1), outside)


def keypoint_gaps(lay: Layout, m: Any, d: Any) -> jax.Array:
    """(M,) geometric gap of each keypoint to its partner: feet to the floor (z = 0), palms to
    the object's box surface. Continuous, unlike MJX's placeholder dist of far-apart pairs."""
    pts = d.site_xpos[np.asarray(lay.keypoint_site_ids)]
    c, r = d.xpos[lay.object_body_id], d.xmat[lay.object_body_id]
    return gaps_to_partners(lay.keypoint_on_object, pts, c, r, m.geom_size[lay.object_geom_id])


def gaps_to_partners(on_object, pts, obj_pos, obj_mat, half) -> jax.Array:
    """keypoint_gaps from arrays, batched over leading axes: pts (..., M, 3), object position
    (..., 3) and rotation (..., 3, 3) in the world, box half sizes (3,)."""
    local = jnp.einsum("...ji,...mj->...mi", obj_mat, pts - obj_pos[..., None, :])
    return jnp.where(np.asarray(on_object), box_sdf(local, half), pts[..., 2])


def keypoint_contact_point(lay: Layout, d: Any) -> jax.Array:
    """(M, 3) world position of each keypoint's deepest contact among its pair slots (MuJoCo's
    contact point, midway between the geoms), realised or not (the metrics gate on
    keypoint_contact_dist); the keypoint's site where it has no slot."""
    con = d._impl.contact
    out = []
    for j, slots in enumerate(lay.keypoint_slots):
        valid = np.asarray([s for s in slots if s >= 0], int)
        if not len(valid):
            out.append(d.site_xpos[lay.keypoint_site_ids[j]])
            continue
        out.append(con.pos[valid][jnp.argmin(con.dist[valid])])
    return jnp.stack(out)


def frame_facts(lay: Layout, m: Any, d: Any) -> dict[str, jax.Array]:
    """Per-frame quantities the losses and metrics read (pure, jittable).

    Returns keys: keypoint_pos (M,3), keypoint_mat (M,3,3), body_pos (nb,3), object_pos (3,),
    object_mat (3,3), pelvis_z (), contact_dist (ncon,), keypoint_gap (M,),
    keypoint_contact_dist (M,), keypoint_contact_pos (M,3), contact_force (ncon,6),
    nonfoot_floor (), object_floor () (bool as float).
    """
    dist = contact_dist(d)
    kp = np.asarray(lay.keypoint_site_ids)
    gaps = []
    for slots in lay.keypoint_slots:
        valid = tuple(s for s in slots if s >= 0)
        gaps.append(_slot_min(dist, valid, BIG_GAP_M))
    eps = 0.0
    nonfoot = _slot_min(dist, lay.nonfoot_floor_slots, BIG_GAP_M) < eps
    obj_floor = _slot_min(dist, lay.object_floor_slots, BIG_GAP_M) < eps
    return {
        "keypoint_pos": d.site_xpos[kp],
        "keypoint_mat": d.site_xmat[kp],
        "body_pos": d.xpos[np.asarray(lay.track_body_ids)],
        "object_pos": d.xpos[lay.object_body_id],
        "object_mat": d.xmat[lay.object_body_id],
        "pelvis_z": d.xpos[lay.pelvis_body_id, 2],
        "contact_dist": dist,
        "keypoint_gap": keypoint_gaps(lay, m, d),
        "keypoint_contact_dist": jnp.stack(gaps),
        "keypoint_contact_pos": keypoint_contact_point(lay, d),
        "contact_force": contact_forces(m, d),
        "nonfoot_floor": nonfoot.astype(dist.dtype),
        "object_floor": obj_floor.astype(dist.dtype),
    }
