"""Diagnostics: where the carried box loses ground on the C reference (hands, box in the hands).

Drafts the spec and computes the ID feed-forward as bench/diag_execution.py does (same /tmp
caches), runs core.execute.c_reference.rollout_c and prints per frame over the carry, place and
release: the root's and the palm midpoint's horizontal error against the draft, the box's
position relative to the palm midpoint against the draft's (the box sliding in the hands), the
palms' summed normal force and tangential force on the box, the tangential force the box needs
(m·|a − g| from its executed acceleration, split into horizontal and vertical), the friction
available (μ·Fn, μ the palm pair's) and the largest cone use, and the box-to-goal error.

Usage: python bench/diag_place.py --spec SPEC [--every N] [--from K] [--set KEY=VALUE ...]
       [--grip-safety X] [--json OUT]
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("diag_execution", ROOT / "bench/diag_execution.py")
dx = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(dx)  # type: ignore[union-attr]


def load(spec_path: str, sets: list[str], grip_safety: float | None):
    import yaml

    import core.draft.timeline as timeline
    import core.execute.init_ff as init_ff
    from core.draft import make_draft
    from core.model import build
    from core.spec import load_spec, parse_spec

    spec = load_spec(spec_path)
    if sets:
        kv = dict(item.split("=", 1) for item in sets)
        ex = dict(spec.execution.model_dump(mode="json"),
                  **{k: yaml.safe_load(v) for k, v in kv.items()})  # fmt: skip
        spec = parse_spec({**spec.model_dump(mode="json"), "execution": ex})
    if grip_safety is not None:
        init_ff.GRIP_SAFETY = grip_safety
    sim = build(spec)
    key = hashlib.sha1(Path(spec_path).read_bytes()).hexdigest()[:8]
    fset = hashlib.sha1(" ".join(sorted(sets)).encode()).hexdigest()[:6] if sets else ""
    dkey = f"{key}_{dx._code_hash('core/draft', 'core/body', 'core/scene')}"
    dkey += f"_p{timeline.GRIP_PENETRATION_M:g}"
    draft = dx._cached(Path(f"/tmp/exechoi_draft_{dkey}.pkl"), lambda: make_draft(sim))
    fkey = f"{dkey}_{hashlib.sha1((ROOT / 'core/execute/init_ff.py').read_bytes()).hexdigest()[:8]}"
    fkey += f"_s{init_ff.GRIP_SAFETY:g}{fset}"

    hinge, root = dx._cached(
        Path(f"/tmp/exechoi_ff_{fkey}.pkl"), lambda: dx.id_feedforward(sim, draft)
    )
    return spec, sim, draft, hinge, root


class Probe:
    """Per frame: palm site positions, the box pose and velocity, per-palm normal force, the
    palms' summed force on the box (world)."""

    def __init__(self, sim):
        m = sim.mj_model
        self.m = m
        self.obj_g = m.geom("object_geom").id
        self.obj_b = m.body("object").id
        self.hands = [m.body(n).id for n in ("l_hand", "r_hand")]
        self.sites = [m.site(n).id for n in ("l_palm", "r_palm")]
        self.rows: dict[int, dict] = {}
        self.f6 = np.zeros(6)
        self.oa = sim.object_qpos_adr

    def __call__(self, k, d):
        m = self.m
        fn, fsum, util, mu_c = [0.0, 0.0], np.zeros(3), 0.0, np.nan
        tors, tors_cap = [0.0, 0.0], [0.0, 0.0]  # torsional moment about the normals, capacity
        for c, side, f in dx.palm_box_contacts(m, d, self.obj_g, self.hands, self.f6):
            mu_c = float(c.friction[0])
            if m.geom_condim[int(c.geom1)] >= 4 or c.dim >= 4:
                tors[side] += float(self.f6[3])
                tors_cap[side] += float(c.friction[2]) * float(self.f6[0])
            util = max(util, float(np.linalg.norm(self.f6[1:3]) / max(mu_c * self.f6[0], 1e-9)))
            fn[side] += float(self.f6[0])
            fsum += f
        self.rows[k] = {
            "palm": d.site_xpos[self.sites].copy(),
            "palm_mat": d.site_xmat[self.sites].copy(),
            "box": d.xpos[self.obj_b].copy(),
            "fn": fn,
            "fsum": fsum,
            "util": util,
            "mu": mu_c,
            "quat": d.qpos[self.oa + 3 : self.oa + 7].copy(),
            "tors": tors,
            "tors_cap": tors_cap,
        }


def analyse(spec, sim, draft, out, probe, every: int, start: int | None):
    import mujoco

    m = sim.mj_model
    dd = mujoco.MjData(m)
    oa = sim.object_qpos_adr
    ev = dict(draft.events)
    dt = float(draft.t_s[1])
    mass = float(m.body_mass[m.body("object").id])
    goal = np.asarray(draft.goal_pos)
    q, dq = out["qpos"], np.asarray(draft.qpos)
    n = len(q)
    sites = probe.sites
    dpalm = np.zeros((n, 2, 3))
    dpmat = np.zeros((n, 2, 9))
    for k in range(n):
        dd.qpos[:] = dq[k]
        mujoco.mj_kinematics(m, dd)
        dpalm[k] = dd.site_xpos[sites]
        dpmat[k] = dd.site_xmat[sites]
    epalm = np.full((n, 2, 3), np.nan)
    for k, r in probe.rows.items():
        epalm[k] = r["palm"]
    box, dbox = q[:, oa : oa + 3], dq[:, oa : oa + 3]
    # the carry's heading at the end (draft box displacement over the carry+place), for signed
    # along-track errors: + = ahead of the draft
    c0 = ev["lift_onset"]
    rel = ev["release"]
    head = dbox[rel, :2] - dbox[c0 + 40, :2]
    head = head / np.linalg.norm(head)

    def along(v):
        return v[..., :2] @ head

    def lateral(v):
        return v[..., :2] @ np.array([-head[1], head[0]])

    pm, dpm = epalm.mean(axis=1), dpalm.mean(axis=1)
    root_e = q[:, :3] - dq[:, :3]
    hand_e = pm - dpm
    rel_e = (box - pm) - (dbox - dpm)  # box relative to the hands, against the draft's
    box_e = box - dbox
    # executed box acceleration (central difference of velocity over frames)
    v = np.gradient(box, dt, axis=0)
    a = np.gradient(v, dt, axis=0)
    need = mass * (a - np.array([0, 0, -9.81]))  # force the palms must give the box
    rows = []
    lo = start if start is not None else ev["lift_onset"] + 40
    hdr = (
        "[cm, N, deg; _al along the carry heading, + ahead of the draft; need = m|a - g|, all "
        "contacts] frame stage | root_al root_lat | hand_al hand_lat | box-hand_al lat dz | "
        "box_al dz | Fn_l Fn_r | need_h need_v | Ft_avail util | goal_err | hand_dz "
        "tilt(box xyz) | palm roll l r"
    )
    rows.append(hdr)
    frames_at = np.round(np.asarray(draft.stage_bounds_s) / dt).astype(int)
    bounds = dict(zip(draft.stage_names, frames_at,
                      strict=False))  # fmt: skip
    names = sorted(bounds, key=bounds.get)

    def stage(k):
        s = [nm for nm in names if bounds[nm] <= k]
        return s[-1] if s else "-"

    series = []
    for k in range(lo, n):
        r = probe.rows.get(k)
        if r is None:
            continue
        fn = r["fn"]
        err = np.zeros(3)
        mujoco.mju_subQuat(
            err, np.asarray(r["quat"], float), np.asarray(dq[k, oa + 3 : oa + 7], float)
        )
        tilt = np.degrees(err)  # box frame rotation vector off the draft (deg)
        # each palm's rotation about its own normal (site z) off the draft's (deg): the box
        # turning with the palms vs turning in them
        proll = []
        for i in range(2):
            ra, rb = r["palm_mat"][i].reshape(3, 3), dpmat[k, i].reshape(3, 3)
            rel = rb.T @ ra
            proll.append(float(np.degrees(np.arctan2(rel[1, 0], rel[0, 0]))))
        mu = r["mu"] if np.isfinite(r["mu"]) else float("nan")
        rec = {
            "k": k,
            "stage": stage(k),
            "root_al": float(along(root_e[k])),
            "root_lat": float(lateral(root_e[k])),
            "hand_al": float(along(hand_e[k])),
            "hand_lat": float(lateral(hand_e[k])),
            "rel_al": float(along(rel_e[k])),
            "rel_lat": float(lateral(rel_e[k])),
            "rel_dz": float(rel_e[k, 2]),
            "box_al": float(along(box_e[k])),
            "box_dz": float(box_e[k, 2]),
            "hand_dz": float(hand_e[k, 2]),
            "tilt_deg": [round(float(x), 2) for x in tilt],
            "palm_roll_deg": [round(x, 2) for x in proll],
            "torsion_nm": [round(x, 2) for x in r["tors"]],
            "torsion_cap_nm": [round(x, 2) for x in r["tors_cap"]],
            "fn": [round(x, 1) for x in fn],
            "need_h": float(np.linalg.norm(need[k, :2])),
            "need_v": float(need[k, 2]),
            "ft_avail": float(mu * sum(fn)) if np.isfinite(mu) else 0.0,
            "util": r["util"],
            "goal": float(np.linalg.norm(box[k] - goal)),
            "draft_goal": float(np.linalg.norm(dbox[k] - goal)),
        }
        series.append(rec)
        if (k - lo) % every == 0:
            rows.append(
                f"{k:4d} {rec['stage'][:7]:7s} | "
                f"{100 * rec['root_al']:+6.1f} {100 * rec['root_lat']:+5.1f} | "
                f"{100 * rec['hand_al']:+6.1f} {100 * rec['hand_lat']:+5.1f} | "
                f"{100 * rec['rel_al']:+6.1f} {100 * rec['rel_lat']:+5.1f} "
                f"{100 * rec['rel_dz']:+5.1f} | "
                f"{100 * rec['box_al']:+6.1f} {100 * rec['box_dz']:+5.1f} | "
                f"{fn[0]:6.1f} {fn[1]:6.1f} | {rec['need_h']:6.1f} {rec['need_v']:6.1f} | "
                f"{rec['ft_avail']:6.1f} {rec['util']:4.2f} | {100 * rec['goal']:5.1f} "
                f"(draft {100 * rec['draft_goal']:4.1f}) | {100 * rec['hand_dz']:+5.1f} "
                + " ".join(f"{x:+5.1f}" for x in tilt)
                + " | "
                + " ".join(f"{x:+5.1f}" for x in proll)
            )
    return rows, series, bounds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", required=True)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--grip-safety", type=float)
    ap.add_argument("--every", type=int, default=3)
    ap.add_argument("--from", dest="start", type=int)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    from core.execute.c_reference import Gains, rollout_c
    from core.metrics import default_outcome_config, goal_reached_frame

    spec, sim, draft, hinge, root = load(a.spec, a.set, a.grip_safety)
    tl, rl = np.asarray(sim.torque_limit), np.asarray(sim.residual_limit)
    tau_ff = np.concatenate([np.clip(hinge, -tl, tl), np.clip(root, -rl, rl)], axis=1)
    probe = Probe(sim)
    out = rollout_c(sim.mj_model, Gains.from_sim(sim), np.asarray(sim.hinge_qpos_adr),
                    np.asarray(draft.qpos, float), np.asarray(draft.qvel[0], float), tau_ff,
                    spec.execution.substeps, on_frame=probe)  # fmt: skip
    rows, series, bounds = analyse(spec, sim, draft, out, probe, a.every, a.start)
    for r in rows:
        print(r)
    oa = sim.object_qpos_adr
    cfg = default_outcome_config()
    goal = np.asarray(draft.goal_pos)
    gerr = np.linalg.norm(out["qpos"][:, oa : oa + 3] - goal, axis=1)
    reached = goal_reached_frame(
        out["qpos"][:, oa : oa + 7], goal, np.asarray(draft.goal_quat), cfg
    )
    summary = {
        "events": {k: int(v) for k, v in dict(draft.events).items()},
        "stage_frames": {k: int(v) for k, v in bounds.items()},
        "goal_err_final_m": float(gerr[-1]),
        "goal_err_min_m": float(np.nanmin(gerr)),
        "success_frame": reached,
        "pelvis_drop_max_m": float(np.nanmax(draft.qpos[:, 2] - out["qpos"][:, 2])),
    }
    print(json.dumps(summary, indent=1))
    if a.json:
        a.json.write_text(json.dumps({"summary": summary, "series": series}, indent=1))


if __name__ == "__main__":
    main()
