# Tune the triangle's tracking and coupling gains (15 of them: c^x, c^y, c^theta of each robot and
# c~^x, c~^y, c~^theta of each edge) for the fastest recovery from the paper's push, with the e-puck's
# wheels never saturating -- and, here, the robots never closer than two e-puck radii.
name: triangle-epuck-distance
description: "as tune-triangle.yaml, and the robots at least 7 cm apart (two e-puck radii)"
base: triangle-epuck.yaml
gains:
  - {gain: c_x, bounds: [0.01, 20]}
  - {gain: c_y, bounds: [0.05, 100]}
  - {gain: c_theta, bounds: [0.01, 10]}
  - {gain: ct_x, bounds: [0.01, 40]}
  - {gain: ct_y, bounds: [0.05, 100]}
  - {gain: ct_theta, bounds: [0.01, 10]}
objective:
  terms:
    - {type: recovery_time, after: 17.25, fraction: 0.05, baseline_window: 1.0, relative_to: jump}
constraints:
  wheels: {profile: epuck, max_saturated_share: 0.0}
  min_distance: 0.07   # two e-puck body radii: the robots never touch
search: {sampler: cmaes, trials: 1201, batch: 16, seed: 0}
engine: {step: 0.01, output_step: 0.05}
