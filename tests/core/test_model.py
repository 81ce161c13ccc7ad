"""core.model.build: the contract of docs/INTERFACES.md, C-vs-MJX agreement, standing, falls."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest

from core.model import HINGE_NAMES, KEYPOINTS, BuildError, build
from core.spec import parse_spec

# copied from docs/INTERFACES.md (the order is the contract)
_CONTRACT_TEXT = """
lumbar_flex lumbar_bend lumbar_twist neck_flex neck_twist
l_shoulder_flex l_shoulder_abd l_shoulder_rot l_elbow_flex l_wrist_flex l_wrist_dev
r_shoulder_flex r_shoulder_abd r_shoulder_rot r_elbow_flex r_wrist_flex r_wrist_dev
l_hip_flex l_hip_abd l_hip_rot l_knee_flex l_ankle_flex l_ankle_inv
r_hip_flex r_hip_abd r_hip_rot r_knee_flex r_ankle_flex r_ankle_inv
"""
CONTRACT_HINGES = _CONTRACT_TEXT.split()


def test_layout_matches_contract(sim_small):
    m = sim_small.mj_model
    assert (m.nq, m.nv, m.nu) == (43, 41, 35)
    assert list(HINGE_NAMES) == CONTRACT_HINGES
    assert sim_small.hinge_names == HINGE_NAMES
    # hinges follow the free root in contract order: qpos 7..35, dofs 6..34
    np.testing.assert_array_equal(sim_small.hinge_qpos_adr, np.arange(7, 36))
    np.testing.assert_array_equal(sim_small.hinge_dof_adr, np.arange(6, 35))
    assert (sim_small.object_qpos_adr, sim_small.object_dof_adr) == (36, 35)
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(m.nu)]
    assert names == [*CONTRACT_HINGES, "res_fx", "res_fy", "res_fz", "res_mx", "res_my", "res_mz"]
    assert KEYPOINTS == ("l_foot", "r_foot", "l_palm", "r_palm")
    for k, sid in zip(KEYPOINTS, sim_small.keypoint_site_ids, strict=True):
        assert mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, int(sid)) == k
    for s in ("l_heel", "l_toe", "r_heel", "r_toe"):
        assert s in sim_small.site_ids
    for g in (
        "floor",
        "pickup",
        "platform",
        "object_geom",
        "l_foot_geom",
        "l_palm_geom",
        "pelvis_geom",
        "l_shank_geom",
    ):
        assert g in sim_small.geom_ids
    lumbar = [HINGE_NAMES[i] for i in sim_small.lumbar_hinge_idx]
    assert lumbar == ["lumbar_flex", "lumbar_bend", "lumbar_twist"]
    assert sim_small.qpos_stand.shape == (43,)
    assert sim_small.kp.shape == sim_small.kd.shape == sim_small.torque_limit.shape == (29,)
    np.testing.assert_allclose(m.dof_damping[sim_small.hinge_dof_adr], sim_small.kd)
    # residual bound 0.05 BW for an 86.36 kg worker: 0.05 * 86.36 * 9.81 = 42.36 N
    np.testing.assert_allclose(sim_small.residual_limit, 42.36, atol=0.01)
    np.testing.assert_allclose(m.actuator_ctrlrange[29:, 1], sim_small.residual_limit)
    np.testing.assert_allclose(m.actuator_ctrlrange[:29, 1], sim_small.torque_limit)


def test_only_explicit_pairs_collide(sim_small):
    m = sim_small.mj_model
    assert not m.geom_contype.any() and not m.geom_conaffinity.any()
    assert m.npair == len(sim_small.contact_pairs) > 0
    d = mujoco.MjData(m)
    d.qpos[:] = sim_small.qpos_stand
    mujoco.mj_forward(m, d)
    for c in d.contact[: d.ncon]:
        assert c.exclude == 0
    # resting contacts at the stand pose: 8 sole spheres + 4 box-on-pickup corners
    assert d.ncon == 12


def test_settings_recorded(sim_small):
    st = sim_small.settings
    assert st["solver"] == "newton" and st["integrator"] == "implicitfast"
    assert st["solver_iterations"] == 4 and st["ls_iterations"] == 8
    # dt = 0.033333 s / 8 substeps; contact time constant max(0.02 s, 2 timesteps) = 0.02 s
    assert st["substeps"] == 8
    assert st["timestep_s"] == pytest.approx(0.033333 / 8)
    assert sim_small.mj_model.opt.timestep == pytest.approx(0.033333 / 8)
    assert st["solref"][0] == pytest.approx(0.02)
    assert sim_small.mj_model.opt.iterations == 4


@pytest.mark.parametrize(("timeconst", "want"), [(0.01, 0.01), (0.0, 2 * 0.033333 / 8)])
def test_contact_timeconst_sets_every_pair_and_is_raised_to_two_timesteps(
    small_spec_data, timeconst, want
):
    ex = {**small_spec_data["execution"], "contact_timeconst_s": timeconst}
    data = {**small_spec_data, "execution": ex}
    sim = build(parse_spec(data))
    m = sim.mj_model
    assert m.npair > 0
    np.testing.assert_allclose(m.pair_solref[:, 0], want, rtol=1e-6)
    np.testing.assert_allclose(m.pair_solref[:, 1], 1.0)
    assert sim.settings["solref"][0] == pytest.approx(want)


def test_bad_geometry_is_a_build_error(small_spec_data):
    data = {**small_spec_data, "scene": dict(small_spec_data["scene"])}
    data["scene"]["obstacles"] = [
        {"kind": "box", "size_m": [0.4, 0.4, 0.6], "position_m": [2.2, 0.0, 0.3]}
    ]
    with pytest.raises(BuildError) as exc:
        build(parse_spec(data))
    assert any(
        p.startswith("scene.platform: intersects scene.obstacles.0") for p in exc.value.problems
    )
    data = {**small_spec_data, "object": {**small_spec_data["object"], "size_m": [0.3, 0.7, 0.3]}}
    with pytest.raises(BuildError) as exc:
        build(parse_spec(data))
    assert exc.value.problems[0].startswith("object.size_m: the 0.30 x 0.70 m box does not fit")


# --- physics: MuJoCo C vs MJX, standing, falling (one jitted mjx.step per session) ---

N_AGREE_STEPS = 30
QPOS_TOL = 1e-5  # float32 MJX vs float64 C over 30 steps (measured ~1e-7)
QVEL_TOL = 1e-3
DIST_TOL = 1e-5  # contact distances (m)


@pytest.fixture(scope="module")
def mjx_step():
    import jax
    from mujoco import mjx

    return jax.jit(mjx.step)


def _stand_data(sim):
    d = mujoco.MjData(sim.mj_model)
    d.qpos[:] = sim.qpos_stand
    mujoco.mj_forward(sim.mj_model, d)
    return d


def _mjx_contacts(sim, dx) -> dict:
    """{(geom1, geom2, slot k): dist} of the active MJX contacts."""
    c = dx._impl.contact
    out, seen = {}, {}
    for g, dist in zip(np.asarray(c.geom), np.asarray(c.dist), strict=True):
        if dist < 0:
            key = (int(g[0]), int(g[1]))
            seen[key] = seen.get(key, 0) + 1
            out[(*key, seen[key])] = float(dist)
    return out


def test_mujoco_c_and_mjx_agree(sim_small, mjx_step):
    from mujoco import mjx

    m = sim_small.mj_model
    d = _stand_data(sim_small)
    # a small torque on the lumbar and knee joints so the body moves, not just sits
    ctrl = np.zeros(m.nu)
    ctrl[[0, 20, 26]] = (15.0, 5.0, 5.0)
    d.ctrl[:] = ctrl
    dx = mjx.put_data(m, d)
    err_q = err_v = 0.0
    for _ in range(N_AGREE_STEPS):
        dx = mjx_step(sim_small.mjx_model, dx)
        mujoco.mj_step(m, d)
        err_q = max(err_q, float(np.abs(np.asarray(dx.qpos) - d.qpos).max()))
        err_v = max(err_v, float(np.abs(np.asarray(dx.qvel) - d.qvel).max()))
    assert err_q < QPOS_TOL and err_v < QVEL_TOL, (err_q, err_v)
    c_dist, seen = {}, {}
    for c in d.contact[: d.ncon]:
        key = (c.geom1, c.geom2)
        seen[key] = seen.get(key, 0) + 1
        c_dist[(*key, seen[key])] = c.dist
    j_dist = _mjx_contacts(sim_small, dx)
    assert set(j_dist) == set(c_dist)
    for k, v in c_dist.items():
        assert j_dist[k] == pytest.approx(v, abs=DIST_TOL)


def test_standing_one_second_zero_torque_no_nan(sim_small, mjx_step):
    from mujoco import mjx

    m = sim_small.mj_model
    dx = mjx.put_data(m, _stand_data(sim_small))
    steps = round(1.0 / m.opt.timestep)  # 60 steps of 1/60 s
    for _ in range(steps):
        dx = mjx_step(sim_small.mjx_model, dx)
    q = np.asarray(dx.qpos)
    assert np.isfinite(q).all() and np.isfinite(np.asarray(dx.qvel)).all()
    # the box stays on the pick-up surface (0.40 m top + 0.15 m half height)
    assert q[sim_small.object_qpos_adr + 2] == pytest.approx(0.55, abs=0.005)
    # joint damping slows the collapse: the pelvis is still above 0.5 m after 1 s
    assert q[2] > 0.5


def test_falling_body_does_not_sink_through_floor(sim_small, mjx_step):
    from mujoco import mjx

    m = sim_small.mj_model
    d = _stand_data(sim_small)
    # lying face-down 0.3 m above the floor: pitched 90 deg forward about y
    d.qpos[0:3] = (0.0, 0.0, 0.3)
    d.qpos[3:7] = (np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0)
    dx = mjx.put_data(m, d)
    for _ in range(90):  # 1.5 s
        dx = mjx_step(sim_small.mjx_model, dx)
    assert np.isfinite(np.asarray(dx.qpos)).all()
    geom_z = np.asarray(dx.geom_xpos)[:, 2]
    for g in ("pelvis_geom", "torso_geom", "l_shank_geom", "r_shank_geom"):
        gid = sim_small.geom_ids[g]
        # resting on the floor: centre about one radius up, never below -2 cm
        assert geom_z[gid] > m.geom_size[gid][0] - 0.02, g


# --- `exechoi inspect` ---


def _inspect_app():
    import typer

    from core.cli import inspect as inspect_cli

    app = typer.Typer()
    app.callback()(lambda: None)  # keep `inspect` a subcommand
    inspect_cli.register(app)
    return app


def test_inspect_json(nominal_path):
    from typer.testing import CliRunner

    res = CliRunner().invoke(_inspect_app(), ["inspect", str(nominal_path), "--json"])
    assert res.exit_code == 0, res.output
    facts = json.loads(res.stdout)
    assert (facts["nq"], facts["nv"], facts["nu"]) == (43, 41, 35)
    assert facts["body_mass_kg"] == pytest.approx(86.36)  # 3DSSPP male p50
    assert sum(facts["segment_mass_kg"].values()) == pytest.approx(86.36, rel=1e-3)
    assert facts["keypoints"] == ["l_foot", "r_foot", "l_palm", "r_palm"]
    assert len(facts["contact_pairs"]) == 19
    assert facts["torque_limit_nm"]["lumbar_flex"] == pytest.approx(200 * 86.36 / 75, abs=0.01)


def test_inspect_png_or_clean_skip(nominal_path, tmp_path):
    from typer.testing import CliRunner

    out = tmp_path / "snap.png"
    res = CliRunner().invoke(_inspect_app(), ["inspect", str(nominal_path), "--png", str(out)])
    assert res.exit_code == 0, res.output
    if out.is_file():
        assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    else:
        assert "--png skipped: no OpenGL backend available" in res.output


def test_inspect_unbuildable_exits_2(small_spec_data, tmp_path):
    import yaml
    from typer.testing import CliRunner

    data = {**small_spec_data, "object": {**small_spec_data["object"], "size_m": [0.3, 0.7, 0.3]}}
    path = tmp_path / "wide.yaml"
    path.write_text(yaml.safe_dump(data))
    res = CliRunner().invoke(_inspect_app(), ["inspect", str(path)])
    assert res.exit_code == 2
    assert "object.size_m: the 0.30 x 0.70 m box does not fit" in res.output


def test_box_resting_on_platform_edge(sim_small, mjx_step):
    # DESIGN pitfall (mujoco #2356, #3476): box-on-edge jitter and phantom deep contacts.
    # Platform: centre x 2.20, 0.60 deep -> near edge at x 1.90; the 0.30 m box centred at
    # x 1.97 overhangs by 0.08 m with its CoM 0.07 m inside the edge: it must rest still.
    from mujoco import mjx

    m = sim_small.mj_model
    d = _stand_data(sim_small)
    a = sim_small.object_qpos_adr
    d.qpos[a : a + 3] = (1.97, 0.0, 1.0 + 0.15 - 0.0005)
    mujoco.mj_forward(m, d)
    dx = mjx.put_data(m, d)
    for _ in range(N_AGREE_STEPS):
        dx = mjx_step(sim_small.mjx_model, dx)
        mujoco.mj_step(m, d)
    q = np.asarray(dx.qpos)
    np.testing.assert_allclose(q[a : a + 3], d.qpos[a : a + 3], atol=QPOS_TOL)
    np.testing.assert_allclose(q[a : a + 3], (1.97, 0.0, 1.1495), atol=2e-3)
    b = sim_small.object_dof_adr
    assert np.abs(np.asarray(dx.qvel)[b : b + 6]).max() < 0.02  # at rest, no jitter
    pid = sim_small.geom_ids["platform"]
    oid = sim_small.geom_ids["object_geom"]
    dists = [v for (g1, g2, _), v in _mjx_contacts(sim_small, dx).items() if {g1, g2} == {pid, oid}]
    assert len(dists) == 4 and min(dists) > -0.005  # no phantom deep contact


def test_elliptic_cone_and_palm_torsion_build_record_and_agree_with_c(small_spec_data, mjx_step):
    # the opt-in elliptic friction cone (BENCHMARKS "Grip creep and the friction cone"): the
    # built model carries it, the settings record it, and MJX steps it as MuJoCo C does
    from mujoco import mjx

    # with the default palm torsion (condim-4 palm pairs, session 8) in the same model
    ex = {**small_spec_data["execution"], "cone": "elliptic", "impratio": 2.0,
          "solver_iterations": 20, "ls_iterations": 20, "grip_torsion_m": 0.08}  # fmt: skip
    sim = build(parse_spec({**small_spec_data, "execution": ex}))
    assert sorted(set(sim.mj_model.pair_dim.tolist())) == [3, 4]
    m = sim.mj_model
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and m.opt.impratio == 2.0
    st = sim.settings
    assert (st["cone"], st["impratio"], st["solver_iterations"]) == ("elliptic", 2.0, 20)
    assert build(parse_spec(small_spec_data)).settings["cone"] == "pyramidal"
    d = _stand_data(sim)
    d.ctrl[[0, 20, 26]] = (15.0, 5.0, 5.0)
    dx = mjx.put_data(m, d)
    err_q = 0.0
    for _ in range(N_AGREE_STEPS):
        dx = mjx_step(sim.mjx_model, dx)
        mujoco.mj_step(m, d)
        err_q = max(err_q, float(np.abs(np.asarray(dx.qpos) - d.qpos).max()))
    assert err_q < QPOS_TOL, err_q
    bad = {**small_spec_data, "execution": {**ex, "cone": "round"}}
    with pytest.raises(ValueError, match="cone"):
        parse_spec(bad)


def test_variants_share_one_compiled_graph(sim_small, small_spec_data):
    # a 5th-percentile woman, a bigger box and a higher platform: same scene structure, so
    # the jitted function must not retrace (workers reuse compiled graphs across jobs)
    import jax

    data = {
        **small_spec_data,
        "worker": {"sex": "female", "percentile": 5},
        "object": {**small_spec_data["object"], "size_m": [0.4, 0.35, 0.2]},
        "scene": {
            **small_spec_data["scene"],
            "platform": {**small_spec_data["scene"]["platform"], "height_m": 1.4},
        },
    }
    other = build(parse_spec(data))
    # the jit cache key is the model's tree structure incl. its static numpy fields, so a
    # trivial function of the model shows a retrace as well as mjx.step would (cheaply)
    fn = jax.jit(lambda mx: mx.body_mass.sum())
    for sim in (sim_small, other):
        fn(sim.mjx_model)
    assert fn._cache_size() == 1
    assert jax.tree_util.tree_structure(sim_small.mjx_model) == jax.tree_util.tree_structure(
        other.mjx_model
    )


@pytest.mark.parametrize(
    "worker",
    [
        {"sex": "female", "percentile": 5},
        {"sex": "male", "percentile": 50},
        {"sex": "male", "percentile": 95},
    ],
)
def test_pd_pose_hold_stands_without_residual(small_spec_data, worker):
    # the returned kp (with kd in dof_damping) must hold the stand pose of a free humanoid for
    # 10 s in MuJoCo C with torques clipped to the strength limits and zero root residual
    # (measured before the ankle armature: every size toppled within 1.5-3.5 s)
    sim = build(parse_spec({**small_spec_data, "worker": worker}))
    m = sim.mj_model
    d = _stand_data(sim)
    q_ref = sim.qpos_stand[sim.hinge_qpos_adr]
    for _ in range(round(10.0 / m.opt.timestep)):
        tau = sim.kp * (q_ref - d.qpos[sim.hinge_qpos_adr])
        d.ctrl[:29] = np.clip(tau, -sim.torque_limit, sim.torque_limit)
        mujoco.mj_step(m, d)
    assert np.isfinite(d.qpos).all()
    assert d.qpos[2] == pytest.approx(sim.qpos_stand[2], abs=0.02)
    assert np.abs(d.qpos[sim.hinge_qpos_adr] - q_ref).max() < 0.05


@pytest.mark.slow
def test_grad_through_30_steps_of_the_built_model_is_finite(sim_small):
    # measured on the 2-core CPU: compile 136-320 s (machine shared, load 6-11), 5.1 s per
    # gradient,
    # all 30 x 35 entries finite; the box rests on the pick-up surface, feet on the floor
    import jax
    import jax.numpy as jnp
    from mujoco import mjx

    m, mx = sim_small.mj_model, sim_small.mjx_model
    d0 = mjx.put_data(m, _stand_data(sim_small))
    a = sim_small.object_qpos_adr

    def loss(ctrl):
        def f(d, u):
            return mjx.step(mx, d.replace(ctrl=u)), None

        d, _ = jax.lax.scan(f, d0, ctrl)
        return jnp.sum(d.qpos[a : a + 3] ** 2) + jnp.sum(d.qpos[:3] ** 2)

    g = np.asarray(jax.jit(jax.grad(loss))(jnp.zeros((30, m.nu))))
    assert np.isfinite(g).all()
    assert np.abs(g).max() > 0


def test_palm_box_contacts_agree_with_mujoco_c(small_spec_data, mjx_step):
    # A 5 kg box squeezed between the hanging palms (1 mm into each palm), left to slide:
    # exercises the two box-box palm pairs in both engines. Same scene structure as
    # sim_small, so the jitted step is reused (no retrace).
    from mujoco import mjx

    probe = build(parse_spec(small_spec_data))
    m = probe.mj_model
    d = _stand_data(probe)
    gap_m = d.site("l_palm").xpos[1] - d.site("r_palm").xpos[1]
    data = {**small_spec_data, "object": {"size_m": [0.2, gap_m + 0.002, 0.2], "mass_kg": 5.0}}
    sim = build(parse_spec(data))
    m = sim.mj_model
    d = _stand_data(sim)
    a = sim.object_qpos_adr
    d.qpos[a : a + 3] = 0.5 * (d.site("l_palm").xpos + d.site("r_palm").xpos)
    mujoco.mj_forward(m, d)
    dx = mjx.put_data(m, d)
    q_ref, adr = sim.qpos_stand[sim.hinge_qpos_adr], sim.hinge_qpos_adr
    palms = {sim.geom_ids["l_palm_geom"], sim.geom_ids["r_palm_geom"]}
    oid = sim.geom_ids["object_geom"]
    # measured: qpos agree to ~1e-5 while the box slides out of the palms (4 steps); at step 5
    # MuJoCo C finds a transient palm-edge contact MJX's box-box does not, and the box's
    # orientation departs (0.05 after 10 steps) — the known box-box difference (#2356)
    for k in range(4):
        d.ctrl[:29] = np.clip(sim.kp * (q_ref - d.qpos[adr]), -sim.torque_limit, sim.torque_limit)
        u = np.clip(
            sim.kp * (q_ref - np.asarray(dx.qpos)[adr]), -sim.torque_limit, sim.torque_limit
        )
        dx = mjx_step(sim.mjx_model, dx.replace(ctrl=dx.ctrl.at[:29].set(u)))
        mujoco.mj_step(m, d)
        np.testing.assert_allclose(np.asarray(dx.qpos), d.qpos, atol=3 * QPOS_TOL)
        if k == 0:  # the squeeze is still on: 4 contacts per palm in both engines
            c_palm = sorted(
                c.dist
                for c in d.contact[: d.ncon]
                if {c.geom1, c.geom2} & palms and oid in (c.geom1, c.geom2)
            )
            j_palm = sorted(
                v
                for (g1, g2, _), v in _mjx_contacts(sim, dx).items()
                if {g1, g2} & palms and oid in (g1, g2)
            )
            assert len(c_palm) == len(j_palm) == 8
    np.testing.assert_allclose(j_palm, c_palm, atol=DIST_TOL)
