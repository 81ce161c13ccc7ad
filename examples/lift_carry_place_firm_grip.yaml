# The nominal task with the session-8 execution physics (the spec defaults; spelled out here),
# the first setting in which the ID
# feed-forward + PD law alone executes it successfully (MuJoCo C and MJX): an elliptic friction
# cone (impratio 2, 8 Newton / 20 line-search iterations) so the squeezed box does not creep down
# between the palms; torsional friction on the palm-object contacts (grip_torsion_m, condim 4)
# so the two-palm grip is not a pivot (with condim 3 the box turned 65 deg in the hands during
# the place and lay on its side); the root residual damped toward the draft's root velocity
# rather than toward rest, with an 8 % BW bound. BENCHMARKS "The first nominal success
# (session 8)"; `bench/diag_execution.py --spec THIS [--mjx]`. Each physics step costs ~3x the
# default example's. Since session 17 the contacts' time constant is 0.01 s (was MuJoCo's
# 0.02 s), so the feet sink 0.2-0.5 cm into the floor instead of 0.5-1.1 (BENCHMARKS "Stiffer
# contacts (session 17)"). Since session 18 the Newton solve is capped at 8 iterations (was 20):
# it converges within 8 on the family's trials, and a vmapped batch runs every capped iteration
# (BENCHMARKS "Solver iterations (session 18)").
name: nominal lift-carry-place, elliptic cone + firm grip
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
            grad_clip: 1.0, residual_bound_bw: 0.08, seed: 0,
            cone: elliptic, impratio: 2.0, solver_iterations: 8, ls_iterations: 20,
            grip_torsion_m: 0.08, root_velocity_target: true, contact_timeconst_s: 0.01,
            modules: {pcrnn: true, bsnn: true, lagbiopn: true, limn: true}}
trial_family: {mass_kg: [5, 25], size_scale: [0.8, 1.2], start_jitter_m: 0.1,
               goal_jitter_m: 0.1, speed_m_s: [0.6, 1.0]}
