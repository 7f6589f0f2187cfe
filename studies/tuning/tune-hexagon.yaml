# Tune the hexagon's gains -- one value of each kind for all robots (c^x, c^y, c^theta) and for all edges
# (c~^x, c~^y, c~^theta): the formation is symmetric -- for the fastest recovery from a push of robot h1
# or of robot h4 (mean of the two), the e-puck's wheels never saturating.
name: hexagon-epuck
description: "fastest mean recovery after a push of h1 or h4, no wheel saturation (e-puck), 6 tied gains"
base: hexagon-epuck.yaml
gains:
  - {gain: c_x, tie: all, bounds: [0.01, 20]}
  - {gain: c_y, tie: all, bounds: [0.05, 100]}
  - {gain: c_theta, tie: all, bounds: [0.01, 10]}
  - {gain: ct_x, tie: all, bounds: [0.01, 40]}
  - {gain: ct_y, tie: all, bounds: [0.05, 100]}
  - {gain: ct_theta, tie: all, bounds: [0.01, 10]}
cases:
  push-h1: {}
  push-h4: {"perturbations[1].robot": h4}
objective:
  terms:
    - {type: recovery_time, after: 30, fraction: 0.05, baseline_window: 1.0, relative_to: jump}
  aggregate: mean
constraints:
  wheels: {profile: epuck, max_saturated_share: 0.0}
search: {sampler: cmaes, trials: 481, batch: 16, seed: 0}
engine: {step: 0.01, output_step: 0.05}
