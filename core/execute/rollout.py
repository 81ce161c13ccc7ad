"""The unrolled execution x_{k+1} = SimStep(x_k, τ_k) (paper Eq. 2, 4) as a checkpointed scan."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from core.execute.balance import demand, foot_torques
from core.execute.frames import frame_facts
from core.execute.layout import N_HINGE, DraftArrays, Layout, SimArrays

# controller(ctrl_params, ctrl_state, obs) -> (Δτ (nu,), α_d (29,), ctrl_state); None = Δτ ≡ 0,
# α_d ≡ 1 (the PCRNN issue plugs its network in here).
Controller = Callable[[Any, Any, dict[str, jax.Array]], tuple[jax.Array, jax.Array, Any]]


def initial_data(sa: SimArrays, qpos: jax.Array, qvel: jax.Array) -> Any:
    """x_0: MJX data at a draft frame, with positions/contacts computed (mjx.forward)."""
    d = mjx.make_data(sa.m).replace(qpos=qpos, qvel=qvel)
    return mjx.forward(sa.m, d)


def _as_dtypes(new: Any, like: Any) -> Any:
    """Cast a stepped Data to the carry's dtypes (x64 gives int32 vs int64 contact ids)."""
    return jax.tree.map(lambda a, b: a.astype(b.dtype) if hasattr(b, "dtype") else a, new, like)


def actuator_limit(sa: SimArrays) -> jax.Array:
    """(nu,) |ctrl| limits: hinge strengths then the root-residual bound."""
    return jnp.concatenate([sa.torque_limit, sa.residual_limit])


def observation(lay: Layout, d: Any, draft_k: dict[str, jax.Array]) -> dict[str, jax.Array]:
    """What a controller may see at step k: the state, the draft frame and its gates."""
    hq = np.asarray(lay.hinge_qpos_adr)
    hv = np.asarray(lay.hinge_dof_adr)
    return {
        "q": d.qpos[hq],
        "qd": d.qvel[hv],
        "q_hat": draft_k["q_hat"][hq],
        "gates": draft_k["gates"],
        "root": d.qpos[0:7],
        "object": d.qpos[lay.object_qpos_adr : lay.object_qpos_adr + 7],
    }


def quat_err_local(q: jax.Array, q_hat: jax.Array, xp=jnp) -> jax.Array:
    """Rotation vector (rad, in q's frame) taking orientation q to q_hat (wxyz). xp: jnp or np."""
    w1, v1 = q[0], q[1:]
    w2, v2 = q_hat[0], q_hat[1:]
    # conj(q) ⊗ q_hat
    w = w1 * w2 + xp.dot(v1, v2)
    v = w1 * v2 - w2 * v1 - xp.cross(v1, v2)
    return 2.0 * xp.sign(w + 1e-12) * v


def root_velocity(q0: jax.Array, q1: jax.Array, dt_s: float, xp=jnp) -> jax.Array:
    """(6,) the draft's root velocity over one control step, in qvel's frames: world linear,
    body angular (rotation vector from q0's to q1's orientation, in q0's frame, over dt)."""
    rot = quat_err_local(q0[3:7], q1[3:7], xp)
    return xp.concatenate([q1[0:3] - q0[0:3], rot]) / dt_s


def root_pd(sa: SimArrays, d: Any, root_hat: jax.Array, vel_hat: jax.Array | None = None):
    """(6,) residual feedback on the root pose: world-frame force, body-frame moment. The
    damping acts on qvel − vel_hat (vel_hat None: toward rest, the default law)."""
    err = jnp.concatenate([root_hat[0:3] - d.qpos[0:3], quat_err_local(d.qpos[3:7], root_hat[3:7])])
    v = d.qvel[0:6] if vel_hat is None else d.qvel[0:6] - vel_hat
    return sa.root_kp * err - sa.root_kd * v


def _substeps(lay, sa, m_k, d, tau_ff, dtau, alpha, q0, q1, substeps, dt_s):
    """S physics steps with the law re-evaluated each substep against the interpolated target.

    Per hinge the muscle torque is the tracking PD plus feed-forward, damping included, within
    the strength limit:  u = clip(τ̄_ff + Δτ + α·(kp·(q̂ − q) + kd·(q̂̇ − q̇)), ±strength),
    q̂ interpolated linearly from q0 to q1 (q̂̇ = its slope). The model integrates the damping
    −α·kd·q̇ implicitly (dof_damping), so the motor command is u + α·kd·q̇ (motors are not
    ctrl-clamped by MuJoCo; the law clips u). Measured on the nominal draft: with the damping
    outside the strength budget (the old law), shoulders lagged the reach by 0.6 rad while
    saturated (kd·q̂̇ alone exceeded their strength); with it inside, 0.03-0.06 rad.
    The root residual = clip(τ̄_ff,root + Δτ_root + root PD toward q1's root, ±bound), its
    damping toward rest or, with execution.root_velocity_target, toward the draft's root
    velocity over the step (core.execute.rollout.root_velocity). With
    execution.balance_gain G > 0 the feet in contact add G × root PD beyond that bound
    (core.execute.balance) to the hinge torques, inside the same strength clip.
    The S steps are a lax.scan: the graph (and its compile) holds one mjx.step whatever S.
    Session 5 measured the scan form at S = 2 against a Python loop: bit-identical gradient,
    compile 260 vs 230 s; at S = 8 (the default since session 6) a loop would hold 8 copies."""
    hq = np.asarray(lay.hinge_qpos_adr)
    hv = np.asarray(lay.hinge_dof_adr)
    qd_hat = (q1[hq] - q0[hq]) / dt_s
    kd = alpha * sa.kd
    root_vel = root_velocity(q0, q1, dt_s) if lay.root_velocity_target else None

    def one(carry, frac):  # one physics step at share `frac` of the control step
        d, tau_sum, power = carry
        q_tgt = q0[hq] + frac * (q1[hq] - q0[hq])
        qd = d.qvel[hv]
        fb = alpha * sa.kp * (q_tgt - d.qpos[hq]) + kd * (qd_hat - qd)
        pd = root_pd(sa, d, q1[0:7], root_vel)
        res_ff = tau_ff[N_HINGE:] + dtau[N_HINGE:]
        res = jnp.clip(res_ff + pd, -sa.residual_limit, sa.residual_limit)
        if lay.balance_gain > 0:  # static: off (0) leaves the graph as it was
            want = demand(lay.balance_gain, pd, res, res_ff, sa.body_weight_n)
            fb = fb + foot_torques(lay, sa, m_k, d, want)
        u = jnp.clip(tau_ff[:N_HINGE] + dtau[:N_HINGE] + fb, -sa.torque_limit, sa.torque_limit)
        ctrl = jnp.concatenate([u + kd * qd, res])
        d = _as_dtypes(mjx.step(m_k, d.replace(ctrl=ctrl)), d)
        power = power + jnp.sum(jax.nn.relu(u * d.qvel[hv]))
        return (d, tau_sum + jnp.concatenate([u, res]), power), None

    zero = (jnp.zeros(lay.nu, d.qpos.dtype), jnp.zeros((), d.qpos.dtype))
    fracs = jnp.arange(substeps, dtype=d.qpos.dtype) / substeps
    # a scan, not a Python loop: one copy of mjx.step (and its adjoint) in the graph whatever S
    (d, tau_sum, power), _ = jax.lax.scan(one, (d, *zero), fracs)
    return d, tau_sum / substeps, power / substeps


def make_step(lay: Layout, substeps: int, controller: Controller | None) -> Callable:
    """The scan body over one control step (checkpointed: only the carry is kept)."""
    hv = np.asarray(lay.hinge_dof_adr)

    def step(sa: SimArrays, ctrl_params: Any, carry, xs):
        d, cstate = carry
        tau_units, draft_k = xs
        tau_ff = tau_units * actuator_limit(sa)
        if controller is None:
            dtau = jnp.zeros(lay.nu, d.qpos.dtype)
            alpha = jnp.ones(N_HINGE, d.qpos.dtype)
            m_k = sa.m
        else:
            dtau, alpha, cstate = controller(ctrl_params, cstate, observation(lay, d, draft_k))
            m_k = sa.m.replace(dof_damping=sa.base_damping.at[hv].set(alpha * sa.kd))
        d, tau, power = _substeps(
            lay,
            sa,
            m_k,
            d,
            tau_ff,
            dtau,
            alpha,
            draft_k["q_hat"],
            draft_k["q_next"],
            substeps,
            sa.m.opt.timestep * substeps,
        )
        out = frame_facts(lay, m_k, d)
        out.update(qpos=d.qpos, qvel=d.qvel, tau=tau, power_pos_w=power)
        out["finite"] = jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel))
        if controller is not None:
            out["ctrl_state"] = cstate  # stacked over k: the nets' per-step outputs (losses)
        return (d, cstate), out

    return step


def draft_inputs(lay: Layout, da: DraftArrays) -> dict[str, jax.Array]:
    """Per-step scan inputs from the draft: poses q̂ at k and k+1 (nq) and the gates χ_{k+1}."""
    return {"q_hat": da.qpos[:-1], "q_next": da.qpos[1:], "gates": da.gates[1:]}


def rollout(
    lay: Layout,
    sa: SimArrays,
    params: dict[str, Any],
    da: DraftArrays,
    x0: tuple[Any, Any],
    *,
    substeps: int,
    controller: Controller | None = None,
) -> dict[str, jax.Array]:
    """Execute H control steps of `substeps` physics steps each.

    Args:
      params: {"tau_ff": (H, nu) feed-forward in units of each actuator's limit,
               "ctrl": controller parameters or None}.
      x0: (MJX data at frame 0, controller state).

    Returns:
      Stacked per-step outputs (leading axis H, frames 1..H): frame_facts keys plus qpos, qvel,
      tau (mean over substeps, N·m / N), power_pos_w, finite; with a controller also
      ctrl_state (its state after each step, stacked; pop it before with_frame0).
    """
    step = make_step(lay, substeps, controller)
    body = jax.checkpoint(lambda c, xs: step(sa, params.get("ctrl"), c, xs))
    _, traj = jax.lax.scan(body, x0, (params["tau_ff"], draft_inputs(lay, da)))
    return traj


def frame0(lay: Layout, sa: SimArrays, d0: Any) -> dict[str, jax.Array]:
    """Frame-0 facts in the same layout as one rollout step (zero torque and power)."""
    out = frame_facts(lay, sa.m, d0)
    out.update(
        qpos=d0.qpos,
        qvel=d0.qvel,
        tau=jnp.zeros(lay.nu, d0.qpos.dtype),
        power_pos_w=jnp.zeros((), d0.qpos.dtype),
        finite=jnp.all(jnp.isfinite(d0.qpos)),
    )
    return out


def with_frame0(f0: dict[str, jax.Array], traj: dict[str, jax.Array]) -> dict[str, jax.Array]:
    """Frames 0..H: frame-0 facts stacked in front of the rollout's H frames."""
    return {k: jnp.concatenate([f0[k][None], v], axis=0) for k, v in traj.items()}
