# Gains tuned by vsform 0.1.0 (`vsform tune studies/tuning/tune-triangle.yaml`), tuning 'triangle-epuck' (fingerprint 7b47ec7a92b8273d).
# Base scenario: studies/tuning/triangle-epuck.yaml.
# Free gains: c_x[1] in [0.01, 20] (log); c_x[2] in [0.01, 20] (log); c_x[3] in [0.01, 20] (log); c_y[1] in [0.05, 100] (log); c_y[2] in [0.05, 100] (log); c_y[3] in [0.05, 100] (log); c_theta[1] in [0.01, 10] (log); c_theta[2] in [0.01, 10] (log); c_theta[3] in [0.01, 10] (log); ct_x[1-2] in [0.01, 40] (log); ct_x[2-3] in [0.01, 40] (log); ct_y[1-2] in [0.05, 100] (log); ct_y[2-3] in [0.05, 100] (log); ct_theta[1-2] in [0.01, 10] (log); ct_theta[2-3] in [0.01, 10] (log).
# Objective (mean over 1 case(s)): 1 x recovery_time (after 17.25, fraction 0.05).
# Constraints: Theorem 3.1 (hard: never simulated when violated); wheels of profile 'epuck' saturated at most 0 % of the time.
# Search: optuna 5.1.0 CmaEsSampler, seed 0, 1201 trials in batches of 16, 135.2 s of evaluation; fixed-step RK4, step 0.01 s.
# Best: trial 1109: objective 45.9, wheels saturated 0 % of the time (peak 0.990149 x the limit), min distance 0.00738525 m, feasible.
# Base gains: objective 71.8, wheels saturated 2 % of the time (peak 59.5995 x the limit), min distance 0.138929 m, infeasible.
# Every gain not listed as free is the base scenario's.
name: triangle-epuck
description: Section 4's triangle and push at e-puck scale (x0.015 in length, x1.5
  in time), Table 1 gains scaled
duration: 120
output_step: 0.05
law: kinematic
reference:
  type: unicycle
  v: 0.05
  omega: 0.2/1.5*sin(t/1.5)
  start: [0, 0, 0]
robots:
- pose: [-0.15, -0.15/sqrt(3), 0]
  place: [-0.15, -0.15/sqrt(3)]
  gains: {c_x: 0.08513529631611302, c_y: 0.5662038567563266, c_theta: 0.4922668040126527}
- pose: [0.15, -0.15/sqrt(3), 0]
  place: [0.15, -0.15/sqrt(3)]
  gains: {c_x: 0.10799239575356719, c_y: 0.49938090854681033, c_theta: 0.03440173608961192}
- pose: [0, 0.3/sqrt(3), 0]
  place: [0, 0.3/sqrt(3)]
  gains: {c_x: 0.07900670932401233, c_y: 0.2607139782973836, c_theta: 0.02274760692396384}
graph:
  edges:
  - between: [1, 2]
    ct_x: 0.17105841752394782
    ct_y: 0.41120497868714717
    ct_theta: 1.8878405523600061
  - between: [2, 3]
    ct_x: 7.119066727331083
    ct_y: 0.39426963501910783
    ct_theta: 1.3574657069756124
perturbations:
- time: 17.25
  robot: 1
  displacement: [0.225, 0.39]
