"""Running a sweep: one task per grid point, resumable, serial or on dask.distributed.

Each point is run by :func:`run_point`, which writes ``DIR/point-<key>.nc``
atomically (temporary file, then rename): a point file that exists is
complete, so a driver killed at any moment loses only the points in flight,
and rerunning the same command skips every finished point. Points are
independent and deterministic, so the combined ``sweep.nc`` is the same
whatever the executor, the number of workers or the number of restarts.
"""

from __future__ import annotations

import os
import time
from dataclasses import fields
from pathlib import Path

import numpy as np
import xarray as xr
import yaml

from ..engine import Ensemble
from ..io import open_run, write_netcdf
from ..params import ModelParams, SceneError
from ..scene import load_scene
from .config import SweepConfig
from .grid import Point, points

SWEEP_FILE = "sweep.nc"
# variables that are the same at every point (the bond table) are stored once
_STATIC = ("bond_cell",)
_MODEL_META = {f.name: f.metadata for f in fields(ModelParams)}


def _complete(path: Path, key: str) -> bool:
    if not path.exists():
        return False
    try:
        with xr.open_dataset(path, engine="netcdf4") as ds:
            return ds.attrs.get("point_key") == key
    except (OSError, ValueError):
        return False


def run_point(raw: dict, key: str, out_dir: str) -> dict:
    """Run one grid point and write its dataset to ``out_dir/point-<key>.nc``.

    Idempotent: a point whose complete file already exists is not run again.
    Runs in the driver's process or on a dask worker.

    Returns
    -------
    dict with ``key``, ``wall_seconds`` and ``bond_updates_per_second``
    (NaN where the point was already complete).
    """
    from ..io import to_dataset

    path = Path(out_dir) / f"point-{key}.nc"
    if _complete(path, key):
        return {"key": key, "wall_seconds": float("nan"), "bond_updates_per_second": float("nan")}
    t0 = time.perf_counter()
    result = Ensemble(load_scene(raw)).run()
    ds = to_dataset(result)
    wall = time.perf_counter() - t0
    ds.attrs["point_key"] = key
    ds.attrs["point_wall_seconds"] = wall
    write_netcdf(ds, path, force=True)
    return {"key": key, "wall_seconds": wall, "bond_updates_per_second": result.stats["bond_updates_per_second"]}


def _grid_coords(cfg: SweepConfig) -> tuple[list[str], dict]:
    dims, coords = [], {}
    for key, values in cfg.grid:
        meta = _MODEL_META[key]
        if key == "kappa":
            dims.append("kappa_range")
            coords["kappa_range"] = (
                "kappa_range",
                np.arange(len(values)),
                {"units": "1", "long_name": "index of the stiffness range"},
            )
            for j, name in enumerate(("kappa_min", "kappa_max")):
                coords[name] = (
                    "kappa_range",
                    np.array([v[j] for v in values], dtype=np.float64),
                    {"units": meta["units"], "long_name": f"{name} of the stiffness range"},
                )
        else:
            dims.append(key)
            arr = np.array(values)
            coords[key] = (key, arr, {"units": meta["units"] or "1", "long_name": meta["doc"]})
    return dims, coords


def combine(cfg: SweepConfig, out_dir: str | Path) -> xr.Dataset:
    """Combine the point files of a finished sweep into one labelled dataset.

    The grid axes come first (``kappa`` pairs become ``kappa_range`` with
    coordinates ``kappa_min``/``kappa_max``), then each observable's own dims.
    Per-point wall time and throughput are the ``timing_*`` variables.
    """
    out_dir = Path(out_dir)
    pts = points(cfg)
    dsets = [open_run(out_dir / p.filename) for p in pts]
    first = dsets[0]
    gdims, coords = _grid_coords(cfg)
    shape = cfg.shape
    for name, c in first.coords.items():
        for ds in dsets[1:]:
            if not np.array_equal(ds[name].values, c.values):
                raise ValueError(f"coordinate {name} differs between grid points")
        coords[name] = c
    data_vars = {}
    for name, var in first.data_vars.items():
        if name in _STATIC:
            data_vars[name] = var
            continue
        arr = np.stack([ds[name].values for ds in dsets]).reshape(shape + var.shape)
        data_vars[name] = (tuple(gdims) + var.dims, arr, dict(var.attrs))
    data_vars["point_key"] = (
        tuple(gdims),
        np.array([p.key for p in pts]).reshape(shape),
        {"units": "1", "long_name": "file point-<key>.nc of the grid point"},
    )
    wall = np.array([ds.attrs["point_wall_seconds"] for ds in dsets]).reshape(shape)
    rate = np.array([ds.attrs["stats_bond_updates_per_second"] for ds in dsets]).reshape(shape)
    data_vars["timing_wall_seconds"] = (tuple(gdims), wall, {"units": "s", "long_name": "wall time of the point"})
    data_vars["timing_bond_updates_per_second"] = (
        tuple(gdims),
        rate,
        {"units": "1/s", "long_name": "kernel throughput of the point"},
    )
    ds = xr.Dataset(data_vars, coords=coords)
    keep = (
        "membrane_nb_version",
        "numba_version",
        "numpy_version",
        "xarray_version",
        "python_version",
        "seed",
        "drive",
        "integrator",
        "precision",
        "dt",
        "velocity_definition",
        "units_note",
        "noise_tails",
        "cvv_note",
        "phi_zero_below",
    )
    ds.attrs.update({k: first.attrs[k] for k in keep if k in first.attrs})
    ds.attrs.update(
        title=f"membrane_nb sweep {cfg.name}",
        sweep_name=cfg.name,
        sweep_yaml=cfg.text,
        base_scene_yaml=yaml.safe_dump(cfg.base, sort_keys=False, default_flow_style=None),
        grid_dims=" ".join(gdims),
        common_random_numbers="realization r uses the same random numbers at every grid point",
    )
    return ds


def _clean_partials(out_dir: Path) -> None:
    for tmp in out_dir.glob(".point-*.part"):
        tmp.unlink(missing_ok=True)


def _executor_env(workers: int) -> dict:
    cores = os.cpu_count() or 1
    return {"NUMBA_NUM_THREADS": str(max(1, cores // workers))}


def run_sweep(
    cfg: SweepConfig,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    retries: int = 2,
) -> Path:
    """Run every unfinished point of a sweep and write ``out_dir/sweep.nc``.

    Parameters
    ----------
    cfg : SweepConfig
    out_dir : path
        Folder for the point files and ``sweep.nc`` (created if missing).
    workers : int, optional
        Run on a ``dask.distributed.LocalCluster`` of this many worker
        processes, one dask thread each, with NUMBA_NUM_THREADS set so that
        workers x threads does not exceed the cores.
    scheduler : str, optional
        Address of an existing dask scheduler (e.g. one started by
        dask-jobqueue); ``out_dir`` must be on a file system the workers share.
    progress : bool
        tqdm bar over points, with ETA.
    retries : int
        dask retries per point (a lost worker's point is rerun).

    Returns
    -------
    Path of ``sweep.nc``.
    """
    if workers is not None and scheduler is not None:
        raise SceneError("--workers and --scheduler: give one, not both")
    if workers is not None and workers < 1:
        raise SceneError(f"--workers: must be an integer >= 1, got {workers}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if not os.access(out_dir, os.W_OK):
        raise PermissionError(f"{out_dir}: folder is not writable")
    _clean_partials(out_dir)
    pts = points(cfg)
    pending = [p for p in pts if not _complete(out_dir / p.filename, p.key)]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(pts), initial=len(pts) - len(pending), unit="point", desc=cfg.name)
    try:
        if pending and (workers is not None or scheduler is not None):
            _run_dask(pending, out_dir, workers, scheduler, retries, bar)
        else:
            for p in pending:
                run_point(p.raw, p.key, str(out_dir))
                if bar is not None:
                    bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    ds = combine(cfg, out_dir)
    return write_netcdf(ds, out_dir / SWEEP_FILE, force=True)


def _run_dask(pending: list[Point], out_dir: Path, workers, scheduler, retries, bar) -> None:
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is not None:
        client = Client(scheduler)
    else:
        cluster = LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, env=_executor_env(workers), dashboard_address=None
        )
        client = Client(cluster)
    try:
        futures = [
            client.submit(
                run_point, p.raw, p.key, str(out_dir.resolve()), key=f"point-{p.key}", retries=retries, pure=False
            )
            for p in pending
        ]
        for fut in as_completed(futures):
            fut.result()
            if bar is not None:
                bar.update(1)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
