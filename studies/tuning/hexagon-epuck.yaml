# Six e-pucks keep a hexagon that breathes and turns -- circumradius 0.2 + 0.05 sin(pi t / 30) m, turning
# at 0.02 rad/s in the virtual centre's frame -- while the centre drives a circle of radius 0.8 m at
# 0.05 m/s; each robot talks to its two neighbours (ring graph). At t = 30 s robot h1 is pushed by
# (0.15, 0.26) m, the paper's push (15, 26) m x 0.01. Gains: the paper's e-puck gains, Table 3 (Section 5).
# The desired speeds stay in 0.029..0.071 m/s and the desired turn rates in 0.030..0.076 rad/s (> 0:
# persistently exciting); the desired motion alone needs at most 3.5 of the e-puck's 6.28 rad/s per wheel.
name: hexagon-epuck
description: "breathing, turning hexagon of 6 e-pucks on a ring graph around a circle; Table 3 gains; push at 30 s"
duration: 120          # [s]
output_step: 0.05      # [s]
law: kinematic
reference: {type: unicycle, v: 0.05, omega: 0.0625, start: [0, 0, 0]}
defaults:
  gains: {c_x: 1, c_y: 30, c_theta: 0.5}       # Table 3 [1/s, -, 1/s]
robots:                # in formation at t = 0: the desired poses (headings from Eq. (13))
  - {name: h1, pose: [0.2, 0.0, 0.2902805025072313],
     place: ["(0.2 + 0.05*sin(pi*t/30))*cos(0.02*t)", "(0.2 + 0.05*sin(pi*t/30))*sin(0.02*t)"]}
  - {name: h2, pose: [0.1, 0.17320508075688773, 0.3219455960534041],
     place: ["(0.2 + 0.05*sin(pi*t/30))*cos(0.02*t + pi/3)", "(0.2 + 0.05*sin(pi*t/30))*sin(0.02*t + pi/3)"]}
  - {name: h3, pose: [-0.1, 0.17320508075688776, -0.11180770564024743],
     place: ["(0.2 + 0.05*sin(pi*t/30))*cos(0.02*t + 2*pi/3)", "(0.2 + 0.05*sin(pi*t/30))*sin(0.02*t + 2*pi/3)"]}
  - {name: h4, pose: [-0.2, 0.0, -0.35314764635476575],
     place: ["(0.2 + 0.05*sin(pi*t/30))*cos(0.02*t + pi)", "(0.2 + 0.05*sin(pi*t/30))*sin(0.02*t + pi)"]}
  - {name: h5, pose: [-0.1, -0.17320508075688773, -0.20440502149360737],
     place: ["(0.2 + 0.05*sin(pi*t/30))*cos(0.02*t + 4*pi/3)", "(0.2 + 0.05*sin(pi*t/30))*sin(0.02*t + 4*pi/3)"]}
  - {name: h6, pose: [0.1, -0.17320508075688776, 0.055475009152043654],
     place: ["(0.2 + 0.05*sin(pi*t/30))*cos(0.02*t + 5*pi/3)", "(0.2 + 0.05*sin(pi*t/30))*sin(0.02*t + 5*pi/3)"]}
graph:
  topology: ring       # h1-h2-h3-h4-h5-h6-h1
  coupling: {ct_x: 2.5, ct_y: 30, ct_theta: 0.1}   # Table 3
perturbations:
  - {time: 30, robot: h1, displacement: [0.15, 0.26]}
