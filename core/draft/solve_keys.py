"""Solve the draft's keyframes with the one compiled IK solver (pre-grasp ... release)."""

from __future__ import annotations

import mujoco
import numpy as np

from core.draft.keyframes import TECHNIQUE_PRIOR, UPRIGHT_PRIOR, Keyframer, x_from_qpos
from core.draft.plan import PALM_OPEN_M, Infeasible, TaskPlan

SITE_TOL_M = 0.02  # a keyframe whose feet or palms miss by more is unreachable


def _palm_targets(box_pos, box_rot, rel_pos, rel_rot, open_m=0.0):
    """Palm poses from a box pose and palm-in-box poses; `open_m` moves them out along -normal."""
    pos = box_pos + rel_pos @ box_rot.T
    rot = np.einsum("ij,pjk->pik", box_rot, rel_rot)
    pos = pos - open_m * rot[:, :, 2]
    return pos, rot


def _quat_rot(q):
    r = np.zeros(9)
    mujoco.mju_quat2Mat(r, q)
    return r.reshape(3, 3)


def _stand_x(kf: Keyframer, feet: np.ndarray) -> np.ndarray:
    x = x_from_qpos(kf.sim, kf.sim.qpos_stand)
    x[0:2] += feet[0, :2] - kf.facts.foot_pos[0, :2]
    return x


def solve_keyframes(kf: Keyframer, tp: TaskPlan) -> tuple[dict[str, np.ndarray], dict]:
    """Returns keyframe vectors x (35,) by name and the grasp (palm-in-box) relative poses."""
    f = kf.facts
    sim = kf.sim
    mass = sim.spec.object.resolved_mass_kg()
    box_rot = _quat_rot(tp.box_quat)
    lift_prior = TECHNIQUE_PRIOR[kf.technique]
    keys: dict[str, np.ndarray] = {}
    report: dict = {}

    def run(name, box_pos, feet, palms, full_rot, load, prior, x0):
        pb = kf.base(box_pos, tp.box_half, prior)
        kf.set_feet(pb, feet, f.foot_rot)
        kf.set_palms(pb, palms[0], palms[1], full_rot, load)
        x, info = kf.solve(pb, x0)
        err = info["site_err_m"]
        report[name] = {"feet_err_m": float(err[:2].max()), "palm_err_m": float(err[2:].max()),
                        "com_off_m": float(info["com_off_m"]),
                        "min_clear_m": float(info["min_clear_m"])}  # fmt: skip
        if err.max() > SITE_TOL_M:
            which = "hands" if err[2:].max() >= err[:2].max() else "feet"
            raise Infeasible(
                f"{name}: the worker's {which} cannot reach their targets "
                f"(miss {100 * err.max():.0f} cm) - box at ({box_pos[0]:.2f}, {box_pos[1]:.2f}, "
                f"{box_pos[2]:.2f}) m is out of reach from the stance"
            )
        keys[name] = x
        return x

    # grasp: palms on the side faces (normals only), then the palm-in-box poses are fixed
    face = np.array([[0.0, tp.box_half[1], 0.0], [0.0, -tp.box_half[1], 0.0]])
    d = mujoco.MjData(sim.mj_model)
    d.qpos[:] = sim.qpos_stand
    mujoco.mj_kinematics(sim.mj_model, d)
    stand_palm_rot = np.array([d.site(n).xmat.reshape(3, 3) for n in ("l_palm", "r_palm")])
    palm0 = (tp.box0 + face @ box_rot.T, np.einsum("ij,pjk->pik", box_rot, stand_palm_rot))
    x_start = _stand_x(kf, tp.pick_feet)
    x_start[2] -= 0.15
    x = run("grasp", tp.box0, tp.pick_feet, palm0, False, 0.0, lift_prior, x_start)
    d.qpos[:] = _qpos(kf, x)
    mujoco.mj_kinematics(sim.mj_model, d)
    sp = np.array([d.site(n).xpos for n in ("l_palm", "r_palm")])
    sr = np.array([d.site(n).xmat.reshape(3, 3) for n in ("l_palm", "r_palm")])
    # palm-in-box poses, snapped onto the faces (the IK leaves sub-mm residuals)
    rel_pos = (sp - tp.box0) @ box_rot
    rel_pos[:, 1] = face[:, 1]
    rel_rot = np.einsum("ji,pjk->pik", box_rot, sr)
    grasp = {"rel_pos": rel_pos, "rel_rot": rel_rot}

    def palms(box_pos, open_m=0.0):
        return _palm_targets(box_pos, box_rot, rel_pos, rel_rot, open_m)

    run("pregrasp", tp.box0, tp.pick_feet, palms(tp.box0, PALM_OPEN_M), True, 0.0, lift_prior, x)
    lift_box = tp.box0 + np.array([0, 0, 0.05])
    x = run("lift", lift_box, tp.pick_feet, palms(lift_box), True, mass, lift_prior, x)
    x = run("carry", tp.carry_box, tp.pick_feet, palms(tp.carry_box), True, mass, UPRIGHT_PRIOR, x)
    x = x.copy()
    x[0:3] += tp.carry_delta
    keys["carry_end"] = x
    for i, p in enumerate(tp.place_via):
        x = run(f"place_{i}", p, tp.place_feet, palms(p), True, mass, UPRIGHT_PRIOR, x)
    run("release", tp.goal, tp.place_feet, palms(tp.goal, PALM_OPEN_M), True, 0.0,
        UPRIGHT_PRIOR, x)  # fmt: skip
    keys["stand_pick"] = _stand_x(kf, tp.pick_feet)
    keys["stand_place"] = _stand_x(kf, tp.place_feet)
    keys["stand0"] = x_from_qpos(sim, sim.qpos_stand)
    return keys, {"grasp": grasp, "keyframes": report}


def _qpos(kf: Keyframer, x: np.ndarray) -> np.ndarray:
    from core.draft.keyframes import qpos_from_x

    return qpos_from_x(kf.sim, x, kf.sim.qpos_stand)
