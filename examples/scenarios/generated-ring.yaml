# Feature: a generated formation -- N robots written in a few lines instead of N entries under robots:.
# formation: places them on a layout (circle, grid or random), starts each at its desired pose at t = 0
# plus a seeded normal offset, and may name the graph over the places (ring, grid, geometric); every robot
# takes defaults (gains, mass, inertia, velocity) and is named r1, r2, ... Here 60 robots on a circle of
# radius 2 m, each coupled to its two neighbours. The same file at swarm scale:
#   vsform check examples/scenarios/generated-ring.yaml --set formation.robots=100000
# (a few seconds and a few hundred MB: benchmarks/bench_check.py measures N = 1e3 ... 1e6).
name: example-generated-ring
seed: 4                          # seed of the offsets below (formation.seed overrides it)
duration: 30                     # [s]
output_step: 0.1                 # [s]
reference: {type: unicycle, v: 1.0, omega: "0.2*sin(t)"}
defaults:
  gains: {c_x: 1.5, c_y: 3, c_theta: 2}
formation:
  robots: 60                     # N
  layout: circle                 # robot 1 on the centre's x axis, then counter-clockwise
  radius: 2.0                    # [m] (default: N * spacing / (2 pi))
  topology: ring                 # robot k joined to k - 1 and k + 1 (and robot N to robot 1)
  offset: [0.1, 0.1, 0.05]       # std. dev. of the initial pose errors (x, y, theta) [m, m, rad]
graph:
  coupling: {ct_x: 1, ct_y: 2, ct_theta: 0.5}
