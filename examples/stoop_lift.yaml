# A planner variant of the nominal task: a box lifted from a low surface, carried a few steps and placed on an
# elevated platform.
name: stoop lifting technique
worker: {sex: male, percentile: 50}          # or {stature_m: 1.76, mass_kg: 86}
object: {size_m: [0.30, 0.32, 0.30], mass_kg: 15.0, friction: 0.9}
scene:
  floor_friction: 0.9
  pickup:   {height_m: 0.40, position_m: [0.60, 0.0], size_m: [0.50, 0.60]}
  platform: {height_m: 1.00, position_m: [2.20, 0.0], size_m: [0.60, 0.80]}
  obstacles: []                              # boxes, or {kind: mesh, mesh: path, position_m: ...}
task: {technique: stoop, transport_speed_m_s: 0.8, frequency_per_min: 1.0,
       duration_h: 1.0, coupling: fair}
execution: {dt_s: 0.033333, substeps: 8, horizon: 300, iterations: 40, lr: 3.0e-4,
            grad_clip: 1.0, seed: 0,
            modules: {pcrnn: true, bsnn: true, lagbiopn: true, limn: true}}
trial_family: {mass_kg: [5, 25], size_scale: [0.8, 1.2], start_jitter_m: 0.1,
               goal_jitter_m: 0.1, speed_m_s: [0.6, 1.0]}
