"""Probe kernels for the benchmarks: the cost of the operations that bound a bond update.

Not used by any simulation. ``membrane_nb.bench`` times them next to the step kernels so that a
throughput number comes with the machine's own bound measured in the same run.
"""

from __future__ import annotations

import numpy as np

from ._jit import jit


@jit
def sqrt_divide(x, y, reps):
    """y[i] = 1 / sqrt(x[i]), ``reps`` times over a 1-D float64 array (IEEE sqrt and divide).

    One bond update needs one square root and one division; this loop has nothing else, so its
    time per element is the bound that the divider puts on a float64 bond loop.
    """
    for _ in range(reps):
        for i in range(x.shape[0]):
            y[i] = 1.0 / np.sqrt(x[i])
