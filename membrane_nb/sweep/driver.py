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

from ..engine import DivergenceError
from ..files import file_lock, partial_prefix
from ..io import open_run, write_netcdf
from ..observables import unit_attrs
from ..params import ModelParams, SceneError
from ..restart import CheckpointError, checkpoint_path, discard, execute
from ..scene import load_scene
from .config import SweepConfig
from .grid import Point, points

SWEEP_FILE = "sweep.nc"
LOCK_FILE = ".sweep.lock"  # held while sweep.nc is checked and written
LOCK_DIR = ".locks"  # one lock file per point, held while the point runs
CONNECT_TIMEOUT_S = 10
# variables that are the same at every point (the bond table) are stored once
_STATIC = ("bond_cell",)
# netCDF attributes of each model key as a grid coordinate: CF units "1" and the model unit in model_units
# (UDUNITS reads "a0" as dimensionless and cannot read "f0"; see observables.unit_attrs)
_MODEL_META = {
    f.name: {**unit_attrs(f.metadata["units"] or "1"), "long_name": f.metadata["doc"]} for f in fields(ModelParams)
}


def _complete(path: Path, key: str) -> bool:
    if not path.exists():
        return False
    try:
        with xr.open_dataset(path, engine="netcdf4") as ds:
            return ds.attrs.get("point_key") == key
    except (OSError, ValueError, RuntimeError):
        return False


def _lock_path(out_dir: Path, key: str) -> Path:
    locks = out_dir / LOCK_DIR
    locks.mkdir(exist_ok=True)
    return locks / f"point-{key}.lock"


def _remove_partials(out_dir: Path, key: str) -> None:
    """Remove the temporary files of point ``key``; only call while holding its lock."""
    prefix = partial_prefix(out_dir / f"point-{key}.nc")  # ".point-KEY.nc."
    for tmp in out_dir.glob(f"{prefix[:-1]}*.part"):
        tmp.unlink(missing_ok=True)


def run_point(raw: dict, key: str, out_dir: str, wait: bool = False, checkpoint_every: float | None = None) -> dict:
    """Run one grid point and write its dataset to ``out_dir/point-<key>.nc``.

    Idempotent and safe for concurrent use: the point is run under an
    exclusive lock (``out_dir/.locks/point-<key>.lock``), so two processes
    (two sweeps into one folder, or dask workers) never run or write the same
    point at once, and temporary files are removed only by the lock's holder.
    Runs in the driver's process or on a dask worker.

    Parameters
    ----------
    raw : dict
        The point's resolved scene.
    key : str
        Its stable identity (:attr:`membrane_nb.sweep.grid.Point.key`).
    out_dir : str
    wait : bool
        Wait for another process that holds the point's lock (and then skip the
        point if that process finished it) instead of returning at once.
    checkpoint_every : float, optional
        Write the point's check-point ``out_dir/point-<key>.nc.checkpoint`` every that many
        seconds of wall time (and, in the driver's process, before SIGINT, SIGTERM or SIGHUP
        end it). A check-point present is resumed from whether or not this is given; one that
        cannot be (another package version, a damaged file) is removed and the point run from
        the start, which the returned ``note`` says.

    Returns
    -------
    dict with ``key``, ``status`` (``"ran"``, ``"exists"`` or, without
    ``wait``, ``"busy"``), ``wall_seconds`` and ``bond_updates_per_second``
    (NaN unless the point ran here), ``resumed_from_step`` (0 unless a check-point was
    resumed from) and ``note`` (why a check-point was not used, or empty).
    """
    from ..io import to_dataset

    out = Path(out_dir)
    path = out / f"point-{key}.nc"
    ckpt = checkpoint_path(path)
    nan = float("nan")
    idle = {"wall_seconds": nan, "bond_updates_per_second": nan, "resumed_from_step": 0, "note": ""}
    with file_lock(_lock_path(out, key), blocking=wait) as held:
        if not held:
            return {"key": key, "status": "busy", **idle}
        _remove_partials(out, key)
        if _complete(path, key):
            discard(ckpt)  # left by a process killed between writing the point and removing it
            return {"key": key, "status": "exists", **idle}
        t0 = time.perf_counter()
        scene = load_scene(raw)

        def write(result):  # with check-points, inside the run's signal handling
            ds = to_dataset(result)
            ds.attrs["point_key"] = key
            ds.attrs["point_wall_seconds"] = time.perf_counter() - t0
            write_netcdf(ds, path, force=True)
            discard(ckpt)
            return result, ds.attrs["point_wall_seconds"]

        run = {"checkpoint": ckpt, "checkpoint_every": checkpoint_every, "finish": write, "finished_note": ""}
        note = ""
        try:
            result, wall = execute(scene, **run)
        except CheckpointError as exc:
            note = f"{exc}; removed, the point ran from t = 0"
            discard(ckpt)
            result, wall = execute(scene, **run)
    return {
        "key": key,
        "status": "ran",
        "wall_seconds": wall,
        "bond_updates_per_second": result.stats["bond_updates_per_second"],
        "resumed_from_step": result.stats["resumed_from_step"],
        "note": note,
    }


def _grid_coords(cfg: SweepConfig) -> tuple[list[str], dict]:
    dims, coords = [], {}
    for key, values in cfg.grid:
        meta = _MODEL_META[key]
        if key == "kappa":
            dims.append("kappa")
            coords["kappa"] = (
                "kappa",
                np.arange(len(values)),
                {"units": "1", "long_name": "index of the stiffness range"},
            )
            for j, name in enumerate(("kappa_min", "kappa_max")):
                coords[name] = (
                    "kappa",
                    np.array([v[j] for v in values], dtype=np.float64),
                    {**meta, "long_name": f"{name} of the stiffness range"},
                )
        else:
            dims.append(key)
            arr = np.array(values)
            attrs = dict(meta)
            if arr.dtype.kind in "US":  # a label (drive, far_edge): no units
                attrs.pop("units")
            coords[key] = (key, arr, attrs)
    return dims, coords


# point-file attributes that are the same at every grid point and describe the whole sweep
_KEPT_ATTRS = (
    "membrane_nb_version",
    "numba_version",
    "numpy_version",
    "xarray_version",
    "python_version",
    "seed",
    "drive",
    "precision",
    "velocity_definition",
    "units_note",
    "model_units_scales",
    "Conventions",  # as the point files (older point files, reused by a rerun, had none)
    "noise_tails",
    "velocity_correlation_note",
    "order_parameter_zero_below",
)


def _per_point(dsets: list[xr.Dataset], pts: list[Point], gdims: tuple[str, ...], shape) -> dict:
    """The variables over the grid dims: point key, dt and integrator (and their choice), timing."""
    data_vars: dict = {}
    data_vars["point_key"] = (
        tuple(gdims),
        np.array([p.key for p in pts]).reshape(shape),
        {"units": "1", "long_name": "file point-<key>.nc of the grid point"},
    )
    wall = np.array([ds.attrs["point_wall_seconds"] for ds in dsets]).reshape(shape)
    rate = np.array([ds.attrs["stats_bond_updates_per_second"] for ds in dsets]).reshape(shape)
    data_vars["dt"] = (
        tuple(gdims),
        np.array([float(ds.attrs["dt"]) for ds in dsets]).reshape(shape),
        {**unit_attrs("t0"), "long_name": "time step dt the grid point ran with"},
    )
    data_vars["integrator"] = (
        tuple(gdims),
        np.array([str(ds.attrs["integrator"]) for ds in dsets]).reshape(shape),
        {"units": "1", "long_name": "integrator the grid point ran with (euler or heun)"},
    )
    if any("dt_auto" in ds.attrs for ds in dsets):
        data_vars["dt_auto"] = (
            tuple(gdims),
            np.array([str(ds.attrs.get("dt_auto", "")) for ds in dsets]).reshape(shape),
            {"units": "1", "long_name": "how run.dt: auto chose dt and the integrator of the grid point"},
        )
    data_vars["timing_wall_seconds"] = (tuple(gdims), wall, {"units": "s", "long_name": "wall time of the point"})
    data_vars["timing_bond_updates_per_second"] = (
        tuple(gdims),
        rate,
        {"units": "1/s", "long_name": "kernel throughput of the point"},
    )
    return data_vars


def combine(cfg: SweepConfig, out_dir: str | Path) -> xr.Dataset:
    """Combine the point files of a finished sweep into one labelled dataset.

    The grid axes come first (a ``kappa`` axis of [kappa_min, kappa_max] pairs is an index
    with coordinates ``kappa_min``/``kappa_max``), then each observable's own dims.
    What may differ between points is a variable over the grid dims, never a
    global attribute: the time step and integrator each point ran with
    (``dt``, ``integrator``; they differ with ``run.dt: auto``, whose choice is
    ``dt_auto``), and its wall time and throughput (``timing_*``).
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
    data_vars.update(_per_point(dsets, pts, tuple(gdims), shape))
    ds = xr.Dataset(data_vars, coords=coords)
    # dt and integrator are per point (variables above); a gridded model key (drive) is a coordinate
    ds.attrs.update({k: first.attrs[k] for k in _KEPT_ATTRS if k in first.attrs and k not in gdims})
    # no time in the history: sweep.nc is the same whenever, however and in how many restarts it ran
    # (only timing_* differ); each point file's history has the time its point ran
    ds.attrs.update(
        title=f"membrane_nb sweep {cfg.name}",
        history=f"membrane_nb {first.attrs.get('membrane_nb_version', '?')}: sweep {cfg.name}, "
        f"{len(pts)} grid points run into point-<key>.nc and combined into {SWEEP_FILE}",
        sweep_name=cfg.name,
        sweep_yaml=cfg.text,
        base_scene_yaml=yaml.safe_dump(cfg.base, sort_keys=False, default_flow_style=None),
        grid_dims=" ".join(gdims),
        common_random_numbers="realization r uses the same random numbers at every grid point",
    )
    return ds


def _clean_partials(out_dir: Path) -> None:
    """Remove temporary point files that no process is writing (left by a killed run)."""
    for tmp in out_dir.glob(".point-*.part"):
        key = tmp.name[len(".point-") :].split(".nc", 1)[0]
        with file_lock(_lock_path(out_dir, key), blocking=False) as held:
            if held:
                _remove_partials(out_dir, key)


def _executor_env(workers: int) -> dict:
    cores = os.cpu_count() or 1
    return {"NUMBA_NUM_THREADS": str(max(1, cores // workers))}


def _n_complete(out_dir: Path, pts: list[Point]) -> int:
    return sum((out_dir / p.filename).exists() for p in pts)


def _check_existing(cfg: SweepConfig, out_dir: Path, pts: list[Point], force: bool) -> None:
    """Refuse to replace the ``sweep.nc`` of a different sweep (another grid or base) without ``force``."""
    path = out_dir / SWEEP_FILE
    if force or not path.exists():
        return
    try:
        with xr.open_dataset(path, engine="netcdf4") as old:
            same = "point_key" in old and sorted(np.asarray(old["point_key"].values).ravel().tolist()) == sorted(
                p.key for p in pts
            )
    except (OSError, ValueError, RuntimeError):
        same = False
    if not same:
        raise FileExistsError(
            f"{path}: holds a different sweep (other grid points); pass --force to replace it, or use another folder"
        )


def run_sweep(
    cfg: SweepConfig,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    retries: int = 2,
    force: bool = False,
    checkpoint_every: float | None = None,
) -> Path:
    """Run every unfinished point of a sweep and write ``out_dir/sweep.nc``.

    Several sweeps may run into one folder at once (each point is run by one
    of them, see :func:`run_point`); each waits for the points the others are
    running before it combines.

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
    force : bool
        Replace a ``sweep.nc`` in ``out_dir`` that belongs to a different sweep.
    checkpoint_every : float, optional
        Check-point every running point every that many seconds of wall time
        (``point-<key>.nc.checkpoint`` in ``out_dir``, see :func:`run_point`), so that a
        killed sweep loses at most that much of each point it was running. A resumed sweep
        continues every point that has a check-point from it.

    Returns
    -------
    Path of ``sweep.nc``.

    Raises
    ------
    FileExistsError
        ``out_dir/sweep.nc`` belongs to a different sweep and ``force`` is false.
    DivergenceError
        A point diverged; the message names the grid point. Like an
        interruption, it carries ``sweep_note``: how many points are complete
        and kept for a rerun.
    """
    if workers is not None and scheduler is not None:
        raise SceneError("--workers and --scheduler: give one, not both")
    if workers is not None and workers < 1:
        raise SceneError(f"--workers: must be an integer >= 1, got {workers}")
    out_dir = Path(out_dir)
    pts = points(cfg)
    _check_existing(cfg, out_dir, pts, force)
    client = _connect(scheduler) if scheduler is not None else None  # before anything is created
    try:
        pending = _pending(out_dir, pts)
    except BaseException:
        if client is not None:
            client.close()
        raise
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(pts), initial=len(pts) - len(pending), unit="point", desc=cfg.name)
    try:
        if workers is not None or client is not None:
            _run_dask(pending, out_dir, workers, client, retries, bar, checkpoint_every)
        else:
            busy = _run_serial(pending, out_dir, bar, False, checkpoint_every)
            _run_serial(busy, out_dir, bar, True, checkpoint_every)  # points another process was running
    except BaseException as exc:
        n = _n_complete(out_dir, pts)
        exc.sweep_note = (
            f"{n} of {len(pts)} points are complete in {out_dir} and kept; rerun the same command to resume"
        )
        raise
    finally:
        if bar is not None:
            bar.close()
    with file_lock(out_dir / LOCK_FILE):
        _check_existing(cfg, out_dir, pts, force)  # a different sweep may have finished meanwhile
        ds = combine(cfg, out_dir)
        return write_netcdf(ds, out_dir / SWEEP_FILE, force=True)


def _pending(out_dir: Path, pts: list[Point]) -> list[Point]:
    """Create ``out_dir`` if needed, remove stale temporary files; the points still to run."""
    out_dir.mkdir(parents=True, exist_ok=True)
    if not os.access(out_dir, os.W_OK | os.X_OK):
        raise PermissionError(f"{out_dir}: folder is not writable")
    _clean_partials(out_dir)
    return [p for p in pts if not _complete(out_dir / p.filename, p.key)]


def _report(p: Point, info: dict, bar) -> None:
    """Say when a point resumed from its check-point, or why its check-point was not used."""
    lines = []
    if info["resumed_from_step"]:
        lines.append(f"{p.label}: resumed from its check-point at step {info['resumed_from_step']}")
    if info["note"]:
        lines.append(f"{p.label}: {info['note']}")
    for line in lines:
        if bar is not None:
            bar.write(line)
        else:
            print(line)


def _run_serial(pending: list[Point], out_dir: Path, bar, wait: bool, checkpoint_every=None) -> list[Point]:
    busy = []
    for p in pending:
        try:
            info = run_point(p.raw, p.key, str(out_dir), wait, checkpoint_every)
        except DivergenceError as exc:
            raise type(exc)(f"{p.label}: {exc}") from None
        status = info["status"]
        _report(p, info, bar)
        if status == "busy":
            busy.append(p)
        elif bar is not None:
            bar.update(1)
    return busy


def _connect(scheduler: str):
    from dask.distributed import Client

    try:
        return Client(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise SceneError(f"--scheduler: cannot connect to {scheduler} ({reason[:100]})") from None


def _run_dask(pending: list[Point], out_dir: Path, workers, client, retries, bar, checkpoint_every=None) -> None:
    """Run ``pending`` on ``client`` (an existing cluster's, closed at the end) or on a new local cluster."""
    import logging

    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    if client is None:
        cluster = LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, env=_executor_env(workers), dashboard_address=None
        )
        client = Client(cluster)
    failed = True
    try:
        todo, wait = pending, False
        while todo:
            futures = {
                client.submit(
                    run_point,
                    p.raw,
                    p.key,
                    str(out_dir.resolve()),
                    wait,
                    checkpoint_every,
                    key=f"point-{p.key}-{int(wait)}",
                    retries=retries,
                    pure=False,
                ): p
                for p in todo
            }
            busy = []
            for fut in as_completed(futures):
                p = futures[fut]
                try:
                    info = fut.result()
                except DivergenceError as exc:
                    for other in futures:
                        other.cancel()
                    raise type(exc)(f"{p.label}: {exc}") from None
                status = info["status"]
                _report(p, info, bar)
                if status == "busy":
                    busy.append(p)
                elif bar is not None:
                    bar.update(1)
            todo, wait = busy, True
        failed = False
    finally:
        log = logging.getLogger("distributed")
        level = log.level
        if failed:  # cancelled tasks make the workers log warnings while they stop: one line is enough
            log.setLevel(logging.CRITICAL)
        try:
            client.close()
            if cluster is not None:
                cluster.close()
        finally:
            log.setLevel(level)
