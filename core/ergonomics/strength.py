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


def summarise(
    ratio: np.ndarray, hinge_names, dt_s: float, prefix: str = "strength"
) -> tuple[dict, dict]:
    """Scores (worst frame, joint, % capable) and per-frame series (min % capable, max ratio),
    keyed `ergo/{prefix}_...` and `{prefix}_...`."""
    pct = pct_capable(ratio)
    per_frame_min = pct.min(axis=1)
    k = int(np.argmin(per_frame_min))
    j = int(np.argmin(pct[k]))
    peak = ratio.max(axis=1)
    scores = {
        f"ergo/{prefix}_pct_capable_min": float(per_frame_min[k]),
        f"ergo/{prefix}_worst_frame": k,
        f"ergo/{prefix}_worst_t_s": k * dt_s,
        f"ergo/{prefix}_worst_joint": str(hinge_names[j]),
        f"ergo/{prefix}_demand_peak": float(ratio.max()),
        f"ergo/{prefix}_saturated_frames": int((peak >= SATURATED_RATIO).sum()),
        f"ergo/{prefix}_cv": STRENGTH_CV,
    }
    series = {f"{prefix}_pct_capable": per_frame_min, f"{prefix}_demand_max": peak}
    return scores, series


# the draft's required demand is also read as held for this long: its inverse dynamics has
# short peaks where a stage blend or a foot's touchdown accelerates a joint within a few frames
# (the 24 kg trial's ankle inversion 2.3x its strength for 14 single frames of the walk), while
# a hold beyond the strength (its shoulders' squeeze, 1.4x over 184 frames) is what fails a lift
SUSTAIN_S = 0.5


def sustained_ratio(ratio: np.ndarray, n: int) -> np.ndarray:
    """(H - n + 1, J) the least demand of each joint over every window of n frames."""
    n = max(1, min(int(n), ratio.shape[0]))
    return np.lib.stride_tricks.sliding_window_view(ratio, n, axis=0).min(axis=-1)


def required_summary(tau_nm: np.ndarray, torque_limit_nm: np.ndarray, hinge_names,
                     dt_s: float) -> tuple[dict, dict]:  # fmt: skip
    """What the drafted motion asks of each joint before the motors clip it: `tau_nm` (H, 29)
    the draft's inverse-dynamics hinge torques (core.execute.init_ff). The executed demand reads
    at most 1 (50 % capable) where a motor saturates; this one says by how much the task would
    exceed the strength: `ergo/required_strength_*`, with `..._saturated_frames` the frames
    where some joint needs at least its strength, `..._over_joints` those joints with their
    frame counts, most first ("l_shoulder_abd 184, r_shoulder_abd 184"; "" when none), and
    `..._sustained_*` the same demand held for SUSTAIN_S (each joint's least demand over a
    window; its peak, joint, window start and % capable). The inverse dynamics' palms squeeze
    core.execute.init_ff.GRIP_SAFETY (1.5) x what friction needs to hold the load, so a lift
    reads somewhat above what a just-sufficient grip would need (BENCHMARKS "The draft's
    required strength": the eval trials that dropped their box read 1.27-1.40 held, those that
    succeeded at most 1.09)."""
    ratio = demand_ratio(tau_nm, torque_limit_nm)
    scores, series = summarise(ratio, hinge_names, dt_s, prefix="required_strength")
    over = (ratio >= SATURATED_RATIO).sum(axis=0)
    order = sorted((-int(c), str(n)) for n, c in zip(hinge_names, over, strict=True) if c > 0)
    scores["ergo/required_strength_over_joints"] = ", ".join(f"{n} {-c}" for c, n in order)
    held = sustained_ratio(ratio, round(SUSTAIN_S / dt_s))
    k, j = np.unravel_index(int(np.argmax(held)), held.shape)
    scores |= {
        "ergo/required_strength_sustained_s": SUSTAIN_S,
        "ergo/required_strength_sustained_peak": float(held[k, j]),
        "ergo/required_strength_sustained_joint": str(hinge_names[j]),
        "ergo/required_strength_sustained_t_s": float(k * dt_s),
        "ergo/required_strength_sustained_pct_capable": float(pct_capable(held[k, j])),
        "ergo/required_strength_source": "inverse dynamics of the draft, unclipped",
    }
    return scores, series
