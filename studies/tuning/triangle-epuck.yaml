# The paper's Section-4 triangle (Figures 4-7) scaled to an e-puck's arena and speeds, the way the paper
# itself scales it for Section 5: lengths x 0.3/20 = 0.015 (a triangle of side 0.3 m; the push (15, 26) m
# becomes (0.225, 0.39) m) and speeds x 0.01 (the virtual centre at 0.05 m/s), so times x 1.5 and the
# gains with a unit of 1/s (c^x, c^theta, c~^x, c~^theta) / 1.5; c^y, c~^y have no unit and are kept.
# With these numbers the ideal closed loop is the paper's, to scale. Table 1's gains below.
# The robots start in formation (the tuning is about the push): the paper pushes at t = 200 s, when the
# centre's heading 0.2 (1 - cos t) has the phase it has at t = 11.5 s; scaled, the push is at 17.25 s.
name: triangle-epuck
description: "Section 4's triangle and push at e-puck scale (x0.015 in length, x1.5 in time), Table 1 gains scaled"
duration: 120          # [s] (paper: 80 s, of which 68.5 s after the push)
output_step: 0.05      # [s]
law: kinematic
reference:             # Eq. (44) scaled: v = 5 x 0.01 m/s, omega(t) = 0.2/1.5 sin(t/1.5)
  type: unicycle
  v: 0.05
  omega: "0.2/1.5*sin(t/1.5)"
  start: [0, 0, 0]
robots:                # in formation at t = 0 (the desired poses); gains: Table 1, the 1/s ones / 1.5
  - pose: [-0.15, "-0.15/sqrt(3)", 0]
    place: [-0.15, "-0.15/sqrt(3)"]
    gains: {c_x: 4, c_y: 4, c_theta: "0.1/1.5"}
  - pose: [0.15, "-0.15/sqrt(3)", 0]
    place: [0.15, "-0.15/sqrt(3)"]
    gains: {c_x: 4, c_y: 1.5, c_theta: "0.3/1.5"}
  - pose: [0, "0.3/sqrt(3)", 0]
    place: [0, "0.3/sqrt(3)"]
    gains: {c_x: "2/1.5", c_y: 3, c_theta: "0.5/1.5"}
graph:                 # Figure 3(a): path 1-2-3; Table 1 couplings, the 1/s ones / 1.5
  edges:
    - {between: [1, 2], ct_x: "19/1.5", ct_y: 15, ct_theta: 2}
    - {between: [2, 3], ct_x: 18, ct_y: 15, ct_theta: 2}
perturbations:         # the paper's push of robot 1, scaled
  - {time: 17.25, robot: 1, displacement: [0.225, 0.39]}
