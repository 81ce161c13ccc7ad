"""Tree-unrolled forward kinematics in JAX for hinge/free-joint MjModels (drafting IK).

Same semantics as MuJoCo's mj_kinematics (body frames, joint anchors, geom/site frames;
tests compare against it). Why not mjx.kinematics: on the shared 2-core CPU its Jacobian graph
took 45-65 s to compile (jacfwd 45 s, grad 65 s, measured under load), above the whole draft's
60 s budget; this unrolled version compiles in a few seconds. Model numbers (offsets, axes)
are array arguments; only the tree topology is static, so every variant of the humanoid
shares one compiled graph."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import mujoco
import numpy as np


class FkParams(NamedTuple):
    body_pos: jnp.ndarray  # (nb, 3)
    body_rot: jnp.ndarray  # (nb, 3, 3)
    body_ipos: jnp.ndarray  # (nb, 3)
    jnt_pos: jnp.ndarray  # (nj, 3)
    jnt_axis: jnp.ndarray  # (nj, 3)
    geom_pos: jnp.ndarray  # (ng, 3)
    geom_rot: jnp.ndarray  # (ng, 3, 3)
    site_pos: jnp.ndarray  # (ns, 3)
    site_rot: jnp.ndarray  # (ns, 3, 3)


class FkTree(NamedTuple):
    """Static topology: per body (parent, ((joint id, type, qpos adr), ...)), world excluded."""

    bodies: tuple[tuple[int, int, tuple[tuple[int, int, int], ...]], ...]
    geom_body: tuple[int, ...]
    site_body: tuple[int, ...]


def _quat_mat(q: np.ndarray) -> np.ndarray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, q)
    return out.reshape(3, 3)


def fk_model(m: mujoco.MjModel) -> tuple[FkTree, FkParams]:
    """Split an MjModel into a static tree and array parameters."""
    bodies = []
    for b in range(1, m.nbody):
        joints = []
        for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
            t = int(m.jnt_type[j])
            if t not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_FREE):
                raise ValueError(f"joint {j}: only hinge and free joints are supported")
            joints.append((int(j), t, int(m.jnt_qposadr[j])))
        bodies.append((int(b), int(m.body_parentid[b]), tuple(joints)))
    tree = FkTree(tuple(bodies), tuple(int(g) for g in m.geom_bodyid),
                  tuple(int(s) for s in m.site_bodyid))  # fmt: skip
    f32 = jnp.float32
    params = FkParams(
        body_pos=jnp.asarray(m.body_pos, f32),
        body_rot=jnp.asarray(np.array([_quat_mat(q) for q in m.body_quat]), f32),
        body_ipos=jnp.asarray(m.body_ipos, f32),
        jnt_pos=jnp.asarray(m.jnt_pos, f32),
        jnt_axis=jnp.asarray(m.jnt_axis, f32),
        geom_pos=jnp.asarray(m.geom_pos, f32),
        geom_rot=jnp.asarray(np.array([_quat_mat(q) for q in m.geom_quat]), f32),
        site_pos=jnp.asarray(m.site_pos, f32),
        site_rot=jnp.asarray(np.array([_quat_mat(q) for q in m.site_quat]), f32),
    )
    return tree, params


def _axis_angle(axis: jnp.ndarray, angle: jnp.ndarray) -> jnp.ndarray:
    x, y, z = axis
    k = jnp.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return jnp.eye(3) + jnp.sin(angle) * k + (1.0 - jnp.cos(angle)) * (k @ k)


def quat_to_mat(q: jnp.ndarray) -> jnp.ndarray:
    q = q / jnp.sqrt(jnp.sum(q * q))
    w, x, y, z = q
    return jnp.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def forward_kinematics(tree: FkTree, p: FkParams, qpos: jnp.ndarray) -> dict[str, jnp.ndarray]:
    """xpos (nb,3), xmat (nb,3,3), xipos (nb,3), geom_xpos/xmat, site_xpos/xmat."""
    nb = len(tree.bodies) + 1
    pos = [jnp.zeros(3)] * nb
    rot = [jnp.eye(3)] * nb
    for b, parent, joints in tree.bodies:
        xp = pos[parent] + rot[parent] @ p.body_pos[b]
        xr = rot[parent] @ p.body_rot[b]
        for j, typ, adr in joints:
            if typ == mujoco.mjtJoint.mjJNT_FREE:
                xp, xr = qpos[adr : adr + 3], quat_to_mat(qpos[adr + 3 : adr + 7])
            else:
                anchor = xp + xr @ p.jnt_pos[j]
                xr = xr @ _axis_angle(p.jnt_axis[j], qpos[adr])
                xp = anchor - xr @ p.jnt_pos[j]
        pos[b], rot[b] = xp, xr
    xpos, xmat = jnp.stack(pos), jnp.stack(rot)
    gb, sb = np.array(tree.geom_body), np.array(tree.site_body)
    return {
        "xpos": xpos,
        "xmat": xmat,
        "xipos": xpos + jnp.einsum("bij,bj->bi", xmat, p.body_ipos),
        "geom_xpos": xpos[gb] + jnp.einsum("gij,gj->gi", xmat[gb], p.geom_pos),
        "geom_xmat": jnp.einsum("gij,gjk->gik", xmat[gb], p.geom_rot),
        "site_xpos": xpos[sb] + jnp.einsum("sij,sj->si", xmat[sb], p.site_pos),
        "site_xmat": jnp.einsum("sij,sjk->sik", xmat[sb], p.site_rot),
    }
