# Gains tuned by vsform 0.1.0 (`vsform tune studies/tuning/tune-hexagon.yaml`), tuning 'hexagon-epuck' (fingerprint 145898536803d68b).
# Base scenario: studies/tuning/hexagon-epuck.yaml.
# Free gains: c_x[all] in [0.01, 20] (log); c_y[all] in [0.05, 100] (log); c_theta[all] in [0.01, 10] (log); ct_x[all] in [0.01, 40] (log); ct_y[all] in [0.05, 100] (log); ct_theta[all] in [0.01, 10] (log).
# Objective (mean over 2 case(s): push-h1, push-h4): 1 x recovery_time (after 30.0, fraction 0.05).
# Constraints: Theorem 3.1 (hard: never simulated when violated); wheels of profile 'epuck' saturated at most 0 % of the time.
# Search: optuna 5.1.0 CmaEsSampler, seed 0, 481 trials in batches of 16, 227.4 s of evaluation; fixed-step RK4, step 0.01 s.
# Best: trial 473: objective 17.75, wheels saturated 0 % of the time (peak 0.995228 x the limit), min distance 0.00435636 m, feasible.
# Base gains: objective 29.85, wheels saturated 0.416 % of the time (peak 19.8286 x the limit), min distance 0.0147001 m, infeasible.
# Every gain not listed as free is the base scenario's.
name: hexagon-epuck
description: breathing, turning hexagon of 6 e-pucks on a ring graph around a circle;
  Table 3 gains; push at 30 s
duration: 120
output_step: 0.05
law: kinematic
reference:
  type: unicycle
  v: 0.05
  omega: 0.0625
  start: [0, 0, 0]
defaults:
  gains: {c_x: 1, c_y: 30, c_theta: 0.5}
robots:
- name: h1
  pose: [0.2, 0.0, 0.2902805025072313]
  place: [(0.2 + 0.05*sin(pi*t/30))*cos(0.02*t), (0.2 + 0.05*sin(pi*t/30))*sin(0.02*t)]
  gains: {c_x: 0.19254187216284877, c_y: 8.273352063686938, c_theta: 2.8598043436114557}
- name: h2
  pose: [0.1, 0.17320508075688773, 0.3219455960534041]
  place: [(0.2 + 0.05*sin(pi*t/30))*cos(0.02*t + pi/3), (0.2 + 0.05*sin(pi*t/30))*sin(0.02*t
      + pi/3)]
  gains: {c_x: 0.19254187216284877, c_y: 8.273352063686938, c_theta: 2.8598043436114557}
- name: h3
  pose: [-0.1, 0.17320508075688776, -0.11180770564024743]
  place: [(0.2 + 0.05*sin(pi*t/30))*cos(0.02*t + 2*pi/3), (0.2 + 0.05*sin(pi*t/30))*sin(0.02*t
      + 2*pi/3)]
  gains: {c_x: 0.19254187216284877, c_y: 8.273352063686938, c_theta: 2.8598043436114557}
- name: h4
  pose: [-0.2, 0.0, -0.35314764635476575]
  place: [(0.2 + 0.05*sin(pi*t/30))*cos(0.02*t + pi), (0.2 + 0.05*sin(pi*t/30))*sin(0.02*t
      + pi)]
  gains: {c_x: 0.19254187216284877, c_y: 8.273352063686938, c_theta: 2.8598043436114557}
- name: h5
  pose: [-0.1, -0.17320508075688773, -0.20440502149360737]
  place: [(0.2 + 0.05*sin(pi*t/30))*cos(0.02*t + 4*pi/3), (0.2 + 0.05*sin(pi*t/30))*sin(0.02*t
      + 4*pi/3)]
  gains: {c_x: 0.19254187216284877, c_y: 8.273352063686938, c_theta: 2.8598043436114557}
- name: h6
  pose: [0.1, -0.17320508075688776, 0.055475009152043654]
  place: [(0.2 + 0.05*sin(pi*t/30))*cos(0.02*t + 5*pi/3), (0.2 + 0.05*sin(pi*t/30))*sin(0.02*t
      + 5*pi/3)]
  gains: {c_x: 0.19254187216284877, c_y: 8.273352063686938, c_theta: 2.8598043436114557}
graph:
  topology: ring
  coupling: {ct_x: 2.5, ct_y: 30, ct_theta: 0.1}
  edges:
  - between: [1, 2]
    ct_x: 0.02646980276520448
    ct_y: 0.8568702167329039
    ct_theta: 1.8703588900262367
  - between: [1, 6]
    ct_x: 0.02646980276520448
    ct_y: 0.8568702167329039
    ct_theta: 1.8703588900262367
  - between: [2, 3]
    ct_x: 0.02646980276520448
    ct_y: 0.8568702167329039
    ct_theta: 1.8703588900262367
  - between: [3, 4]
    ct_x: 0.02646980276520448
    ct_y: 0.8568702167329039
    ct_theta: 1.8703588900262367
  - between: [4, 5]
    ct_x: 0.02646980276520448
    ct_y: 0.8568702167329039
    ct_theta: 1.8703588900262367
  - between: [5, 6]
    ct_x: 0.02646980276520448
    ct_y: 0.8568702167329039
    ct_theta: 1.8703588900262367
perturbations:
- time: 30
  robot: h1
  displacement: [0.15, 0.26]
