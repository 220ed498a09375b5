# Default scene: a small leader-driven membrane (N = 64, 8 realizations, t = 500), Phi(t) and row velocities.
model:
  N: 64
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
  t_end: 500
  dt: 0.1
  integrator: euler
  precision: float64
  realizations: 8
  seed: 2012
observe:
  row_velocity: {times: [100, 500]}
  order_parameter: {every: 5}
