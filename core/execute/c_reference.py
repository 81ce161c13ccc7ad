"""The execution control law of core.execute.rollout in plain MuJoCo C (CPU reference).

Same law, same model: per control step k and substep s,
  u = clip(τ̄_ff[k] + α·(kp·(q̂_k + s/S (q̂_{k+1} − q̂_k) − q) + kd·(q̂̇ − q̇)), ±strength)
(the muscle torque, damping included, within the strength limit), applied as ctrl = u + α·kd·q̇
because the model integrates the damping −α·kd·q̇ implicitly (dof_damping); the root residual
= clip(τ̄_ff,root + root PD, ±bound) (damped toward rest, or toward the draft's root velocity
with execution.root_velocity_target). Used as the speed
reference of the MJX rollout (bench/) and for fast what-if diagnostics of a draft (no JAX
compile); frames_c / score_c give its frames the product's metrics. Not differentiable.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from core.execute.balance import demand, foot_torques_c
from core.execute.rollout import quat_err_local, root_velocity


@dataclass(frozen=True)
class Gains:
    """Host copies of the law's numbers (from core.execute.layout.SimArrays)."""

    kp: np.ndarray  # (29,)
    kd: np.ndarray  # (29,) joint damping (the model's dof_damping)
    torque_limit: np.ndarray  # (29,)
    residual_limit: np.ndarray  # (6,)
    root_kp: np.ndarray  # (6,)
    root_kd: np.ndarray  # (6,)
    balance_gain: float = 0.0  # execution.balance_gain (core.execute.balance); 0 = off
    body_weight_n: float = 0.0
    foot_site_ids: tuple[int, ...] = ()
    root_velocity_target: bool = False  # execution.root_velocity_target

    @classmethod
    def from_sim_arrays(cls, sa) -> Gains:
        f = lambda x: np.asarray(x, dtype=float)  # noqa: E731
        return cls(f(sa.kp), f(sa.kd), f(sa.torque_limit), f(sa.residual_limit), f(sa.root_kp),
                   f(sa.root_kd))  # fmt: skip

    @classmethod
    def from_sim(cls, sim) -> Gains:
        """The same numbers straight from a SimModel (no MJX forward; as make_sim_arrays)."""
        from core.execute.layout import ROOT_HOLD_M, ROOT_HOLD_RAD, ROOT_INERTIA_KGM2

        f = lambda x: np.asarray(x, dtype=float)  # noqa: E731
        bound = f(sim.residual_limit)
        root_kp = np.concatenate([bound[:3] / ROOT_HOLD_M, bound[3:] / ROOT_HOLD_RAD])
        inertia = np.array([sim.body_mass_kg] * 3 + [ROOT_INERTIA_KGM2] * 3)
        root_kd = 2.0 * np.sqrt(root_kp * inertia)
        return cls(f(sim.kp), f(sim.kd), f(sim.torque_limit), f(sim.residual_limit), root_kp,
                   root_kd, float(sim.spec.execution.balance_gain), sim.body_mass_kg * 9.81,
                   tuple(int(i) for i in sim.keypoint_site_ids[:2]),
                   bool(sim.spec.execution.root_velocity_target))  # fmt: skip


def root_pd(g: Gains, d: mujoco.MjData, root_hat: np.ndarray, vel_hat=None) -> np.ndarray:
    err = np.concatenate(
        [root_hat[0:3] - d.qpos[0:3], quat_err_local(d.qpos[3:7], root_hat[3:7], np)]
    )
    v = d.qvel[0:6] if vel_hat is None else d.qvel[0:6] - vel_hat
    return g.root_kp * err - g.root_kd * v


def rollout_c(
    m: mujoco.MjModel,
    g: Gains,
    hinge_qadr: np.ndarray,
    q_hat: np.ndarray,
    qvel0: np.ndarray,
    tau_ff: np.ndarray,
    substeps: int,
    hinge_bounds: np.ndarray | None = None,
    on_frame: Callable[[int, mujoco.MjData], None] | None = None,
) -> dict[str, np.ndarray]:
    """Execute H = len(tau_ff) control steps from draft frame 0 in MuJoCo C.

    Args:
      q_hat: (H+1, nq) draft poses; tau_ff: (H, nu) feed-forward in N·m / N (not units).
      hinge_bounds: (H, 2, 29) per-step muscle torque bounds (lo, hi); default ±strength.
      on_frame: called as on_frame(k + 1, d) after control step k (diagnostics: contacts).
    Returns: qpos, qvel (H+1, ·), tau (H, nu) mean over substeps, root residual share,
    power_pos_w (H,) positive muscle power (mean over substeps, as core.execute.rollout)."""
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = q_hat[0], qvel0
    mujoco.mj_forward(m, d)
    h = len(tau_ff)
    n_h = len(hinge_qadr)
    hinge_dadr = np.asarray(hinge_qadr) - 1  # one free joint before the hinges
    qpos, qvel = np.empty((h + 1, m.nq)), np.empty((h + 1, m.nv))
    taus = np.zeros((h, m.nu))
    power = np.zeros(h)
    qpos[0], qvel[0] = d.qpos, d.qvel
    dt_s = m.opt.timestep * substeps
    for k in range(h):
        qd_hat = (q_hat[k + 1, hinge_qadr] - q_hat[k, hinge_qadr]) / dt_s
        vel = root_velocity(q_hat[k], q_hat[k + 1], dt_s, np) if g.root_velocity_target else None
        for s in range(substeps):
            tgt = q_hat[k, hinge_qadr] + (s / substeps) * (q_hat[k + 1, hinge_qadr]
                                                           - q_hat[k, hinge_qadr])  # fmt: skip
            qd = d.qvel[hinge_dadr]
            fb = g.kp * (tgt - d.qpos[hinge_qadr]) + g.kd * (qd_hat - qd)
            lo, hi = (-g.torque_limit, g.torque_limit) if hinge_bounds is None else hinge_bounds[k]
            pd = root_pd(g, d, q_hat[k + 1], vel)
            res = np.clip(tau_ff[k, n_h:] + pd, -g.residual_limit, g.residual_limit)
            if g.balance_gain > 0:
                want = demand(g.balance_gain, pd, res, tau_ff[k, n_h:], g.body_weight_n, np)
                fb = fb + foot_torques_c(m, d, g.foot_site_ids, hinge_dadr, want)
            u = np.clip(tau_ff[k, :n_h] + fb, lo, hi)
            d.ctrl[:] = np.concatenate([u + g.kd * qd, res])  # the model integrates -kd q̇
            mujoco.mj_step(m, d)
            taus[k] += np.concatenate([u, res]) / substeps
            power[k] += np.sum(np.maximum(u * d.qvel[hinge_dadr], 0.0)) / substeps  # as MJX's
        qpos[k + 1], qvel[k + 1] = d.qpos, d.qvel
        if on_frame is not None:
            on_frame(k + 1, d)
        if not np.isfinite(d.qpos).all():
            qpos[k + 1 :], qvel[k + 1 :] = np.nan, np.nan
            break
    return {"qpos": qpos, "qvel": qvel, "tau": taus, "power_pos_w": power}


def frames_c(sim, qpos: np.ndarray, qvel: np.ndarray) -> dict[str, np.ndarray]:
    """Frames 0..H of recorded C states with the keys core.execute.facts.rollout_facts reads
    (as core.execute.frames.frame_facts gives them for MJX). One contact slot per explicit pair
    (MuJoCo's pair order, `c_layout`): the least dist of its active contacts, else the pair's
    geometric distance (mj_geomDistance, capped at BIG_GAP_M), so a keypoint's contact distance
    is continuous above the floor as MJX's sphere-plane dist is."""
    from core.execute.frames import BIG_GAP_M, gaps_to_partners

    m = sim.mj_model
    d = mujoco.MjData(m)
    pairs = _pairs(m)
    lay = c_layout(sim)
    slot = {frozenset(map(int, p)): i for i, p in enumerate(pairs)}
    kp = np.asarray(lay.keypoint_site_ids)
    obj_b = lay.object_body_id
    n, fromto = len(qpos), np.zeros(6)
    dist = np.full((n, len(pairs)), np.nan)
    out = {"keypoint_pos": np.full((n, len(kp), 3), np.nan),
           "keypoint_mat": np.full((n, len(kp), 3, 3), np.nan)}  # fmt: skip
    obj_pos, obj_mat = np.full((n, 3), np.nan), np.full((n, 3, 3), np.nan)
    cpos = np.full((n, len(kp), 3), np.nan)
    owner = {s: j for j, slots in enumerate(lay.keypoint_slots) for s in slots if s >= 0}
    finite = np.isfinite(qpos).all(axis=1) & np.isfinite(qvel).all(axis=1)
    for k in np.nonzero(finite)[0]:
        d.qpos[:], d.qvel[:] = qpos[k], qvel[k]
        mujoco.mj_forward(m, d)
        dk = np.full(len(pairs), np.inf)
        for g, dc in zip(d.contact.geom, d.contact.dist, strict=True):
            i = slot.get(frozenset(map(int, g)))
            if i is not None:
                dk[i] = min(dk[i], float(dc))
        for i in np.nonzero(np.isinf(dk))[0]:
            dk[i] = mujoco.mj_geomDistance(m, d, *map(int, pairs[i]), BIG_GAP_M, fromto)
        dist[k] = dk
        out["keypoint_pos"][k] = d.site_xpos[kp]
        cpos[k] = _keypoint_contact_point_c(d, slot, owner, d.site_xpos[kp])
        out["keypoint_mat"][k] = d.site_xmat[kp].reshape(-1, 3, 3)
        obj_pos[k], obj_mat[k] = d.xpos[obj_b], d.xmat[obj_b].reshape(3, 3)
    half = m.geom_size[lay.object_geom_id]
    gap = gaps_to_partners(lay.keypoint_on_object, out["keypoint_pos"], obj_pos, obj_mat, half)
    out["keypoint_gap"] = np.asarray(gap, dtype=float)

    def slot_min(slots) -> np.ndarray:
        slots = [s for s in slots if s >= 0]
        return dist[:, slots].min(axis=1) if slots else np.full(n, BIG_GAP_M)

    return {
        **out,
        "finite": finite,
        "qpos": qpos,
        "qvel": qvel,
        "contact_dist": dist,
        "keypoint_contact_dist": np.stack([slot_min(s) for s in lay.keypoint_slots], 1),
        "keypoint_contact_pos": cpos,
        "nonfoot_floor": (slot_min(lay.nonfoot_floor_slots) < 0).astype(float),
        "object_floor": (slot_min(lay.object_floor_slots) < 0).astype(float),
    }


def _keypoint_contact_point_c(d, slot: dict, owner: dict, site_pos: np.ndarray) -> np.ndarray:
    """(M, 3) as core.execute.frames.keypoint_contact_point, from MuJoCo C's contacts of each
    keypoint's pair slots (slot: geom pair -> slot, owner: slot -> keypoint; the site where
    none is listed)."""
    out, depth = np.array(site_pos, float), np.full(len(site_pos), np.inf)
    for c in d.contact[: d.ncon]:
        j = owner.get(slot.get(frozenset((int(c.geom1), int(c.geom2))), -1))
        if j is not None and c.dist < depth[j]:
            out[j], depth[j] = c.pos, c.dist
    return out


def _pairs(m: mujoco.MjModel) -> np.ndarray:
    return np.stack([m.pair_geom1, m.pair_geom2], axis=1).astype(int)


def c_layout(sim):
    """The Layout of a SimModel with MuJoCo C's contact slots (one per explicit pair, in pair
    order, as frames_c records them); needs no MJX call."""
    from core.execute.layout import make_layout

    return make_layout(sim, geom_pairs=_pairs(sim.mj_model))


def score_c(sim, draft, out: dict[str, np.ndarray]):
    """core.metrics.compute_metrics of a rollout_c run (frames_c): (metrics, events, facts)."""
    from core.execute.facts import rollout_facts
    from core.metrics import compute_metrics

    lay = c_layout(sim)
    frames = frames_c(sim, out["qpos"], out["qvel"])
    f = rollout_facts(sim, lay, draft, frames, tau=out["tau"], power_pos_w=out["power_pos_w"])
    metrics, events = compute_metrics(f)
    return metrics, events, f
