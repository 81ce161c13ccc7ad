# The paper's nominal task: a box lifted from a low surface, carried a few steps and placed on an
# elevated platform. Its execution block pins the pre-session-8 contact physics (pyramidal cone,
# 4 / 8 solver iterations, condim-3 palms, residual damped toward rest, 5 % BW, MuJoCo's default
# 0.02 s contact time constant): the test suite and the CPU/GPU benchmarks run on this shape,
# and on it the unoptimised law fails by
# object_drop at frame ~205. The spec defaults (and examples/lift_carry_place_firm_grip.yaml)
# are the physics under which the same task executes successfully.
name: nominal lift-carry-place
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
            cone: pyramidal, impratio: 1.0, solver_iterations: 4, ls_iterations: 8,
            grip_torsion_m: 0.0, root_velocity_target: false, contact_timeconst_s: 0.02,
            modules: {pcrnn: true, bsnn: true, lagbiopn: true, limn: true}}
trial_family: {mass_kg: [5, 25], size_scale: [0.8, 1.2], start_jitter_m: 0.1,
               goal_jitter_m: 0.1, speed_m_s: [0.6, 1.0]}
