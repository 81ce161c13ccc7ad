"""BPTT gradients through a contact-rich rollout match central finite differences (float64).

Runs tests/core/gradcheck_case.py in a process of its own (jax_enable_x64 is process-global).

Measured 2026-12-17, AD vs central FD of J in float64 (H = 6, S = 2):
- window from 2 frames after both palms close, on the draft of 03bcf84 (palms on the faces):
  at ε = 1e-6 every entry agrees to 2e-8 relative (l_hip_flex -0.2549353003 vs -0.2549352950,
  r_knee_flex 0.7593353075 vs 0.7593353059); at ε = 1e-4 … 1e-2 FD jumps (l_hip_flex 6.1,
  -30.6, 4.6; r_knee_flex 46.5 at 1e-3) while AD stays: J is piecewise smooth in τ̄_ff —
  contact activation, the strength clip and the touching masks switch within 1e-4 of the
  actuator limit. That is why session 1's float32 check at ε = 1e-2 (float32 J forbids a
  smaller ε) disagreed 10–30×: it measured the kinks, not a wrong gradient.
- this window (2 frames before the palms close, session 3's draft: palms targeted 2.5 cm inside
  the faces, the box on the pick-up): FD is the same to 7 digits at ε = 1e-7, 1e-6 and 1e-5,
  and AD agrees on three entries to 1e-7 but differs by 2.7e-4 relative on l_hip_flex
  (-0.0620023 vs -0.0619857) and by 0.47 % on r_shoulder_flex (0.0090027 vs 0.0090453). The
  loss's only stop-gradients are on boolean masks, so this small AD bias sits in the physics
  (MJX collision/solver derivatives with deeply penetrating palm contacts) — open, see #5.
Hence float64, ε = 1e-6, tolerance 1 % per entry or 1e-3 of the largest checked entry.
- 2026-12-22, the draft of 6e829ce (carry at 0.53 × stature): J = 0.0471743 jumps by 1.08e-4
  within 1e-6 of τ̄ at k = 1 (+ε on l_hip_flex, −ε on r_shoulder_flex): central FD −53.8 / +53.8,
  but the far-side one-sided FD equals AD to 6e-6 relative (l_hip_flex −0.00082196 backward vs
  −0.00082195 AD; r_shoulder_flex −0.00041456 forward vs −0.00041457), and the three other
  entries agree centrally to 2e-7. Hence entries whose one-sided FDs disagree are checked
  against the far side's, and at least three smooth entries that move J must agree centrally.
- 2026-12-24, the draft of fab89a6 (the box held where the palms closed): τ̄ itself sat on a
  piece of its own, J one ε either side on the other (fd_fwd -108.4, fd_bwd +108.4 on
  l_hip_flex): the 1.084e-4 jump is MJX's solver warm-start choice (warm start or smooth
  acceleration, whichever costs less), which flips where the two costs are equal to rounding.
  The case now runs without the warm start (gradcheck_case.py): J is linear in ε there.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

CASE = Path(__file__).with_name("gradcheck_case.py")
HORIZON, EPS = 6, 1e-6


def test_gradient_matches_central_differences_in_float64():
    root = Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": str(root)}
    r = subprocess.run(
        [sys.executable, str(CASE), str(HORIZON), str(EPS)],
        cwd=root, capture_output=True, text=True, timeout=1800, env=env,
    )  # fmt: skip
    assert r.returncode == 0, (r.stdout + r.stderr)[-4000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["dtype"] == "float64" and out["model_dtype"] == "float64", out
    assert out["finite"]
    assert out["support_dist_min_m"] < 0.002, out  # the box rests on the pick-up surface
    assert max(out["touching_per_frame"]) > 0, out  # really through contacts
    ad = np.array([row["ad"] for row in out["rows"]])
    scale = np.abs(ad).max()
    assert scale > 1e-3, out  # the checked entries move J
    assert (np.abs(ad) > 1e-3).sum() >= 3, out

    def close(a, b):
        return abs(a - b) <= 1e-2 * abs(b) + 1e-3 * scale

    smooth = [close(r["fd_fwd"], r["fd_bwd"]) for r in out["rows"]]
    # J is piecewise smooth (contact activation, masks): where a switch lies within ε of this τ̄
    # on one side, the one-sided differences disagree and AD is the derivative of the piece it
    # sits on — it must equal the one-sided difference on the far side of the switch.
    for row, sm in zip(out["rows"], smooth, strict=True):
        if sm:
            assert close(row["ad"], row["fd"]), (row, json.dumps(out))
        else:
            assert close(row["ad"], row["fd_fwd"]) or close(row["ad"], row["fd_bwd"]), row
    # at least three checked entries are away from a switch and move J
    assert sum(sm and abs(r["ad"]) > 1e-3 for r, sm in zip(out["rows"], smooth, strict=True)) >= 3
