"""Diagnostics: the nominal draft executed by the execution law in MuJoCo C (no JAX rollout).

Drafts the spec once (pickled under /tmp, keyed by the draft code and spec), computes the
inverse-dynamics feed-forward once (core.execute.init_ff, pickled likewise), runs
core.execute.c_reference.rollout_c and prints per-phase facts: fall frame, box height over the
pick-up, palm-to-face gaps, the COM against the planted soles, root residual (% BW),
goal error and the success frame (object within 5 cm / 10 deg of the goal for 20 frames).

Usage: python bench/diag_execution.py [--spec SPEC] [--bound BW] [--no-ff] [--json OUT]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import pickle
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _code_hash(*dirs: str) -> str:
    h = hashlib.sha1()
    for d in dirs:
        for p in sorted((ROOT / d).glob("*.py")):
            h.update(p.read_bytes())
    return h.hexdigest()[:10]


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
    ap.add_argument("--no-ff", action="store_true", help="τ_ff ≡ 0 (pd-only)")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--frames", action="store_true", help="print a per-10-frame table")
    a = ap.parse_args()

    import mujoco
    import numpy as np

    from core.draft import make_draft
    from core.draft.balance import com_and_support
    from core.execute.c_reference import Gains, rollout_c
    from core.execute.layout import make_layout, make_sim_arrays, stand_data
    from core.metrics import default_outcome_config, goal_reached_frame
    from core.model import build
    from core.spec import load_spec

    spec = load_spec(a.spec)
    if a.bound is not None:
        ex = spec.execution.model_copy(update={"residual_bound_bw": a.bound})
        spec = spec.model_copy(update={"execution": ex})
    sim = build(spec)
    m = sim.mj_model
    key = hashlib.sha1(Path(a.spec).read_bytes()).hexdigest()[:8]
    dkey = f"{key}_{_code_hash('core/draft', 'core/body', 'core/scene')}"
    t0 = time.perf_counter()
    draft = _cached(Path(f"/tmp/exechoi_draft_{dkey}.pkl"), lambda: make_draft(sim))
    draft_s = time.perf_counter() - t0
    fkey = f"{dkey}_{hashlib.sha1((ROOT / 'core/execute/init_ff.py').read_bytes()).hexdigest()[:8]}"

    def ff():
        import jax

        from core.execute.init_ff import inverse_dynamics_ff
        from core.execute.layout import make_draft_arrays

        ds = stand_data(sim)
        lay, sa = make_layout(sim, ds), make_sim_arrays(sim, ds)
        da = make_draft_arrays(sim, lay, draft)
        fn = jax.jit(lambda sa_, da_: inverse_dynamics_ff(lay, sa_, da_, spec.execution.dt_s))
        _, hinge, root = fn(sa, da)
        return np.asarray(hinge, float), np.asarray(root, float)

    t0 = time.perf_counter()
    hinge, root = _cached(Path(f"/tmp/exechoi_ff_{fkey}.pkl"), ff)
    ff_s = time.perf_counter() - t0
    tl, rl = np.asarray(sim.torque_limit), np.asarray(sim.residual_limit)
    tau_ff = np.concatenate([np.clip(hinge, -tl, tl), np.clip(root, -rl, rl)], axis=1)
    if a.no_ff:
        tau_ff[:] = 0.0
    t0 = time.perf_counter()
    out = rollout_c(m, Gains.from_sim(sim), np.asarray(sim.hinge_qpos_adr),
                    np.asarray(draft.qpos, float), np.asarray(draft.qvel[0], float), tau_ff,
                    spec.execution.substeps)  # fmt: skip
    c_s = time.perf_counter() - t0
    rec = facts(sim, draft, out, com_and_support, goal_reached_frame, default_outcome_config())
    rec.update(draft_s=round(draft_s, 1), ff_s=round(ff_s, 1), c_rollout_s=round(c_s, 2),
               bound_bw=spec.execution.residual_bound_bw, ff=not a.no_ff)  # fmt: skip
    if a.frames:
        for row in rec.pop("table"):
            print(row)
    else:
        rec.pop("table")
    print(json.dumps(rec, indent=1), flush=True)
    if a.json:
        a.json.write_text(json.dumps(rec, indent=2))
    del mujoco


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
        "palm_gap_m_at_lift_onset": gap[min(lo, end)].round(4).tolist(),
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
