"""REBA (Hignett & McAtamney 2000, Appl. Ergon. 31:201) scored per frame, vectorised in numpy.

Group A = trunk, neck, legs (Table A) + load/force; group B = upper arm, lower arm, wrist
(Table B) + coupling; Table C + activity gives the final score (1..15). Arms are scored per
side and the worse side is reported. Observer thresholds are in core.ergonomics.angles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.ergonomics.angles import (
    ABDUCTED_DEG,
    TWIST_TOL_DEG,
    UPRIGHT_TOL_DEG,
    WRIST_DEV_DEG,
    PostureAngles,
    TaskAdders,
)

# Table A [neck 1–3][trunk 1–5][legs 1–4]
TABLE_A = np.array(
    [
        [[1, 2, 3, 4], [2, 3, 4, 5], [2, 4, 5, 6], [3, 5, 6, 7], [4, 6, 7, 8]],
        [[1, 2, 3, 4], [3, 4, 5, 6], [4, 5, 6, 7], [5, 6, 7, 8], [6, 7, 8, 9]],
        [[3, 3, 5, 6], [4, 5, 6, 7], [5, 6, 7, 8], [6, 7, 8, 9], [7, 8, 9, 9]],
    ]
)
# Table B [upper arm 1–6][lower arm 1–2][wrist 1–3]
TABLE_B = np.array(
    [
        [[1, 2, 2], [1, 2, 3]],
        [[1, 2, 3], [2, 3, 4]],
        [[3, 4, 5], [4, 5, 5]],
        [[4, 5, 5], [5, 6, 7]],
        [[6, 7, 8], [7, 8, 8]],
        [[7, 8, 8], [8, 9, 9]],
    ]
)
# Table C [score A 1–12][score B 1–12]
TABLE_C = np.array(
    [
        [1, 1, 1, 2, 3, 3, 4, 5, 6, 7, 7, 7],
        [1, 2, 2, 3, 4, 4, 5, 6, 6, 7, 7, 8],
        [2, 3, 3, 3, 4, 5, 6, 7, 7, 8, 8, 8],
        [3, 4, 4, 4, 5, 6, 7, 8, 8, 9, 9, 9],
        [4, 4, 4, 5, 6, 7, 8, 8, 9, 9, 9, 9],
        [6, 6, 6, 7, 8, 8, 9, 9, 10, 10, 10, 10],
        [7, 7, 7, 8, 9, 9, 9, 10, 10, 11, 11, 11],
        [8, 8, 8, 9, 10, 10, 10, 10, 10, 11, 11, 11],
        [9, 9, 9, 10, 10, 10, 11, 11, 11, 12, 12, 12],
        [10, 10, 10, 11, 11, 11, 11, 12, 12, 12, 12, 12],
        [11, 11, 11, 11, 12, 12, 12, 12, 12, 12, 12, 12],
        [12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12, 12],
    ]
)
COUPLING_ADDER = {"good": 0, "fair": 1, "poor": 2, "unacceptable": 3}
ACTION_LEVELS = ((1, 0, "negligible"), (3, 1, "low"), (7, 2, "medium"), (10, 3, "high"),
                 (15, 4, "very high"))  # fmt: skip


def trunk_score(flex_deg, bend_deg, twist_deg) -> np.ndarray:
    """1 upright; 2 flexion or extension 0–20°; 3 flexion 20–60° or extension > 20°;
    4 flexion > 60°; +1 twist or side-bend."""
    f = np.asarray(flex_deg, float)
    s = np.select(
        [np.abs(f) <= UPRIGHT_TOL_DEG, f < -20.0, f < 0.0, f <= 20.0, f <= 60.0],
        [1, 3, 2, 2, 3],
        4,
    )
    twisted = (np.abs(bend_deg) > TWIST_TOL_DEG) | (np.abs(twist_deg) > TWIST_TOL_DEG)
    return s + twisted


def neck_score(flex_deg, bend_deg, twist_deg) -> np.ndarray:
    """1 flexion 0–20°; 2 flexion > 20° or extension; +1 twist or side-bend."""
    f = np.asarray(flex_deg, float)
    s = np.where((f >= -UPRIGHT_TOL_DEG) & (f <= 20.0), 1, 2)
    twisted = (np.abs(bend_deg) > TWIST_TOL_DEG) | (np.abs(twist_deg) > TWIST_TOL_DEG)
    return s + twisted


def legs_score(bilateral, knee_flex_deg) -> np.ndarray:
    """1 bilateral weight bearing; 2 unilateral/unstable; +1 knees 30–60°; +2 knees > 60°."""
    k = np.asarray(knee_flex_deg, float)
    base = np.where(np.asarray(bilateral, bool), 1, 2)
    return base + np.select([k > 60.0, k >= 30.0], [2, 1], 0)


def upper_arm_score(flex_deg, abd_deg, rot_deg, raised, supported) -> np.ndarray:
    """1 within ±20°; 2 extension > 20° or flexion 20–45°; 3 45–90°; 4 > 90°;
    +1 abducted or rotated, +1 shoulder raised, −1 supported (never below 1)."""
    f = np.asarray(flex_deg, float)
    s = np.select([f < -20.0, f <= 20.0, f <= 45.0, f <= 90.0], [2, 1, 2, 3], 4)
    abd = (np.abs(abd_deg) > ABDUCTED_DEG) | (np.abs(rot_deg) > ABDUCTED_DEG)
    s = s + abd + np.asarray(raised, bool) - np.asarray(supported, bool)
    return np.maximum(s, 1)


def lower_arm_score(elbow_flex_deg) -> np.ndarray:
    """1 flexion 60–100°; 2 otherwise."""
    e = np.asarray(elbow_flex_deg, float)
    return np.where((e >= 60.0) & (e <= 100.0), 1, 2)


def wrist_score(flex_deg, dev_deg, twisted) -> np.ndarray:
    """1 flexion/extension 0–15°; 2 > 15°; +1 deviated or twisted."""
    s = np.where(np.abs(np.asarray(flex_deg, float)) <= 15.0, 1, 2)
    return s + ((np.abs(dev_deg) > WRIST_DEV_DEG) | np.asarray(twisted, bool))


def load_adder(load_kg, shock) -> np.ndarray:
    """<5 kg 0; 5–10 kg +1; >10 kg +2; +1 shock or rapid build-up of force."""
    w = np.asarray(load_kg, float)
    return np.select([w > 10.0, w >= 5.0], [2, 1], 0) + np.asarray(shock, bool)


def table_c(score_a, score_b) -> np.ndarray:
    """Table C lookup; scores beyond 12 are read at 12."""
    a = np.clip(np.asarray(score_a), 1, 12) - 1
    b = np.clip(np.asarray(score_b), 1, 12) - 1
    return TABLE_C[a, b]


def action_level(score) -> tuple[int, str]:
    """REBA action level 0..4 and its label for a final score."""
    for hi, level, label in ACTION_LEVELS:
        if score <= hi:
            return level, label
    return 4, "very high"


@dataclass(frozen=True)
class RebaScores:
    """Per-frame REBA sub-scores (N,), arm scores (N, 2), final (N,)."""

    trunk: np.ndarray
    neck: np.ndarray
    legs: np.ndarray
    upper_arm: np.ndarray
    lower_arm: np.ndarray
    wrist: np.ndarray
    score_a: np.ndarray
    score_b: np.ndarray  # worse side
    score_c: np.ndarray
    activity: np.ndarray
    final: np.ndarray


def score(p: PostureAngles, t: TaskAdders) -> RebaScores:
    """REBA per frame for a posture series and its adders."""
    if t.coupling not in COUPLING_ADDER:
        raise ValueError(f"coupling: must be one of {', '.join(COUPLING_ADDER)} (got {t.coupling})")
    tr = trunk_score(p.trunk_flex_deg, p.trunk_bend_deg, p.trunk_twist_deg)
    nk = neck_score(p.neck_flex_deg, p.neck_bend_deg, p.neck_twist_deg)
    lg = legs_score(p.legs_bilateral, p.knee_flex_deg)
    ua = upper_arm_score(
        p.upper_arm_flex_deg, p.upper_arm_abd_deg, p.upper_arm_rot_deg,
        p.shoulder_raised, p.arm_supported,
    )  # fmt: skip
    la = lower_arm_score(p.elbow_flex_deg)
    wr = wrist_score(p.wrist_flex_deg, p.wrist_dev_deg, p.wrist_twist_end)
    a = TABLE_A[nk - 1, tr - 1, lg - 1] + load_adder(t.load_kg, t.shock)
    b_side = TABLE_B[ua - 1, la - 1, wr - 1] + COUPLING_ADDER[t.coupling]
    b = b_side.max(axis=-1)
    c = table_c(a, b)
    act = np.asarray(t.static, int) + np.asarray(t.repeated, int) + np.asarray(t.rapid_change, int)
    final = np.clip(c + act, 1, 15)
    return RebaScores(tr, nk, lg, ua, la, wr, a, b, c, act, final)
