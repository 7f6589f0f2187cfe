# The paper's Section-4 case (kinematic law (16), Table 1 gains, path graph 1-2-3, virtual centre (44),
# the printed initial poses: the robots cross the formation at up to hundreds of m/s in the first
# second) as the first base of the safety study (studies/safety/run.py adds the filter and the network);
# 30 s, the law every 10 ms (sampled-data loop), no perturbation.
name: safety-triangle
duration: 30           # [s]
output_step: 0.05      # [s]
sample_period: 0.01    # [s]
law: kinematic
reference:             # Eq. (44): the virtual centre is a unicycle
  type: unicycle
  v: 5                 # [m/s]
  omega: "0.2*sin(t)"  # [rad/s]
  start: [0, 0, 0]
robots:                # initial poses as printed; headings restored (pi/3, pi, pi/2)
  - pose: [23.56, 4.01, "pi/3"]
    place: [-10, "-10*sqrt(3)/3"]          # Figure 4: equilateral triangle of side 20 m
    gains: {c_x: 6, c_y: 4, c_theta: 0.1}  # Table 1
  - pose: [5, 1.23, "pi"]
    place: [10, "-10*sqrt(3)/3"]
    gains: {c_x: 6, c_y: 1.5, c_theta: 0.3}
  - pose: [12, 15.55, "pi/2"]
    place: [0, "20*sqrt(3)/3"]
    gains: {c_x: 2, c_y: 3, c_theta: 0.5}
graph:                 # Table 1 couplings; none between robots 1 and 3
  edges:
    - {between: [1, 2], ct_x: 19, ct_y: 15, ct_theta: 3}
    - {between: [2, 3], ct_x: 27, ct_y: 15, ct_theta: 3}
