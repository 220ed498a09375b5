"""The Python entry point: ``membrane_nb.run(scene, **overrides)``."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import xarray as xr

from .engine import Ensemble
from .io import to_dataset
from .scene import DEFAULT_SCENE, load_scene


def run(
    scene: str | Path | Mapping = DEFAULT_SCENE,
    overrides: Mapping[str, Any] | None = None,
    *,
    progress: bool = False,
    include_timing: bool = True,
    **params: Any,
) -> xr.Dataset:
    """Run a scene and return its labelled dataset.

    Parameters
    ----------
    scene : str, path or mapping
        Built-in scene name, YAML file or parsed mapping (default ``"demo"``).
    overrides : mapping, optional
        Dotted keys, ``{"model.c0": 7, "run.dt": 0.05}``.
    progress : bool
        Show a tqdm progress bar.
    include_timing : bool
        Put wall time and throughput into the attributes.
    **params
        Bare keys as shorthand for overrides, e.g. ``N=32, dt=0.05``.

    Returns
    -------
    xarray.Dataset
        Variables as declared in ``membrane_nb.observables.VARIABLES``.

    Examples
    --------
    >>> ds = membrane_nb.run("demo", N=16, t_end=10, realizations=2)  # doctest: +SKIP
    >>> ds.Phi.mean("realization")  # doctest: +SKIP
    """
    merged = dict(overrides or {})
    merged.update(params)
    sc = load_scene(scene, merged)
    return to_dataset(Ensemble(sc).run(progress=progress), include_timing=include_timing)
