# Feature: the barrier-certificate safety filter (docs/safety.md): a triangle drives a circle past a disc
# and a square, inside an arena. `vsform run examples/scenarios/safety.yaml` writes summary.json with the
# least distances, the violations and how often (and how much) the filter changed the law's commands.
name: safety-example
description: A triangle passes a disc and a square inside an arena; the filter keeps the robots apart and off them.
duration: 40
output_step: 0.05
sample_period: 0.05            # the law and the filter run every 50 ms (without it: safety.control_period)
reference: {v: 0.6, omega: 0.15, start: [-4, 0, 0]}   # a circle of radius 4 m about (-4, 4)
defaults:
  gains: {c_x: 1.2, c_y: 8, c_theta: 2.5}
graph: {topology: complete}
robots:
  - {name: a, pose: [-4.8, -0.6, 0], place: [-0.8, -0.6]}
  - {name: b, pose: [-4.8, 0.6, 0], place: [-0.8, 0.6]}
  - {name: c, pose: [-3.4, 0.0, 0], place: [0.6, 0.0]}
safety:
  distance: 0.4                # least distance between two robot centres [m]
  projection: 0.1              # the point ahead of each robot the barriers act on [m]; costs 2 x 0.1 m of room
  gain: 2.0                    # gamma of dh/dt >= -gamma h: how fast a robot may approach a limit [1/s]
  class_k: linear              # or cubic (gamma h^3, the Robotarium's)
  max_speed: 1.5               # |v| of the filtered command [m/s]
  max_turn_rate: 4.0           # |omega| [rad/s]
  clearance: 0.2               # centre to obstacle or wall [m] (default distance / 2)
  mode: centralized            # or decentralized: each robot its own programme, with the robots it senses
  solver: daqp                 # qpsolvers' DAQP (the [safety] extra); quadprog, osqp, clarabel, piqp also work
obstacles:                     # static; circles and convex polygons (either way round)
  - {centre: [-1.91, 0.95], radius: 0.4}
  - {vertices: [[-4.3, 6.4], [-3.7, 6.4], [-3.7, 7.0], [-4.3, 7.0]]}
arena: {x: [-9.5, 1.5], y: [-1.5, 9.5]}  # a rectangle the robots stay inside
