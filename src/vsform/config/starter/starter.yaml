# A vsform scenario: four robots keep a square while its centre drives a wavy path.
# Check it:  vsform check THIS_FILE        Run it:  vsform run THIS_FILE --out runs/first
# Every key, its type, unit and default: docs/scenario.md. Numbers may be written as constant
# expressions ("pi/3"); places and the centre's motion may be expressions in t (seconds).
name: starter
description: four robots on a ring graph keep a 2 m square (kinematic law (16))
seed: 0                  # seed of every random choice (e.g. graph.topology: random_geometric)
duration: 40             # simulated time [s]
output_step: 0.1         # output grid [s]
law: kinematic           # kinematic (16) | dynamic (36)
# controller: {type: KEY, parameters: {}}   # a law of your own instead of (16)/(36): docs/extending.md
tracking_only: false     # true: every coupling gain 0 (robots only track their own places)

reference:               # the virtual centre; type unicycle (v, omega) or path (x(t), y(t))
  type: unicycle
  v: 1.0                 # forward speed v_vc(t) [m/s]; must keep the robots' speeds nonzero
  omega: "0.1 + 0.3*sin(0.4*t)"   # turn rate omega_vc(t) [rad/s]; a straight line (omega = 0) is not PE
  start: [0, 0, 0]       # x, y [m], heading [rad] at t = 0

defaults:                # what every robot takes unless it says otherwise
  gains: {c_x: 1.5, c_y: 15, c_theta: 1.5, c_vx: 4.0, c_vv: 4.0, c_omega: 4.0}   # c_y large: turns are slow
  mass: 1.0              # [kg], dynamic law only
  inertia: 1.0           # [kg m^2], dynamic law only

robots:                  # pose: initial (x [m], y [m], theta [rad]); place: (p_x, p_y) in the centre's frame [m]
  - {name: a, pose: [1.5, 1.2, 0.3], place: [1, 1]}
  - {name: b, pose: [-1.4, 0.6, -0.2], place: [-1, 1]}
  - {name: c, pose: [-0.7, -1.6, "pi/6"], place: [-1, -1]}
  - {name: d, pose: [0.9, -0.8, 0], place: [1, -1], gains: {c_x: 1.5}}   # own gains override defaults

graph:                   # who talks to whom, and how strongly
  topology: ring         # none | path | ring | complete | star | grid | random_geometric
  coupling: {ct_x: 1.0, ct_y: 8.0, ct_theta: 0.5}   # every edge's coupling gains
  edges:                 # extra edges, or the topology's edges with their own gains
    - {between: [a, c], ct_x: 0.5, ct_y: 4.0, ct_theta: 0.2}

perturbations:           # a robot's pose jumps at a time (robot by number or name)
  - {time: 20, robot: b, displacement: [0.8, -0.5], heading: 0.3}

integrator: {method: LSODA, rtol: 1.0e-9, atol: 1.0e-9}
