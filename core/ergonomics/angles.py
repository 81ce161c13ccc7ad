"""Observer-style posture angles (deg) and task adders: the inputs REBA and RULA score.

Every field is an array over frames (N,); arm fields are (N, 2) for [left, right]. Angles are
the ones an ergonomist reads off a posture: trunk flexion relative to vertical, neck relative
to the trunk, upper arm relative to the trunk, lower arm as elbow flexion (0 = straight),
wrist flexion/deviation relative to the forearm, knee flexion (0 = straight).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

# Thresholds the scoring methods leave to the observer (ours, stated once here).
UPRIGHT_TOL_DEG = 5.0  # |trunk/neck flexion| within this counts as upright / neutral
TWIST_TOL_DEG = 10.0  # trunk/neck twist or side-bend beyond this earns the +1
ABDUCTED_DEG = 20.0  # upper-arm abduction or rotation beyond this earns the +1
WRIST_DEV_DEG = 10.0  # radial/ulnar deviation beyond this earns the +1
ARM_OUT_TO_SIDE_DEG = 30.0  # RULA lower-arm +1: abduction beyond this = working out to the side
ARM_ACROSS_MIDLINE_DEG = -10.0  # RULA lower-arm +1: adduction beyond this = across the midline


@dataclass(frozen=True)
class PostureAngles:
    """Per-frame posture, degrees. Shapes: body fields (N,), arm fields (N, 2) [left, right]."""

    trunk_flex_deg: np.ndarray
    trunk_bend_deg: np.ndarray
    trunk_twist_deg: np.ndarray
    neck_flex_deg: np.ndarray
    neck_bend_deg: np.ndarray
    neck_twist_deg: np.ndarray
    legs_bilateral: np.ndarray  # bool: both feet bearing weight
    knee_flex_deg: np.ndarray  # the more flexed weight-bearing knee
    upper_arm_flex_deg: np.ndarray  # signed elevation: + forward/side, − extension
    upper_arm_abd_deg: np.ndarray
    upper_arm_rot_deg: np.ndarray
    elbow_flex_deg: np.ndarray
    wrist_flex_deg: np.ndarray
    wrist_dev_deg: np.ndarray
    shoulder_raised: np.ndarray  # bool (N, 2); the humanoid has no shoulder elevation: False
    arm_supported: np.ndarray  # bool (N, 2)
    wrist_twist_end: np.ndarray  # bool (N, 2); no forearm pronation dof: False

    @property
    def n_frames(self) -> int:
        return int(np.shape(self.trunk_flex_deg)[0])


@dataclass(frozen=True)
class TaskAdders:
    """Load, coupling and activity adders per frame (N,)."""

    load_kg: np.ndarray  # load in the hands (0 when not holding)
    shock: np.ndarray  # bool: shock or rapid build-up of force
    static: np.ndarray  # bool: a body part held static > 1 min
    repeated: np.ndarray  # bool: repeated actions > 4/min
    rapid_change: np.ndarray  # bool: rapid large posture change or unstable base
    coupling: str  # good | fair | poor | unacceptable


class PostureInput(BaseModel):
    """One posture as a planner writes it in an angles file (degrees; arm values one side)."""

    model_config = ConfigDict(extra="forbid", strict=False, allow_inf_nan=False, frozen=True)
    trunk_flex_deg: float = Field(0.0, ge=-90, le=180)
    trunk_bend_deg: float = Field(0.0, ge=-90, le=90)
    trunk_twist_deg: float = Field(0.0, ge=-90, le=90)
    neck_flex_deg: float = Field(0.0, ge=-90, le=90)
    neck_bend_deg: float = Field(0.0, ge=-90, le=90)
    neck_twist_deg: float = Field(0.0, ge=-90, le=90)
    legs_bilateral: bool = True
    knee_flex_deg: float = Field(0.0, ge=0, le=180)
    upper_arm_flex_deg: float = Field(0.0, ge=-90, le=180)
    upper_arm_abd_deg: float = Field(0.0, ge=-90, le=180)
    upper_arm_rot_deg: float = Field(0.0, ge=-120, le=120)
    elbow_flex_deg: float = Field(0.0, ge=0, le=180)
    wrist_flex_deg: float = Field(0.0, ge=-90, le=90)
    wrist_dev_deg: float = Field(0.0, ge=-60, le=60)
    shoulder_raised: bool = False
    arm_supported: bool = False
    wrist_twist_end: bool = False
    load_kg: float = Field(0.0, ge=0, le=100)
    shock: bool = False
    static: bool = False
    repeated: bool = False
    rapid_change: bool = False
    coupling: Literal["good", "fair", "poor", "unacceptable"] = "good"


_ARM_FIELDS = {
    "upper_arm_flex_deg",
    "upper_arm_abd_deg",
    "upper_arm_rot_deg",
    "elbow_flex_deg",
    "wrist_flex_deg",
    "wrist_dev_deg",
    "shoulder_raised",
    "arm_supported",
    "wrist_twist_end",
}


def from_inputs(items: list[PostureInput]) -> tuple[PostureAngles, TaskAdders]:
    """Stack planner postures (N of them, the same arm values on both sides) into arrays."""
    vals = {}
    for f in fields(PostureAngles):
        col = np.array([getattr(p, f.name) for p in items])
        vals[f.name] = np.stack([col, col], axis=1) if f.name in _ARM_FIELDS else col
    couplings = {p.coupling for p in items}
    if len(couplings) > 1:
        raise ValueError("coupling: must be the same for every posture in one file")
    adders = TaskAdders(
        load_kg=np.array([p.load_kg for p in items], float),
        shock=np.array([p.shock for p in items]),
        static=np.array([p.static for p in items]),
        repeated=np.array([p.repeated for p in items]),
        rapid_change=np.array([p.rapid_change for p in items]),
        coupling=couplings.pop(),
    )
    return PostureAngles(**vals), adders
