"""Strength demand: joint torque as a fraction of strength, and the share of people strong enough.

Population model (an assumption, stated): a joint's strength across the population is normal
around the model's torque limit, taken as the 50th-percentile strength of the simulated
worker's body size, with a coefficient of variation of 0.25. Static joint strengths in
Chaffin, Andersson & Martin, *Occupational Biomechanics*, show CVs of roughly 0.2–0.4, and
3DSSPP's percent-capable uses the same normal form with joint-specific means and SDs.
% capable = 100 · (1 − Φ((demand − mean) / sd)) = 100 · (1 − Φ((ratio − 1) / CV)).
The motors clip at the limit, so a saturated joint reads ratio 1 (50 % capable) even when
the task would need more: saturated frames are counted and reported.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtr

STRENGTH_CV = 0.25
SATURATED_RATIO = 0.999


def demand_ratio(tau_nm: np.ndarray, torque_limit_nm: np.ndarray) -> np.ndarray:
    """|tau| / limit per frame and joint, (N, J)."""
    lim = np.asarray(torque_limit_nm, float)
    if np.any(lim <= 0):
        raise ValueError("torque_limit: every joint's limit must be > 0 N·m")
    return np.abs(np.asarray(tau_nm, float)) / lim


def pct_capable(ratio: np.ndarray, cv: float = STRENGTH_CV) -> np.ndarray:
    """Percent of the population whose strength exceeds the demand, same shape as ratio."""
    return 100.0 * (1.0 - ndtr((np.asarray(ratio, float) - 1.0) / cv))


def summarise(ratio: np.ndarray, hinge_names, dt_s: float) -> tuple[dict, dict]:
    """Scores (worst frame, joint, % capable) and per-frame series (min % capable, max ratio)."""
    pct = pct_capable(ratio)
    per_frame_min = pct.min(axis=1)
    k = int(np.argmin(per_frame_min))
    j = int(np.argmin(pct[k]))
    scores = {
        "ergo/strength_pct_capable_min": float(per_frame_min[k]),
        "ergo/strength_worst_frame": k,
        "ergo/strength_worst_t_s": k * dt_s,
        "ergo/strength_worst_joint": str(hinge_names[j]),
        "ergo/strength_demand_peak": float(ratio.max()),
        "ergo/strength_saturated_frames": int((ratio.max(axis=1) >= SATURATED_RATIO).sum()),
        "ergo/strength_cv": STRENGTH_CV,
    }
    series = {"strength_pct_capable": per_frame_min, "strength_demand_max": ratio.max(axis=1)}
    return scores, series
