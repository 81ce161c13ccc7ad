"""The scorer on the real humanoid (core.model, MuJoCo C only, no JAX compile): names, axes,
keypoint order and the lumbar moment agree with the model."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from core.ergonomics import SimFacts, evaluate_rollout
from core.ergonomics.anthro import upper_body_fraction
from core.spec import load_spec

N = 7  # frame 0 standing, frames 1..6 a static 45 deg stoop


@pytest.fixture(scope="module")
def stoop(nominal_path):
    from core.model import build

    sim = build(load_spec(nominal_path))
    m, d = sim.mj_model, mujoco.MjData(sim.mj_model)
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)  # gravity moment only
    i_flex = sim.hinge_names.index("lumbar_flex")
    qpos = np.tile(sim.qpos_stand, (N, 1))
    # qpos_stand leans ~2.5 deg at the ankles (COM over the feet); score an exactly upright
    # body instead so the expected angles are exact: root unrotated, every hinge at zero
    qpos[:, 3:7] = (1.0, 0.0, 0.0, 0.0)
    qpos[:, sim.hinge_qpos_adr] = 0.0
    qpos[1:, sim.hinge_qpos_adr[i_flex]] = np.radians(45.0)
    kp = np.zeros((N, 4, 3))
    tau = np.zeros((N - 1, m.nu))
    for k in range(N):
        d.qpos[:], d.qvel[:], d.qacc[:] = qpos[k], 0.0, 0.0
        mujoco.mj_inverse(m, d)
        kp[k] = d.site_xpos[sim.keypoint_site_ids]
        if k < N - 1:
            tau[k, :29] = d.qfrc_inverse[sim.hinge_dof_adr]
    tid = m.body("torso").id
    lever_m = d.subtree_com[tid][0] - d.xanchor[m.joint("lumbar_flex").id][0]
    arrays = {"qpos": qpos, "tau": tau, "keypoint_pos": kp}
    rep = evaluate_rollout(sim.spec, SimFacts.from_sim(sim), arrays, {})
    return sim, rep, float(m.body_subtreemass[tid]), float(lever_m)


def test_trunk_angle_and_reba_on_the_model(stoop):
    _, rep, _, _ = stoop
    assert rep.series["trunk_flex_deg"][0] == pytest.approx(0.0, abs=1e-6)
    assert rep.series["trunk_flex_deg"][1:] == pytest.approx(45.0, abs=1e-6)
    # stoop, no load (events absent): trunk 3, neck 1, legs 1 (both foot sites on the floor)
    # -> Table A 2; arms hanging UA 1, LA 2, wrist 1 -> Table B 1 + fair 1 = 2; C[2][2] = 2
    assert rep.scores["ergo/reba_peak"] == 2 and rep.scores["ergo/reba_peak_frame"] == 1


def test_lumbar_moment_and_compression_on_the_model(stoop):
    sim, rep, m_sub, lever = stoop
    # the model's torso subtree is the de Leva mass above L4/L5: 0.4911 * 86.36 = 42.41 kg
    assert m_sub == pytest.approx(upper_body_fraction("male") * sim.body_mass_kg, rel=1e-3)
    # static moment = m g x = 42.41 * 9.81 * lever (about 0.20 m at 45 deg) ~ 84 N·m;
    # compression = M / 0.05 + 42.41 * 9.81 * cos 45 ~ 1677 + 294 ~ 1972 N
    moment = m_sub * 9.81 * lever
    assert rep.scores["ergo/l4l5_moment_peak_nm"] == pytest.approx(moment, rel=1e-4)
    expect_n = moment / 0.05 + upper_body_fraction("male") * sim.body_mass_kg * 9.81 * np.cos(
        np.radians(45)
    )
    assert rep.scores["ergo/l4l5_compression_peak_n"] == pytest.approx(expect_n, rel=1e-4)
    assert 1500.0 < expect_n < 2500.0
    assert rep.scores["ergo/l4l5_time_above_al_s"] == 0.0


def test_niosh_not_applicable_without_events_and_strength(stoop):
    _, rep, _, _ = stoop
    s = rep.scores
    assert s["ergo/niosh_li"] is None and s["ergo/niosh_status"].startswith("not applicable")
    # lumbar_flex demand 84 / 230 N·m = 0.365 -> 100 * (1 - Phi((0.365 - 1)/0.25)) ~ 99.4 %
    assert s["ergo/strength_worst_joint"] == "lumbar_flex"
    assert 99.0 < s["ergo/strength_pct_capable_min"] < 99.9
