# The nominal task with the session-7 execution physics: an elliptic friction cone (impratio 2,
# 20 Newton / line-search iterations) so the squeezed box does not creep out of the palms, and
# stance-leg balance (balance_gain 6) so the feet carry what the 5 % BW residual cannot. The ID
# feed-forward + PD law alone then runs to the horizon without a fall or a drop (MJX: timeout,
# box 0.20 m short of the goal); the default example fails by object_drop at frame ~205.
# Each physics step costs ~3x the default's (BENCHMARKS "Grip creep and the friction cone").
# The figures above are the ID feed-forward + PD law with no optimisation:
# `bench/diag_execution.py --spec THIS [--mjx]`. BPTT through the elliptic cone needs
# core.mjx_patches' third patch (session 7).
name: nominal lift-carry-place, elliptic cone + stance balance
worker: {sex: male, percentile: 50}          # or {stature_m: 1.76, mass_kg: 86}
object: {size_m: [0.30, 0.32, 0.30], mass_kg: 15.0, friction: 0.9}
scene:
  floor_friction: 0.9
  pickup:   {height_m: 0.40, position_m: [0.60, 0.0], size_m: [0.50, 0.60]}
  platform: {height_m: 1.00, position_m: [2.20, 0.0], size_m: [0.60, 0.80]}
  obstacles: []                              # boxes, or {kind: mesh, mesh: path, position_m: ...}
task: {technique: squat, transport_speed_m_s: 0.8, frequency_per_min: 1.0,
       duration_h: 1.0, coupling: fair}
execution: {dt_s: 0.033333, substeps: 8, horizon: 300, iterations: 40, lr: 3.0e-4,
            grad_clip: 1.0, residual_bound_bw: 0.05, seed: 0,
            cone: elliptic, impratio: 2.0, solver_iterations: 20, ls_iterations: 20,
            balance_gain: 6.0, grip_torsion_m: 0.0, root_velocity_target: false,
            contact_timeconst_s: 0.02,
            modules: {pcrnn: true, bsnn: true, lagbiopn: true, limn: true}}
trial_family: {mass_kg: [5, 25], size_scale: [0.8, 1.2], start_jitter_m: 0.1,
               goal_jitter_m: 0.1, speed_m_s: [0.6, 1.0]}
