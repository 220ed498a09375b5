"""Kernel benchmarks for airspeed velocity: the step kernels on every path of docs/performance.md.

    asv continuous HEAD~1 HEAD        # both commits side by side, flags a change beyond 10 %
    asv run --quick --python=same     # this checkout only, once each (a smoke test of the suite)

Each ``time_steps`` call advances the bench scene (``membrane_nb.bench.bench_scene``: LDM, random
kappa in [0.25, 0.75], sigma = 0.2, dt = 0.05) with one path changed by a fixed number of steps,
about 2e7 bond-updates, on one thread, R = 2: the workload of ``membrane-nb bench``'s path table.
Compilation is excluded (``setup`` steps twice first). Only long-standing public functions are
used (``bench_scene``, ``compile_cost``, ``init_state``, ``advance``), so the suite runs against older
commits too.
"""

from __future__ import annotations

import numba

from membrane_nb.bench import bench_scene, compile_cost
from membrane_nb.dynamics import advance
from membrane_nb.state import init_state

# path name -> the bench_scene arguments that make it (docs/performance.md, "Every path")
PATHS = {
    "ldm": {},
    "epsilon": {"epsilon": 0.3},
    "pm": {"drive": "pm"},
    "heun": {"integrator": "heun"},
    "n32": {"N": 32},
    "n512": {"N": 512},
}
WORK = 2e7  # bond-updates per timed call
R = 2


class KernelPaths:
    """Seconds per call of ``advance`` for about 2e7 bond-updates; lower is better."""

    params = (list(PATHS), ["float64", "float32"])
    param_names = ["path", "precision"]
    number = 1
    repeat = (3, 10, 20.0)
    warmup_time = 0.0
    timeout = 300

    def setup(self, path, precision):
        numba.set_num_threads(1)
        self.state = init_state(bench_scene(R=R, precision=precision, **PATHS[path]))
        advance(self.state, 2)  # compile (or load from numba's cache) and warm up
        bonds = self.state.lattice.n_bonds * R
        self.steps = max(1, int(WORK / bonds))

    def time_steps(self, path, precision):
        advance(self.state, self.steps)


def track_compile_cold_seconds():
    """Seconds of the first ``advance`` in a fresh process with an empty numba cache (import included)."""
    return compile_cost()["cold"]


track_compile_cold_seconds.unit = "seconds"
track_compile_cold_seconds.timeout = 300
