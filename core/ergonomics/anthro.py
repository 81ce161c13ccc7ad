"""de Leva (1996) segment mass fractions and the upper-body share carried at L4/L5."""

from __future__ import annotations

# % of body mass per segment (one side for paired segments), de Leva 1996 Table 4.
DE_LEVA_PCT: dict[str, dict[str, float]] = {
    "male": {
        "head_neck": 6.94, "trunk": 43.46, "upper_arm": 2.71, "forearm": 1.62, "hand": 0.61,
        "thigh": 14.16, "shank": 4.33, "foot": 1.37,
    },
    "female": {
        "head_neck": 6.68, "trunk": 42.57, "upper_arm": 2.55, "forearm": 1.38, "hand": 0.56,
        "thigh": 14.78, "shank": 4.81, "foot": 1.29,
    },
}  # fmt: skip
PAIRED = ("upper_arm", "forearm", "hand", "thigh", "shank", "foot")

# de Leva splits the trunk into upper (UPT), middle (MPT) and lower (LPT) parts: male
# 15.96 + 16.33 + 11.17 = 43.46 %, female 15.45 + 14.65 + 12.47 = 42.57 %. The LPT runs from
# the omphalion down to the hip joint centres; L4/L5 lies about at the omphalion's level, so
# the trunk mass above L4/L5 is taken as UPT + MPT (an approximation we state, not de Leva's).
TRUNK_ABOVE_L4L5_PCT = {"male": 15.96 + 16.33, "female": 15.45 + 14.65}


def whole_body_sum_pct(sex: str) -> float:
    """Sum of all segment fractions with paired segments counted twice (≈ 100 %)."""
    t = DE_LEVA_PCT[sex]
    return sum(v * (2 if k in PAIRED else 1) for k, v in t.items())


def upper_body_fraction(sex: str) -> float:
    """Mass above L4/L5 as a fraction of body mass: head + neck + trunk above L4/L5 + both
    arms (upper arm, forearm, hand). Male 0.4911, female 0.4576."""
    if sex not in DE_LEVA_PCT:
        raise ValueError(f"sex: must be male or female (got {sex!r})")
    t = DE_LEVA_PCT[sex]
    arms = 2 * (t["upper_arm"] + t["forearm"] + t["hand"])
    return (t["head_neck"] + TRUNK_ABOVE_L4L5_PCT[sex] + arms) / 100.0
