"""Score trial specs on the C reference: outcome, slip peak and the draft's planted-knee figures.

    .venv/bin/python bench/export_trials.py --out /tmp/trials
    .venv/bin/python bench/score_trials_c.py /tmp/trials/s0_i0.yaml [more specs ...]
    .venv/bin/python bench/score_trials_c.py --pairs --set impratio=4 /tmp/trials/*.yaml

`--pairs` adds each contact pair's deepest penetration (cm) and its frame, deepest first;
`--jitter SEED` adds Gaussian noise of `--jitter-nm` (N m, default JITTER_NM) to every hinge's
feed-forward torque at every frame, per seed:
a replica of the same law, for the run-to-run spread of these figures (the C rollout through
contacts is chaotic: sub-millimetre draft changes moved a slip peak by 5 cm/s, BENCHMARKS
"The C reference's noise floor", session 22); the JSON line then carries `jitter`.
`--set KEY=VALUE` overrides an execution field of the contact physics (contact_timeconst_s,
impratio, solver_iterations, ...; repeatable). The cached draft and feed-forward do not depend
on those (the feed-forward is contact-free inverse dynamics), so the cache key leaves them out.
`zmp_out_cm`: per stage, the draft's ZMP's largest distance outside the planted soles (cm).

Per spec, one JSON line. The law is bench/diag_execution.py's: the cached draft, its ID
feed-forward and the PD law, no optimisation (core.execute.c_reference.rollout_c). The metrics
are the product's (core.execute.c_reference.score_c): success, failure class, end frame, slip peak
(contact point) and where the site-based peak is, penetration. The draft's figures are the peak
knee acceleration over frames where that foot is planted on three consecutive frames (deg/s²,
frame, side), each knee's minimum angle, and the pelvis's peak vertical speed. Drafts and
feed-forwards are cached in /tmp under a hash of the spec and of every core/*.py, so a worktree
with other code gets its own.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
JITTER_NM = 1e-3  # --jitter: std of the noise on each hinge's feed-forward torque
sys.path.insert(0, str(ROOT / "bench"))


def _key(spec_path: Path, coupling: str | None = None) -> str:
    import core

    h = hashlib.sha1(spec_path.read_bytes())
    h.update(str(coupling).encode())  # the draft's release depends on task.coupling
    for f in sorted(Path(core.__file__).parent.rglob("*.py")):
        h.update(f.read_bytes())
    return h.hexdigest()[:12]


def draft_figures(sim, draft) -> dict:
    names = list(sim.hinge_names)
    adr = np.asarray(sim.hinge_qpos_adr)
    dt = float(sim.spec.execution.dt_s)
    q = np.asarray(draft.qpos)
    on = np.asarray(draft.contacts)[:, :2] > 0
    peak, kmin = (0.0, 0, ""), {}
    for i, side in enumerate("lr"):
        knee = q[:, adr[names.index(f"{side}_knee_flex")]]
        planted = on[:-2, i] & on[1:-1, i] & on[2:, i]
        acc = np.degrees(np.abs(np.diff(knee, 2)) / dt**2) * planted
        peak = max(peak, (float(acc.max()), int(acc.argmax()) + 1, side))
        kmin[side] = round(float(np.degrees(knee.min())), 1)
    vz = np.abs(np.diff(q[:, 2])) / dt
    return {"planted_knee_acc_peak": [round(peak[0]), peak[1], peak[2]], "knee_min_deg": kmin,
            "pelvis_vz_peak_m_s": [round(float(vz.max()), 3), int(vz.argmax())]}  # fmt: skip


def pair_penetration(sim, out, top: int = 4) -> list:
    """[(pair 'geom1/geom2', deepest penetration cm, frame)], deepest first, top few."""
    from core.execute.c_reference import frames_c

    m = sim.mj_model
    dist = frames_c(sim, out["qpos"], out["qvel"])["contact_dist"]
    rows = []
    for i in range(m.npair):
        col = np.where(np.isfinite(dist[:, i]), dist[:, i], np.inf)
        k = int(col.argmin())
        if col[k] < 0:
            g1, g2 = (m.geom(int(g)).name for g in (m.pair_geom1[i], m.pair_geom2[i]))
            rows.append((f"{g1}/{g2}", round(-100.0 * float(col[k]), 3), k))
    return sorted(rows, key=lambda r: -r[1])[:top]


def score(path: Path, pairs: bool = False, overrides: dict | None = None,
          jitter: int | None = None, jitter_nm: float = JITTER_NM,
          coupling: str | None = None) -> dict:  # fmt: skip
    from diag_execution import _cached, id_feedforward, product_metrics

    from core.draft import make_draft
    from core.ergonomics.strength import required_summary
    from core.execute.c_reference import Gains, rollout_c
    from core.model import build, fit_handles
    from core.spec import load_spec

    t0 = time.perf_counter()
    spec = load_spec(path)
    if overrides:
        spec = spec.with_execution(**overrides)
    if coupling:
        spec = spec.model_copy(update={"task": spec.task.model_copy(update={"coupling": coupling})})
    sim = build(spec)
    key = _key(path, coupling)
    draft = _cached(Path(f"/tmp/exechoi_score_draft_{key}.pkl"), lambda: make_draft(sim))
    sim = fit_handles(sim, draft)  # coupling "good": hand-holds where the palms grip
    from core.execute import init_ff

    fkey = f"{key}_{spec.task.coupling}_{init_ff.GRIP_SAFETY:g}_{init_ff.HANDLE_GRIP_SAFETY:g}"
    hinge, root = _cached(Path(f"/tmp/exechoi_score_ff_{fkey}.pkl"),
                          lambda: id_feedforward(sim, draft))  # fmt: skip
    tl, rl = np.asarray(sim.torque_limit), np.asarray(sim.residual_limit)
    if jitter is not None:
        hinge = hinge + np.random.default_rng(jitter).normal(0.0, jitter_nm, np.shape(hinge))
    tau_ff = np.concatenate([np.clip(hinge, -tl, tl), np.clip(root, -rl, rl)], axis=1)
    out = rollout_c(sim.mj_model, Gains.from_sim(sim), np.asarray(sim.hinge_qpos_adr),
                    np.asarray(draft.qpos, float), np.asarray(draft.qvel[0], float), tau_ff,
                    spec.execution.substeps)  # fmt: skip
    pm = product_metrics(sim, draft, out)
    extra = {"pen_pairs": pair_penetration(sim, out)} if pairs else {}
    return {"spec": path.stem, "mass_kg": round(float(spec.object.mass_kg), 2),
            "success": pm["success"], "failure_class": pm["failure_class"],
            "end_frame": pm["end_frame"], "slip_peak_cm_s": round(pm["slip_peak_cm_s"], 2),
            "slip_peak_at": [pm["slip_peak_frame"], pm["slip_peak_contact"]],
            "site_slip_peak": pm["slip_peak"],
            "penetration_max_cm": round(pm["penetration_max_cm"], 3),
            "goal_error_cm": round(100.0 * pm["object_goal_error_m"], 2),
            "coupling": spec.task.coupling,
            "required_held": _held(required_summary, hinge, tl, sim),
            "zmp_out_cm": {k: round(100.0 * v, 1) for k, v in
                           draft.diagnostics.get("zmp_outside_support_max_m", {}).items()},
            **draft_figures(sim, draft), **extra,
            "s": round(time.perf_counter() - t0, 1)}  # fmt: skip


def _held(required_summary, hinge, tl, sim) -> list:
    """[held 0.5 s required strength, joint] of the draft's ID (x the 50th-percentile)."""
    s, _ = required_summary(np.asarray(hinge, float), tl, sim.hinge_names,
                            float(sim.spec.execution.dt_s))  # fmt: skip
    return [round(float(s["ergo/required_strength_sustained_peak"]), 3),
            s["ergo/required_strength_sustained_joint"]]  # fmt: skip


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("specs", nargs="+", type=Path)
    ap.add_argument("--pairs", action="store_true", help="per-pair deepest penetration")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a contact-physics execution field (repeatable)",
    )
    ap.add_argument("--jitter", type=int, metavar="SEED", help="feed-forward noise replica")
    ap.add_argument("--jitter-nm", type=float, default=JITTER_NM, help="its std (N m)")
    ap.add_argument(
        "--coupling",
        choices=("good", "fair", "poor"),
        help="override task.coupling (good: hand-holds, core.model.fit_handles)",
    )
    ap.add_argument(
        "--handle-squeeze",
        type=float,
        metavar="X",
        help="what-if: init_ff.HANDLE_GRIP_SAFETY (the squeeze with hand-holds)",
    )
    a = ap.parse_args()
    overrides = {k: yaml.safe_load(v) for k, v in (kv.split("=", 1) for kv in a.set)}
    if a.handle_squeeze is not None:
        from core.execute import init_ff

        init_ff.HANDLE_GRIP_SAFETY = a.handle_squeeze
    for path in a.specs:
        res = score(path, a.pairs, overrides, a.jitter, a.jitter_nm, a.coupling)
        print(json.dumps({**res, "set": overrides, "jitter": a.jitter, "jitter_nm": a.jitter_nm,
                          "handle_squeeze": a.handle_squeeze}),
              flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
