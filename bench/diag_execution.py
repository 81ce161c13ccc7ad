"""Diagnostics: the nominal draft executed by the execution law in MuJoCo C (no JAX rollout).

Drafts the spec once (pickled under /tmp, keyed by the draft code and spec), computes the
inverse-dynamics feed-forward once (core.execute.init_ff, pickled likewise), runs
core.execute.c_reference.rollout_c and prints per-phase facts: fall frame, box height over the
pick-up, the box's tilt off the draft over the lift and the first frame a palm is > 1 cm off
the box, palm-to-face gaps, the COM against the planted soles, root residual (% BW), goal error
and the success frame (object within 5 cm / 10 deg of the goal for 20 frames), and the
product's metrics (core.metrics) on the C frames with where the slip peak is. --grip prints
the per-frame grip table (GripProbe), --mjx adds the product's MJX forward rollout of the same
law scored by core.metrics, --elliptic is a what-if on the C model's friction cone.

Usage: python bench/diag_execution.py [--spec SPEC] [--bound BW] [--set KEY=VALUE ...] [--no-ff]
       [--json OUT] [--frames]
       [--grip] [--mjx] [--elliptic IMPRATIO] [--penetration M] [--grip-safety X]
       [--flat-wrist SCALE [--flat-extra DEG]] [--wrist-kp SCALE] [--mass KG] [--swing-along S]
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import pickle
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _code_hash(*dirs: str) -> str:
    h = hashlib.sha1()
    for d in dirs:
        for p in sorted((ROOT / d).glob("*.py")):
            h.update(p.read_bytes())
    return h.hexdigest()[:10]


def id_feedforward(sim, draft) -> tuple[np.ndarray, np.ndarray]:
    """(hinge (H, 29), root (H, 6)) feed-forward of the draft by MJX inverse dynamics (N·m, N)."""
    import jax

    from core.execute.init_ff import inverse_dynamics_ff
    from core.execute.layout import make_draft_arrays, make_layout, make_sim_arrays, stand_data

    ds = stand_data(sim)
    lay, sa = make_layout(sim, ds), make_sim_arrays(sim, ds)
    da = make_draft_arrays(sim, lay, draft)
    dt = sim.spec.execution.dt_s
    fn = jax.jit(lambda sa_, da_: inverse_dynamics_ff(lay, sa_, da_, dt))
    _, hinge, root = fn(sa, da)
    return np.asarray(hinge, float), np.asarray(root, float)


def _cached(path: Path, fn):
    if path.exists():
        return pickle.loads(path.read_bytes())
    out = fn()
    path.write_bytes(pickle.dumps(out))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "examples" / "lift_carry_place.yaml"))
    ap.add_argument("--bound", type=float, help="override execution.residual_bound_bw")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override an execution field, e.g. --set grip_torsion_m=0.06 (repeatable)",
    )
    ap.add_argument("--mass", type=float, help="what-if: override object.mass_kg")
    ap.add_argument(
        "--wrist-kp",
        type=float,
        metavar="SCALE",
        help="what-if: the C law with the wrists' kp (and kd) scaled by SCALE",
    )
    ap.add_argument(
        "--wrist-kd",
        type=float,
        metavar="SCALE",
        help="what-if: the wrists' damping scaled by SCALE in the C law and in the model's "
        "implicit dof_damping (--wrist-kp scales the law's kd only: the model keeps its damping)",
    )
    ap.add_argument(
        "--penetration",
        type=float,
        metavar="M",
        help="what-if: core.draft.timeline.GRIP_PENETRATION_M (palm targets inside the faces)",
    )
    ap.add_argument(
        "--near-share",
        type=float,
        metavar="S",
        help="what-if: core.draft.solve_keys.GRASP_NEAR_SHARE (grip along the faces)",
    )
    ap.add_argument(
        "--swing-along",
        type=float,
        metavar="S",
        help="what-if: core.draft.footsteps.SWING_ALONG_SHARE (horizontal swing ends at S)",
    )
    ap.add_argument(
        "--grip-safety",
        type=float,
        metavar="X",
        help="what-if: core.execute.init_ff.GRIP_SAFETY (feed-forward squeeze / friction need)",
    )
    ap.add_argument(
        "--flat-wrist",
        type=float,
        metavar="SCALE",
        help="what-if: wrist feed-forward += SCALE·kp·Δq, Δq the wrist flex/dev that lays the "
        "draft's held palm flat on its face (plus --flat-extra deg of flexion); C only",
    )
    ap.add_argument("--flat-extra", type=float, default=0.0, metavar="DEG")
    ap.add_argument("--no-ff", action="store_true", help="τ_ff ≡ 0 (pd-only)")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--frames", action="store_true", help="print a per-5-frame table")
    ap.add_argument(
        "--elliptic",
        type=float,
        metavar="IMPRATIO",
        help="what-if: the C model with an elliptic friction cone and this impratio",
    )
    ap.add_argument(
        "--mjx",
        action="store_true",
        help="also the MJX forward rollout of the same law (compiles the forward graph)",
    )
    ap.add_argument(
        "--grip",
        action="store_true",
        help="per-frame grip table over the grasp-lift (palm contacts, box tilt)",
    )
    a = ap.parse_args()

    import mujoco
    import numpy as np

    from core.draft import make_draft
    from core.draft.balance import com_and_support
    from core.execute.c_reference import Gains, rollout_c
    from core.metrics import default_outcome_config, goal_reached_frame
    from core.model import build
    from core.spec import load_spec

    spec = load_spec(a.spec)
    if a.bound is not None:
        a.set.append(f"residual_bound_bw={a.bound}")
    if a.set:  # validated like any spec: a bad key or value exits with pydantic's message
        import yaml

        from core.spec import parse_spec

        kv = dict(item.split("=", 1) for item in a.set)
        ex = dict(spec.execution.model_dump(mode="json"),
                  **{k: yaml.safe_load(v) for k, v in kv.items()})  # fmt: skip
        spec = parse_spec({**spec.model_dump(mode="json"), "execution": ex})
    if a.mass is not None:
        spec = spec.model_copy(
            update={"object": spec.object.model_copy(update={"mass_kg": a.mass})}
        )
    import core.draft.footsteps as footsteps
    import core.draft.solve_keys as solve_keys
    import core.draft.timeline as timeline
    import core.execute.init_ff as init_ff

    if a.penetration is not None:
        timeline.GRIP_PENETRATION_M = a.penetration
    if a.near_share is not None:
        solve_keys.GRASP_NEAR_SHARE = a.near_share
    if a.swing_along is not None:
        footsteps.SWING_ALONG_SHARE = a.swing_along
    if a.grip_safety is not None:
        init_ff.GRIP_SAFETY = a.grip_safety
    sim = build(spec)
    m = sim.mj_model
    key = hashlib.sha1(Path(a.spec).read_bytes()).hexdigest()[:8]
    # --set changes the model (contacts) and the law, not the draft: it keys the ff cache only
    fset = hashlib.sha1(" ".join(sorted(a.set)).encode()).hexdigest()[:6] if a.set else ""
    if a.mass is not None:
        key += f"_m{a.mass:g}"
    dkey = f"{key}_{_code_hash('core/draft', 'core/body', 'core/scene')}"
    dkey += f"_p{timeline.GRIP_PENETRATION_M:g}"
    if solve_keys.GRASP_NEAR_SHARE != 0.0:
        dkey += f"_n{solve_keys.GRASP_NEAR_SHARE:g}"
    if footsteps.SWING_ALONG_SHARE != 1.0:
        dkey += f"_a{footsteps.SWING_ALONG_SHARE:g}"
    t0 = time.perf_counter()
    draft = _cached(Path(f"/tmp/exechoi_draft_{dkey}.pkl"), lambda: make_draft(sim))
    draft_s = time.perf_counter() - t0
    from core.model import fit_handles

    sim = fit_handles(sim, draft)  # task.coupling "good": hand-holds where the palms grip
    m = sim.mj_model
    fkey = f"{dkey}_{hashlib.sha1((ROOT / 'core/execute/init_ff.py').read_bytes()).hexdigest()[:8]}"
    fkey += f"_s{init_ff.GRIP_SAFETY:g}{fset}"

    t0 = time.perf_counter()
    hinge, root = _cached(Path(f"/tmp/exechoi_ff_{fkey}.pkl"), lambda: id_feedforward(sim, draft))
    ff_s = time.perf_counter() - t0
    tl, rl = np.asarray(sim.torque_limit), np.asarray(sim.residual_limit)
    gains = Gains.from_sim(sim)
    if a.flat_wrist is not None:  # what-if only: the product's feed-forward is core/execute
        hinge = hinge + a.flat_wrist * gains.kp * flat_wrist_dq(sim, draft, a.flat_extra)[:-1]
    tau_ff = np.concatenate([np.clip(hinge, -tl, tl), np.clip(root, -rl, rl)], axis=1)
    if a.no_ff:
        tau_ff[:] = 0.0
    if a.elliptic is not None:  # what-if only (the product's model is core/model.py)
        m.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        m.opt.impratio = a.elliptic
    if a.wrist_kp is not None:  # what-if only: the product's gains are core/body/gains.py
        w = np.array(["wrist" in n for n in sim.hinge_names])
        gains = dataclasses.replace(gains, kp=np.where(w, gains.kp * a.wrist_kp, gains.kp),
                                    kd=np.where(w, gains.kd * a.wrist_kp, gains.kd))  # fmt: skip
    if a.wrist_kd is not None:  # what-if only, law and model alike
        w = np.array(["wrist" in n for n in sim.hinge_names])
        gains = dataclasses.replace(gains, kd=np.where(w, gains.kd * a.wrist_kd, gains.kd))
        dof = np.asarray(sim.hinge_qpos_adr)[w] - 1  # one free joint before the hinges
        m.dof_damping[dof] *= a.wrist_kd
    probe = GripProbe(sim, draft) if a.grip else None
    t0 = time.perf_counter()
    out = rollout_c(m, gains, np.asarray(sim.hinge_qpos_adr),
                    np.asarray(draft.qpos, float), np.asarray(draft.qvel[0], float), tau_ff,
                    spec.execution.substeps, on_frame=probe)  # fmt: skip
    c_s = time.perf_counter() - t0
    if probe is not None:
        for row in probe.table(out, tau_ff, tl):
            print(row)
    rec = facts(sim, draft, out, com_and_support, goal_reached_frame, default_outcome_config())
    rec["metrics"] = product_metrics(sim, draft, out)
    rec.update(draft_s=round(draft_s, 1), ff_s=round(ff_s, 1), c_rollout_s=round(c_s, 2),
               bound_bw=spec.execution.residual_bound_bw, ff=not a.no_ff)  # fmt: skip
    if a.mjx:
        rec["mjx"] = mjx_forward(sim, spec, draft, zero_ff=a.no_ff, wrist_kd=a.wrist_kd)
    if a.frames:
        for row in rec.pop("table"):
            print(row)
    else:
        rec.pop("table")
    print(json.dumps(rec, indent=1), flush=True)
    if a.json:
        a.json.write_text(json.dumps(rec, indent=2))
    del mujoco


def product_metrics(sim, draft, out) -> dict:
    """The product's metrics (core.metrics.compute_metrics) on the C frames
    (core.execute.c_reference.score_c), with where the slip peak is and, for comparison, the
    peak under the pre-session-10 gate (keypoint site within CONTACT_TOL_M of its partner)."""
    from core.execute.c_reference import score_c
    from core.metrics import CONTACT_TOL_M, realised_contact
    from core.metrics.signals import scheduled_slip_peak_at, tangential_slip_speed_m_s
    from core.model import KEYPOINTS

    metrics, _, f = score_c(sim, draft, out)
    e = int(metrics["phys/end_frame"]) + 1
    slip = tangential_slip_speed_m_s(f.keypoint_pos_m, f.keypoint_normal, f.object_pose,
                                     f.keypoint_on_object, f.dt_s)[: e - 1]  # fmt: skip

    def where(in_contact) -> dict:
        peak, k, j = scheduled_slip_peak_at(slip, f.schedule[:e], in_contact[:e])
        return {"cm_s": round(peak, 2), "frames": [k, k + 1], "keypoint": KEYPOINTS[j]}

    keep = ("success", "failure_class", "end_frame", "penetration_max_cm", "slip_peak_cm_s",
            "work_kj", "contact_loss_share", "object_goal_error_m", "slip_peak_frame",
            "slip_peak_contact")  # fmt: skip
    res = {k.split("/", 1)[1]: v for k, v in metrics.items() if k.split("/", 1)[1] in keep}
    res["slip_peak"] = where(realised_contact(f))
    res["slip_peak_site_gate"] = where(f.keypoint_gap_m < CONTACT_TOL_M)
    return res


def mjx_forward(sim, spec, draft, zero_ff: bool, wrist_kd: float | None = None) -> dict:
    """The product's compiled MJX forward rollout (ID feed-forward or τ_ff ≡ 0, no optimisation)
    scored by core.metrics.compute_metrics, as core.execute.pipeline does for pd-only.
    `wrist_kd`: the --wrist-kd what-if (the law's kd and the model's dof_damping alike)."""
    from core.execute.engine import zero_params
    from core.execute.facts import rollout_facts
    from core.execute.layout import make_draft_arrays, make_layout, make_sim_arrays, stand_data
    from core.metrics import compute_metrics
    from core.runner import compiled_for

    ex = spec.execution
    ds = stand_data(sim)
    lay, sa = make_layout(sim, ds), make_sim_arrays(sim, ds)
    if wrist_kd is not None:
        w = np.array(["wrist" in n for n in sim.hinge_names])
        dof = np.asarray(lay.hinge_dof_adr)[w]
        damping = sa.base_damping.at[dof].multiply(wrist_kd)
        sa = dataclasses.replace(sa, kd=np.where(w, sa.kd * wrist_kd, sa.kd),
                                 base_damping=damping,
                                 m=sa.m.replace(dof_damping=damping))  # fmt: skip
    da = make_draft_arrays(sim, lay, draft)
    h = da.qpos.shape[0] - 1
    t0 = time.perf_counter()
    fns = compiled_for(lay, h, ex.substeps, ex.dt_s, "pd-only")
    params = zero_params(lay, h) if zero_ff else {"tau_ff": fns.init_ff(sa, da)[0], "ctrl": None}
    frames = fns.forward(sa, params, da, fns.x0(sa, da.qpos[0], da.qvel[0]))
    frames = {k: np.asarray(v) for k, v in frames.items()}
    wall = time.perf_counter() - t0
    f = rollout_facts(sim, lay, draft, frames, tau=frames["tau"][1:],
                      power_pos_w=frames["power_pos_w"][1:])  # fmt: skip
    metrics, _ = compute_metrics(f)
    oa = sim.object_qpos_adr
    q = frames["qpos"]
    end = int(metrics["phys/end_frame"])
    ev = dict(draft.events)
    rel = ev["release"]
    tilt = [np.degrees(quat_angle(q[k, oa + 3 : oa + 7], draft.qpos[k, oa + 3 : oa + 7]))
            for k in range(ev["lift_onset"], 101)]  # fmt: skip
    out = {k.split("/", 1)[1]: v for k, v in metrics.items()
           if k.split("/", 1)[1] in ("failure_class", "end_frame", "success", "penetration_max_cm",
                                     "slip_peak_cm_s", "work_kj", "joint_limit_excess_max_deg",
                                     "root_residual_peak_bw")}  # fmt: skip
    # past the first failure too (the classification stops there): the box's first frame 10 cm
    # under its start and the deepest palm/box penetration, over the whole rollout
    lift = q[:, oa + 2] - q[0, oa + 2]
    drop = np.nonzero(lift[ev["lift_onset"] :] < -0.10)[0]
    pen = np.asarray(f.contact_dist_m)
    pen_k = -np.nanmin(pen.reshape(len(pen), -1), axis=1) if pen.size else np.zeros(len(q))
    out.update(
        box_lift_max_m_whole=float(np.nanmax(lift[:rel])),
        box_below_start_10cm_frame=int(ev["lift_onset"] + drop[0]) if len(drop) else None,
        penetration_over_3cm_frames=[int(k) for k in np.nonzero(pen_k > 0.03)[0][:5]],
        joint_limit_over_5deg_frames=[
            int(k) for k in np.nonzero(np.asarray(f.joint_limit_excess_deg) > 5.0)[0][:5]
        ],
        box_lift_max_m=float(np.nanmax(q[: min(rel, end + 1), oa + 2] - q[0, oa + 2])),
        box_tilt_max_deg_lift=float(np.nanmax(tilt)) if tilt else None,
        pelvis_drop_max_m=float(np.nanmax(draft.qpos[: end + 1, 2] - q[: end + 1, 2])),
        compile_and_run_s=round(wall, 1),
    )
    return out


def flat_wrist_dq(sim, draft, extra_deg: float = 0.0) -> np.ndarray:
    """(K, 29) per draft frame, where the palms are scheduled on the box: the wrist flex/dev
    change (rad, least squares on the wrist joint axes) that turns each palm's normal onto the
    box face it faces (the draft's palms are ~2 deg off the faces, fingers out), plus
    `extra_deg` of flexion; zero elsewhere."""
    import mujoco

    m = sim.mj_model
    d = mujoco.MjData(m)
    names = list(sim.hinge_names)
    hq = np.asarray(sim.hinge_qpos_adr)
    obj = m.body("object").id
    sites = [m.site(n).id for n in ("l_palm", "r_palm")]
    wrist = [[names.index(f"{s}_wrist_flex"), names.index(f"{s}_wrist_dev")] for s in "lr"]
    jnt = {int(a): i for i, a in enumerate(m.jnt_qposadr)}
    on = np.asarray(draft.contacts)[:, 2:4].max(axis=1)
    dq = np.zeros((len(draft.qpos), len(names)))
    for k in np.nonzero(on > 0)[0]:
        d.qpos[:] = draft.qpos[k]
        mujoco.mj_kinematics(m, d)
        rot = d.xmat[obj].reshape(3, 3)
        for p in range(2):
            n = d.site_xmat[sites[p]].reshape(3, 3)[:, 2]
            a = int(np.argmax(np.abs(rot.T @ n)))
            face = rot[:, a] * np.sign(rot[:, a] @ n)
            e = np.cross(n, face)
            s = np.linalg.norm(e)
            e = e / s * np.arcsin(min(s, 1.0)) if s > 1e-9 else e
            axes = np.array([d.xaxis[jnt[int(hq[j])]] for j in wrist[p]]).T
            dq[k, wrist[p]] = np.linalg.lstsq(axes, e, rcond=None)[0]
            dq[k, wrist[p][0]] += np.radians(extra_deg)
    return dq * on[:, None]


def palm_box_contacts(m, d, obj_g: int, hands, f6: np.ndarray):
    """Yield (contact, side, force on the box in the world) for each active contact of a hand
    body in `hands` (left, right) with the box geom; f6 is filled with mj_contactForce's
    contact-frame force/torque (normal first) of that contact."""
    import mujoco

    for i in range(d.ncon):
        c = d.contact[i]
        g = (int(c.geom1), int(c.geom2))
        bodies = [int(m.geom_bodyid[x]) for x in g]
        if obj_g not in g or not set(bodies) & set(hands):
            continue
        side = hands.index(bodies[0] if bodies[0] in hands else bodies[1])
        mujoco.mj_contactForce(m, d, i, f6)
        f = np.asarray(c.frame).reshape(3, 3).T @ f6[:3]  # on geom2
        yield c, side, (f if g[1] == obj_g else -f)


class GripProbe:
    """Per frame (after each control step): the box's tilt from the draft (rotation vector, box
    frame, deg) and height off it, per palm the contact count, summed normal force (N), force
    centroid (box frame, m) and largest friction-cone use |f_t| / (mu f_n), the palms' net torque
    on the box about its COM (world, N·m, forces only), the box's angular velocity (box frame)
    and x acceleration from the palm forces, each palm's pitch in the world x-z plane against
    the draft's and its normal's tilt off the face (deg), the wrist flex/dev torques executed and
    fed forward (l, r), the arm joints' mean |PD| and |ff| (N·m) and which of them saturate."""

    def __init__(self, sim, draft):
        import mujoco

        m = sim.mj_model
        self.m, self.draft = m, draft
        self.obj_g = m.geom("object_geom").id
        self.obj_b = m.body("object").id
        self.mass = float(m.body_mass[self.obj_b])
        self.hands = [m.body(n).id for n in ("l_hand", "r_hand")]
        self.oa = sim.object_qpos_adr
        self.sites = [m.site(n).id for n in ("l_palm", "r_palm")]
        self.od = sim.mj_model.jnt_dofadr[m.joint("object_root").id]
        self.ev = dict(draft.events)
        self.lo, self.hi = (
            self.ev["lift_onset"] - 3,
            min(self.ev["lift_onset"] + 50, len(draft.qpos)),
        )
        self.rows: dict[int, dict] = {}
        self._f6 = np.zeros(6)
        self._mj = mujoco

    def __call__(self, k: int, d) -> None:
        if not self.lo <= k < self.hi:
            return
        mj, m = self._mj, self.m
        com = d.xpos[self.obj_b].copy()
        rot = d.xmat[self.obj_b].reshape(3, 3)
        rec = {"n": [0, 0], "fn": [0.0, 0.0], "c": [np.zeros(3), np.zeros(3)], "tau": np.zeros(3),
               "fsum": np.zeros(3), "util": [0.0, 0.0]}  # fmt: skip
        for c, side, f in palm_box_contacts(m, d, self.obj_g, self.hands, self._f6):
            mu = float(c.friction[0])
            rec["util"][side] = max(
                rec["util"][side],
                float(np.linalg.norm(self._f6[1:3]) / max(mu * self._f6[0], 1e-9)),
            )
            rec["n"][side] += 1
            rec["fn"][side] += float(self._f6[0])
            rec["c"][side] = rec["c"][side] + self._f6[0] * (rot.T @ (c.pos - com))
            rec["tau"] += np.cross(c.pos - com, f)
            rec["fsum"] += f
        for s in range(2):
            rec["c"][s] = rec["c"][s] / max(rec["fn"][s], 1e-9)
        q_hat = self.draft.qpos[k, self.oa + 3 : self.oa + 7]
        q = d.qpos[self.oa + 3 : self.oa + 7]
        err = np.zeros(3)
        mj.mju_subQuat(err, np.asarray(q, float), np.asarray(q_hat, float))  # box frame
        rec["tilt"] = err
        # palm normals (site z) in the box frame: their tilt off the face normal (deg, about box x)
        normals = [rot.T @ d.site_xmat[i].reshape(3, 3)[:, 2] for i in self.sites]
        rec["ptilt"] = [float(np.degrees(np.arctan2(n[2], abs(n[1])))) for n in normals]
        # palm roll about the grip axis: world pitch of each palm's fingers direction vs the draft
        rec["proll"] = [self._pitch(d.site_xmat[i]) for i in self.sites]
        rec["w"] = rot.T @ d.qvel[self.od + 3 : self.od + 6]
        rec["dz"] = float(d.qpos[self.oa + 2] - self.draft.qpos[k, self.oa + 2])
        self.rows[k] = rec

    def _pitch(self, xmat) -> float:
        """Angle (deg) of a palm site's y axis (along the hand) in the world x-z plane."""
        y = np.asarray(xmat).reshape(3, 3)[:, 1]
        return float(np.degrees(np.arctan2(y[2], y[0])))

    def draft_pitch(self) -> np.ndarray:
        import mujoco

        d = mujoco.MjData(self.m)
        out = np.zeros((len(self.draft.qpos), 2))
        for k in range(self.lo, self.hi):
            d.qpos[:] = self.draft.qpos[k]
            mujoco.mj_kinematics(self.m, d)
            out[k] = [self._pitch(d.site_xmat[i]) for i in self.sites]
        return out

    def table(self, out, tau_ff, limit) -> list[str]:
        dp = self.draft_pitch()
        rows = [
            "frame tilt_deg(box xyz) |tilt| dz_draft | n_l n_r Fn_l Fn_r | centroid_l (box) "
            "centroid_r (box) | tau_com (world) | w (box) | arm |PD| / |ff| / sat"
        ]
        arm = slice(5, 17)
        tau = out["tau"][:, :29]
        for k, r in sorted(self.rows.items()):
            t = np.degrees(r["tilt"])
            pd = tau[k - 1, arm] - tau_ff[k - 1, arm]
            rows.append(
                f"{k:4d} {t[0]:+6.1f} {t[1]:+6.1f} {t[2]:+6.1f} {np.linalg.norm(t):5.1f} "
                f"{r['dz']:+.3f} | {r['n'][0]} {r['n'][1]} {r['fn'][0]:6.1f} {r['fn'][1]:6.1f} | "
                + " ".join(f"{v:+.3f}" for v in r["c"][0])
                + " "
                + " ".join(f"{v:+.3f}" for v in r["c"][1])
                + " | "
                + " ".join(f"{v:+6.2f}" for v in r["tau"])
                + " | "
                + " ".join(f"{v:+5.2f}" for v in r["w"])
                + f" | util {r['util'][0]:.2f} {r['util'][1]:.2f}"
                + f" xacc {r['fsum'][0] / self.mass:+5.1f}"
                + " | pitch-draft "
                + " ".join(f"{r['proll'][i] - dp[k, i]:+5.1f}" for i in range(2))
                + f" | ptilt {r['ptilt'][0]:+5.1f} {r['ptilt'][1]:+5.1f} wrist u "
                + " ".join(f"{tau[k - 1, j]:+5.1f}" for j in (9, 10, 15, 16))
                + " ff "
                + " ".join(f"{tau_ff[k - 1, j]:+5.1f}" for j in (9, 10, 15, 16))
                + f" | {np.abs(pd).mean():5.1f} {np.abs(tau_ff[k - 1, arm]).mean():5.1f} "
                + "".join(
                    "S" if abs(v) > 0.99 * lim else "."
                    for v, lim in zip(tau[k - 1, arm], limit[arm], strict=True)
                )
            )
        return rows


def quat_angle(q, q_hat) -> float:
    w = abs(float(np.dot(q, q_hat)) / (np.linalg.norm(q) * np.linalg.norm(q_hat)))
    return 2.0 * float(np.arccos(min(w, 1.0)))


def facts(sim, draft, out, com_and_support, goal_reached_frame, cfg) -> dict:
    import mujoco
    import numpy as np

    m = sim.mj_model
    d = mujoco.MjData(m)
    qpos, tau = out["qpos"], out["tau"]
    oa = sim.object_qpos_adr
    ev = dict(draft.events)
    bw = sim.body_mass_kg * 9.81
    res = tau[:, 29:]
    res_bw = np.abs(res).max(axis=1) / bw  # as core.metrics.signals.residual_bw
    pelvis_drop = draft.qpos[:, 2] - qpos[:, 2]
    floor = m.geom("floor").id
    soles = {m.geom(f"{s}_sole{i}_geom").id for s in "lr" for i in range(4)}
    obj_g = m.geom("object_geom").id
    palms = [m.geom(n).id for n in ("l_palm_geom", "r_palm_geom")]
    nonfoot = np.zeros(len(qpos), bool)
    foot = np.zeros((len(qpos), 2))
    fs = [m.site(n).id for n in ("l_foot", "r_foot")]
    dd = mujoco.MjData(m)
    gap = np.full((len(qpos), 2), np.nan)
    for k, q in enumerate(qpos):
        if not np.isfinite(q).all():
            nonfoot[k:] = True
            break
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        dd.qpos[:] = draft.qpos[k]
        mujoco.mj_kinematics(m, dd)
        foot[k] = np.linalg.norm(d.site_xpos[fs] - dd.site_xpos[fs], axis=1)
        for c in range(d.ncon):
            g = {int(d.contact[c].geom1), int(d.contact[c].geom2)}
            if floor in g and not (g - {floor}) <= soles:
                nonfoot[k] = True
        for i, pg in enumerate(palms):
            ft = np.zeros(6)
            gap[k, i] = mujoco.mj_geomDistance(m, d, pg, obj_g, 0.2, ft)
    fell = (pelvis_drop > cfg.fall_pelvis_drop_m) | nonfoot
    fall_k = int(np.argmax(fell)) if fell.any() else None
    box_z0 = qpos[0, oa + 2]
    lift = qpos[:, oa + 2] - box_z0
    held = np.zeros(len(qpos), bool)
    held[ev["lift_onset"] : ev["release"]] = True
    com, sup = com_and_support(sim, np.nan_to_num(qpos), np.asarray(draft.contacts)[:, :2], held)
    dcom, dsup = com_and_support(sim, np.asarray(draft.qpos), np.asarray(draft.contacts)[:, :2],
                                 held)  # fmt: skip

    def margin(c, s):  # signed x margin of the COM inside the sole-centre x span (+ inside)
        if len(s) == 0:
            return np.nan
        return float(min(c[0] - s[:, 0].min(), s[:, 0].max() - c[0]))

    com_m = np.array([margin(c, s) for c, s in zip(com, sup, strict=True)])
    dcom_m = np.array([margin(c, s) for c, s in zip(dcom, dsup, strict=True)])
    goal = np.asarray(draft.goal_pos)
    gerr = np.linalg.norm(qpos[:, oa : oa + 3] - goal, axis=1)
    reached = goal_reached_frame(qpos[:, oa : oa + 7], goal, np.asarray(draft.goal_quat), cfg)
    end = fall_k if fall_k is not None else len(qpos) - 1
    rerr = np.linalg.norm(qpos[:, :2] - draft.qpos[:, :2], axis=1)
    table = [f"{k:4d} rxy {rerr[k]:.3f} feet {foot[k, 0]:.3f} {foot[k, 1]:.3f} "
             f"pdrop {pelvis_drop[k]:+.3f} boxdz {lift[k]:+.3f} gap "
             f"{gap[k, 0]:+.3f} {gap[k, 1]:+.3f} com_m {com_m[k]:+.3f} dcom_m {dcom_m[k]:+.3f} "
             f"res {100 * res_bw[k - 1] if k else 0:5.1f}"
             for k in range(0, len(qpos), 5)]  # fmt: skip
    lo, rel = ev["lift_onset"], ev["release"]
    e = max(end, 1)
    # the box's rotation off the draft (deg) over the lift (lift_onset .. carry start) and the
    # first frame after the palms closed where either palm is > 1 cm off the box
    tilt = np.zeros(len(qpos))
    for k in range(len(qpos)):
        if np.isfinite(qpos[k]).all():
            tilt[k] = np.degrees(
                quat_angle(qpos[k, oa + 3 : oa + 7], draft.qpos[k, oa + 3 : oa + 7])
            )
    bounds = dict(zip(draft.stage_names, draft.stage_bounds_s, strict=False))
    c0 = round(float(bounds["carry"]) / float(draft.t_s[1]))
    off = np.nonzero(np.nanmax(gap[lo + 3 : rel], axis=1) > 0.01)[0]
    return {
        "events": {k: int(v) for k, v in ev.items()},
        "stage_frames": dict(
            zip(
                draft.stage_names,
                np.round(np.asarray(draft.stage_bounds_s) / float(draft.t_s[1]))
                .astype(int)
                .tolist()[:-1],
                strict=True,
            )
        ),
        "fall_frame": fall_k,
        "box_lift_max_m_before_release": float(np.nanmax(lift[: min(rel, end + 1)])),
        "box_lift_at_frame": {str(k): float(lift[min(k, end)]) for k in (lo + 15, lo + 30, rel)},
        "box_tilt_max_deg_lift": float(tilt[lo : max(min(c0, end) + 1, lo + 1)].max()),
        "box_tilt_max_deg_lift_frame": int(
            lo + np.argmax(tilt[lo : max(min(c0, end) + 1, lo + 1)])
        ),
        "palm_off_box_frame": int(lo + 3 + off[0]) if len(off) else None,
        "palm_gap_m_at_lift_onset": gap[min(lo, end)].round(4).tolist(),
        "palm_penetration_max_cm": float(-100 * np.nanmin(gap[: end + 1])),
        "palm_penetration_max_cm_frame": int(np.nanargmin(gap[: end + 1]) // 2),
        "palm_gap_max_m_grasp_window": float(np.nanmax(gap[lo : max(min(rel, end + 1), lo + 1)])),
        "feet_slip_max_m_handling": float(np.nanmax(foot[: min(rel, end) + 1])),
        "com_margin_min_m_exec_handling": float(np.nanmin(com_m[: min(rel, end) + 1])),
        "com_margin_min_m_draft_handling": float(np.nanmin(dcom_m[: rel + 1])),
        "residual_peak_pct_bw": float(100 * res_bw[:e].max()),
        "residual_mean_pct_bw": float(100 * res_bw[:e].mean()),
        "goal_err_final_m": float(gerr[end]),
        "goal_err_min_m": float(np.nanmin(gerr[: end + 1])),
        "success_frame": reached if fall_k is None else None,
        "table": table,
    }


if __name__ == "__main__":
    main()
