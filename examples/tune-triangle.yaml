# vsform tune examples/tune-triangle.yaml --out runs/tune-triangle --report
#
# Design the gains of the paper's Section-4 triangle (scenarios/kinematic-connected.yaml, Table 1 gains)
# for the push of robot 1 or of robot 3 -- whichever is worse -- keeping the robots 2 m apart.
# Every key is described in docs/tune.md.
name: triangle-push
description: "Section 4's triangle: c^x per robot, the couplings per edge; worst of two pushes"
base: ../scenarios/kinematic-connected.yaml   # a scenario file (relative to this file) or a mapping
set: {duration: 260}                           # overrides of the base, for every case ([s])
gains:                                         # the free gains; bounds inside Theorem 3.1 (> 0; c_y > -1)
  - {gain: c_x, bounds: [0.1, 20]}             # one free value per robot (robots: all)
  - {gain: c_theta, tie: all, bounds: [0.05, 5]}   # one value shared by every robot
  - {gain: ct_x, bounds: [0.1, 40]}            # one value per edge of the graph (1-2 and 2-3): symmetric
  - {gain: ct_y, edges: [[2, 3]], bounds: [0.1, 60]}   # only the edge 2-3
objective:
  terms:                                       # minimised: the weighted sum
    - {type: index_integral, window: [200, 260]}        # integral of I(t), Eq. (43) [m^2 s]
    - {type: effort, signal: v, weight: 0.001, window: [200, 260]}   # int sum_i (v_i - v_di)^2
  aggregate: worst                             # over the cases: mean | worst
cases:                                         # disturbance cases: overrides of the base
  push-1: {}                                   # the paper's push of robot 1 at t = 200 s
  push-3: {"perturbations[1].robot": 3}        # the same push, of robot 3
constraints:
  min_distance: 2.0                            # robots never closer than 2 m (on the ideal loop) [m]
search: {sampler: cmaes, trials: 97, batch: 16, seed: 0}
engine: {step: 0.01, output_step: 0.1}
