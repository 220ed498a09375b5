# Fig. 3a-b, constant stiffness kappa = 0.5: tractions of layers 18 and 19 at t = 300 (LDM).
model:
  N: 128
  a0: 1.0
  c0: 10.0
  F0: 1.0
  sigma: 0.2
  drive: ldm
  kappa: 0.5
  epsilon: 0.0
  delta: 0.025
  far_edge: free
run:
  t_end: 300
  dt: 0.1
  integrator: euler
  precision: float64
  realizations: 64
  seed: 2012
observe:
  traction: {layers: [18, 19], times: [300]}
  row_velocity: {times: [300]}
