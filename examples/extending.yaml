# A law, a plant, a reference and a metric of your own (docs/extending.md), defined and registered in
# examples/extending.py. Run it with:
#   vsform --import examples/extending.py check examples/extending.yaml
#   vsform --import examples/extending.py run examples/extending.yaml
name: extending
description: vd-cos law (16 with v_d cos(thetae) feed-forward, turn rate clipped) on unicycles with actuator lag,
  behind a lemniscate virtual centre; the peak speed as a run metric
duration: 60
output_step: 0.1
law: kinematic
controller: {type: vd-cos, parameters: {omega_max: 2.0}}
plant: {type: actuator-lag, parameters: {tau_v: 0.2, tau_omega: 0.1}}
reference: {type: lemniscate, parameters: {a: 20.0, w: 0.05}}
metrics: [peak-speed]
defaults:
  gains: {c_x: 1.0, c_y: 2.0, c_theta: 1.5}
robots:
  - {place: [0, 0], pose: [-1, 0.5, 0.3]}
  - {place: [-1, 1], pose: [-2, 2, 0]}
  - {place: [-1, -1], pose: [-1.5, -1, -0.2]}
graph:
  topology: ring
  coupling: {ct_x: 1.0, ct_y: 1.0, ct_theta: 1.0}
