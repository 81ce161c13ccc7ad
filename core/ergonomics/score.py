"""score_rollout: every ergonomics score of one executed rollout, as a flat `ergo/...` dict."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.ergonomics import lowback, niosh, posture, reba, rula, strength
from core.ergonomics.angles import TaskAdders
from core.ergonomics.anthro import upper_body_fraction
from core.ergonomics.niosh_rollout import niosh_scores

STATIC_HOLD_S = 60.0  # REBA/RULA "static > 1 min"
REPEATED_PER_MIN = 4.0  # REBA/RULA "repeated > 4/min"


@dataclass(frozen=True)
class SimFacts:
    """What the scorer needs from the built model, as plain values (no core.model import)."""

    hinge_names: tuple[str, ...]
    torque_limit: np.ndarray  # (29,) N·m, 50th-percentile strength of this worker
    body_mass_kg: float
    stature_m: float
    dt_s: float  # control step: frame k is at t = k · dt_s
    sex: str = "male"
    hinge_qpos_adr: np.ndarray | None = None  # (29,); default 7 + arange(29) (after the root)
    settings: dict = field(default_factory=dict)

    @classmethod
    def from_sim(cls, sim: Any) -> SimFacts:
        """Duck-typed from a core.model.SimModel (read by attribute, never imported here)."""
        return cls(
            hinge_names=tuple(sim.hinge_names),
            torque_limit=np.asarray(sim.torque_limit, float),
            body_mass_kg=float(sim.body_mass_kg),
            stature_m=float(sim.stature_m),
            dt_s=float(sim.spec.execution.dt_s),
            sex=str(sim.spec.worker.sex),
            hinge_qpos_adr=np.asarray(sim.hinge_qpos_adr, int),
        )


@dataclass(frozen=True)
class ErgoReport:
    """Scores (flat, JSON-safe) and per-frame series for plots (arrays, (H+1,) or (H,))."""

    scores: dict[str, Any]
    series: dict[str, np.ndarray]


def _hold_mask(n: int, events: dict[str, int]) -> np.ndarray:
    """Frames where the hands carry the object: lift_onset ≤ k ≤ placement."""
    m = np.zeros(n, bool)
    if "lift_onset" in events:
        end = events.get("placement", events.get("release", n - 1))
        m[int(events["lift_onset"]) : int(end) + 1] = True
    return m


def _adders(spec, facts: SimFacts, hold: np.ndarray, pa, load_kg: float) -> TaskAdders:
    n = len(hold)
    hold_s = hold.sum() * facts.dt_s
    arm = pa.upper_arm_flex_deg
    # trunk and arms only: a walking knee swings ~60° in 0.3 s every step, which is gait, not
    # the "rapid large posture change" REBA means
    big = np.column_stack([pa.trunk_flex_deg, arm[:, 0], arm[:, 1]])
    return TaskAdders(
        load_kg=np.where(hold, load_kg, 0.0),
        shock=np.zeros(n, bool),
        static=np.full(n, hold_s > STATIC_HOLD_S) & hold,
        repeated=np.full(n, spec.task.frequency_per_min > REPEATED_PER_MIN),
        rapid_change=posture.rapid_change(big, facts.dt_s),
        coupling=spec.task.coupling,
    )


def _peak(prefix: str, final: np.ndarray, dt_s: float, level_fn) -> dict[str, Any]:
    k = int(np.argmax(final))
    level, label = level_fn(int(final[k]))
    return {
        f"ergo/{prefix}_peak": int(final[k]),
        f"ergo/{prefix}_peak_frame": k,
        f"ergo/{prefix}_peak_t_s": k * dt_s,
        f"ergo/{prefix}_action_level": level,
        f"ergo/{prefix}_action": label,
        f"ergo/{prefix}_mean": float(final.mean()),
    }


def evaluate_rollout(spec, facts: SimFacts, arrays: dict, events: dict[str, int]) -> ErgoReport:
    """All scores and series of one rollout.

    Args:
      spec: the VariantSpec (object mass, task frequency/duration/coupling, worker sex).
      facts: SimFacts.
      arrays: `qpos` (H+1, nq), `tau` (H, nu) with the 29 hinge motors first (N·m), or
        `joint_tau` (H, 29): the net joint torque (actuator minus the implicit PD damping
        α·kd·q̇), preferred when present because the muscle must supply the damping part too;
        `keypoint_pos` (H+1, 4, 3) in KEYPOINTS order; optional `contacts` (H+1, 4) 0/1
        (without it, foot contact comes from foot-site height and two hands are assumed).
      events: frame indices, `lift_onset` and `placement` used (and `release` if present).
    """
    qpos = np.asarray(arrays["qpos"], float)
    tau, torque_source = _hinge_torques(arrays, len(facts.hinge_names))
    kp = np.asarray(arrays["keypoint_pos"], float)
    bad = [k for k, a in (("qpos", qpos), ("tau", tau), ("keypoint_pos", kp))
           if not np.isfinite(a).all()]  # fmt: skip
    if bad:
        why = f"not scored: non-finite values in {', '.join(bad)} (a diverged rollout)"
        return ErgoReport({"ergo/status": why, "ergo/niosh_li": None}, {})
    n = qpos.shape[0]
    adr = facts.hinge_qpos_adr
    adr = 7 + np.arange(len(facts.hinge_names)) if adr is None else np.asarray(adr, int)
    hinge, root_q = qpos[:, adr], qpos[:, 3:7]
    contacts = arrays.get("contacts")
    feet = (np.asarray(contacts)[:, 0:2] > 0.5) if contacts is not None else (
        posture.feet_contact_from_height(kp))  # fmt: skip
    pa = posture.extract(hinge, facts.hinge_names, root_q, feet)
    load_kg = float(spec.object.resolved_mass_kg())
    hold = _hold_mask(n, events)
    adders = _adders(spec, facts, hold, pa, load_kg)
    rb, ru = reba.score(pa, adders), rula.score(pa, adders)
    out: dict[str, Any] = {
        "ergo/status": "scored",
        "ergo/load_kg": load_kg,
        "ergo/frames": n,
        "ergo/dt_s": facts.dt_s,
        "ergo/torque_source": torque_source,
    }
    out |= niosh_scores(spec, kp, root_q, contacts, events, load_kg)
    out |= _peak("reba", rb.final, facts.dt_s, reba.action_level)
    out |= _peak("rula", ru.final, facts.dt_s, rula.action_level)
    load_scores, load_series = _load_scores(facts, tau, hinge, root_q, np.where(hold, load_kg, 0.0))
    out |= load_scores
    if arrays.get("required_tau") is not None:
        req = np.asarray(arrays["required_tau"], float)[:, : len(facts.hinge_names)]
        if np.isfinite(req).all():
            req_scores, req_series = strength.required_summary(
                req, facts.torque_limit, facts.hinge_names, facts.dt_s
            )
            out |= req_scores
            load_series |= req_series
        else:
            out["ergo/required_strength_source"] = "not scored: non-finite required_tau"
    series = {
        "t_s": np.arange(n) * facts.dt_s,
        "reba": rb.final,
        "rula": ru.final,
        "trunk_flex_deg": pa.trunk_flex_deg,
        **load_series,
    }
    return ErgoReport(out, series)


def _hinge_torques(arrays: dict, n_h: int) -> tuple[np.ndarray, str]:
    """(H, 29) hinge torques: the net `joint_tau` when given, else the actuator `tau`."""
    if arrays.get("joint_tau") is not None:
        return np.asarray(arrays["joint_tau"], float), "joint_tau"
    if arrays.get("tau") is not None:
        return np.asarray(arrays["tau"], float)[:, :n_h], "actuator tau"
    raise ValueError("arrays: needs tau (H, nu) or joint_tau (H, 29) in N·m")


def _load_scores(facts: SimFacts, tau, hinge, root_q, hand_load_kg) -> tuple[dict, dict]:
    """L4/L5 load and strength demand from the hinge torques (H rows)."""
    idx = {nm: i for i, nm in enumerate(facts.hinge_names)}
    lum = [idx["lumbar_flex"], idx["lumbar_bend"], idx["lumbar_twist"]]
    frac = upper_body_fraction(facts.sex)
    nt = tau.shape[0]
    axis = posture.trunk_axis_world(root_q[:nt], hinge[:nt, lum[0]], hinge[:nt, lum[1]])
    lb = lowback.l4l5_load(tau[:, lum], axis, frac * facts.body_mass_kg, hand_load_kg[:nt])
    scores = lowback.summarise(lb, facts.dt_s) | {"ergo/l4l5_upper_body_fraction": frac}
    ratio = strength.demand_ratio(tau, facts.torque_limit)
    st_scores, st_series = strength.summarise(ratio, facts.hinge_names, facts.dt_s)
    series = {
        "l4l5_moment_nm": lb.moment_nm,
        "l4l5_compression_n": lb.compression_n,
        "l4l5_shear_n": lb.shear_n,
        **st_series,
    }
    return scores | st_scores, series


def score_rollout(spec, facts: SimFacts, arrays: dict, events: dict[str, int]) -> dict[str, Any]:
    """The flat `ergo/...` dict of one rollout (see evaluate_rollout for the inputs)."""
    return evaluate_rollout(spec, facts, arrays, events).scores


__all__ = ["ErgoReport", "SimFacts", "evaluate_rollout", "niosh", "score_rollout"]
