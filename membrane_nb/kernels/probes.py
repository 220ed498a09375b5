"""Probe kernels for the benchmarks: the cost of the operations that bound a bond update.

Not used by any simulation. ``membrane_nb.bench`` times them next to the step kernels so that a
throughput number comes with the machine's own bound measured in the same run.
"""

from __future__ import annotations

import numpy as np

from ._jit import jit


@jit
def sqrt_divide(x, y, one, reps):
    """y[i] = one / sqrt(x[i]), ``reps`` times over a 1-D array (IEEE sqrt and divide).

    One bond update needs one square root and one division; this loop has nothing else, so its
    time per element is the bound that the divider puts on a bond loop of x's dtype (``one`` is
    1 in that dtype, so that float32 stays float32).
    """
    for _ in range(reps):
        for i in range(x.shape[0]):
            y[i] = one / np.sqrt(x[i])
