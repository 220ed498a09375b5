# A 2 x 2 x 2 x 2 sweep on a small lattice: on 2 cores 33-43 s cold (mostly Numba compilation), 5 s warm.
scene: fig3-heterogeneous
set:
  model.N: 24
  model.drive: pm
  run.t_end: 50
  run.realizations: 4
  observe.traction.layers: [4, 5]
  observe.traction.times: [50]
  observe.row_velocity.times: [50]
  observe.order_parameter.every: 10
grid:
  xi: [2.0, 5.0]
  sigma: [0.1, 0.2]
  kappa: [[0.5, 0.5], [0.25, 0.75]]
  epsilon: [0.0, 0.15]
