"""The humanoid's 29 hinges: names (contract order), axes, ranges of motion and strength."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Peak joint torques (N m) of a 75 kg reference adult, one value per hinge (the larger of the
# two directions, since the motors are symmetric). These are APPROXIMATIONS assembled from
# published maximal isometric joint torques of healthy adults: trunk flexion/extension, lateral
# bend and axial twist (Kumar 1996; Chaffin, Andersson & Martin, "Occupational Biomechanics",
# 4th ed., strength tables used by 3DSSPP-style strength norms), shoulder, elbow and wrist
# (Chaffin et al.; Stobbe 1982 as tabulated there), hip, knee and ankle (Anderson, Madigan &
# Nussbaum 2007, J. Biomech. 40:3105, young adults). They are scaled linearly by body mass
# (torque_limit = value * mass_kg / 75), i.e. normalised strength in N m/kg is held fixed;
# sex and percentile differences in strength beyond body mass are not modelled.
STRENGTH_REF_MASS_KG = 75.0


@dataclass(frozen=True)
class Hinge:
    name: str
    body: str  # body the joint moves (child side)
    axis: tuple[float, float, float]  # in the body frame (= world frame at the zero pose)
    range_deg: tuple[float, float]
    strength_nm: float  # at STRENGTH_REF_MASS_KG


def _side(side: str) -> list[Hinge]:
    """Arm and leg hinges of one side; axes mirror so the sign convention is anatomical."""
    m = 1.0 if side == "l" else -1.0  # abduction/rotation/deviation axes mirror across y
    p = side
    return [
        # arm hangs along -z: forward flexion rotates about -y; abduction away from midline
        Hinge(f"{p}_shoulder_flex", f"{p}_upper_arm", (0, -1, 0), (-60, 180), 90.0),
        Hinge(f"{p}_shoulder_abd", f"{p}_upper_arm", (m, 0, 0), (-30, 180), 80.0),
        Hinge(f"{p}_shoulder_rot", f"{p}_upper_arm", (0, 0, -m), (-90, 90), 50.0),  # internal +
        Hinge(f"{p}_elbow_flex", f"{p}_forearm", (0, -1, 0), (0, 150), 70.0),
        Hinge(f"{p}_wrist_flex", f"{p}_hand", (-m, 0, 0), (-70, 80), 15.0),  # palm flexion +
        Hinge(f"{p}_wrist_dev", f"{p}_hand", (0, -1, 0), (-30, 20), 15.0),  # radial +
    ]


def _leg(side: str) -> list[Hinge]:
    m = 1.0 if side == "l" else -1.0
    p = side
    return [
        Hinge(f"{p}_hip_flex", f"{p}_thigh", (0, -1, 0), (-30, 120), 200.0),
        Hinge(f"{p}_hip_abd", f"{p}_thigh", (m, 0, 0), (-30, 45), 140.0),
        Hinge(f"{p}_hip_rot", f"{p}_thigh", (0, 0, -m), (-45, 45), 70.0),  # internal +
        Hinge(f"{p}_knee_flex", f"{p}_shank", (0, 1, 0), (0, 150), 220.0),  # heel back +
        Hinge(f"{p}_ankle_flex", f"{p}_foot", (0, -1, 0), (-50, 30), 180.0),  # toes up +
        Hinge(f"{p}_ankle_inv", f"{p}_foot", (-m, 0, 0), (-20, 35), 50.0),  # sole inward +
    ]


HINGES: tuple[Hinge, ...] = (
    # trunk forward flexion rotates the torso top toward +x: about +y; bend to the left: -x
    Hinge("lumbar_flex", "torso", (0, 1, 0), (-30, 90), 200.0),
    Hinge("lumbar_bend", "torso", (-1, 0, 0), (-35, 35), 150.0),
    Hinge("lumbar_twist", "torso", (0, 0, 1), (-45, 45), 80.0),
    Hinge("neck_flex", "head", (0, 1, 0), (-60, 70), 40.0),
    Hinge("neck_twist", "head", (0, 0, 1), (-80, 80), 20.0),
    *_side("l"),
    *_side("r"),
    *_leg("l"),
    *_leg("r"),
)
HINGE_NAMES: tuple[str, ...] = tuple(h.name for h in HINGES)
LUMBAR_NAMES: tuple[str, ...] = ("lumbar_flex", "lumbar_bend", "lumbar_twist")
assert len(HINGES) == 29


def torque_limits_nm(body_mass_kg: float) -> np.ndarray:
    """(29,) symmetric torque limits, scaled linearly with body mass (see module notes)."""
    ref = np.array([h.strength_nm for h in HINGES])
    return ref * (body_mass_kg / STRENGTH_REF_MASS_KG)
