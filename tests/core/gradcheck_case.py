"""The float64 gradient check of Module B's BPTT objective (run by test_gradcheck.py in a process
of its own: jax_enable_x64 is process-global). Prints one JSON object on its last line.

Window: H frames of the nominal draft from START_BEFORE frames before both palms are scheduled on
the box (box resting on the pick-up surface — the box-on-box contact of DESIGN.md's NaN pitfall —
palms closing on its faces, feet on the floor). Module A drafts in float32 (its IK scan is
written for it); the MJX model, the draft arrays, the state and τ̄_ff are then float64.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import jax
import mujoco
import numpy as np

START_BEFORE = 2  # frames before both palms are scheduled on the box (it still rests on the
# pick-up: since session 3's grip squeeze the box leaves it within frames of the palms closing)
ENTRIES = (  # (control step k, hinge): legs, trunk, arms
    (1, "l_hip_flex"),
    (2, "r_knee_flex"),
    (3, "lumbar_flex"),
    (3, "l_elbow_flex"),
    (1, "r_shoulder_flex"),
)


def main(horizon: int, eps: float) -> dict:
    from core.draft import make_draft
    from core.evaluate.prep import slice_draft
    from core.model import _put_model, build
    from core.spec import load_spec

    root = Path(__file__).resolve().parents[2]
    sim = build(load_spec(root / "examples" / "lift_carry_place.yaml"))
    draft = make_draft(sim)
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    from core.execute.engine import compile_fns
    from core.execute.layout import make_draft_arrays, make_layout, make_sim_arrays, stand_data
    from core.execute.losses import default_weights

    # no solver warm start here: MJX picks the warm start or the smooth acceleration by comparing
    # their costs (mjx solver.solve), and where the two are equal to rounding the choice flips
    # with a 1e-6 change of τ̄, moving J between two pieces 1.084e-4 apart (measured
    # 2026-12-24 on l_hip_flex, k = 1: J at τ̄ + s ε, s = -3..3, alternated between them, AD
    # -6.92e-4 on one and -6.60e-4 on the other, whatever the solver tolerance). Without it J
    # is smooth there: J(τ̄ + s ε) - J(τ̄) = -4.802e-4 s ε for every s, AD -4.8017e-4.
    m = sim.mj_model
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_WARMSTART)
    sim = dataclasses.replace(sim, mjx_model=_put_model(m))
    on = np.flatnonzero(draft.contacts[:, 2:].min(axis=1) > 0.5)
    d = dataclasses.replace(slice_draft(draft, int(on[0]) - START_BEFORE, horizon), events={})
    ds = stand_data(sim)
    lay = make_layout(sim, ds)
    sa = make_sim_arrays(sim, ds, dtype=jnp.float64)
    da = make_draft_arrays(sim, lay, d, dtype=jnp.float64)
    ex = sim.spec.execution
    fns = compile_fns(lay, horizon, ex.substeps, ex.dt_s)
    d0 = fns.x0(sa, da.qpos[0], da.qvel[0])
    units = fns.init_ff(sa, da)[0]
    w = default_weights().as_array()

    def j_and_grad(tau):
        (j, _, fr), g = fns.loss_grad(sa, {"tau_ff": tau, "ctrl": None}, da, d0, w)
        return float(j), np.asarray(g["tau_ff"]), fr

    j, g, fr = j_and_grad(units)
    names = list(sim.hinge_names)
    rows = []
    for k, name in ENTRIES:
        i = names.index(name)
        jp = j_and_grad(units.at[k, i].add(eps))[0]
        jm = j_and_grad(units.at[k, i].add(-eps))[0]
        rows.append({
            "k": k, "joint": name, "ad": float(g[k, i]), "fd": (jp - jm) / (2 * eps),
            "fd_fwd": (jp - j) / eps, "fd_bwd": (j - jm) / eps,
        })  # fmt: skip
    dist = np.asarray(fr["contact_dist"])
    return {
        "dtype": str(units.dtype),
        "model_dtype": str(sa.m.body_mass.dtype),
        "J": j,
        "eps": eps,
        "rows": rows,
        "finite": bool(np.isfinite(g).all()),
        "support_dist_min_m": float(dist[:, np.asarray(lay.object_support_slots)].min()),
        "palm_gap_min_m": float(np.asarray(fr["keypoint_gap"])[:, 2:].min()),
        "touching_per_frame": (dist < 0).sum(axis=1).tolist(),
    }


if __name__ == "__main__":
    h, e = int(sys.argv[1]), float(sys.argv[2])
    print(json.dumps(main(h, e)))
