"""RULA (McAtamney & Corlett 1993, Appl. Ergon. 24:91) scored per frame, vectorised in numpy.

Group A = upper arm, lower arm, wrist, wrist twist (Table A) + muscle use + force/load = score
C; group B = neck, trunk, legs (Table B) + muscle use + force/load = score D; Table C gives the
grand score (1..7). Arms per side, the worse side is reported. Thresholds: core.ergonomics.angles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.ergonomics.angles import (
    ARM_ACROSS_MIDLINE_DEG,
    ARM_OUT_TO_SIDE_DEG,
    TWIST_TOL_DEG,
    UPRIGHT_TOL_DEG,
    WRIST_DEV_DEG,
    PostureAngles,
    TaskAdders,
)
from core.ergonomics.reba import lower_arm_score as _reba_lower_arm
from core.ergonomics.reba import upper_arm_score as _reba_upper_arm

# Table A [upper arm 1–6][lower arm 1–3][wrist 1–4][wrist twist 1–2]
TABLE_A = np.array(
    [
        [[1, 2, 2, 2, 2, 3, 3, 3], [2, 2, 2, 2, 3, 3, 3, 3], [2, 3, 3, 3, 3, 3, 4, 4]],
        [[2, 3, 3, 3, 3, 4, 4, 4], [3, 3, 3, 3, 3, 4, 4, 4], [3, 4, 4, 4, 4, 4, 5, 5]],
        [[3, 3, 4, 4, 4, 4, 5, 5], [3, 4, 4, 4, 4, 4, 5, 5], [4, 4, 4, 4, 4, 5, 5, 5]],
        [[4, 4, 4, 4, 4, 5, 5, 5], [4, 4, 4, 4, 4, 5, 5, 5], [4, 4, 4, 5, 5, 5, 6, 6]],
        [[5, 5, 5, 5, 5, 6, 6, 7], [5, 6, 6, 6, 6, 7, 7, 7], [6, 6, 6, 7, 7, 7, 7, 8]],
        [[7, 7, 7, 7, 7, 8, 8, 9], [8, 8, 8, 8, 8, 9, 9, 9], [9, 9, 9, 9, 9, 9, 9, 9]],
    ]
).reshape(6, 3, 4, 2)
# Table B [neck 1–6][trunk 1–6][legs 1–2]
TABLE_B = np.array(
    [
        [1, 3, 2, 3, 3, 4, 5, 5, 6, 6, 7, 7],
        [2, 3, 2, 3, 4, 5, 5, 5, 6, 7, 7, 7],
        [3, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7, 7],
        [5, 5, 5, 6, 6, 7, 7, 7, 7, 7, 8, 8],
        [7, 7, 7, 7, 7, 8, 8, 8, 8, 8, 8, 8],
        [8, 8, 8, 8, 8, 8, 8, 9, 9, 9, 9, 9],
    ]
).reshape(6, 6, 2)
# Table C [score C 1–8+][score D 1–7+]
TABLE_C = np.array(
    [
        [1, 2, 3, 3, 4, 5, 5],
        [2, 2, 3, 4, 4, 5, 5],
        [3, 3, 3, 4, 4, 5, 6],
        [3, 3, 3, 4, 5, 6, 6],
        [4, 4, 4, 5, 6, 7, 7],
        [4, 4, 5, 6, 6, 7, 7],
        [5, 5, 6, 6, 7, 7, 7],
        [5, 5, 6, 7, 7, 7, 7],
    ]
)
ACTION_LEVELS = ((2, 1, "acceptable"), (4, 2, "investigate further"),
                 (6, 3, "investigate and change soon"),
                 (7, 4, "investigate and change immediately"))  # fmt: skip


def upper_arm_score(flex_deg, abd_deg, raised, supported) -> np.ndarray:
    """Same position bands as REBA (1..4); +1 shoulder raised, +1 abducted, −1 supported."""
    return _reba_upper_arm(flex_deg, abd_deg, np.zeros_like(abd_deg), raised, supported)


def lower_arm_score(elbow_flex_deg, abd_deg) -> np.ndarray:
    """1 flexion 60–100°; 2 otherwise; +1 working out to the side or across the midline."""
    a = np.asarray(abd_deg, float)
    out = (a > ARM_OUT_TO_SIDE_DEG) | (a < ARM_ACROSS_MIDLINE_DEG)
    return _reba_lower_arm(elbow_flex_deg) + out


def wrist_score(flex_deg, dev_deg) -> np.ndarray:
    """1 neutral; 2 flexion/extension up to 15°; 3 beyond 15°; +1 deviated."""
    f = np.abs(np.asarray(flex_deg, float))
    s = np.select([f <= UPRIGHT_TOL_DEG, f <= 15.0], [1, 2], 3)
    return s + (np.abs(dev_deg) > WRIST_DEV_DEG)


def neck_score(flex_deg, bend_deg, twist_deg) -> np.ndarray:
    """1 flexion 0–10°; 2 10–20°; 3 > 20°; 4 extension; +1 twisted, +1 side-bent."""
    f = np.asarray(flex_deg, float)
    s = np.select([f < -UPRIGHT_TOL_DEG, f <= 10.0, f <= 20.0], [4, 1, 2], 3)
    return s + (np.abs(twist_deg) > TWIST_TOL_DEG) + (np.abs(bend_deg) > TWIST_TOL_DEG)


def trunk_score(flex_deg, bend_deg, twist_deg) -> np.ndarray:
    """1 upright; 2 flexion 0–20° (extension scored 2 too: our choice); 3 20–60°; 4 > 60°;
    +1 twisted, +1 side-bent."""
    f = np.asarray(flex_deg, float)
    s = np.select([np.abs(f) <= UPRIGHT_TOL_DEG, f <= 20.0, f <= 60.0], [1, 2, 3], 4)
    return s + (np.abs(twist_deg) > TWIST_TOL_DEG) + (np.abs(bend_deg) > TWIST_TOL_DEG)


def legs_score(bilateral) -> np.ndarray:
    """1 legs and feet supported and balanced; 2 otherwise."""
    return np.where(np.asarray(bilateral, bool), 1, 2)


def force_score(load_kg, static_or_repeated, shock) -> np.ndarray:
    """0: < 2 kg intermittent; 1: 2–10 kg intermittent; 2: 2–10 kg static/repeated or ≥ 10 kg
    intermittent; 3: ≥ 10 kg static/repeated, or shock / rapid build-up."""
    w = np.asarray(load_kg, float)
    sr = np.asarray(static_or_repeated, bool)
    s = np.select([w >= 10.0, w >= 2.0], [np.where(sr, 3, 2), np.where(sr, 2, 1)], 0)
    return np.where(np.asarray(shock, bool), 3, s)


def action_level(score) -> tuple[int, str]:
    """RULA action level 1..4 and its label for a grand score."""
    for hi, level, label in ACTION_LEVELS:
        if score <= hi:
            return level, label
    return 4, ACTION_LEVELS[-1][2]


@dataclass(frozen=True)
class RulaScores:
    """Per-frame RULA sub-scores; arm parts (N, 2), the rest (N,)."""

    upper_arm: np.ndarray
    lower_arm: np.ndarray
    wrist: np.ndarray
    neck: np.ndarray
    trunk: np.ndarray
    legs: np.ndarray
    score_c: np.ndarray  # worse side
    score_d: np.ndarray
    final: np.ndarray


def score(p: PostureAngles, t: TaskAdders) -> RulaScores:
    """RULA per frame for a posture series and its adders (coupling is not part of RULA)."""
    ua = upper_arm_score(p.upper_arm_flex_deg, p.upper_arm_abd_deg, p.shoulder_raised,
                         p.arm_supported)  # fmt: skip
    la = lower_arm_score(p.elbow_flex_deg, p.upper_arm_abd_deg)
    wr = wrist_score(p.wrist_flex_deg, p.wrist_dev_deg)
    tw = np.where(np.asarray(p.wrist_twist_end, bool), 2, 1)
    nk = neck_score(p.neck_flex_deg, p.neck_bend_deg, p.neck_twist_deg)
    tr = trunk_score(p.trunk_flex_deg, p.trunk_bend_deg, p.trunk_twist_deg)
    lg = legs_score(p.legs_bilateral)
    static_rep = np.asarray(t.static, bool) | np.asarray(t.repeated, bool)
    muscle = static_rep.astype(int)
    force = force_score(t.load_kg, static_rep, t.shock)
    a = TABLE_A[np.minimum(ua, 6) - 1, np.minimum(la, 3) - 1, np.minimum(wr, 4) - 1, tw - 1]
    c = (a + (muscle + force)[..., None]).max(axis=-1)
    b = TABLE_B[np.minimum(nk, 6) - 1, np.minimum(tr, 6) - 1, lg - 1]
    d = b + muscle + force
    final = TABLE_C[np.clip(c, 1, 8) - 1, np.clip(d, 1, 7) - 1]
    return RulaScores(ua, la, wr, nk, tr, lg, c, d, final)
