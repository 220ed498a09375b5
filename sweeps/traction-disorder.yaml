# Fig. 3/4 question as a sweep: traction statistics of layers 18, 19 at t = 300 against the
# stiffness range and the bond-length disorder (LDM, N = 128, 16 realizations per point).
scene: fig3-heterogeneous
set:
  run.realizations: 16
grid:
  kappa: [[0.5, 0.5], [0.25, 0.75], [0.0, 1.0]]
  epsilon: [0.0, 0.15, 0.45]
