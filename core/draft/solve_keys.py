"""Solve the draft's keyframes with the one compiled IK solver (pre-grasp ... release), each in
its stance frame (the pick-up stance for reach/grasp/lift/carry, the platform stance after)."""

from __future__ import annotations

import mujoco
import numpy as np

from core.draft.frames import (
    point_to_local,
    point_to_world,
    root_to_world,
    rot_to_local,
    rot_to_world,
    rz,
)
from core.draft.keyframes import (
    PALM_ROLL_SHARE,
    TECHNIQUE_PRIOR,
    UPRIGHT_PRIOR,
    Keyframer,
    x_from_qpos,
)
from core.draft.plan import FOOT_LIFT_M, PALM_OPEN_M, Infeasible, TaskPlan

SITE_TOL_M = 0.02  # a keyframe whose feet or palms miss by more is unreachable
WITHDRAW_AHEAD_M = 0.10  # withdrawn palms: this far ahead of the sole centres
RETREAT_COM_TOL_M = 0.03  # withdraw / lower keyframes: the COM within this of the feet's centre
WITHDRAW_OUT_M = 0.05  # withdrawn palms: this much farther out to the sides than when opened
WITHDRAW_ELBOW_RAD = 1.0  # the withdraw keyframe's IK starts from elbows bent this far
HOLD_ROOT_TOL = np.array([0.01, 0.01, 0.01, 0.02, 0.02, 0.02])  # m, rad
# palm centres this share of the half depth toward the worker (negative: away from the worker).
# Session 4 measured -0.2 (3 cm away: the executed squeeze sits on the palms' wrist edge, on the
# worker's side of the palm centre, and the box hangs from it like a pendulum): in MuJoCo C the
# box tilted 25 instead of 47 deg and the fall came at frame 148 instead of 137, but the MJX
# forward rollout failed at frame 60 (a contact 4.0 cm deep > 3 cm as the palms close) and
# tilted the box more; not kept (BENCHMARKS.md "Execution physics (session 4)")
GRASP_NEAR_SHARE = 0.0
PALMS = ("l_palm", "r_palm")
# the grasp's pull toward the place's palm roll (of the normals' weight): gentle, then firm where
# the gentle pull leaves more than GRASP_ROLL_TOL_RAD of it (the squat then goes deep)
GRASP_ROLL_SHARES = (1.0,)
# the rolled grasp only where the place's estimated roll (_place_roll, before the slack) exceeds
# this: the 1.40 m platform 92.5 deg; the nominal family 42-49 deg, whose box the rolled grasp
# (palm finger axis held at 45 deg to the box edges through the hold) let slide down the palms
# and turn in them at the walk's deceleration (BENCHMARKS "The gentle grasp drops the family's
# box"). Below it the grasp stays as solved (normals only) and the held roll at FIRM_ROLL_SHARE.
GRASP_ROLL_MIN_RAD = float(np.radians(70.0))
FIRM_ROLL_SHARE = 0.1
GRASP_ROLL_TOL_RAD = float(np.radians(40.0))
GRASP_ROLL_PARTS = (1.0, 0.75, 0.5, 0.25)  # of the place's roll, tried in turn at the grasp
ROLL_FALLBACK = (0.1,)  # held roll shares tried in turn where a pose misses its sites
# the grasp aims this far past the place's straight-armed roll: the elbows there keep some bend
# (held at the limit, the arms left the walk's long step no slack and a stance foot skated)
PLACE_ROLL_SLACK_RAD = float(np.radians(10.0))
# a grasp squatting deeper than this reaches through a crouch with the pelvis back (the knees
# swept into the pick-up surface on the straight path from the stand)
CROUCH_KNEE_RAD = float(np.radians(90.0))
CROUCH_BACK_M = 0.12


def world_qpos(sim, frame: np.ndarray, x_local: np.ndarray, base: np.ndarray) -> np.ndarray:
    """qpos from x = [root pos, root rotvec, 29 hinges] local to a stance frame."""
    q = base.copy()
    q[0:3], q[3:7] = root_to_world(frame, x_local)
    q[sim.hinge_qpos_adr] = x_local[6:]
    return q


def quat_rot(q) -> np.ndarray:
    r = np.zeros(9)
    mujoco.mju_quat2Mat(r, np.asarray(q, float))
    return r.reshape(3, 3)


STAND_BEND_RAD = {"hip_flex": 0.06, "knee_flex": 0.12, "ankle_flex": 0.06}
STAND_DROP_M = 0.003  # what the slight knee bend shortens the legs by (about 2 mm) + 1 mm


def stand_local(sim) -> np.ndarray:
    """The model's stand pose as x local to its own stance frame (pelvis over the origin),
    knees slightly bent (a straight knee is singular for the per-frame foot correction)."""
    x = x_from_qpos(sim, sim.qpos_stand)
    x[2] += FOOT_LIFT_M - STAND_DROP_M
    for j, name in enumerate(sim.hinge_names):
        x[6 + j] += STAND_BEND_RAD.get(name[2:], 0.0)
    return x


def grasp_faces(tp: TaskPlan) -> tuple[np.ndarray, np.ndarray]:
    """Palm contact points on the box (box frame) for (left, right) palms: on the two faces on
    the worker's left and right at the pick-up stance, mid-height, GRASP_NEAR_SHARE of the
    half depth toward the worker (negative: away from it); and the faces' box axis."""
    box_rot = quat_rot(tp.box_quat)
    left = box_rot.T @ (rz(float(tp.pick_frame[2])) @ np.array([0.0, 1.0, 0.0]))
    a = int(np.argmax(np.abs(left)))
    face = np.zeros((2, 3))
    face[0, a] = np.sign(left[a]) * tp.box_half[a]
    face[1, a] = -face[0, a]
    # along the faces: GRASP_NEAR_SHARE > 0 nearer the worker's edge, < 0 farther from it
    back = box_rot.T @ (rz(float(tp.pick_frame[2])) @ np.array([-1.0, 0.0, 0.0]))
    b = int(np.argmax(np.abs(back)))
    face[:, b] = np.sign(back[b]) * GRASP_NEAR_SHARE * tp.box_half[b]
    return face, np.array(a)


def _palm_targets(box_pos, box_rot, rel_pos, rel_rot, open_m=0.0):
    """Palm poses from a box pose and palm-in-box poses; `open_m` moves them out along -normal."""
    pos = box_pos + rel_pos @ box_rot.T
    rot = np.einsum("ij,pjk->pik", box_rot, rel_rot)
    return pos - open_m * rot[:, :, 2], rot


def _sites(sim, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = mujoco.MjData(sim.mj_model)
    d.qpos[:] = q
    mujoco.mj_kinematics(sim.mj_model, d)
    return (np.array([d.site(n).xpos.copy() for n in PALMS]),
            np.array([d.site(n).xmat.reshape(3, 3).copy() for n in PALMS]))  # fmt: skip


class _Runner:
    """Solves one named keyframe after another, keeping the results and a per-key report."""

    def __init__(self, kf: Keyframer, tp: TaskPlan):
        self.kf, self.tp = kf, tp
        self.keys: dict[str, np.ndarray] = {}
        self.report: dict = {}
        self.roll_share = PALM_ROLL_SHARE  # the held palms' roll weight (FIRM_ROLL_SHARE unrolled)

    def run(self, name, frame, box_pos, box_rot, palms, full_rot, load, prior, x0,
            hold_root=False, roll_share=None, loosen=True,
            com_tol=None) -> np.ndarray:  # fmt: skip
        kf, tp = self.kf, self.tp
        roll_share = self.roll_share if roll_share is None else roll_share
        starts = x0 if isinstance(x0, tuple) else (x0,)
        x0 = starts[0]
        pb = kf.base(frame, box_pos, box_rot, tp.box_half, prior)
        if hold_root:  # only the arms open/close: the root stays where x0 has it
            pb["lo"][:6] = np.maximum(pb["lo"][:6], x0[:6] - HOLD_ROOT_TOL)
            pb["hi"][:6] = np.minimum(pb["hi"][:6], x0[:6] + HOLD_ROOT_TOL)
        kf.set_feet(pb, point_to_local(frame, tp.feet(frame)), kf.facts.foot_rot)
        if com_tol is not None:  # a static stance: the COM nearer the middle of the feet
            pb["com_tol"] = np.array(com_tol)
        # a held roll the pose cannot keep is loosened rather than missing the sites
        for share in (roll_share, *[s for s in ROLL_FALLBACK if loosen and s < roll_share]):
            kf.set_palms(pb, point_to_local(frame, palms[0]), rot_to_local(frame, palms[1]),
                         full_rot, load, share)  # fmt: skip
            # from each start; the cheapest that reaches its sites (else the closest)
            sols = [kf.solve(pb, s) for s in starts]
            x, info = min(sols, key=lambda s: (s[1]["site_err_m"].max() > SITE_TOL_M,
                                               float(s[1]["cost"])))  # fmt: skip
            err = info["site_err_m"]
            if err.max() <= SITE_TOL_M or not full_rot:
                break
        self.report[name] = {"feet_err_m": float(err[:2].max()),
                             "palm_err_m": float(err[2:].max()),
                             "com_off_m": float(info["com_off_m"]),
                             "min_clear_m": float(info["min_clear_m"]),
                             "palm_roll_share": float(share) if full_rot else 0.0}  # fmt: skip
        if err.max() > SITE_TOL_M:
            which = "hands" if err[2:].max() >= err[:2].max() else "feet"
            raise Infeasible(
                f"{name}: the worker's {which} cannot reach their targets "
                f"(miss {100 * err.max():.0f} cm) - box at ({box_pos[0]:.2f}, {box_pos[1]:.2f}, "
                f"{box_pos[2]:.2f}) m is out of reach from the stance"
            )
        self.keys[name] = x
        return x


def _roll_about_normals(rel_a: np.ndarray, rel_b: np.ndarray) -> np.ndarray:
    """(2,) rad: each palm's turn about its own normal (site z) from pose rel_a to rel_b."""
    d = np.einsum("pji,pjk->pik", rel_a, rel_b)
    return np.arctan2(d[:, 1, 0], d[:, 0, 0])


def _rz_local(rel: np.ndarray, roll: np.ndarray) -> np.ndarray:
    c, s = np.cos(roll), np.sin(roll)
    turn = np.zeros((len(roll), 3, 3))
    turn[:, 0, 0], turn[:, 0, 1], turn[:, 1, 0], turn[:, 1, 1], turn[:, 2, 2] = c, -s, s, c, 1
    return np.einsum("pij,pjk->pik", rel, turn)


def _place_roll(r: _Runner, stand: np.ndarray, rel_pos: np.ndarray, rel_rot: np.ndarray):
    """(2,) rad: the roll about the palm normals, from the palm-in-box poses `rel_rot`, that the
    hold over the platform does not shed when pulled toward rel_rot's (the arrival above the
    platform and the place waypoints, upright, each from the stand pose). The place is the
    hold's hard end: the arms are high and straight with the wrist deviation at its limit (elbow
    flexion only adds to the roll there), while low in the lift and the carry the elbows bend to
    match it. An over-estimate (LM from straight arms: nominal 49 deg where the chained
    keyframes need ~25), so the grasp pulls gently first (GRASP_ROLL_SHARES)."""
    tp, kf = r.tp, r.kf
    mass = kf.sim.spec.object.resolved_mass_kg()
    rot1 = rz(tp.turn_rad) @ quat_rot(tp.box_quat)
    rolls = []
    for i, p in enumerate(tp.place_via[:-1]):
        palms = _palm_targets(p, rot1, rel_pos, rel_rot)
        x = r.run(f"probe_{i}", tp.place_frame, p, rot1, palms, True, mass, UPRIGHT_PRIOR, stand,
                  roll_share=1.0)  # fmt: skip
        del r.keys[f"probe_{i}"], r.report[f"probe_{i}"]
        _, sr = _sites(kf.sim, world_qpos(kf.sim, tp.place_frame, x, kf.sim.qpos_stand))
        rolls.append(_roll_about_normals(rel_rot, np.einsum("ji,pjk->pik", rot1, sr)))
    rolls = np.array(rolls)
    return rolls[np.argmax(np.abs(rolls).max(1))]


def _grasp(r: _Runner, stand: np.ndarray, prior: dict) -> tuple[np.ndarray, dict]:
    """Grasp keyframe: palms on the side faces (normals only), then again with their roll about
    the normals turned to what the place needs (_place_roll; as far as the pick-up allows: the
    squat then rolls the fingers forward with an upright trunk and deep knees), then the
    palm-in-box poses."""
    sim, tp = r.kf.sim, r.tp
    rot0 = quat_rot(tp.box_quat)
    face, axis = grasp_faces(tp)
    _, stand_rot = _sites(sim, sim.qpos_stand)  # palm frames of the stand pose (yaw 0)
    palm0 = (tp.box0 + face @ rot0.T, rot_to_world(tp.pick_frame, stand_rot))
    x0 = stand.copy()
    x0[2] -= 0.15
    x = r.run("grasp", tp.pick_frame, tp.box0, rot0, palm0, False, 0.0, prior, x0)
    sp, sr = _sites(sim, world_qpos(sim, tp.pick_frame, x, sim.qpos_stand))
    rel_pos = (sp - tp.box0) @ rot0  # palm-in-box poses, snapped onto the faces
    rel_pos[:, int(axis)] = face[:, int(axis)]
    rel_rot = np.einsum("ji,pjk->pik", rot0, sr)
    roll = _place_roll(r, stand, rel_pos, rel_rot)
    est_deg = float(np.degrees(np.abs(roll).max()))
    if np.abs(roll).max() < GRASP_ROLL_MIN_RAD:  # the firm grasp: as solved, roll held loosely
        r.roll_share = FIRM_ROLL_SHARE
        r.report["grasp"] = {**r.report["grasp"], "place_roll_est_deg": est_deg, "rolled": False}
        shift = face.copy()
        shift[:, int(axis)] = 0.0
        return x, {"rel_pos": rel_pos, "rel_rot": rel_rot, "open_shift": -shift, "rolled": False,
                   "hold_roll_share": FIRM_ROLL_SHARE}  # fmt: skip
    roll += np.sign(roll) * PLACE_ROLL_SLACK_RAD
    x_free, best = x, (np.inf, x, r.report["grasp"])
    for share in GRASP_ROLL_SHARES:  # gentle first: the firm pull squats deep
        for part in GRASP_ROLL_PARTS:  # as much of the roll as the pick-up reaches
            palm1 = _palm_targets(tp.box0, rot0, rel_pos, _rz_local(rel_rot, part * roll))
            try:
                x = r.run("grasp", tp.pick_frame, tp.box0, rot0, palm1, True, 0.0, prior, x_free,
                          roll_share=share, loosen=False)  # fmt: skip
            except Infeasible:
                continue
            _, sr = _sites(sim, world_qpos(sim, tp.pick_frame, x, sim.qpos_stand))
            got = _roll_about_normals(rel_rot, np.einsum("ji,pjk->pik", rot0, sr))
            miss = float(np.abs(roll - got).max())
            if miss < best[0]:
                best = (miss, x, {**r.report["grasp"], "roll_share": share, "place_roll_part": part,
                                  "place_roll_miss_deg": float(np.degrees(miss))})  # fmt: skip
            break
        if best[0] <= GRASP_ROLL_TOL_RAD:
            break
    _, x, r.report["grasp"] = best
    r.report["grasp"] = {**r.report["grasp"], "place_roll_est_deg": est_deg, "rolled": True}
    r.keys["grasp"] = x
    sp, sr = _sites(sim, world_qpos(sim, tp.pick_frame, x, sim.qpos_stand))
    rel_pos = (sp - tp.box0) @ rot0
    rel_pos[:, int(axis)] = face[:, int(axis)]
    # the open palms (pre-grasp) sit unshifted along the faces and slide to the shifted grip
    # while closing: the shifted open pose is farther than the straight arm reaches, and the
    # per-frame correction then snapped the elbows onto their limit (a velocity step)
    shift = face.copy()
    shift[:, int(axis)] = 0.0
    rel_rot = np.einsum("ji,pjk->pik", rot0, sr)
    return x, {"rel_pos": rel_pos, "rel_rot": rel_rot, "open_shift": -shift, "rolled": True,
               "hold_roll_share": PALM_ROLL_SHARE}  # fmt: skip


def _retreat(r: _Runner, palms_open: tuple, rot1: np.ndarray, x: np.ndarray) -> dict:
    """Withdraw: open palms drawn back over the worker's side of the platform edge; lower: hands
    straight down behind the edge, below its top (else the arms would sweep down through the
    platform). Returns the two palm position targets (world)."""
    tp, place = r.tp, r.tp.place_frame
    local = point_to_local(place, palms_open[0])
    local[:, 0] = min(local[:, 0].min(), tp.foot_local[:, 0].mean() + WITHDRAW_AHEAD_M)
    local[:, 2] += 0.03
    # and out to the sides: with its orientation free the palm turns as the elbow bends, and
    # an edge of it swept 3-7 mm into the placed box's face on the way back
    mid_y = point_to_local(place, tp.goal)[1]
    local[:, 1] += np.sign(local[:, 1] - mid_y) * WITHDRAW_OUT_M
    free = {"withdraw": point_to_world(place, local)}
    # start from bent elbows: at a straight elbow the palm's distance to the shoulder has no
    # first-order dependence on the elbow angle, and Gauss-Newton pulled the hands back by
    # moving the pelvis instead (the nominal's withdraw keyframe had the COM 22 cm behind the
    # feet, and the executed worker fell backward after the release)
    x0 = x.copy()
    for side in ("l", "r"):
        x0[6 + r.kf.hinge(f"{side}_elbow_flex")] = max(
            x0[6 + r.kf.hinge(f"{side}_elbow_flex")], WITHDRAW_ELBOW_RAD
        )
    try:  # the pelvis held over the feet (where the release left it) ...
        x = r.run("withdraw", place, tp.goal, rot1, (free["withdraw"], palms_open[1]), None,
                  0.0, UPRIGHT_PRIOR, x0, hold_root=True, com_tol=RETREAT_COM_TOL_M)  # fmt: skip
    except Infeasible:  # ... unless the arms cannot withdraw that far without it
        x = r.run("withdraw", place, tp.goal, rot1, (free["withdraw"], palms_open[1]), None,
                  0.0, UPRIGHT_PRIOR, x0)  # fmt: skip
    local[:, 2] = min(local[:, 2].min() - 0.2, 0.45 * r.kf.sim.stature_m)
    free["lower"] = point_to_world(place, local)
    r.run("lower", place, tp.goal, rot1, (free["lower"], palms_open[1]), None, 0.0,
          UPRIGHT_PRIOR, x, com_tol=RETREAT_COM_TOL_M)  # fmt: skip
    return free


def solve_keyframes(kf: Keyframer, tp: TaskPlan) -> tuple[dict[str, np.ndarray], dict]:
    """Keyframe vectors x (35,) local to their stance frames, by name, and the grasp
    (palm-in-box) relative poses, per-key report and retreat palm targets."""
    mass = kf.sim.spec.object.resolved_mass_kg()
    rot0 = quat_rot(tp.box_quat)
    rot1 = rz(tp.turn_rad) @ rot0  # the box after the turn
    pick, place = tp.pick_frame, tp.place_frame
    r = _Runner(kf, tp)
    stand = stand_local(kf.sim)
    lift_prior = TECHNIQUE_PRIOR[kf.technique]
    x, grasp = _grasp(r, stand, lift_prior)

    def palms(box_pos, box_rot, open_m=0.0):
        return _palm_targets(box_pos, box_rot, grasp["rel_pos"], grasp["rel_rot"], open_m)

    pre_pos, pre_rot = palms(tp.box0, rot0, PALM_OPEN_M)
    pre = (pre_pos + grasp["open_shift"] @ rot0.T, pre_rot)
    r.run("pregrasp", pick, tp.box0, rot0, pre, True, 0.0, lift_prior, x, hold_root=True)
    rolled = grasp["rolled"]
    if rolled and x[6 + kf.hinge("l_knee_flex")] > CROUCH_KNEE_RAD:
        r.keys["crouch"] = 0.5 * (stand + r.keys["pregrasp"])
        r.keys["crouch"][0] -= CROUCH_BACK_M
    lift_box = tp.box0 + np.array([0, 0, 0.05])
    x = r.run("lift", pick, lift_box, rot0, palms(lift_box, rot0), True, mass, lift_prior, x)
    carry_box = pick_carry_box(tp)
    rise_box = 0.5 * (lift_box + carry_box)
    x = r.run("rise", pick, rise_box, rot0, palms(rise_box, rot0), True, mass, lift_prior, x)
    # upright keyframes start from the stand pose (from the lift pose LM stays crouched)
    # ... or from the lift's bent arms: the held roll may need them (solve_keys._grasp)
    x = r.run("carry", pick, carry_box, rot0, palms(carry_box, rot0), True, mass,
              UPRIGHT_PRIOR, (stand, x) if rolled else stand)  # fmt: skip
    arrive = tp.place_via[0]
    x = r.run("carry_end", place, arrive, rot1, palms(arrive, rot1), True, mass,
              UPRIGHT_PRIOR, (x, stand) if rolled else x)  # fmt: skip
    for i, p in enumerate(tp.place_via[1:]):
        x = r.run(f"place_{i}", place, p, rot1, palms(p, rot1), True, mass, UPRIGHT_PRIOR, x)
    opened = palms(tp.goal, rot1, PALM_OPEN_M)
    x = r.run("release", place, tp.goal, rot1, opened, True, 0.0, UPRIGHT_PRIOR, x,
              hold_root=True)  # fmt: skip
    free = _retreat(r, opened, rot1, x)
    r.keys["stand"] = stand
    return r.keys, {"grasp": grasp, "keyframes": r.report, "free_palms": free}


def pick_carry_box(tp: TaskPlan) -> np.ndarray:
    return point_to_world(tp.pick_frame, tp.carry_local)
