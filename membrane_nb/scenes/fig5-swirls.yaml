# Fig. 5, pre-strained sheet (delta = 0.45): velocity correlations along Y and the bond diagonals at t = 500, 1000.
model:
  N: 128
  a0: 1.0
  c0: 10.0
  F0: 1.0
  sigma: 0.2
  drive: ldm
  kappa: [0.25, 0.75]
  epsilon: 0.0
  delta: 0.45
  far_edge: free
run:
  t_end: 1000
  dt: 0.1
  integrator: euler
  precision: float64
  realizations: 16
  seed: 2012
observe:
  velocity_correlation: {rows: [40, 95], times: [500, 1000], max_lag: 32}
  snapshot: {times: [1000]}
