"""What a run gives before it becomes a dataset: :class:`RunResult`.

Its own module so that :mod:`membrane_nb.io` (the result as an ``xarray.Dataset``) needs nothing of
the engine that computes it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .params import Scene

__all__ = ["RunResult"]


@dataclass
class RunResult:
    """Raw output of a run, before it becomes an ``xarray.Dataset`` (see ``io``).

    Attributes
    ----------
    scene : Scene
    realizations : (R,) int
        Global realization indices.
    data : dict of str to ndarray
        One array per recorded variable, dims as in ``observables.VARIABLES``.
    times : dict of str to (T,) float64
        Observation times [t0] of each recorded observable.
    stats : dict
        Wall, kernel and compilation time and the kernel throughput of the run.
    device : str or None
        The GPU's name with ``run.backend: cuda``, else None.
    """

    scene: Scene
    realizations: np.ndarray
    data: dict[str, np.ndarray]
    times: dict[str, np.ndarray]
    stats: dict = field(default_factory=dict)
    device: str | None = None
