"""One stored variant (job result + rollout arrays) and the per-frame signals it is coloured by."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from planner_ui.data import VariantData

log = logging.getLogger("exechoi.planner_ui")

# name -> (label, unit, colour-scale low, colour-scale high)
SIGNALS: dict[str, tuple[str, str, float, float]] = {
    "slip": ("contact slip speed", "cm/s", 0.0, 10.0),
    "effort": ("joint effort", "% of strength", 0.0, 100.0),
    "penetration": ("penetration depth", "cm", 0.0, 2.0),
    "reba": ("REBA score", "-", 1.0, 12.0),
}
KEYPOINT_ON_OBJECT = np.array([False, False, True, True])  # core.model KEYPOINTS order
CONTACT_GAP_M = 0.005  # a keypoint body counts as in contact within 5 mm (as core.metrics)


@dataclass(frozen=True)
class FrameContacts:
    """Contacts of one frame in world coordinates: points (n, 3), forces (n, 3) N."""

    points_m: np.ndarray
    forces_n: np.ndarray


@dataclass(frozen=True)
class VariantScene:
    """Host-derived per-frame data of one variant: qpos, per-body signals, contacts, goal."""

    data: VariantData
    mj_model: mujoco.MjModel
    dt_s: float
    qpos: np.ndarray  # (T+1, nq)
    body_signal: dict[str, np.ndarray]  # name -> (T+1, nbody), units in SIGNALS
    contacts: list[FrameContacts]
    goal_pos_m: np.ndarray
    goal_quat: np.ndarray
    goal_tol_m: float
    object_size_m: tuple[float, float, float]
    force_source: str  # "stored" | "host re-evaluation (mj_forward)" | "none"
    notes: tuple[str, ...] = ()

    @property
    def frames(self) -> int:
        return int(self.qpos.shape[0])


def _frame_contacts(m: mujoco.MjModel, d: mujoco.MjData, with_force: bool) -> FrameContacts:
    pts, frc = [], []
    f6 = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        pts.append(np.array(c.pos))
        if with_force:
            mujoco.mj_contactForce(m, d, i, f6)
            frame = np.array(c.frame).reshape(3, 3)  # rows: normal, tangent1, tangent2
            frc.append(frame.T @ f6[:3])
        else:
            frc.append(np.zeros(3))
    if not pts:
        return FrameContacts(np.zeros((0, 3)), np.zeros((0, 3)))
    return FrameContacts(np.asarray(pts), np.asarray(frc))


def _host_pass(sim: Any, arrays: dict[str, np.ndarray], qpos: np.ndarray) -> dict[str, Any]:
    """Per-frame host kinematics + collision (and constraint forces when qvel and tau exist).

    No time step is taken: each stored state is evaluated where it is (mj_fwdPosition, or
    mj_forward for the contact forces of the stored state and actuator command)."""
    m = sim.mj_model
    d = mujoco.MjData(m)
    n = qpos.shape[0]
    qvel, tau = arrays.get("qvel"), arrays.get("tau")
    with_force = (
        qvel is not None and tau is not None and qvel.shape == (n, m.nv) and tau.shape[1] == m.nu
    )
    kp_ids = np.asarray(sim.keypoint_site_ids, int)
    kp_body = m.site_bodyid[kp_ids]
    # each keypoint's partner body: the box for the palms, the world (floor, scene) for the feet
    partner = np.where(KEYPOINT_ON_OBJECT, int(sim.body_ids["object"]), 0)
    kp_pos = np.zeros((n, len(kp_ids), 3))
    kp_rot = np.zeros((n, len(kp_ids), 3, 3))
    kp_contact = np.zeros((n, len(kp_ids), 3))
    pen = np.zeros((n, m.nbody))
    touching = np.zeros((n, m.nbody), bool)
    contacts = []
    for k in range(n):
        d.qpos[:] = qpos[k]
        if with_force:
            d.qvel[:] = qvel[k]
            d.ctrl[:] = tau[min(k, len(tau) - 1)]
            mujoco.mj_forward(m, d)
        else:
            mujoco.mj_fwdPosition(m, d)
        kp_pos[k] = d.site_xpos[kp_ids]
        kp_rot[k] = d.site_xmat[kp_ids].reshape(-1, 3, 3)
        kp_contact[k] = kp_pos[k]
        depth = np.full(len(kp_ids), np.inf)
        for i in range(d.ncon):
            c = d.contact[i]
            b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
            for b in (b1, b2):
                pen[k, b] = max(pen[k, b], -float(c.dist) * 100.0)
                touching[k, b] |= float(c.dist) < CONTACT_GAP_M
            for j, kb in enumerate(kp_body):  # the keypoint's deepest contact with its partner
                other = b2 if kb == b1 else b1 if kb == b2 else None
                if other == partner[j] and c.dist < depth[j]:
                    kp_contact[k, j], depth[j] = c.pos, c.dist
        contacts.append(_frame_contacts(m, d, with_force))
    return {
        "kp_pos": kp_pos,
        "kp_rot": kp_rot,
        "kp_contact": kp_contact,
        "pen_cm": pen,
        "touching": touching,
        "contacts": contacts,
        "force_source": "host re-evaluation (mj_forward)" if with_force else "none",
    }


def _effort_pct(sim: Any, tau: np.ndarray | None, n: int) -> np.ndarray:
    """(n, nbody) max |τ| / strength over the hinges of each body, % (frame k uses τ[k])."""
    m = sim.mj_model
    out = np.zeros((n, m.nbody))
    if tau is None or len(tau) == 0:
        return out
    nh = len(sim.hinge_names)
    pct = np.abs(np.asarray(tau, float)[:, :nh]) / np.asarray(sim.torque_limit, float) * 100.0
    rows = pct[np.minimum(np.arange(n), len(pct) - 1)]
    for i, name in enumerate(sim.hinge_names):
        b = int(m.jnt_bodyid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)])
        out[:, b] = np.maximum(out[:, b], rows[:, i])
    return out


def _slip_cm_s(sim: Any, host: dict[str, Any], qpos: np.ndarray, dt_s: float) -> np.ndarray:
    """(n, nbody) tangential slip of each keypoint over its partner while touching, cm/s: the
    product's slip (core.metrics.signals.contact_point_slip_m_s, at the keypoint's deepest
    contact with its partner), so a foot or palm rolling over its contact does not light up."""
    from core.metrics.signals import contact_point_slip_m_s

    m = sim.mj_model
    n = qpos.shape[0]
    out = np.zeros((n, m.nbody))
    if n < 2:
        return out
    a = int(sim.object_qpos_adr)
    normal = host["kp_rot"][:, :, :, 2]
    slip = contact_point_slip_m_s(host["kp_contact"], host["kp_pos"], host["kp_rot"], normal,
                                  qpos[:, a : a + 7], KEYPOINT_ON_OBJECT, dt_s)  # fmt: skip
    slip = np.concatenate([np.zeros((1, slip.shape[1])), slip], axis=0) * 100.0
    for j, sid in enumerate(np.asarray(sim.keypoint_site_ids, int)):
        b = int(m.site_bodyid[sid])
        out[:, b] = np.where(host["touching"][:, b], np.maximum(out[:, b], slip[:, j]), out[:, b])
    return out


def _reba(sim: Any, data: VariantData, host: dict[str, Any], qpos: np.ndarray) -> np.ndarray:
    """(n,) REBA score per frame from core.ergonomics (posture only; needs no torques)."""
    from core.ergonomics import SimFacts, evaluate_rollout

    n = qpos.shape[0]
    arrays = {
        "qpos": qpos,
        "keypoint_pos": data.arrays.get("keypoint_pos", host["kp_pos"]),
        "joint_tau": np.zeros((max(n - 1, 1), len(sim.hinge_names))),
    }
    if "contacts" in data.arrays:
        arrays["contacts"] = data.arrays["contacts"]
    events = {k: int(v) for k, v in _events(data).items()}
    rep = evaluate_rollout(sim.spec, SimFacts.from_sim(sim), arrays, events)
    return np.asarray(rep.series["reba"], float)[:n]


def _events(data: VariantData) -> dict[str, Any]:
    rep = data.summary.get("draft_report") or {}
    ev = rep.get("events") if isinstance(rep, dict) else None
    return {k: v for k, v in (ev or {}).items() if isinstance(v, int | float)}


def _goal(sim: Any, data: VariantData) -> tuple[np.ndarray, np.ndarray]:
    """The object's goal pose: the draft's if reported, else centred on the platform top."""
    rep = data.summary.get("draft_report") or {}
    if isinstance(rep, dict) and rep.get("goal_pos") is not None:
        q = rep.get("goal_quat") or [1.0, 0.0, 0.0, 0.0]
        return np.asarray(rep["goal_pos"], float), np.asarray(q, float)
    p = sim.spec.scene.platform
    size = sim.mj_model.geom_size[sim.geom_ids["object_geom"]]
    pos = np.array([p.position_m[0], p.position_m[1], p.height_m + size[2]])
    return pos, np.array([1.0, 0.0, 0.0, 0.0])


def derive(sim: Any, data: VariantData) -> VariantScene:
    """Every per-frame quantity the comparison view draws, computed once on the host."""
    from core.metrics.outcome import default_outcome_config

    m = sim.mj_model
    if "qpos" not in data.arrays:
        raise ValueError(f"job {data.job_id}: rollout has no 'qpos' array")
    qpos = np.asarray(data.arrays["qpos"], float)
    if qpos.ndim != 2 or qpos.shape[1] != m.nq:
        raise ValueError(f"job {data.job_id}: qpos shape {qpos.shape}, expected (T+1, {m.nq})")
    dt_s = float(sim.spec.execution.dt_s)
    host = _host_pass(sim, data.arrays, qpos)
    notes: list[str] = []
    human = np.array([0 < b < m.nbody and b != sim.body_ids["object"] for b in range(m.nbody)])
    signals = {
        "slip": _slip_cm_s(sim, host, qpos, dt_s),
        "effort": _effort_pct(sim, data.arrays.get("tau"), qpos.shape[0]),
        "penetration": host["pen_cm"],
    }
    if data.arrays.get("tau") is None:
        notes.append("no stored torques: effort is zero")
    try:
        reba = _reba(sim, data, host, qpos)
        signals["reba"] = np.where(human[None, :], reba[:, None], 0.0)
    except Exception as exc:  # scoring is optional for drawing; say why it is missing
        log.warning("REBA series unavailable for %s: %s", data.job_id, exc)
        notes.append(f"REBA unavailable: {exc}")
        signals["reba"] = np.zeros_like(host["pen_cm"])
    goal_pos, goal_quat = _goal(sim, data)
    size = m.geom_size[sim.geom_ids["object_geom"]] * 2.0
    return VariantScene(
        data=data,
        mj_model=m,
        dt_s=dt_s,
        qpos=qpos,
        body_signal=signals,
        contacts=host["contacts"],
        goal_pos_m=goal_pos,
        goal_quat=goal_quat,
        goal_tol_m=float(default_outcome_config().goal_pos_tol_m),
        object_size_m=(float(size[0]), float(size[1]), float(size[2])),
        force_source=host["force_source"],
        notes=tuple(notes),
    )


def build_scene(data: VariantData) -> VariantScene:
    """Build the variant's model from its stored spec (core.model) and derive its signals.

    Hand-holds (task.coupling "good") are drawn where the run placed them: its settings record
    each lip's box-frame centre (core.model.fit_handles), which the built model does not know."""
    from core.model import build, place_handles
    from core.spec import parse_spec

    sim = build(parse_spec(data.spec))
    lips = data.settings.get("hand_hold_pos_m")
    if lips:
        sim = place_handles(sim, lips, put_mjx=False)
    return derive(sim, data)
