"""Initial feed-forward τ̄_ff from MJX inverse dynamics of the draft, contact-consistent.

mjx.inverse on a kinematic draft with feet exactly on the floor finds (almost) no contact force
(soft contacts need penetration), so the whole body weight would land on the root. Instead we
take the contact-free inverse dynamics τ = M(q̂)q̈̂ + c(q̂, q̂̇) − passive (what mjx.inverse
returns without constraints), let the scheduled palms carry the object's required wrench and the
scheduled feet carry the humanoid root's, by ridge least squares on the contact Jacobians, and
keep what the feet cannot explain as the root residual (clipped to its bound by the caller).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from core.execute.layout import N_HINGE, DraftArrays, Layout, SimArrays

GRAVITY = 9.81
# squeeze = GRIP_SAFETY x what friction needs to hold the object's weight. On again (session 3):
# with the palms targeted 2.5 cm inside the faces (core.draft.timeline.GRIP_PENETRATION_M) the PD
# alone squeezed ~85 N per palm and the 15 kg box stayed on the surface; with 1.5 ~165 N and it
# rose 0.2 m (C reference, 5 % BW; 2.5 gave no more, the shoulders saturate). Session 2 measured
# on the old law/draft that three AdamW steps on the grasp window then raised J (4.97 -> 6.83)
GRIP_SAFETY = 1.5
# with hand-holds (task.coupling "good") the lips carry the weight; the squeeze only steadies the
# box. 22.0 kg box (the 17.2 kg trial s1_i1 made heavier), C reference: 0.3 holds it through the
# carry (slip peak 10.6 cm/s); 0.0 lets it swing on the lips (26.9 cm/s) (BENCHMARKS, session 26)
HANDLE_GRIP_SAFETY = 0.3
RIDGE_FORCE = 1e-6  # per N² (forces are cheap)
RIDGE_MOMENT = 1e-3  # per (N·m)²: foot/palm moments are penalised so forces carry the load
QACC_SMOOTH_FRAMES = 2.0  # Gaussian σ (frames) on the draft's qacc: its stage blends have
# velocity jumps whose finite-difference spikes would otherwise saturate the feed-forward


def smooth_time(x: jax.Array, sigma_frames: float) -> jax.Array:
    """Gaussian smoothing along axis 0 with edge padding (σ in frames; 0 = unchanged)."""
    if sigma_frames <= 0:
        return x
    r = int(np.ceil(3 * sigma_frames))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma_frames) ** 2)
    k = jnp.asarray(k / k.sum(), x.dtype)
    xp = jnp.concatenate([jnp.repeat(x[:1], r, 0), x, jnp.repeat(x[-1:], r, 0)], axis=0)
    return jax.vmap(lambda col: jnp.convolve(col, k, mode="valid"), in_axes=1, out_axes=1)(xp)


def _contact_free_id(m: Any, qpos: jax.Array, qvel: jax.Array, qacc: jax.Array) -> tuple:
    d = mjx.make_data(m).replace(qpos=qpos, qvel=qvel)
    d = mjx.fwd_position(m, d)
    d = mjx.fwd_velocity(m, d)
    # no passive forces: the joint damping is the tracking law's own kd·(q̂̇ − q̇) term, which
    # vanishes on the draft (core.execute.rollout._substeps)
    qfrc = d.qfrc_bias + mjx.mul_m(m, d, qacc)
    return d, qfrc


def _ridge(a: jax.Array, b: jax.Array, reg: jax.Array) -> jax.Array:
    """argmin_x ||a x − b||² + Σ reg_i x_i²."""
    return jnp.linalg.solve(a.T @ a + jnp.diag(reg), a.T @ b)


def _frame(lay: Layout, sa: SimArrays, qpos, qvel, qacc, gates):
    d, qfrc = _contact_free_id(sa.m, qpos, qvel, qacc)
    od = lay.object_dof_adr
    obj = slice(od, od + 6)
    hum = slice(0, od)
    kp_body = sa.m.site_bodyid[np.asarray(lay.keypoint_site_ids)]
    pts = d.site_xpos[np.asarray(lay.keypoint_site_ids)]
    jac = [mjx.jac(sa.m, d, pts[j], kp_body[j]) for j in range(len(lay.keypoint_site_ids))]
    # palms: forces f_j on the object at the palm sites explain the object's required wrench
    palm_idx = [j for j, on in enumerate(lay.keypoint_on_object) if on]
    a_obj = jnp.concatenate(
        [gates[j] * mjx.jac(sa.m, d, pts[j], lay.object_body_id)[0][obj] for j in palm_idx],
        axis=1,
    )
    f_palm = _ridge(a_obj, qfrc[obj], jnp.full(a_obj.shape[1], RIDGE_FORCE))
    tau_h = qfrc[hum]
    for n, j in enumerate(palm_idx):  # the object pushes back on the palms
        tau_h = tau_h + gates[j] * jac[j][0][hum] @ f_palm[3 * n : 3 * n + 3]
    # a friction grip: the palms also squeeze toward each other (an internal force, no net
    # wrench on the object) hard enough for the friction cone to carry the object's weight
    pl, pr = pts[palm_idx[0]], pts[palm_idx[1]]
    inward = (pr - pl) / jnp.maximum(jnp.linalg.norm(pr - pl), 1e-6)
    mu = jnp.min(sa.friction[np.asarray(lay.grip_slots)])
    f_sq = sa.grip_safety * sa.m.body_mass[lay.object_body_id] * GRAVITY / (2.0 * mu)
    for j, sign in zip(palm_idx, (1.0, -1.0), strict=True):
        tau_h = tau_h + gates[j] * jac[j][0][hum] @ (sign * f_sq * inward)
    # feet: floor wrenches w_i at the sole sites explain the root's 6 components
    foot_idx = [j for j, on in enumerate(lay.keypoint_on_object) if not on]
    g_cols = [
        gates[j] * jnp.concatenate([jac[j][0][hum], jac[j][1][hum]], axis=1) for j in foot_idx
    ]
    g = jnp.concatenate(g_cols, axis=1)  # (nv_h, 6·feet)
    reg = jnp.tile(jnp.array([RIDGE_FORCE] * 3 + [RIDGE_MOMENT] * 3), len(foot_idx))
    w = _ridge(g[0:6], tau_h[0:6], reg)
    tau_h = tau_h - g @ w
    return tau_h[6 : 6 + N_HINGE], tau_h[0:6]


def inverse_dynamics_ff(lay: Layout, sa: SimArrays, da: DraftArrays, dt_s: float) -> tuple:
    """(τ̄_ff in limit units (H, nu), hinge torques N·m (H, 29), root residual N/N·m (H, 6)).

    qacc is the forward difference of the draft's qvel, so frame k's torque drives k -> k+1.
    """
    qacc = smooth_time((da.qvel[1:] - da.qvel[:-1]) / dt_s, QACC_SMOOTH_FRAMES)
    hinge, root = jax.vmap(lambda q, v, a, c: _frame(lay, sa, q, v, a, c))(
        da.qpos[:-1], da.qvel[:-1], qacc, da.gates[:-1]
    )
    safe_res = jnp.where(sa.residual_limit > 0, sa.residual_limit, 1.0)
    units = jnp.concatenate(
        [
            jnp.clip(hinge / sa.torque_limit, -1.0, 1.0),
            jnp.where(sa.residual_limit > 0, jnp.clip(root / safe_res, -1.0, 1.0), 0.0),
        ],
        axis=1,
    )
    return units, hinge, root
