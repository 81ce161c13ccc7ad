# The firm-grip nominal (lift_carry_place_firm_grip.yaml) with a box that has handles or
# hand-hold cut-outs (task.coupling: good): the box gets a lip over each palm where the draft
# closes its grip (core.model.fit_handles), so it hangs on the palms' upper edges and the
# feed-forward squeezes 0.3 x (not 1.5 x) what friction would need. The squeeze alone drops
# the family's 20-25 kg boxes (the shoulders lack the strength for it); BENCHMARKS
# "Hand-holds (session 26)". Also the NIOSH coupling multiplier of 'good' (1.00).
name: nominal lift-carry-place, firm grip, box with hand-holds
worker: {sex: male, percentile: 50}          # or {stature_m: 1.76, mass_kg: 86}
object: {size_m: [0.30, 0.32, 0.30], mass_kg: 15.0, friction: 0.9}
scene:
  floor_friction: 0.9
  pickup:   {height_m: 0.40, position_m: [0.60, 0.0], size_m: [0.50, 0.60]}
  platform: {height_m: 1.00, position_m: [2.20, 0.0], size_m: [0.60, 0.80]}
  obstacles: []                              # boxes, or {kind: mesh, mesh: path, position_m: ...}
task: {technique: squat, transport_speed_m_s: 0.8, frequency_per_min: 1.0,
       duration_h: 1.0, coupling: good}
execution: {dt_s: 0.033333, substeps: 8, horizon: 300, iterations: 40, lr: 3.0e-4,
            grad_clip: 1.0, residual_bound_bw: 0.08, seed: 0,
            cone: elliptic, impratio: 2.0, solver_iterations: 8, ls_iterations: 20,
            grip_torsion_m: 0.08, root_velocity_target: true, contact_timeconst_s: 0.01,
            modules: {pcrnn: true, bsnn: true, lagbiopn: true, limn: true}}
trial_family: {mass_kg: [5, 25], size_scale: [0.8, 1.2], start_jitter_m: 0.1,
               goal_jitter_m: 0.1, speed_m_s: [0.6, 1.0]}
