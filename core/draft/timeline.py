"""Stage-wise nominal trajectories (joint space + root), blended across boundaries, and the
task-space schedule (feet, box, palms) sampled at the draft frames."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.draft.footsteps import gait_for_speed, plan_walk, walk_drop_m
from core.draft.plan import PALM_OPEN_M, TaskPlan
from core.draft.profiles import blend_weights, minjerk, via_spline
from core.draft.stages import StagePlan

BLEND_WINDOW_S = 0.3
GRASP_CLOSE_SHARE = 0.25  # share of grasp_lift spent closing the palms onto the faces
LIFT_CLEAR_SHARE = 0.5
PLACE_SETTLE_SHARE = 0.85  # the box reaches the goal here; the rest of `place` is a settle


@dataclass(frozen=True)
class Timeline:
    x_nom: np.ndarray  # (K, 35) blended nominal [root pos, root rotvec, hinges]
    feet_pos: np.ndarray  # (K, 2, 3)
    feet_on: np.ndarray  # (K, 2)
    box_pos: np.ndarray  # (K, 3)
    palm_pos: np.ndarray  # (K, 2, 3) targets (valid where palm_active)
    palm_rot: np.ndarray  # (K, 2, 3, 3)
    palm_active: np.ndarray  # (K,) bool: palms constrained (grasp_lift .. release)
    palms_on: np.ndarray  # (K,) 0/1 palm contact (grasp .. release)
    events_s: dict[str, float]
    gait: dict


def _walk(t, span, feet, delta, spec, stature, leg):
    step, _, _ = gait_for_speed(spec.task.transport_speed_m_s, stature, float(np.hypot(*delta)))
    drop = walk_drop_m(leg, step) if step > 0 else 0.0
    return plan_walk(t, span[0], span[1], feet, delta, spec.task.transport_speed_m_s, stature,
                     drop)  # fmt: skip


def _segments(t, sp: StagePlan, keys, tp: TaskPlan, walks) -> list[np.ndarray]:
    """Nominal x(t) of each stage over the whole time axis (held outside the stage)."""
    out = []
    for name in sp.names:
        a, b = sp.span(name)
        dur = b - a
        if name == "approach":
            x = np.repeat(keys["stand0"][None], len(t), 0)
            x[:, 0:3] += walks["approach"].pelvis_offset
        elif name == "carry":
            x = np.repeat(keys["carry"][None], len(t), 0)
            x[:, 0:3] += walks["carry"].pelvis_offset
        else:
            seq = {
                "reach": [(0, "stand_pick"), (1, "pregrasp")],
                "grasp_lift": [(0, "pregrasp"), (GRASP_CLOSE_SHARE, "grasp"),
                               (LIFT_CLEAR_SHARE, "lift"), (1, "carry")],
                "place": [(0, "carry_end")]
                + [((i + 1) * PLACE_SETTLE_SHARE / len(tp.place_via), f"place_{i}")
                   for i in range(len(tp.place_via))] + [(1, f"place_{len(tp.place_via) - 1}")],
                "release": [(0, f"place_{len(tp.place_via) - 1}"), (1, "release")],
                "retreat": [(0, "release"), (min(1.0, 1.2 / dur), "stand_place")],
            }[name]  # fmt: skip
            kt = np.array([a + s * dur for s, _ in seq])
            x = via_spline(t, kt, np.array([keys[k] for _, k in seq]))
        out.append(x)
    return out


def _box_path(t, sp: StagePlan, tp: TaskPlan, carry_walk) -> tuple[np.ndarray, dict]:
    g0, g1 = sp.span("grasp_lift")
    c0, c1 = sp.span("carry")
    p0, p1 = sp.span("place")
    t_grasp = g0 + GRASP_CLOSE_SHARE * (g1 - g0)
    t_clear = g0 + LIFT_CLEAR_SHARE * (g1 - g0)
    t_place = p0 + PLACE_SETTLE_SHARE * (p1 - p0)
    lift = np.array([tp.box0, tp.box0 + np.array([0.0, 0.0, 0.05]), tp.carry_box])
    box = via_spline(t, np.array([t_grasp, t_clear, g1]), lift)
    carry = tp.carry_box + carry_walk.pelvis_offset
    # raise the box during the walk where it must pass above the platform edge
    raise_m = max(0.0, tp.place_via[0][2] - tp.carry_box[2]) if len(tp.place_via) > 2 else 0.0
    ramp = minjerk((t - (c0 + 0.25 * (c1 - c0))) / (0.45 * (c1 - c0)))
    carry[:, 2] += raise_m * ramp
    sel = (t > c0) & (t <= c1)
    box[sel] = carry[sel]
    via = [tp.carry_box + tp.carry_delta + [0, 0, raise_m], *tp.place_via]
    kt = p0 + np.array([i * PLACE_SETTLE_SHARE / (len(via) - 1) for i in range(len(via))]) * (
        p1 - p0
    )
    sel = t > c1
    box[sel] = via_spline(t[sel], kt, np.array(via))
    return box, {"lift_onset": t_grasp, "placement": t_place}


def build_timeline(t, sp: StagePlan, keys, grasp, tp: TaskPlan, sim, facts) -> Timeline:
    spec = sim.spec
    feet_pick = tp.pick_feet
    d_app = feet_pick[0, :2] - facts.foot_pos[0, :2]
    walks = {
        "approach": _walk(t, sp.span("approach"), facts.foot_pos, d_app, spec, sim.stature_m,
                          facts.leg_length_m),
        "carry": _walk(t, sp.span("carry"), feet_pick, tp.carry_delta[:2], spec, sim.stature_m,
                       facts.leg_length_m),
    }  # fmt: skip
    segs = _segments(t, sp, keys, tp, walks)
    w = blend_weights(t, sp.bounds_s, np.full(len(sp.names) - 1, BLEND_WINDOW_S))
    x_nom = np.einsum("kn,nkd->kd", w, np.array(segs))
    _a0, a1 = sp.span("approach")
    feet = np.where((t <= a1)[:, None, None], walks["approach"].feet_pos, walks["carry"].feet_pos)
    on = np.where((t <= a1)[:, None], walks["approach"].feet_on, walks["carry"].feet_on)
    box, ev = _box_path(t, sp, tp, walks["carry"])
    rel_pos, rel_rot = grasp["rel_pos"], grasp["rel_rot"]
    palm_pos = box[:, None, :] + rel_pos[None]  # box stays level: rotation is the identity
    palm_rot = np.repeat(rel_rot[None], len(t), 0)
    normal = palm_rot[:, :, :, 2]
    g0, _ = sp.span("grasp_lift")
    r0, r1 = sp.span("release")
    t_grasp = ev["lift_onset"]
    close = 1.0 - minjerk((t - g0) / (t_grasp - g0))
    open_ = minjerk((t - r0) / (r1 - r0))
    palm_pos = palm_pos - (PALM_OPEN_M * (close + open_))[:, None, None] * normal
    active = (t >= g0) & (t <= r1)
    palms_on = ((t >= t_grasp) & (t < r0)).astype(float)
    ev["release"] = r0
    gait = {k: {"step_length_m": v.step_length_m, "cadence_steps_s": v.cadence_steps_s,
                "steps": v.steps.tolist()} for k, v in walks.items()}  # fmt: skip
    return Timeline(x_nom, feet, on, box, palm_pos, palm_rot, active, palms_on, ev, gait)
