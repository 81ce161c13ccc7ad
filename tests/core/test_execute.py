"""Module B on real MJX physics: gradients through contacts, the optimiser, the baselines.

All physics tests share one 24-step window of the nominal draft (grasp/lift: feet on the floor,
palms on the box, box resting on the pick-up surface) so each graph compiles once per session.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

WINDOW = 24


def _slice_draft(draft, k0: int, k1: int, **changes):
    """Frames k0..k1 of a draft as a draft of its own, without its events (the metrics of these
    windows must not depend on events such as lift onset that a window may cut)."""
    from core.evaluate.prep import slice_draft

    return dataclasses.replace(slice_draft(draft, k0, k1 - k0), events={}, **changes)


@pytest.fixture(scope="module")
def win(nominal_sim_draft):
    """Everything for the grasp window: model arrays, compiled functions, x0, initial params."""
    from core.execute.layout import make_draft_arrays, make_layout, make_sim_arrays, stand_data
    from core.runner import compiled_for

    sim, draft = nominal_sim_draft
    assert draft.feasible, draft.reason
    palms_on = np.flatnonzero(draft.contacts[:, 2:].min(axis=1) > 0.5)
    # palms closing on the box, box on the pick-up (since session 3's grip squeeze the box
    # leaves the surface within frames of the palms closing, so the window starts before)
    k0 = int(palms_on[0]) - 4
    d = _slice_draft(draft, k0, k0 + WINDOW)
    ds = stand_data(sim)
    lay, sa = make_layout(sim, ds), make_sim_arrays(sim, ds)
    da = make_draft_arrays(sim, lay, d)
    ex = sim.spec.execution
    fns = compiled_for(lay, WINDOW, ex.substeps, ex.dt_s, "exechoi")
    d0 = fns.x0(sa, da.qpos[0], da.qvel[0])
    units, _, _ = fns.init_ff(sa, da)
    return {"sim": sim, "draft": d, "lay": lay, "sa": sa, "da": da, "fns": fns, "d0": d0,
            "params": {"tau_ff": units, "ctrl": None}, "k0": k0}  # fmt: skip


def _loss_grad(win, params=None, sa=None):
    from core.execute.losses import default_weights

    w = default_weights().as_array()
    return win["fns"].loss_grad(sa or win["sa"], params or win["params"], win["da"], win["d0"], w)


def _metrics(win, frames, draft=None):
    from core.execute.facts import rollout_facts
    from core.metrics import compute_metrics

    fr = {k: np.asarray(v) for k, v in frames.items()}
    facts = rollout_facts(
        win["sim"], win["lay"], draft or win["draft"], fr,
        tau=fr["tau"][1:], power_pos_w=fr["power_pos_w"][1:],
    )  # fmt: skip
    return compute_metrics(facts)[0]


def test_window_is_contact_rich_and_gradient_is_finite(win):
    from core.execute.engine import finite_share

    (j, per_term, fr), g = _loss_grad(win)
    lay = win["lay"]
    dist = np.asarray(fr["contact_dist"])
    # the box rests on the pick-up surface (the known MJX NaN source) and the palms touch it
    assert dist[:, np.asarray(lay.object_support_slots)].min() < 0.002
    assert np.asarray(fr["keypoint_gap"])[:, 2:].min() < 0.005
    feet = np.asarray(fr["keypoint_gap"])[:, :2]
    assert feet.min(axis=0).max() < 0.005 and feet.max() < 0.05  # both feet on/near the floor
    assert np.isfinite(float(j)) and np.all(np.isfinite(np.asarray(per_term)))
    assert finite_share(g) == 1.0
    assert float(jnp.max(jnp.abs(g["tau_ff"]))) > 0.0


def test_optimiser_reduces_the_objective(win):
    from core.execute.engine import optimise
    from core.execute.losses import default_weights

    ex = win["sim"].spec.execution
    res = optimise(
        win["fns"], win["sa"], win["da"], win["d0"], win["params"],
        iterations=3, lr=ex.lr, grad_clip=ex.grad_clip, weights=default_weights(),
    )  # fmt: skip
    losses = [h["loss"] for h in res.history]
    assert res.skipped_updates == 0
    assert all(h["finite_grad_share"] == 1.0 for h in res.history)
    assert losses[-1] < losses[0], losses
    assert res.history[-1].get("final") and len(res.history) == 4
    # the returned iterate is the lowest-J one, and its parameters really give that J
    assert res.selected_iteration == int(np.argmin(losses)), (res.selected_iteration, losses)
    (j_sel, _, _), _ = _loss_grad(win, res.params)
    assert float(j_sel) == pytest.approx(min(losses), rel=1e-5)


def test_a_worse_last_iterate_is_not_the_one_returned(win):
    """An lr 1000x the default makes the step overshoot (τ̄_ff moves by ~0.3 of each actuator's
    limit): J rises, and optimise returns the iteration-0 parameters and rollout, not the last."""
    from core.execute.engine import optimise
    from core.execute.losses import default_weights

    ex = win["sim"].spec.execution
    res = optimise(
        win["fns"], win["sa"], win["da"], win["d0"], win["params"],
        iterations=1, lr=1000 * ex.lr, grad_clip=ex.grad_clip, weights=default_weights(),
    )  # fmt: skip
    j0, j1 = (h["loss"] for h in res.history)
    assert j1 > j0, (j0, j1)
    assert res.selected_iteration == 0
    np.testing.assert_array_equal(
        np.asarray(res.params["tau_ff"]), np.asarray(win["params"]["tau_ff"])
    )
    (j_sel, _, fr), _ = _loss_grad(win, res.params)
    assert float(j_sel) == pytest.approx(j0, rel=1e-6)
    np.testing.assert_allclose(np.asarray(res.frames["qpos"]), np.asarray(fr["qpos"]), atol=1e-6)


def test_a_judged_success_outranks_a_lower_j(win):
    """engine.SELECTION_RULE in optimise: the same overshooting step as above (J rises at
    iteration 1), judged by the real metrics (facts.judge_for), records each iterate's class;
    and when iteration 0 is judged a failure and iteration 1 a success, the higher-J success
    is returned, with its own parameters."""
    from core.execute.engine import optimise, outcome_tier
    from core.execute.facts import judge_for
    from core.execute.losses import default_weights

    ex = win["sim"].spec.execution
    real = judge_for(win["sim"], win["lay"], win["draft"])
    kw = dict(iterations=1, lr=1000 * ex.lr, grad_clip=ex.grad_clip, weights=default_weights())
    res = optimise(win["fns"], win["sa"], win["da"], win["d0"], win["params"], judge=real, **kw)
    classes = [h["outcome"] for h in res.history]
    assert all(c in ("none", "timeout", "object_drop", "humanoid_fall",
                     "constraint_violation", "diverged") for c in classes), classes  # fmt: skip
    # the metrics of the returned rollout give the class recorded for its iteration
    m = _metrics(win, res.frames)
    assert m["phys/failure_class"] == classes[res.selected_iteration]
    # ... and the headline metrics recorded for that iterate are its own
    rec = res.history[res.selected_iteration]["metrics"]
    for k in ("object_goal_error_m", "penetration_max_cm", "slip_peak_cm_s", "work_kj"):
        assert rec[k] == pytest.approx(m[f"phys/{k}"], rel=1e-6, abs=1e-9), k
    assert rec["end_frame"] == m["phys/end_frame"]
    keys = [(outcome_tier(c), h["loss"]) for c, h in zip(classes, res.history, strict=True)]
    assert res.selected_iteration == keys.index(min(keys))

    calls = []

    def judge(frames):  # iteration 0 "dropped the box", iteration 1 "placed it"
        calls.append(len(calls))
        return "object_drop" if len(calls) == 1 else "none"

    res = optimise(win["fns"], win["sa"], win["da"], win["d0"], win["params"], judge=judge, **kw)
    j0, j1 = (h["loss"] for h in res.history)
    assert j1 > j0 and res.selected_iteration == 1, (j0, j1, res.selected_iteration)
    assert [h["outcome"] for h in res.history] == ["object_drop", "none"]
    (j_sel, _, _), _ = _loss_grad(win, res.params)
    assert float(j_sel) == pytest.approx(j1, rel=1e-5)


def test_zero_pd_gains_make_the_humanoid_fall(win):
    sa = win["sa"]
    zero = dataclasses.replace(
        sa,
        kp=jnp.zeros_like(sa.kp),
        kd=jnp.zeros_like(sa.kd),
        root_kp=jnp.zeros_like(sa.root_kp),
        root_kd=jnp.zeros_like(sa.root_kd),
        m=sa.m.replace(dof_damping=jnp.zeros_like(sa.m.dof_damping)),
    )
    zero_ff = {"tau_ff": jnp.zeros_like(win["params"]["tau_ff"]), "ctrl": None}
    (_, _, fr), _ = _loss_grad(win, zero_ff, zero)
    m = _metrics(win, fr)
    assert m["phys/failure_class"] == "humanoid_fall", m
    # with the model's gains and the inverse-dynamics feed-forward it stands through the window
    (_, _, fr), _ = _loss_grad(win)
    m = _metrics(win, fr)
    assert m["phys/failure_class"] != "humanoid_fall", m
    assert m["phys/pelvis_drop_max_m"] < 0.1


@pytest.fixture(scope="module")
def replay(win):
    return lambda d: win["fns"].replay(win["sa"], _arrays(win, d))


def _arrays(win, d):
    from core.execute.layout import make_draft_arrays

    return make_draft_arrays(win["sim"], win["lay"], d)


def test_draft_only_measures_a_box_held_3mm_inside_the_platform(win, replay):
    # box (0.30 m high) centred 0.15 m - 3 mm above the 1.00 m platform top: 0.3 cm penetration
    spec = win["sim"].spec
    oa = win["lay"].object_qpos_adr
    qpos = win["draft"].qpos.copy()
    (x, y), top = spec.scene.platform.position_m, spec.scene.platform.height_m
    qpos[:, oa : oa + 7] = [x, y, top + spec.object.size_m[2] / 2 - 0.003, 1, 0, 0, 0]
    qvel = np.zeros_like(win["draft"].qvel)
    contacts = win["draft"].contacts.copy()
    contacts[:, 2:] = 0.0
    d = _slice_draft(win["draft"], 0, WINDOW, qpos=qpos, qvel=qvel, contacts=contacts)
    fr = {k: np.asarray(v) for k, v in replay(d).items()}
    plat = [s for s in win["lay"].object_support_slots if s in _platform_slots(win)]
    assert -fr["contact_dist"][:, plat].min() * 100 == pytest.approx(0.3, abs=0.01)


def _platform_slots(win):
    import mujoco

    from core.execute.layout import stand_data

    mj = win["sim"].mj_model
    pl = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_GEOM, "platform")
    geom = np.asarray(stand_data(win["sim"])._impl.contact.geom)
    return {i for i, (a, b) in enumerate(geom) if pl in (a, b)}


def test_draft_only_flags_a_draft_that_sinks_the_box(win, replay):
    from core.execute.engine import replay_torques
    from core.metrics.signals import positive_power_w

    oa = win["lay"].object_qpos_adr
    qpos = win["draft"].qpos.copy()
    qpos[:, oa + 2] -= 0.04  # the draft sinks the box 4 cm into the pick-up surface
    d = _slice_draft(win["draft"], 0, WINDOW, qpos=qpos)
    frames = replay(d)
    hinge, root = replay_torques(win["fns"], win["sa"], _arrays(win, d))
    qd = d.qvel[1:, np.asarray(win["lay"].hinge_dof_adr)]
    from core.execute.facts import rollout_facts
    from core.metrics import compute_metrics

    facts = rollout_facts(
        win["sim"], win["lay"], d, {k: np.asarray(v) for k, v in frames.items()},
        tau=np.concatenate([hinge, root], 1), power_pos_w=positive_power_w(hinge, qd),
    )  # fmt: skip
    m = compute_metrics(facts)[0]
    assert m["phys/failure_class"] == "constraint_violation", m
    assert m["phys/penetration_max_cm"] > 3.0
    assert np.all(np.isfinite(jax.tree.leaves(frames)[0]))


def test_strict_mode_bound_zero_applies_no_residual(win):
    sa = win["sa"]
    strict = dataclasses.replace(
        sa,
        residual_limit=jnp.zeros_like(sa.residual_limit),
        root_kp=jnp.zeros_like(sa.root_kp),
        root_kd=jnp.zeros_like(sa.root_kd),
    )
    units, _, _ = win["fns"].init_ff(strict, win["da"])
    assert float(jnp.max(jnp.abs(units[:, 29:]))) == 0.0  # bound 0: the residual gets nothing
    (j, _, fr), _ = _loss_grad(win, {"tau_ff": units, "ctrl": None}, strict)
    assert float(jnp.max(jnp.abs(fr["tau"][:, 29:]))) == 0.0
    assert np.isfinite(float(j))
    assert m_res(win, fr) == 0.0


def m_res(win, fr):
    return _metrics(win, fr)["phys/root_residual_peak_bw"]


def _c_reference(win, units):
    from core.execute.c_reference import Gains, rollout_c

    sim, sa, lay = win["sim"], win["sa"], win["lay"]
    limit = np.concatenate([np.asarray(sa.torque_limit), np.asarray(sa.residual_limit)])
    da = win["da"]
    return rollout_c(sim.mj_model, Gains.from_sim_arrays(sa), np.asarray(lay.hinge_qpos_adr),
                     np.asarray(da.qpos, float), np.asarray(da.qvel[0], float),
                     np.asarray(units, float) * limit, sim.spec.execution.substeps)  # fmt: skip


def test_mjx_rollout_matches_the_mujoco_c_reference_of_the_same_law(win):
    # the benchmark's CPU reference (core.execute.c_reference) runs the execution law of
    # core.execute.rollout in MuJoCo C: same model, feed-forward and gains -> same motion
    (_, _, fr), _ = _loss_grad(win)
    c = _c_reference(win, win["params"]["tau_ff"])
    q_mjx = np.asarray(fr["qpos"])
    hq = np.asarray(win["lay"].hinge_qpos_adr)
    assert np.isfinite(c["qpos"]).all()
    root = np.abs(q_mjx[:, 0:3] - c["qpos"][:, 0:3]).max(axis=1)
    # measured: 1.7e-5 m after one step, 3.5e-4 m after three, 1.3-4.7 cm at most over the 24
    # contact-rich steps depending on the gains (float32 MJX vs float64 C: palm/box contacts switch
    # on at slightly different steps, then the motions part)
    assert root[:4].max() < 1e-3, root
    assert root.max() < 0.06, root
    assert np.abs(q_mjx[:4, hq] - c["qpos"][:4, hq]).max() < 1e-2  # hinges, rad


def test_tracking_law_keeps_the_damping_inside_the_strength_budget(win):
    # the law tracks the draft's velocity: kd·(q̂̇ − q̇), with u (damping included) clipped to
    # the strength. The old law (damping toward zero velocity, outside the budget) lagged the
    # nominal reach by 0.6 rad at the shoulders; with the inverse-dynamics feed-forward the
    # hinges now follow the grasp window closely and no hinge command exceeds its strength.
    c = _c_reference(win, win["params"]["tau_ff"])
    hq = np.asarray(win["lay"].hinge_qpos_adr)
    lag = np.abs(c["qpos"][:, hq] - np.asarray(win["da"].qpos)[:, hq])
    assert lag.max() < 0.15, lag.max(axis=0)
    limit = np.asarray(win["sa"].torque_limit)
    assert (np.abs(c["tau"][:, :29]) <= limit * (1 + 1e-6)).all()
