"""de Leva (1996) segment inertia parameters, scaled to a worker's stature and body mass."""

from __future__ import annotations

from dataclasses import dataclass

# de Leva P. (1996) "Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters",
# J. Biomech. 29(9):1223-1230, Table 4 (and the trunk subdivision rows).
# Per segment, (male, female): length of the reference subject (m), mass fraction of the whole
# body (%), centre-of-mass position (fraction of the length from the proximal end point named
# in the comment), radii of gyration (fractions of the length) about the sagittal,
# transverse and longitudinal axes.
# Reference subjects: male stature 1.741 m, female 1.735 m.
_TABLE: dict[str, dict[str, tuple[float, float, float, tuple[float, float, float]]]] = {
    # name: sex: (length_m, mass_pct, com_frac, (r_sag, r_trans, r_long))
    "head": {  # vertex -> C7 (CERV); CoM from the vertex
        "male": (0.2429, 6.94, 0.5976, (0.362, 0.376, 0.312)),
        "female": (0.2002, 6.68, 0.5894, (0.330, 0.359, 0.318)),
    },
    "trunk": {  # CERV -> mid-hip joint centres (MIDH); CoM from CERV
        "male": (0.6033, 43.46, 0.4486, (0.372, 0.347, 0.191)),
        "female": (0.5293, 42.57, 0.4151, (0.357, 0.339, 0.171)),
    },
    "lower_trunk": {  # omphalion (OMPH) -> MIDH; CoM from OMPH
        "male": (0.1457, 11.17, 0.6115, (0.615, 0.551, 0.587)),
        "female": (0.1815, 12.47, 0.4920, (0.433, 0.402, 0.444)),
    },
    "upper_arm": {  # shoulder joint centre -> elbow joint centre
        "male": (0.2817, 2.71, 0.5772, (0.285, 0.269, 0.158)),
        "female": (0.2751, 2.55, 0.5754, (0.278, 0.260, 0.148)),
    },
    "forearm": {  # elbow -> wrist joint centre
        "male": (0.2689, 1.62, 0.4574, (0.276, 0.265, 0.121)),
        "female": (0.2643, 1.38, 0.4559, (0.261, 0.257, 0.094)),
    },
    "hand": {  # wrist -> 3rd metacarpale
        "male": (0.0862, 0.61, 0.7900, (0.628, 0.513, 0.401)),
        "female": (0.0780, 0.56, 0.7474, (0.531, 0.454, 0.335)),
    },
    "thigh": {  # hip joint centre -> knee joint centre
        "male": (0.4222, 14.16, 0.4095, (0.329, 0.329, 0.149)),
        "female": (0.3685, 14.78, 0.3612, (0.369, 0.364, 0.162)),
    },
    "shank": {  # knee -> lateral malleolus
        "male": (0.4340, 4.33, 0.4459, (0.255, 0.249, 0.103)),
        "female": (0.4323, 4.81, 0.4416, (0.271, 0.267, 0.093)),
    },
    "foot": {  # heel -> toe tip; CoM from the heel
        "male": (0.2581, 1.37, 0.4415, (0.257, 0.245, 0.124)),
        "female": (0.2283, 1.29, 0.4014, (0.299, 0.279, 0.139)),
    },
}
REFERENCE_STATURE_M = {"male": 1.741, "female": 1.735}
# Lateral malleolus height above the floor as a fraction of stature (Drillis & Contini 1966).
ANKLE_HEIGHT_FRAC = 0.039

# Segments of the whole body with their multiplicity (both sides counted); "trunk" counts once
# and is split in the model into pelvis (= de Leva lower trunk) and torso (the rest).
BODY_SEGMENTS: dict[str, int] = {
    "head": 1,
    "trunk": 1,
    "upper_arm": 2,
    "forearm": 2,
    "hand": 2,
    "thigh": 2,
    "shank": 2,
    "foot": 2,
}


@dataclass(frozen=True)
class Segment:
    """One scaled segment: length (m), mass (kg), CoM fraction, radii of gyration (fractions)."""

    name: str
    length_m: float
    mass_kg: float
    com_frac: float
    gyration: tuple[float, float, float]

    def diag_inertia(self, length_m: float | None = None) -> tuple[float, float, float]:
        """Principal moments (kg m^2) about (x: sagittal, y: transverse, z: long) axes."""
        ln = self.length_m if length_m is None else length_m
        return tuple(self.mass_kg * (r * ln) ** 2 for r in self.gyration)  # type: ignore[return-value]


def mass_fraction(segment: str, sex: str) -> float:
    """Mass fraction (0-1) of one segment of the given sex."""
    return _TABLE[segment][sex][1] / 100.0


def whole_body_fraction_sum(sex: str) -> float:
    """Sum of the mass fractions over the whole body, both sides counted (should be 1)."""
    return sum(mass_fraction(s, sex) * n for s, n in BODY_SEGMENTS.items())


def length_scale(stature_m: float, sex: str) -> float:
    """Factor scaling the reference lengths so ankle height + shank + thigh + trunk + head
    (the standing chain) equals the stature exactly."""
    chain_ref = ANKLE_HEIGHT_FRAC * REFERENCE_STATURE_M[sex] + sum(
        _TABLE[s][sex][0] for s in ("shank", "thigh", "trunk", "head")
    )
    return stature_m / chain_ref


def segments(stature_m: float, mass_kg: float, sex: str) -> dict[str, Segment]:
    """All de Leva segments scaled to this worker (lengths by stature, masses by body mass).

    Masses are renormalised by the table's fraction sum, so the segments add up to the body
    mass exactly (the published female fractions sum to 99.99 %)."""
    scale = length_scale(stature_m, sex)
    norm = whole_body_fraction_sum(sex)
    out = {}
    for name, rows in _TABLE.items():
        length_m, pct, com, gyr = rows[sex]
        out[name] = Segment(name, length_m * scale, mass_kg * pct / 100.0 / norm, com, gyr)
    return out


def ankle_height_m(stature_m: float, sex: str) -> float:
    """Height of the ankle joint centre above the floor (m) in the scaled chain."""
    return ANKLE_HEIGHT_FRAC * REFERENCE_STATURE_M[sex] * length_scale(stature_m, sex)
