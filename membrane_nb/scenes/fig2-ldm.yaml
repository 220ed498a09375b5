# Fig. 2, leader driven model: row velocities at t = 100 and 1000, phi_n(t) kymograph, Phi(t).
model:
  N: 128
  a0: 1.0
  c0: 10.0
  F0: 1.0
  sigma: 0.2
  drive: ldm
  kappa: [0.25, 0.75]
  epsilon: 0.0
  delta: 0.025
  far_edge: free
run:
  t_end: 1000
  dt: 0.1
  integrator: euler
  precision: float64
  realizations: 16
  seed: 2012
observe:
  row_velocity: {times: [100, 1000]}
  order_parameter: {every: 10}
