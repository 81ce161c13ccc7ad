"""Stance-leg balance: the root PD's demand beyond the residual bound, carried by the feet.

The residual (a bounded PD on the root pose, `core.execute.rollout.root_pd`) saturates at 5 %
of body weight whenever the root is 2 cm off the draft, and the draft's walk needs more than
that (its ZMP leaves the stance soles in most single-support frames of the nominal carry;
BENCHMARKS "Grip creep and the friction cone"). With `execution.balance_gain` G > 0 the law asks
for G × the root PD, takes what the residual gives, caps the rest's force at
BALANCE_FORCE_CAP_BW of body weight per axis, and has the legs of the feet in floor contact
produce it as a floor reaction: foot wrenches w solve the root rows J_rootᵀ w = demand by ridge
least squares (as `core.execute.init_ff` distributes the draft's root wrench), and the joints
add τ = −J_hingeᵀ w (virtual-model control). Contact is a discrete event: its gate passes no
gradient. Measured in MuJoCo C on the nominal draft (elliptic cone, impratio 2, 20 iterations,
5 % BW): G = 5–6 with the cap at 200–300 N kept the humanoid up to the horizon (without: a fall
at frame 224); G = 4, 7, 8 or a 500 N cap fell at 275–287.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from core.execute.init_ff import RIDGE_FORCE, RIDGE_MOMENT
from core.execute.layout import Layout, SimArrays

BALANCE_FORCE_CAP_BW = 0.3  # per-axis cap of the demanded force (× body weight; 250 N at 86 kg)


def demand(gain, pd, res, res_ff, body_weight_n, xp=jnp):
    """(6,) what the feet must add: gain × root PD less what the residual delivered
    (res − res_ff), its force clipped to ±BALANCE_FORCE_CAP_BW · body weight. xp: jnp or np."""
    want = gain * pd - (res - res_ff)
    cap = BALANCE_FORCE_CAP_BW * body_weight_n
    return xp.concatenate([xp.clip(want[:3], -cap, cap), want[3:]])


def foot_torques(lay: Layout, sa: SimArrays, m: Any, d: Any, want: jax.Array) -> jax.Array:
    """(29,) hinge torques with which the feet in floor contact push the root by `want` (6,)
    (generalised root force: world force, body-frame moment). Zero with no foot in contact."""
    dist = d._impl.contact.dist
    cols = []
    for j, on_obj in enumerate(lay.keypoint_on_object):
        if on_obj:
            continue
        slots = np.asarray([s for s in lay.keypoint_slots[j] if s >= 0])
        on = jax.lax.stop_gradient((jnp.min(dist[slots]) < 0.0).astype(want.dtype))
        site = lay.keypoint_site_ids[j]
        jp, jr = mjx.jac(m, d, d.site_xpos[site], sa.m.site_bodyid[site])
        cols.append(on * jnp.concatenate([jp, jr], axis=1))  # (nv, 6)
    a = jnp.concatenate(cols, axis=1)
    inv_reg = jnp.tile(jnp.array([1 / RIDGE_FORCE] * 3 + [1 / RIDGE_MOMENT] * 3, want.dtype),
                       len(cols))  # fmt: skip
    return -(a[np.asarray(lay.hinge_dof_adr)] @ _ridge_wide(a[:6], inv_reg, want, jnp))


def _ridge_wide(a_root, inv_reg, want, xp):
    """argmin_w ‖a_root w − want‖² + Σ w_i² / inv_reg_i, as R⁻¹aᵀ(aR⁻¹aᵀ + I)⁻¹ want: a 6 × 6
    solve whose condition (~1e3) float32 survives; the 12 × 12 normal equations (~1e9) lost 17 %
    of the leg torques against float64 MuJoCo C."""
    ar = a_root * inv_reg[None, :]
    return ar.T @ xp.linalg.solve(ar @ a_root.T + xp.eye(a_root.shape[0]), want)


def foot_torques_c(m: Any, d: Any, foot_site_ids: tuple[int, ...], hinge_dof_adr: np.ndarray,
                   want: np.ndarray) -> np.ndarray:  # fmt: skip
    """The same in MuJoCo C (core.execute.c_reference): a foot is in contact when any contact of
    its body has negative distance."""
    import mujoco

    cols = []
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    con = d.contact[: d.ncon]
    for site in foot_site_ids:
        body = m.site_bodyid[site]
        on = any(
            (m.geom_bodyid[c.geom1] == body or m.geom_bodyid[c.geom2] == body) and c.dist < 0
            for c in con
        )
        mujoco.mj_jacSite(m, d, jp, jr, site)
        cols.append(float(on) * np.concatenate([jp, jr]).T)
    a = np.concatenate(cols, axis=1)
    inv_reg = np.tile([1 / RIDGE_FORCE] * 3 + [1 / RIDGE_MOMENT] * 3, len(cols))
    return -(a[hinge_dof_adr] @ _ridge_wide(a[:6], inv_reg, want, np))
