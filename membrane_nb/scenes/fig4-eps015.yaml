# Fig. 4a-b, kappa = 1 with bond-length disorder epsilon = 0.15: tractions of layers 18, 19 at t = 300.
model:
  N: 128
  a0: 1.0
  c0: 10.0
  F0: 1.0
  sigma: 0.2
  drive: ldm
  kappa: 1.0
  epsilon: 0.15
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
