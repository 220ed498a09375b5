"""The Python entry point: ``membrane_nb.run(scene, **overrides)``."""

from __future__ import annotations

import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import xarray as xr

from .io import to_dataset
from .params import Scene, SceneError
from .progress import bar
from .restart import Plan, discard, execute
from .scene import DEFAULT_SCENE, load_scene, require_observables


def run(
    scene: str | Path | Mapping | Scene = DEFAULT_SCENE,
    overrides: Mapping[str, Any] | None = None,
    *,
    progress: bool = False,
    include_timing: bool = True,
    checkpoint: str | Path | None = None,
    checkpoint_every: float | str | None = None,
    continue_from: str | Path | None = None,
    **params: Any,
) -> xr.Dataset:
    """Run a scene and return its labelled dataset.

    Parameters
    ----------
    scene : str, path, mapping or Scene
        Built-in scene name, YAML file, parsed mapping or a validated
        :class:`~membrane_nb.params.Scene` (default ``"demo"``).
    overrides : mapping, optional
        Dotted keys, ``{"model.c0": 7, "run.dt": 0.05}``.
    progress : bool
        Show a tqdm progress bar.
    include_timing : bool
        Put wall time and throughput into the attributes.
    checkpoint : path, optional
        A check-point file (``.npz``). If it exists, the run resumes from it (one line on
        standard error says from when); it is written every ``checkpoint_every`` seconds of
        wall time and before SIGINT (Ctrl-C), SIGTERM or SIGHUP end the run, and removed when
        the run completes (the returned dataset then holds everything). A check-point of
        another scene, package version or state layout raises
        :class:`~membrane_nb.checkpoint.CheckpointError`.
    checkpoint_every : float or "auto", optional
        Seconds between check-points; with ``checkpoint`` the default ``"auto"`` is 300 s, or
        longer when one save takes more than 1 % of that.
    continue_from : path, optional
        A run file recorded with ``observe.final_state: true``: the run starts from its final
        state and its observations are copied, so the result equals a run of ``scene`` from
        t = 0, bit for bit. ``scene`` must equal the stored scene except for a later
        ``run.t_end`` (and observations after the stored run's end).
    **params
        Bare keys as shorthand for overrides, e.g. ``N=32, dt=0.05``.

    Returns
    -------
    xarray.Dataset
        Variables as declared in ``membrane_nb.observables.VARIABLES``.

    Examples
    --------
    A short run of the built-in demo scene on a small lattice. The demo observes the row
    velocities at t = 100 and 500, so a shorter ``t_end`` needs observation times within it:

    >>> import membrane_nb
    >>> ds = membrane_nb.run("demo", {"observe.row_velocity.times": [5, 10]}, N=16, t_end=10, realizations=2)
    >>> ds.order_parameter.dims
    ('realization', 't_order_parameter')
    >>> ds.sizes["realization"], ds.sizes["row"]
    (2, 16)
    >>> ds.t_row_velocity.values.tolist()
    [5.0, 10.0]

    A scene can also be a mapping; the keys it leaves out take their defaults:

    >>> scene = {
    ...     "model": {"N": 8, "drive": "pm"},
    ...     "run": {"t_end": 2, "realizations": 3},
    ...     "observe": {"order_parameter": {"every": 1}},
    ... }
    >>> ds = membrane_nb.run(scene, include_timing=False)
    >>> ds.order_parameter.shape  # realizations x observation times t = 0, 1, 2
    (3, 3)
    """
    merged = dict(overrides or {})
    both = sorted(set(merged) & set(params))
    if both:
        raise SceneError(f"{both[0]}: set twice (in overrides and as a keyword); set it once")
    merged.update(params)
    sc = require_observables(load_scene(scene, merged))
    if checkpoint is not None and checkpoint_every is None:
        checkpoint_every = "auto"
    with bar(sc.name, enabled=progress) as report:
        plan = Plan(
            checkpoint=checkpoint,
            checkpoint_every=checkpoint_every,
            continue_from=continue_from,
            continue_flag="continue_from",
            progress=report,
            say=lambda line: print(line, file=sys.stderr),
            # inside the run's signal handling: Ctrl-C while the dataset is built keeps a check-point
            finish=lambda result: to_dataset(result, include_timing=include_timing),
        )
        ds = execute(sc, plan)
    if checkpoint is not None:
        discard(checkpoint)
    return ds
