"""Diagnostics: is the stance-foot "slip" sliding, or the sole site moving while the foot rolls?

Runs the execution law in MuJoCo C (as bench/diag_execution.py: cached draft and ID
feed-forward, core.execute.c_reference.rollout_c) and, after every control step, records for
each foot and palm keypoint: the site's position (what core.metrics differentiates between
frames), and the tangential speed of the body's material points at its realised contacts
(foot–floor, palm–object, relative to the partner), from MuJoCo's contact points.

    python bench/diag_slip.py --spec /tmp/trials/s0_i0.yaml [--around K] [--window 12]

Prints the product's slip peak (frame, keypoint), then per frame around it: the site's speed
in the WORLD (for a palm that includes the carried box's motion, so it is not the metric, which
is relative to the box), the contact points' fastest tangential sliding speed relative to the
partner, and the body's angular speed (rad/s).
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))


def point_velocity(m, d, body: int, p: np.ndarray) -> np.ndarray:
    """World linear velocity of body's material point at world position p."""
    import mujoco

    v6 = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, body, v6, 0)
    return v6[3:] + np.cross(v6[:3], p - d.xpos[body])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", required=True)
    ap.add_argument("--around", type=int, default=None, help="centre frame (default: the peak)")
    ap.add_argument("--window", type=int, default=12)
    a = ap.parse_args()

    import mujoco
    from diag_execution import _cached, _code_hash, id_feedforward, product_metrics

    from core.draft import make_draft
    from core.execute.c_reference import Gains, rollout_c
    from core.model import KEYPOINTS, build
    from core.spec import load_spec

    spec = load_spec(a.spec)
    sim = build(spec)
    m = sim.mj_model
    key = hashlib.sha1(Path(a.spec).read_bytes()).hexdigest()[:8]
    dkey = f"{key}_{_code_hash('core/draft', 'core/body', 'core/scene')}_slip"
    draft = _cached(Path(f"/tmp/exechoi_draft_{dkey}.pkl"), lambda: make_draft(sim))
    hinge, root = _cached(Path(f"/tmp/exechoi_ff_{dkey}.pkl"), lambda: id_feedforward(sim, draft))
    tl, rl = np.asarray(sim.torque_limit), np.asarray(sim.residual_limit)
    tau_ff = np.concatenate([np.clip(hinge, -tl, tl), np.clip(root, -rl, rl)], axis=1)

    site_ids = np.asarray(sim.keypoint_site_ids)
    kp_body = m.site_bodyid[site_ids]
    rows: list[dict] = []

    def on_frame(k: int, d) -> None:
        slide = np.zeros(len(KEYPOINTS))
        for c in d.contact[: d.ncon]:
            b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
            for j, b in enumerate(kp_body):
                if b not in (b1, b2):
                    continue
                other = b2 if b == b1 else b1
                v = point_velocity(m, d, b, c.pos)
                if other != 0:  # relative to the partner's material point (the box)
                    v = v - point_velocity(m, d, other, c.pos)
                n = c.frame[:3]
                vt = v - (v @ n) * n
                slide[j] = max(slide[j], float(np.linalg.norm(vt)))
        omega = np.zeros(len(KEYPOINTS))
        for j, b in enumerate(kp_body):
            v6 = np.zeros(6)
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, int(b), v6, 0)
            omega[j] = float(np.linalg.norm(v6[:3]))
        rows.append({"k": k, "site": d.site_xpos[site_ids].copy(), "slide": slide, "omega": omega})

    out = rollout_c(m, Gains.from_sim(sim), np.asarray(sim.hinge_qpos_adr),
                    np.asarray(draft.qpos, float), np.asarray(draft.qvel[0], float), tau_ff,
                    spec.execution.substeps, on_frame=on_frame)  # fmt: skip
    pm = product_metrics(sim, draft, out)
    print({k: pm[k] for k in ("success", "failure_class", "end_frame", "slip_peak_cm_s")})
    print("slip peak:", pm["slip_peak"])
    dt = spec.execution.dt_s
    site = np.stack([r["site"] for r in rows])  # frames 1..H
    k0 = a.around if a.around is not None else pm["slip_peak"]["frames"][0]
    print(f"{'k':>4} " + " ".join(f"{n:>22}" for n in KEYPOINTS))
    print("     " + " ".join(f"{'site/contact/omega':>22}" for _ in KEYPOINTS))
    for k in range(max(2, k0 - a.window), min(len(rows), k0 + a.window)):
        r = rows[k - 1]
        v_site = np.linalg.norm(site[k - 1] - site[k - 2], axis=-1) / dt * 100
        cells = [
            f"{v_site[j]:7.1f} {r['slide'][j] * 100:7.1f} {r['omega'][j]:6.2f}"
            for j in range(len(KEYPOINTS))
        ]
        print(f"{k:>4} " + " ".join(f"{c:>22}" for c in cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
