"""The metrics of one executed trial: a flat dict with units plus event-aligned signals."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from core.metrics.outcome import OutcomeConfig, OutcomeInputs, classify, default_outcome_config
from core.metrics.signals import (
    accel_norm_m_s2,
    box_lowest_point_z_m,
    contact_point_slip_m_s,
    event_window,
    penetration_max_cm,
    quat_angle_deg,
    residual_bw,
    scheduled_slip_peak_at,
    tangential_slip_speed_m_s,
    work_kj,
)

CONTACT_TOL_M = 0.005  # the losses' touching gate: a keypoint's site within 5 mm of its partner
# The metrics' realised-contact gate: a keypoint is in contact when the closest of its MuJoCo
# contact pairs (feet: the 4 sole spheres / floor; palms: palm box / object) has dist <= this
# (negative is penetration): with margin 0 the solver's contact acts exactly there. Unlike the
# site-height gate (site within CONTACT_TOL_M) a sole hovering a few mm up does not count and a
# foot on its heel or toes alone does. No positive tolerance: on wet_floor (C) both soles were
# 0.2-0.6 mm in the air while skidding at 67-69 cm/s (a 1 mm tolerance counted it); the
# kinematic draft (draft-only) plants its soles 1 mm into the floor and its palms 25 mm into
# the box, so its scheduled contacts count too.
CONTACT_DIST_TOL_M = 0.0
EVENT_HALF_WIDTH = 15  # frames either side of an event (0.5 s at 30 Hz)


def metric_settings() -> dict[str, str | float]:
    """How the contact-dependent metrics were measured (a fresh dict for Result.settings)."""
    return {
        "contact_gate": "realised: min MuJoCo contact dist of the keypoint's pairs <= "
        "contact_dist_tol_m (keypoint_contact_dist)",
        "contact_dist_tol_m": CONTACT_DIST_TOL_M,
        "slip": "peak tangential speed of the keypoint body's material point under its deepest "
        "contact over its partner's (feet vs world, palms vs the object), carried rigidly over "
        "each interval scheduled and in contact at both ends (slip_site_peak_cm_s: the keypoint "
        "site's motion instead, which also counts rolling)",
    }


@dataclass(frozen=True)
class RolloutFacts:
    """What the metrics read from one rollout of T control steps (T+1 frames), host arrays.

    keypoints follow core.model KEYPOINTS (feet, then palms); residual (T, 6) and power_pos_w (T,)
    belong to the interval ending at frames 1..T.
    """

    dt_s: float
    finite: np.ndarray  # (T+1,) bool
    pelvis_z_m: np.ndarray  # (T+1,)
    draft_pelvis_z_m: np.ndarray  # (T+1,)
    nonfoot_floor_contact: np.ndarray  # (T+1,) bool
    object_floor_contact: np.ndarray  # (T+1,) bool
    object_pose: np.ndarray  # (T+1, 7)
    object_size_m: tuple[float, float, float]
    object_rest_z_m: float
    goal_pos: np.ndarray  # (3,)
    goal_quat: np.ndarray  # (4,)
    contact_dist_m: np.ndarray  # (T+1, ncon)
    keypoint_pos_m: np.ndarray  # (T+1, M, 3)
    keypoint_normal: np.ndarray  # (T+1, M, 3)
    keypoint_on_object: np.ndarray  # (M,) bool
    keypoint_gap_m: np.ndarray  # (T+1, M) site-to-partner geometric gap
    keypoint_contact_dist_m: np.ndarray  # (T+1, M) min contact dist of the keypoint's pairs
    schedule: np.ndarray  # (T+1, M)
    power_pos_w: np.ndarray  # (T,)
    residual: np.ndarray  # (T, 6)
    joint_limit_excess_deg: np.ndarray  # (T+1,)
    residual_bound_bw: float
    body_weight_n: float
    platform_top_z_m: float
    events: dict[str, int] = field(default_factory=dict)
    stage_bound_frames: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    keypoint_names: tuple[str, ...] = ()  # (M,) names for the metrics (core.model KEYPOINTS)
    # (T+1, M, 3) the keypoint's contact point and (T+1, M, 3, 3) its site's frame
    # (core.execute.frames); None: slip falls back to the keypoint site's motion
    keypoint_contact_pos_m: np.ndarray | None = None
    keypoint_rot: np.ndarray | None = None


def _keypoint_name(f: RolloutFacts, j: int) -> str:
    if j < 0:
        return ""
    return f.keypoint_names[j] if j < len(f.keypoint_names) else str(j)


def realised_contact(f: RolloutFacts) -> np.ndarray:
    """(T+1, M) bool: the keypoint's realised contact (CONTACT_DIST_TOL_M, metric_settings)."""
    return np.asarray(f.keypoint_contact_dist_m) <= CONTACT_DIST_TOL_M


def _finite_or(x: float, fallback: float) -> float:
    return float(x) if math.isfinite(float(x)) else fallback


def slip_intervals(f: RolloutFacts, site_slip: np.ndarray) -> np.ndarray:
    """(T, M) slip per interval k -> k+1: the sliding of the keypoint's contact point
    (signals.contact_point_slip_m_s) where it was recorded, else the site's motion."""
    if f.keypoint_contact_pos_m is None or f.keypoint_rot is None:
        return site_slip
    return contact_point_slip_m_s(
        f.keypoint_contact_pos_m, f.keypoint_pos_m, f.keypoint_rot, f.keypoint_normal,
        f.object_pose, f.keypoint_on_object, f.dt_s,
    )  # fmt: skip


def _event_signals(f: RolloutFacts, slip_m_s: np.ndarray) -> dict[str, np.ndarray]:
    """§4.1 event-aligned signals over ±EVENT_HALF_WIDTH frames (edge values repeated)."""
    w = EVENT_HALF_WIDTH
    t = len(f.pelvis_z_m) - 1
    palms = np.asarray(f.keypoint_on_object, bool)
    hand_acc = accel_norm_m_s2(f.keypoint_pos_m[:, palms], f.dt_s).mean(axis=-1)
    bounds = [int(b) for b in f.stage_bound_frames if 0 < int(b) < t]
    out = {
        "event/offsets_s": np.arange(-w, w + 1) * f.dt_s,
        "event/transition_frames": np.asarray(bounds, dtype=np.int64),
        "event/hand_acc_m_s2": np.stack([event_window(hand_acc, b, w) for b in bounds])
        if bounds
        else np.zeros((0, 2 * w + 1)),
    }
    feet = ~palms
    foot_slip = np.concatenate([np.zeros((1, int(feet.sum()))), slip_m_s[:, feet]], axis=0)
    stance = (f.schedule[:, feet] > 0.5) & realised_contact(f)[:, feet]
    stance_slip = np.max(np.where(stance, foot_slip, 0.0), axis=-1) * 100.0
    lift = int(f.events.get("lift_onset", 0))
    out["event/stance_slip_cm_s"] = event_window(stance_slip, min(lift, t), w)
    sd = box_lowest_point_z_m(f.object_pose, f.object_size_m) - f.platform_top_z_m
    place = int(f.events.get("placement", t))
    out["event/platform_min_sd_m"] = event_window(sd, min(place, t), w)
    return {k: np.nan_to_num(v, nan=0.0, posinf=0.0, neginf=0.0) for k, v in out.items()}


def _outcome_inputs(f: RolloutFacts, res_bw_frames: np.ndarray) -> OutcomeInputs:
    pen = np.maximum(0.0, -np.min(f.contact_dist_m, axis=-1)) * 100.0
    return OutcomeInputs(
        finite=f.finite,
        pelvis_z_m=f.pelvis_z_m,
        draft_pelvis_z_m=f.draft_pelvis_z_m,
        nonfoot_floor_contact=f.nonfoot_floor_contact,
        object_floor_contact=f.object_floor_contact,
        object_pose=f.object_pose,
        object_rest_z_m=f.object_rest_z_m,
        goal_pos=np.asarray(f.goal_pos),
        goal_quat=np.asarray(f.goal_quat),
        penetration_cm=pen,
        joint_limit_excess_deg=f.joint_limit_excess_deg,
        residual_bw=res_bw_frames,
        residual_bound_bw=f.residual_bound_bw,
    )


def compute_metrics(
    f: RolloutFacts, cfg: OutcomeConfig | None = None
) -> tuple[dict[str, float | int | bool | str], dict[str, np.ndarray]]:
    """Flat `phys/...` metrics (JSON-safe scalars) and `event/...` arrays of one trial.

    Metrics cover frames 0..end_frame: a trial terminates at its first failure (paper §3.1).
    """
    cfg = cfg or default_outcome_config()
    res = residual_bw(f.residual, f.body_weight_n) if len(f.residual) else np.zeros(0)
    res_frames = np.concatenate([[0.0], res])
    success, failure, end = classify(_outcome_inputs(f, res_frames), cfg)
    e = end + 1  # frames kept
    site_slip = tangential_slip_speed_m_s(
        f.keypoint_pos_m, f.keypoint_normal, f.object_pose, f.keypoint_on_object, f.dt_s
    )
    slip = slip_intervals(f, site_slip)
    in_contact = realised_contact(f)
    sched = f.schedule > 0.5
    lost = sched[:e] & ~in_contact[:e]
    goal_err = np.linalg.norm(f.object_pose[:e, 0:3] - f.goal_pos[None], axis=-1)
    goal_ang = quat_angle_deg(f.object_pose[:e, 3:7], np.broadcast_to(f.goal_quat, (e, 4)))
    res_kept = res_frames[1:e] if e > 1 else np.zeros(1)
    slip_peak, slip_k, slip_j = scheduled_slip_peak_at(
        slip[: e - 1], f.schedule[:e], in_contact[:e]
    )
    site_peak = scheduled_slip_peak_at(site_slip[: e - 1], f.schedule[:e], in_contact[:e])[0]
    m: dict[str, float | int | bool | str] = {
        "phys/success": bool(success),
        "phys/failure_class": failure,
        "phys/end_frame": int(end),
        "phys/end_time_s": float(end * f.dt_s),
        "phys/penetration_max_cm": penetration_max_cm(f.contact_dist_m[:e]),
        "phys/slip_peak_cm_s": slip_peak,
        # where: the interval's first frame and the keypoint (-1 and "" where nothing slid)
        "phys/slip_peak_frame": slip_k,
        "phys/slip_peak_contact": _keypoint_name(f, slip_j),
        # the same peak of the keypoint sites' motion (sessions 1-14's slip: counts rolling)
        "phys/slip_site_peak_cm_s": site_peak,
        "phys/work_kj": work_kj(f.power_pos_w[: e - 1], f.dt_s),
        "phys/root_residual_peak_bw": float(np.max(res_kept)),
        "phys/root_residual_mean_bw": float(np.mean(res_kept)),
        "phys/object_goal_error_m": float(goal_err[-1]),
        "phys/object_goal_error_deg": float(goal_ang[-1]),
        "phys/pelvis_drop_max_m": float(np.max(f.draft_pelvis_z_m[:e] - f.pelvis_z_m[:e])),
        "phys/contact_loss_share": float(lost.sum() / max(int(sched[:e].sum()), 1)),
        "phys/joint_limit_excess_max_deg": float(np.max(f.joint_limit_excess_deg[:e])),
    }
    bad = [k for k, v in m.items() if isinstance(v, float) and not math.isfinite(v)]
    for k in bad:  # a non-finite number is a diverged trial, never a NaN in JSON
        m[k] = _finite_or(m[k], -1.0)
    if bad:
        m["phys/success"], m["phys/failure_class"] = False, "diverged"
    return m, _event_signals(f, slip)
