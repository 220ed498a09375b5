# Finite-size scaling of the LDM order parameter: N in the grid makes sweep.nc a tree, one group per N,
# with Phi(t) collected over N in the root. On 2 cores: about 7 s.
#   .venv/bin/membrane-nb sweep sweeps/finite-size.yaml -o finite-size
#   .venv/bin/python docs/examples/finite_size.py finite-size/sweep.nc
scene: fig2-ldm
set:
  run.t_end: 300
  run.realizations: 4
  observe.row_velocity.times: [300]
grid:
  N: [32, 48, 64, 96, 128]
