# A hexagon on a ring (radius 10 m, ring graph) on the paper's virtual centre (44), as the second base of
# the safety study: robot 1 is thrown across the formation at t = 5 s, (-24, 6) m, and drives back
# through its neighbours' paths; the law runs every 10 ms (sampled-data loop).
name: safety-hexagon
duration: 30           # [s]
output_step: 0.05      # [s]
sample_period: 0.01    # [s]
law: kinematic
reference: {type: unicycle, v: 5, omega: "0.2*sin(t)", start: [0, 0, 0]}
defaults:
  gains: {c_x: 2, c_y: 2, c_theta: 0.5}
robots:                # at their desired poses at t = 0 (heading 0: omega_vc(0) = 0)
  - {pose: [10, 0, 0], place: [10, 0]}
  - {pose: ["10*cos(1*pi/3)", "10*sin(1*pi/3)", 0], place: ["10*cos(1*pi/3)", "10*sin(1*pi/3)"]}
  - {pose: ["10*cos(2*pi/3)", "10*sin(2*pi/3)", 0], place: ["10*cos(2*pi/3)", "10*sin(2*pi/3)"]}
  - {pose: ["10*cos(3*pi/3)", "10*sin(3*pi/3)", 0], place: ["10*cos(3*pi/3)", "10*sin(3*pi/3)"]}
  - {pose: ["10*cos(4*pi/3)", "10*sin(4*pi/3)", 0], place: ["10*cos(4*pi/3)", "10*sin(4*pi/3)"]}
  - {pose: ["10*cos(5*pi/3)", "10*sin(5*pi/3)", 0], place: ["10*cos(5*pi/3)", "10*sin(5*pi/3)"]}
graph:
  topology: ring
  coupling: {ct_x: 10, ct_y: 8, ct_theta: 1}
perturbations:
  - {time: 5, robot: 1, displacement: [-24, 6]}
