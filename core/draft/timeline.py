"""Stage-wise nominal trajectories (joints + root local to the moving stance frame), blended
across boundaries, and the task-space schedule (feet, box, palms) sampled at the draft frames."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from core.draft.footsteps import StepPlan, sample_walk, walk_drop_m
from core.draft.frames import mat_quat, point_to_world, rz
from core.draft.plan import PALM_OPEN_M, TaskPlan
from core.draft.profiles import blend_weights, minjerk, via_spline
from core.draft.solve_keys import quat_rot
from core.draft.stages import StagePlan

BLEND_WINDOW_S = 0.3
GRASP_CLOSE_SHARE = 0.25  # share of grasp_lift spent closing the palms onto the faces
LIFT_CLEAR_SHARE = 0.4
RISE_SHARE = 0.66  # the box is halfway from the lift to the carry pose here
PLACE_SETTLE_SHARE = 0.95  # the box reaches the goal here; the rest of `place` is a settle
# the place's box segments (arrival -> above the goal -> goal) get time in proportion to
# length ** PLACE_TIME_EXPONENT (1: ∝ length; 0.5: equal peak acceleration of their
# minimum-jerk profiles; 0 = equal times, as before, which pushed the ~20 cm reach-out through
# in a third of the stage at ~5 m/s² while the executed pelvis lagged 9 cm behind; BENCHMARKS
# "The family trials' box landed short"); 1 left the last ~5 cm lowering ~0.17 s at ~1 g, so the
# executed hands overshot the stop by ~4 cm and set the box down late and ahead of its goal
# (8 family trials on the C reference with hand-holds: goal error 0.9-4.5 cm, mean 2.8; at 0.5
# 0.5-3.7, mean 2.0; 0.25 timed one out at 6.4; BENCHMARKS "The set-down's timing", session 27)
PLACE_TIME_EXPONENT = 0.5
# ... except after the rolled grasp (solve_keys.GRASP_ROLL_MIN_RAD: the 1.40 m platform), whose
# box still turns ~30 deg in the hands: there the equal split (0) let the lowering square it to
# 8 deg by the release (success 272, 1.0 cm); timed by length it was released 22 deg off and
# tipped (6.9 cm)
ROLLED_PLACE_TIME_EXPONENT = 0.0
PALM_RAMP_S = 0.3  # the correction takes over / releases the palms over this time
RETREAT_SHARES = (0.45, 0.75)  # withdraw, lower keyframes (share of the retreat)
LOWER_EASE_SHARE = 0.4  # the retreating palm targets ease out over this last share of the lowering
RAISE_SPAN = (0.25, 0.70)  # share of the carry over which the box rises to clear the platform
GRIP_PENETRATION_M = 0.025  # held palms are targeted this far inside the faces: the tracking PD
# error itself is the squeeze a friction grip needs (targets on the faces gave ~10 N per palm and
# the 15 kg box never left the pick-up surface in the C reference)


@dataclass(frozen=True)
class Timeline:
    x_local: np.ndarray  # (K, 35) blended nominal [root pos, root rotvec, hinges] in `frame`
    frame: np.ndarray  # (K, 3) stance frame path (x, y, yaw)
    feet_pos: np.ndarray  # (K, 2, 3)
    feet_yaw: np.ndarray  # (K, 2)
    feet_on: np.ndarray  # (K, 2)
    box_pos: np.ndarray  # (K, 3)
    box_quat: np.ndarray  # (K, 4)
    palm_pos: np.ndarray  # (K, 2, 3) targets (valid where palm_active)
    palm_rot: np.ndarray  # (K, 2, 3, 3)
    palm_active: np.ndarray  # (K,) bool: palms constrained (grasp_lift .. retreat's lower)
    palm_free: np.ndarray  # (K,) bool: palm orientation free (withdrawing after release)
    palm_weight: np.ndarray  # (K,) [0, 1] weight of the palm targets in the correction
    palms_on: np.ndarray  # (K,) 0/1 palm contact (grasp .. release)
    events_s: dict[str, float]
    gait: dict
    walk_drop_m: np.ndarray  # (K,) the walk's pelvis drop (footsteps.walk_drop_m; 0 outside)
    palm_roll_share: float | None = None  # the held palms' roll weight (solve_keys._grasp)


def place_shares(via, exponent: float = PLACE_TIME_EXPONENT) -> np.ndarray:
    """(len(via),) the shares of `place` at which the box passes its waypoints: 0 at arrival,
    PLACE_SETTLE_SHARE at the goal, each segment's time ∝ its length ** PLACE_TIME_EXPONENT."""
    via = np.asarray(via, float)
    seg = np.linalg.norm(np.diff(via, axis=0), axis=1)
    w = np.maximum(seg, 1e-3) ** exponent
    return PLACE_SETTLE_SHARE * np.concatenate([[0.0], np.cumsum(w) / w.sum()])


def _segments(t, sp: StagePlan, keys, place_via, walk_offset,
              exponent: float = PLACE_TIME_EXPONENT) -> list[np.ndarray]:  # fmt: skip
    """Nominal local x(t) of each stage over the whole time axis (held outside the stage)."""
    n_place = len(place_via) - 1
    shares = place_shares(place_via, exponent)
    last = f"place_{n_place - 1}"
    r0, r1 = RAISE_SPAN
    out = []
    for name in sp.names:
        a, b = sp.span(name)
        dur = b - a
        seq = {
            "approach": [(0, "stand"), (1, "stand")],
            "reach": [(0, "stand"), (0.6, "crouch"), (1, "pregrasp")] if "crouch" in keys
            else [(0, "stand"), (1, "pregrasp")],
            "grasp_lift": [(0, "pregrasp"), (GRASP_CLOSE_SHARE, "grasp"),
                           (LIFT_CLEAR_SHARE, "lift"), (RISE_SHARE, "rise"), (1, "carry")],
            "carry": [(0, "carry"), (r0, "carry"), (r1, "carry_end"), (1, "carry_end")],
            "place": [(0, "carry_end")]
            + [(float(shares[i + 1]), f"place_{i}") for i in range(n_place)]
            + [(1, last)],
            "release": [(0, last), (1, "release")],
            "retreat": [(0, "release"), (RETREAT_SHARES[0], "withdraw"),
                        (RETREAT_SHARES[1], "lower"), (1.0, "stand")],
        }[name]  # fmt: skip
        kt = np.array([a + s * dur for s, _ in seq])
        x = via_spline(t, kt, np.array([keys[k] for _, k in seq]))
        if name == "carry":
            x[:, 0:3] += walk_offset
        out.append(x)
    return out


def _box_path(
    t, sp: StagePlan, tp: TaskPlan, walk, exponent: float = PLACE_TIME_EXPONENT
) -> tuple[np.ndarray, np.ndarray, dict]:
    g0, g1 = sp.span("grasp_lift")
    c0, c1 = sp.span("carry")
    p0, p1 = sp.span("place")
    t_grasp = g0 + GRASP_CLOSE_SHARE * (g1 - g0)
    t_clear = g0 + LIFT_CLEAR_SHARE * (g1 - g0)
    t_place = p0 + PLACE_SETTLE_SHARE * (p1 - p0)
    carry_box = point_to_world(tp.pick_frame, tp.carry_local)
    lift_box = tp.box0 + np.array([0.0, 0.0, 0.05])
    lift = np.array([tp.box0, lift_box, 0.5 * (lift_box + carry_box), carry_box])
    t_rise = g0 + RISE_SHARE * (g1 - g0)
    box = via_spline(t, np.array([t_grasp, t_clear, t_rise, g1]), lift)
    rot0 = quat_rot(tp.box_quat)
    yaw = np.where(t > c0, walk.frame[:, 2] - tp.pick_frame[2], 0.0)
    yaw = np.where(t > c1, tp.turn_rad, yaw)
    # during the walk the box rides with the stance frame (and the pelvis sway/drop), rising
    # over RAISE_SPAN to pass above the platform edge
    ramp = minjerk((t - (c0 + RAISE_SPAN[0] * (c1 - c0))) / (np.ptp(RAISE_SPAN) * (c1 - c0)))
    local = tp.carry_local + walk.offset * np.array([1.0, 1.0, 0.0])  # sways, does not drop
    local[:, 2] += tp.raise_m * ramp
    sel = (t > c0) & (t <= c1)
    for k in np.nonzero(sel)[0]:
        box[k] = point_to_world(walk.frame[k], local[k])
    kt = p0 + place_shares(tp.place_via, exponent) * (p1 - p0)
    sel = t > c1
    box[sel] = via_spline(t[sel], kt, np.array(tp.place_via))
    quat = np.array([mat_quat(rz(float(a)) @ rot0) for a in yaw])
    return box, quat, {"lift_onset": t_grasp, "placement": t_place}


def _palm_path(t, sp: StagePlan, box, box_quat, grasp, t_grasp: float, free_palms: dict):
    """Palm targets: palm-in-box poses on the box path, opened by PALM_OPEN_M before the grasp
    and during release; in the retreat the open palms follow a Cartesian path back over the
    worker's side of the surface edge and down (release -> withdraw -> lower), orientation
    free, before the arms hang (the targets let go late in the lowering). Returns
    (pos (K,2,3), rot (K,2,3,3), active, free, weight)."""
    box_rot = np.array([quat_rot(q) for q in box_quat])
    palm_pos = box[:, None, :] + np.einsum("kij,pj->kpi", box_rot, grasp["rel_pos"])
    palm_rot = np.einsum("kij,pjl->kpil", box_rot, grasp["rel_rot"])
    g0, _ = sp.span("grasp_lift")
    r0, r1 = sp.span("release")
    close = 1.0 - minjerk((t - g0) / (t_grasp - g0))
    open_ = minjerk((t - r0) / (r1 - r0))
    squeeze = GRIP_PENETRATION_M * (1.0 - close) * (1.0 - open_)
    offset = squeeze - PALM_OPEN_M * (close + open_)
    palm_pos = palm_pos + offset[:, None, None] * palm_rot[:, :, :, 2]
    # closing palms slide from the unshifted open pose onto the grip (solve_keys._grasp)
    shift = np.einsum("kij,pj->kpi", box_rot, grasp.get("open_shift", np.zeros((2, 3))))
    pre = t < t_grasp
    palm_pos[pre] = palm_pos[pre] + close[pre, None, None] * shift[pre]
    a, b = sp.span("retreat")
    kt = np.array([r1, a + RETREAT_SHARES[0] * (b - a), a + RETREAT_SHARES[1] * (b - a)])
    end = int(np.searchsorted(t, r1, side="right"))
    path = np.array([palm_pos[max(end - 1, 0)], free_palms["withdraw"], free_palms["lower"]])
    sel = t > r1
    palm_pos[sel] = via_spline(t[sel], kt, path.reshape(3, -1)).reshape(-1, 2, 3)
    # eased out over the last LOWER_EASE_SHARE of the lowering only: eased out over the whole
    # PALM_RAMP_S before the lower keyframe (0.3 s, about all of a 0.6-0.75 scaled retreat's
    # lowering), the hands followed the joint-space blend withdraw -> lower, which swings them
    # forward, and a palm passed 0.1 mm from the platform edge in the nominal and 2.7 cm into it
    # at dt = 1/15 s (the e2e viewer's draft)
    ramp = min(PALM_RAMP_S, LOWER_EASE_SHARE * (kt[-1] - kt[-2]))
    weight = minjerk((t - g0) / PALM_RAMP_S) * (1.0 - minjerk((t - kt[-1]) / ramp + 1))
    return palm_pos, palm_rot, (t >= g0) & (t <= kt[-1]), t > r1, weight


def build_timeline(t, sp: StagePlan, keys, grasp, tp: TaskPlan, steps: StepPlan, sim, facts,
                   free_palms: dict) -> Timeline:  # fmt: skip
    c0, _ = sp.span("carry")
    drop = walk_drop_m(facts.leg_length_m, steps.step_length_m) if steps.swings else 0.0
    walk = sample_walk(t, c0, steps, tp.foot_local, drop)
    expo = ROLLED_PLACE_TIME_EXPONENT if grasp.get("rolled") else PLACE_TIME_EXPONENT
    segs = _segments(t, sp, keys, tp.place_via, walk.offset, expo)
    w = blend_weights(t, sp.bounds_s, np.full(len(sp.names) - 1, BLEND_WINDOW_S))
    x_local = np.einsum("kn,nkd->kd", w, np.array(segs))
    box, box_quat, ev = _box_path(t, sp, tp, walk, expo)
    t_grasp = ev["lift_onset"]
    palm_pos, palm_rot, active, free, weight = _palm_path(t, sp, box, box_quat, grasp, t_grasp,
                                                  free_palms)  # fmt: skip
    r0, _ = sp.span("release")
    palms_on = ((t >= t_grasp) & (t < r0)).astype(float)
    ev["release"] = r0
    gait = {"carry": {"step_length_m": steps.step_length_m,
                      "cadence_steps_s": steps.cadence_steps_s,
                      "pivot_steps": steps.n_turn_steps, "turn_deg": float(np.degrees(tp.turn_rad)),
                      "steps": walk.steps}}  # fmt: skip
    return Timeline(
        x_local,
        walk.frame,
        walk.feet_pos,
        walk.feet_yaw,
        walk.feet_on,
        box,
        box_quat,
        palm_pos,
        palm_rot,
        active,
        free,
        weight,
        palms_on,
        ev,
        gait,
        -walk.offset[:, 2],
        grasp.get("hold_roll_share"),
    )


def hold_where_grasped(tl: Timeline, t: np.ndarray, sp: StagePlan, palm_site: np.ndarray,
                       k0: int) -> tuple[Timeline, np.ndarray, np.ndarray]:  # fmt: skip
    """Where the corrected palms closed on the faces at the lift onset (frame k0), the draft
    holds the box: (timeline, miss (2, 3) in the box frame, share (K,)).

    The balance pass puts the COM over the soles by shifting the pelvis back, and the straight
    arms then miss their grasp targets: the palms close 2.4-4.1 cm above the faces' centre.
    The draft used to slide them down the faces to the centre through the lift (9-16 cm/s)
    while the executed grip held, so the executed box rode that much under the draft's, landed
    early on the platform and the palms slid down it (BENCHMARKS "The draft's grip is rigid",
    session 21). Now the palms keep the miss along the faces (not the squeeze into them): the
    box rides that much lower in their grip (box_shift) to the place, where the palm targets
    take the miss on (share 0 -> 1 over the place's travel), so the box lands on its goal with
    the palms where they closed. (Taking it on in the walk's raise instead put the palms 3 cm
    higher on the carried box, the straight arms pulled the pelvis 2 cm back and the knees
    locked at the walk's end: a fall and a timeout in 4 trials.)"""
    rot0 = quat_rot(tl.box_quat[k0])
    miss = (rot0.T @ (palm_site - tl.palm_pos[k0]).T).T  # (2, 3) box frame
    normal = np.einsum("ij,pj->pi", rot0.T, tl.palm_rot[k0, :, :, 2])
    miss = miss - np.sum(miss * normal, axis=1, keepdims=True) * normal
    p0, _ = sp.span("place")
    p1 = tl.events_s["placement"] - PALM_RAMP_S
    share = minjerk((t - p0) / max(p1 - p0, 1e-6))
    frames = np.arange(len(t))
    end = int(np.argmax(tl.palm_free)) if tl.palm_free.any() else len(t)  # the release ends
    fade = 1.0 - minjerk((frames - end) / (PALM_RAMP_S / float(t[1] - t[0])))
    box_rot = np.array([quat_rot(q) for q in tl.box_quat])
    on = share * fade  # after the release the palms' free path eases the miss out
    shift = np.einsum("kij,pj->kpi", box_rot[np.minimum(frames, end)], miss) * on[:, None, None]
    return dataclasses.replace(tl, palm_pos=tl.palm_pos + shift), miss, share


def box_shift(tl: Timeline, t: np.ndarray, sp: StagePlan, palm_site: np.ndarray,
              miss: np.ndarray, share: np.ndarray) -> np.ndarray:  # fmt: skip
    """(K, 3) shift of the held box from its planned path that keeps it rigid in the corrected
    palms' grip (hold_where_grasped): the palms' mean miss of their targets, less the onset miss
    the targets have not yet taken on. Zero at the lift onset; eased out over PALM_RAMP_S before
    the placement (the box lands on the goal); never below its rest height (frame 0) in
    the lift."""
    t_on, t_place = tl.events_s["lift_onset"], tl.events_s["placement"]
    w = (t >= t_on) * (1.0 - minjerk((t - (t_place - PALM_RAMP_S)) / PALM_RAMP_S))
    box_rot = np.array([quat_rot(q) for q in tl.box_quat])
    onset = np.einsum("kij,j->ki", box_rot, miss.mean(0)) * (1.0 - share)[:, None]
    out = w[:, None] * (np.mean(palm_site - tl.palm_pos, axis=1) - onset)
    g0, g1 = sp.span("grasp_lift")
    lift = (t >= g0) & (t <= g1)
    out[lift, 2] = np.maximum(out[lift, 2], tl.box_pos[0, 2] - tl.box_pos[lift, 2])
    return out
