# Participatory model: ordering against the drive's decay length xi and the noise sigma.
scene: fig2-pm
set:
  run.realizations: 8
grid:
  xi: [2.0, 5.0, 10.0]
  sigma: [0.1, 0.2, 0.4]
