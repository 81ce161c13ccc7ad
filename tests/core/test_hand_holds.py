"""Hand-holds (task.coupling "good"): the lips on the box's side faces, placed over the palms'
grip by core.model.fit_handles, and what they change in MuJoCo C: a box heavier than the
squeeze can hold hangs on the palms' upper edges instead of sliding down them.

Host work and MuJoCo C only, plus one inverse-dynamics graph (the C rollout's feed-forward) on
a 40-frame window from the palms' closing.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

WINDOW = ("grasp", 40)


@pytest.fixture(scope="module")
def good_spec(nominal_path):
    from core.spec import load_spec

    spec = load_spec(nominal_path)
    return _coupling(spec, "good")


def _coupling(spec, coupling: str):
    return spec.model_copy(update={"task": spec.task.model_copy(update={"coupling": coupling})})


def _box_frame(sim, d, pts) -> np.ndarray:
    ob = sim.body_ids["object"]
    return (pts - d.xpos[ob]) @ d.xmat[ob].reshape(3, 3)


def test_only_good_coupling_builds_hand_holds(good_spec):
    from core.model import HANDLE_GEOMS, build, has_handles
    from core.scene.scene import contact_pairs

    sim = build(good_spec)
    fair = build(_coupling(good_spec, "fair"))
    assert has_handles(sim) and not has_handles(fair)
    assert sim.settings["hand_holds"] is True and fair.settings["hand_holds"] is False
    names = {(a, b) for a, b, _, _ in sim.contact_pairs}
    assert {("l_palm_geom", HANDLE_GEOMS[0]), ("r_palm_geom", HANDLE_GEOMS[1])} <= names
    assert not any(HANDLE_GEOMS[0] in p for p in {(a, b) for a, b, _, _ in fair.contact_pairs})
    # a lip touches only its palm: never the surfaces, the floor or the other hand
    lip = [p for p in contact_pairs(good_spec.scene, good_spec.object, 0.08, True)
           if p.geom2 in HANDLE_GEOMS]  # fmt: skip
    assert [(p.geom1, p.geom2, p.condim) for p in lip] == [
        ("l_palm_geom", HANDLE_GEOMS[0], 4), ("r_palm_geom", HANDLE_GEOMS[1], 4)]  # fmt: skip
    # massless: the object's mass and inertia are the spec's either way
    ob = sim.body_ids["object"]
    assert sim.mj_model.body_mass[ob] == pytest.approx(fair.mj_model.body_mass[ob])
    np.testing.assert_allclose(sim.mj_model.body_inertia[ob], fair.mj_model.body_inertia[ob])


def test_fit_puts_each_lip_on_its_palms_upper_edge(good_spec, nominal_sim_draft):
    from core.execute.layout import make_layout, make_sim_arrays, stand_data
    from core.model import HANDLE_GEOMS, build, fit_handles, place_handles

    _, draft = nominal_sim_draft  # the draft does not depend on the hand-holds
    sim = build(good_spec)
    fitted = fit_handles(sim, draft)
    assert fitted is not sim and fitted.mj_model is not sim.mj_model
    k = fitted.settings["hand_hold_fit_frame"]
    on = np.asarray(draft.contacts)[:, 2:4] > 0
    assert on[k].all() and not on[:k].all(axis=1).any()  # the first frame both palms grip
    m, d = fitted.mj_model, mujoco.MjData(fitted.mj_model)
    d.qpos[:] = np.asarray(draft.qpos)[k]
    mujoco.mj_kinematics(m, d)
    hy = good_spec.object.size_m[1] / 2
    for side, name, sign in zip("lr", HANDLE_GEOMS, (-1, 1), strict=True):
        g, h = fitted.geom_ids[f"{side}_palm_geom"], fitted.geom_ids[name]
        pr, lr_ = d.geom_xmat[g].reshape(3, 3), d.geom_xmat[h].reshape(3, 3)
        np.testing.assert_allclose(lr_, d.xmat[fitted.body_ids["object"]].reshape(3, 3))
        # centred over the palm's upper end face (local +z, the wrist end), the lip's underside
        # level with the face's centre: the palm's raised corner sits in the lip
        ph, lh = m.geom_size[g], m.geom_size[h]
        top = _box_frame(fitted, d, (d.geom_xpos[g] + pr[:, 2] * ph[2])[None])[0]
        centre = _box_frame(fitted, d, d.geom_xpos[h][None])[0]
        axes = d.xmat[fitted.body_ids["object"]].reshape(3, 3).T @ pr  # palm axes, box frame
        # centre = the face's centre + half the lip's thickness along the palm's axis, moved
        # along the palm's normal (across the face) only
        shift = centre - top - axes[:, 2] * lh[2]
        assert np.linalg.norm(np.cross(shift, axes[:, 1])) < 1e-9
        assert abs(centre[2] - lh[2] - top[2]) < 0.002  # underside level with the face centre
        corners = _box_frame(fitted, d, np.array([d.geom_xpos[g] + pr @ (a * ph[0], 0, ph[2])
                                                  for a in (-1, 1)]))  # fmt: skip
        assert corners[:, 2].max() > centre[2] - lh[2] + 0.005  # tilted: a corner is in the lip
        assert lh[0] == pytest.approx(ph[0] + 0.01)
        # its centre 0.5 cm out of the side face: from 2 cm inside it to 3 cm out
        assert centre[1] == pytest.approx(sign * (hy + 0.005), abs=1e-9)
        across = abs((_box_frame(fitted, d, d.geom_xpos[h][None] + lr_[:, 1] * lh[1])[0]
                      - centre)[1])  # fmt: skip
        assert across == pytest.approx(0.025, abs=1e-9)
        np.testing.assert_allclose(fitted.settings["hand_hold_pos_m"][name], m.geom_pos[h],
                                   atol=1e-4)  # fmt: skip
    # the MJX model carries the fitted lips; the built model is untouched
    h = fitted.geom_ids[HANDLE_GEOMS[1]]
    np.testing.assert_allclose(np.asarray(fitted.mjx_model.geom_pos)[h], m.geom_pos[h], atol=1e-6)
    assert not np.allclose(sim.mj_model.geom_pos[h], m.geom_pos[h])
    # the layout counts a lip as the object (the palms' contact slots), and the squeeze drops
    fair = build(_coupling(good_spec, "fair"))
    lay = make_layout(fitted, stand_data(fitted))
    lay0 = make_layout(fair, stand_data(fair))
    assert len(lay.grip_slots) == 2 * len(lay0.grip_slots)  # + each palm-lip pair (box-box)
    assert float(make_sim_arrays(fitted).grip_safety) == pytest.approx(0.3)
    assert float(make_sim_arrays(fair).grip_safety) == pytest.approx(1.5)
    # the recorded centres alone rebuild the fitted lips (the viewer's place_handles)
    again = place_handles(sim, fitted.settings["hand_hold_pos_m"], put_mjx=False)
    for name in HANDLE_GEOMS:
        h = again.geom_ids[name]
        np.testing.assert_allclose(again.mj_model.geom_pos[h], m.geom_pos[h], atol=1e-4)
        np.testing.assert_allclose(again.mj_model.geom_size[h], m.geom_size[h])
    assert again.mjx_model is None and place_handles(fair, {}) is fair
    # nothing to fit: no hand-holds, or no grip in the draft
    assert fit_handles(fair, draft) is fair
    nogrip = dataclasses.replace(draft, contacts=np.zeros_like(np.asarray(draft.contacts)))
    assert fit_handles(sim, nogrip) is sim


def _lifts(spec, draft, mass_kg: float) -> dict[str, dict]:
    """The window's C rollouts of the execution law (ID feed-forward + PD) with the object made
    mass_kg (the draft held fixed, as a sweep does), with hand-holds and with the friction grip:
    how far the box rose against the draft, and how far the palms slid along its side faces.
    One ID graph serves both: the contact-free ID does not see the lips, so the friction grip's
    feed-forward is the hand-hold model's with the squeeze at GRIP_SAFETY."""
    import jax
    import jax.numpy as jnp

    from core.execute.c_reference import Gains, rollout_c
    from core.execute.init_ff import GRIP_SAFETY, inverse_dynamics_ff
    from core.execute.layout import make_draft_arrays, make_layout, make_sim_arrays, stand_data
    from core.model import build, fit_handles

    spec = spec.model_copy(update={"object": spec.object.model_copy(update={"mass_kg": mass_kg})})
    sim = fit_handles(build(spec), draft)
    fair = build(_coupling(spec, "fair"))
    ds = stand_data(sim)
    lay, sa = make_layout(sim, ds), make_sim_arrays(sim, ds)
    da = make_draft_arrays(sim, lay, draft)
    id_ff = jax.jit(lambda s, a: inverse_dynamics_ff(lay, s, a, spec.execution.dt_s))
    squeeze = dataclasses.replace(sa, grip_safety=jnp.asarray(GRIP_SAFETY, sa.grip_safety.dtype))
    out = {}
    for name, model, arrays in (("hand-holds", sim, sa), ("squeeze", fair, squeeze)):
        _, hinge, root = id_ff(arrays, da)
        out[name] = _rollout(model, draft, hinge, root, rollout_c, Gains)
    return out


def _rollout(sim, draft, hinge, root, rollout_c, gains) -> dict:
    tl, rl = np.asarray(sim.torque_limit), np.asarray(sim.residual_limit)
    tau = np.concatenate([np.clip(np.asarray(hinge, float), -tl, tl),
                          np.clip(np.asarray(root, float), -rl, rl)], 1)  # fmt: skip
    out = rollout_c(sim.mj_model, gains.from_sim(sim), np.asarray(sim.hinge_qpos_adr),
                    np.asarray(draft.qpos, float), np.asarray(draft.qvel[0], float), tau,
                    sim.spec.execution.substeps)  # fmt: skip
    q = out["qpos"]
    assert np.isfinite(q).all()
    m, d = sim.mj_model, mujoco.MjData(sim.mj_model)
    palm_z = []
    for qk in q:
        d.qpos[:] = qk
        mujoco.mj_kinematics(m, d)
        sites = np.array([d.site_xpos[sim.site_ids[f"{s}_palm"]] for s in "lr"])
        palm_z.append(_box_frame(sim, d, sites)[:, 2])
    oz = sim.object_qpos_adr + 2
    dq = np.asarray(draft.qpos)
    return {
        "rise": float(q[-1, oz] - q[0, oz]),
        "draft_rise": float(dq[-1, oz] - dq[0, oz]),
        "slide": float(np.abs(np.asarray(palm_z) - palm_z[0]).max()),
    }


def test_a_box_too_heavy_for_the_squeeze_hangs_on_the_hand_holds(good_spec, nominal_sim_draft):
    from core.evaluate.prep import slice_draft, window_start

    _, full = nominal_sim_draft
    draft = slice_draft(full, window_start(full, WINDOW[0]), WINDOW[1])
    runs = _lifts(good_spec, draft, 26.0)
    held, squeezed = runs["hand-holds"], runs["squeeze"]
    print(f"\nhand-holds {held}\nsqueeze    {squeezed}")
    # measured (nominal draft, 26 kg): with hand-holds the box rose 0.327 m of the draft's
    # 0.348 with the palms 1.7 cm lower on it at most (settling into the lips); squeezed, it
    # stayed on the surface (-0.006 m) and the palms slid 0.42 m up and off it
    assert held["draft_rise"] > 0.2  # the window lifts the box
    assert held["slide"] < 0.03 and held["rise"] > 0.8 * held["draft_rise"], held
    assert squeezed["slide"] > 0.1 and squeezed["rise"] < 0.3 * held["draft_rise"], squeezed
