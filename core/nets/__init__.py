"""Module B's four networks (PCRNN, BSNN, LagBioPN, LiMN) and the bundle the execution loop uses.

API for the execution loop (core/execute/, core/runner.py)
==========================================================

Everything is a single-example `eqx.Module`; vmap over a leading axis for batches. All
hyperparameters are static (`NetConfig`, `NetDims`, frozen and hashable).

Build once per variant (host side)::

    from core.nets import Controller, NetConfig, NetDims, Switches, StepInputs
    sw = Switches.for_method(method)            # "exechoi" | "no-pcrnn" | ... (§3.2)
    # or Switches.from_spec(spec.execution.modules)
    w = (100.0, 10.0, 1000.0, 1.0, 0.1, 1.0)    # tuned constants w_⋆, order OMEGA
    cfg = NetConfig(switches=sw, dt_s=spec.execution.dt_s, const_weights=w, w_tot=sum(w))
    # -> BSNN starts exactly at these constants (and no-bsnn keeps them); terms outside Ω
    #    (e.g. the root residual) keep their own fixed weight in the loop.
    dims = NetDims(n_q=29, n_act=29, n_gates=4, n_ctx=4, n_prior=29)
    ctrl = Controller.init(key, dims, cfg, torque_limit_nm=sim.torque_limit)  # ε_τ in N·m
    ctrl = ctrl.with_prior(load_prior(path, expected_spec_hash=spec.content_hash()))  # optional

Inside the lax.scan step k (pure)::

    inp = StepInputs(q, qdot, object_pose, gates_chi, scene_context, draft_q, draft_qdot,
                     bio_q, bio_qdot, bio_qddot, bio_ctx)      # shapes: see StepInputs
    delta_tau, alpha_d, weights, pi, h_next, bio = step(ctrl, h, inp)
    # τ_k = clip(τ̄_ff,k + delta_tau + alpha_d ⊙ PD)  (α_d per actuator; Eq. 4)
    # J_base += Σ_⋆ weights[⋆] L_⋆(x_{k+1}) Δt, weights in OMEGA order (t, c, g, p, e, s)
    # carry h_next; h_0 = ctrl.initial_memory() at each trajectory start (zeros)

After the scan (outs = the stacked StepOut, tau/qdot at the prior's coordinates, (H, n))::

    reg = regularisers(ctrl, outs, tau_hinge, qdot_hinge)   # {"sch", "bio", "lambda"}
    J = J_base + reg["sch"] + reg["bio"] + reg["lambda"]    # Alg. 2 line 18

Optimiser (Alg. 2 line 19; the ablations' "excluded from optimisation")::

    params, static = eqx.partition(ctrl, trainable_filter(ctrl))
    # grads = jax.grad(loss)(params) with ctrl = eqx.combine(params, static) inside;
    # optax.adamw(...).update(grads, state, params) ; eqx.apply_updates(params, updates)

Semantics of the switches (all nets always exist, so every method shares one pytree shape):
  pcrnn off -> Δτ ≡ 0, α_d ≡ 1, PCRNN params masked out;
  bsnn off -> weights = w_tot · const_weights / Σ const_weights, L_sch = 0, params masked out;
  lagbiopn off -> τ_bio = 0, λ_bio = 0, L_bio = L_λ = 0, gate masked out;
  limn off -> h ≡ 0 (z̃ = [z, 0]), LiMN params masked out.
LagBioPN's ψ (L and V nets) is always frozen during execution (Alg. 2 takes a frozen ψ): it is
fitted offline by `distill` and saved with `save_prior` (eqx.tree_serialise_leaves, file name
versioned by format and spec hash). Its gate λ̃(z̃) is trained during execution
(NetConfig.train_prior_gate), which is what L_λ regularises.

Or through core.execute.rollout's controller protocol (obs dict -> Δτ (nu,), α_d (29,))::

    from core.nets.adapter import execute_controller
    fn, params0, state0 = execute_controller(ctrl, nu=35, scene_context=ctx, load_ratio=m/M)
    # rollout(..., params={"tau_ff": ..., "ctrl": params0}, x0=(d0, state0), controller=fn);
    # state.last (a StepOut) holds π, w, τ_bio, λ_bio of the step: copy it into the frame dict
    # so they are stacked over H for J_base and `regularisers`. obs may add qd_hat, qdd_hat
    # (draft hinge velocity/acceleration) and scene (per-trial context); see inputs_from_obs.
    # With NetDims.n_prior_ctx = 5 the prior sees adapter.prior_context (gravity in the pelvis
    # frame + palm gates × load ratio).

Offline prior (before execution; host side)::

    q, qd, qdd, tau = teacher_from_rollout(q_hinge, qd_hinge, tau_hinge, dt_s)  # feasible run
    prior = distill(ctrl.prior, q, qd, qdd, tau, steps, key, teacher_ctx=ctx)   # Eq. 8
    path = save_prior(out_dir, prior, spec.content_hash())  # lagbiopn-v1-<hash16>.eqx + .json

Recommended inputs (the loop's choice; all documented on make_feature / StepInputs):
  object_pose position relative to the pelvis; scene_context pre-normalised (object mass /
  body mass, μ, platform height / stature); bio_qddot = the draft's hinge acceleration at t_k
  (so τ_bio is the prior's torque for the intended motion); bio_ctx (NetDims.n_prior_ctx) =
  gravity direction in the pelvis frame and palm gates × object mass / body mass, since a
  hinge-only V(q) cannot see pelvis tilt or the carried load. Init leaves are strongly typed
  (no weak types), so the first optimiser update does not retrace the BPTT graph.

Units: ε_τ is eps_tau_frac · torque limit [N·m] when limits are given to init, else
eps_tau_frac in units of each actuator's limit. τ_bio is in N·m of the prior's coordinates;
NetConfig.tau_scale_nm / power_scale_w normalise the L_bio and L_dist terms.
"""

from core.nets.bsnn import BSNN, constant_schedule, entropy, schedule_loss
from core.nets.config import METHODS, OMEGA, NetConfig, NetDims, Switches, default_config
from core.nets.controller import (
    BioTerms,
    Controller,
    StepInputs,
    StepOut,
    init,
    load_controller,
    regularisers,
    save_controller,
    step,
    trainable_filter,
)
from core.nets.distill import (
    PRIOR_FORMAT_VERSION,
    dataset_dist_loss,
    distill,
    load_prior,
    prior_filename,
    psi_filter,
    save_prior,
    teacher_from_rollout,
)
from core.nets.feature import augment, make_feature
from core.nets.lagbiopn import (
    AnalyticPrior,
    LagBioPN,
    bio_step_loss,
    dist_loss,
    gate_step_loss,
    inverse_dynamics,
    power_proxy,
    soft_pos,
)
from core.nets.limn import LiMN
from core.nets.pcrnn import PCRNN

__all__ = [
    "BSNN",
    "METHODS",
    "OMEGA",
    "PCRNN",
    "PRIOR_FORMAT_VERSION",
    "AnalyticPrior",
    "BioTerms",
    "Controller",
    "LagBioPN",
    "LiMN",
    "NetConfig",
    "NetDims",
    "StepInputs",
    "StepOut",
    "Switches",
    "augment",
    "bio_step_loss",
    "constant_schedule",
    "dataset_dist_loss",
    "default_config",
    "dist_loss",
    "distill",
    "entropy",
    "gate_step_loss",
    "init",
    "inverse_dynamics",
    "load_controller",
    "load_prior",
    "make_feature",
    "power_proxy",
    "prior_filename",
    "psi_filter",
    "regularisers",
    "save_controller",
    "save_prior",
    "schedule_loss",
    "soft_pos",
    "step",
    "teacher_from_rollout",
    "trainable_filter",
]
