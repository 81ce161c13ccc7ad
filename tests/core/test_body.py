"""Humanoid proxy: de Leva masses, stature, sign conventions of the hinges."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from core.body import deleva
from core.body.humanoid import add_humanoid
from core.body.joints import HINGE_NAMES, HINGES, torque_limits_nm
from core.spec import anthropometry


def _humanoid(sex: str, pct: int) -> tuple[mujoco.MjModel, float, float]:
    stature_m, mass_kg = anthropometry(sex, pct)
    spec = mujoco.MjSpec()
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    add_humanoid(spec, stature_m, mass_kg, sex)
    return spec.compile(), stature_m, mass_kg


@pytest.mark.parametrize("sex", ["male", "female"])
def test_deleva_fractions_sum_to_one(sex):
    # male: 6.94 + 43.46 + 2*(2.71 + 1.62 + 0.61 + 14.16 + 4.33 + 1.37) = 100.00 %
    # female: 6.68 + 42.57 + 2*(2.55 + 1.38 + 0.56 + 14.78 + 4.81 + 1.29) = 99.99 %
    assert deleva.whole_body_fraction_sum(sex) == pytest.approx(1.0, abs=2e-4)


def test_head_fraction_is_not_the_10x_bug():
    assert deleva.mass_fraction("head", "male") == pytest.approx(0.0694)
    assert deleva.mass_fraction("head", "female") == pytest.approx(0.0668)


@pytest.mark.parametrize(("sex", "pct"), [("female", 5), ("male", 50), ("male", 95)])
def test_segment_masses_and_standing_height(sex, pct):
    m, stature_m, mass_kg = _humanoid(sex, pct)
    # every humanoid body except the world carries a de Leva segment
    assert m.body_mass[1:].sum() == pytest.approx(mass_kg, rel=0.005)
    assert (m.body_mass[1:] > 0).all() and (m.body_inertia[1:] > 0).all()
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    sole_z = min(d.site(f"{s}_foot").xpos[2] for s in "lr")
    height_m = d.site("vertex").xpos[2] - sole_z
    assert height_m == pytest.approx(stature_m, rel=0.02)
    # head top = top of the head sphere geom, not just the site
    head = d.geom("head_geom")
    assert head.xpos[2] + m.geom("head_geom").size[0] - sole_z == pytest.approx(stature_m, rel=0.02)
    # 2 x (upper arm + forearm + hand) = 2 x 4.94 % of body mass for a male (de Leva)
    if sex == "male":
        arms = sum(
            m.body(f"{s}_{b}").mass[0] for s in "lr" for b in ("upper_arm", "forearm", "hand")
        )
        assert arms == pytest.approx(mass_kg * 0.0988, rel=1e-3)


def test_strength_scales_with_body_mass():
    lim = torque_limits_nm(75.0)
    assert lim[HINGE_NAMES.index("lumbar_flex")] == pytest.approx(200.0)
    np.testing.assert_allclose(torque_limits_nm(150.0), 2 * lim)


def _point_after(m, d, joint: str, angle_rad: float, site_or_body: str) -> np.ndarray:
    d.qpos[:] = m.qpos0
    d.qpos[m.joint(joint).qposadr[0]] = angle_rad
    mujoco.mj_kinematics(m, d)
    try:
        return d.site(site_or_body).xpos.copy()
    except KeyError:
        return d.body(site_or_body).xipos.copy()


# (joint, point moved, axis index, expected sign of displacement for a positive angle)
_SIGNS = [
    ("lumbar_flex", "vertex", 0, +1),  # trunk bends forward: head to +x
    ("lumbar_bend", "vertex", 1, +1),  # bends to the worker's left
    ("neck_flex", "vertex", 0, +1),
    ("l_shoulder_flex", "l_palm", 0, +1),  # arm raised forward
    ("r_shoulder_flex", "r_palm", 0, +1),
    ("l_shoulder_abd", "l_palm", 1, +1),  # away from the midline
    ("r_shoulder_abd", "r_palm", 1, -1),
    ("l_elbow_flex", "l_palm", 0, +1),
    ("l_hip_flex", "l_toe", 0, +1),  # thigh raised forward
    ("l_hip_abd", "l_foot", 1, +1),
    ("r_hip_abd", "r_foot", 1, -1),
    ("l_knee_flex", "l_heel", 0, -1),  # heel back
    ("l_ankle_flex", "l_toe", 2, +1),  # toes up
    ("l_wrist_flex", "l_hand", 1, -1),  # left palm faces -y: flexion moves the hand medially
    ("r_wrist_flex", "r_hand", 1, +1),
]


@pytest.mark.parametrize(("joint", "point", "axis", "sign"), _SIGNS)
def test_hinge_sign_convention(joint, point, axis, sign):
    m, _, _ = _humanoid("male", 50)
    d = mujoco.MjData(m)
    p0 = _point_after(m, d, joint, 0.0, point)
    p1 = _point_after(m, d, joint, 0.3, point)
    assert sign * (p1[axis] - p0[axis]) > 0.005


def test_ranges_contain_zero_pose():
    for h in HINGES:
        assert h.range_deg[0] <= 0.0 <= h.range_deg[1], h.name
