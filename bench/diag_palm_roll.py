"""Diagnostics: the drafted palms' orientation relative to the drafted box through the hold.

Drafts each spec (Module A only, no execution) and prints, per 5 frames of the hold (lift
onset .. release), each palm's roll relative to its grasp pose about the grip axis (the box
axis through the palm normals), the tilt of its normal off the grasp's, and the left arm's
shoulder / elbow / wrist angles; then the peak |roll| per palm. The roll is what the executed
box turns by in the hands (BENCHMARKS "Why the high platform's box turns in the hands").

Usage: python bench/diag_palm_roll.py [SPEC ...] [--frames] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ARM = ("shoulder_flex", "shoulder_abd", "shoulder_rot", "elbow_flex", "wrist_flex", "wrist_dev")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("specs", nargs="*", default=[str(ROOT / "examples" / "high_platform.yaml")])
    ap.add_argument("--frames", action="store_true", help="print a per-5-frame table")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(ROOT / ".jax_cache"))
    from core.draft import make_draft
    from core.draft.diagnostics import palm_roll_in_box
    from core.model import build
    from core.spec import load_spec

    out = {}
    for path in a.specs:
        sim = build(load_spec(path))
        d = make_draft(sim)
        if not d.feasible:
            print(f"{Path(path).stem}: infeasible: {d.reason}")
            out[Path(path).stem] = {"feasible": False, "reason": d.reason}
            continue
        k0, k1 = d.events["lift_onset"], d.events["release"]
        roll, tilt = palm_roll_in_box(sim, d.qpos, k0)
        adr = dict(zip(sim.hinge_names, sim.hinge_qpos_adr, strict=True))
        hold = slice(k0, k1)
        peak = np.abs(roll[hold]).max(0)
        kpk = k0 + np.abs(roll[hold]).argmax(0)
        name = Path(path).stem
        print(f"== {name}: hold {k0}..{k1}, peak |roll| L {peak[0]:.1f} deg @ {kpk[0]}, "
              f"R {peak[1]:.1f} deg @ {kpk[1]}; peak normal tilt "
              f"{np.abs(tilt[hold]).max():.1f} deg")  # fmt: skip
        if a.frames:
            print("frame  rollL  rollR  tiltL  " + " ".join(f"{j[:11]:>11}" for j in ARM))
            for k in range(k0, k1 + 1, 5):
                ang = [np.degrees(d.qpos[k, adr["l_" + j]]) for j in ARM]
                print(f"{k:5d} {roll[k, 0]:6.1f} {roll[k, 1]:6.1f} {tilt[k, 0]:6.1f}  "
                      + " ".join(f"{v:11.1f}" for v in ang))  # fmt: skip
        out[name] = {"hold": [int(k0), int(k1)], "peak_roll_deg": peak.tolist(),
                     "peak_frame": kpk.tolist(),
                     "peak_tilt_deg": float(np.abs(tilt[hold]).max()),
                     "roll_deg": roll.tolist()}  # fmt: skip
    if a.json:
        a.json.write_text(json.dumps(out))


if __name__ == "__main__":
    main()
