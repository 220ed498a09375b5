"""Running a sweep: one task per grid point, resumable, serial or on dask.distributed.

Each point is run by :func:`run_point`, which writes ``DIR/point-<key>.nc``
atomically (temporary file, then rename): a point file that exists is
complete, so a driver killed at any moment loses only the points in flight,
and rerunning the same command skips every finished point. Points are
independent and deterministic, so the combined ``sweep.nc`` is the same
whatever the executor, the number of workers or the number of restarts.
"""

from __future__ import annotations

import contextlib
import enum
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from ..engine import DivergenceError
from ..files import file_lock, note_on, partial_prefix
from ..io import write_netcdf
from ..params import SceneError
from ..restart import CheckpointError, Plan, checkpoint_path, discard, execute
from ..units import UnitsError, require_model_units
from . import zarrstore
from .combine import write_combined
from .config import SweepConfig, checked_scene
from .grid import Point, points
from .layout import LOCK_DIR, labelled_as, point_coords, point_dataset, relabel

SWEEP_FILE = "sweep.nc"
LOCK_FILE = ".sweep.lock"  # held while sweep.nc is checked and written
CONNECT_TIMEOUT_S = 10


class Status(str, enum.Enum):
    """What :func:`run_point` did with a point (a ``str``: ``Status.RAN == "ran"``)."""

    RAN = "ran"  # computed here and written
    EXISTS = "exists"  # its point file (or its region of the store) was already there
    COPIED = "copied"  # its finished point file copied into the Zarr store
    RELABELLED = "relabelled"  # a point file of a sweep over other grid keys, given this sweep's labels
    DIVERGED = "diverged"  # the run diverged: a result, not a fault (``note`` says how)
    BUSY = "busy"  # another process holds its lock (only without ``wait``)


@dataclass(frozen=True)
class Outcome:
    """The outcome of one grid point (:func:`run_point`).

    Attributes
    ----------
    key : str
        The point's key (``point-<key>.nc``).
    status : Status
    wall_seconds, bond_updates_per_second : float
        The point's wall time [s] and kernel throughput [1/s]; NaN unless it ran here.
    resumed_from_step : int
        The step of the check-point it resumed from (0: none).
    note : str
        Why a check-point was not used, or how the run diverged; empty otherwise.
    """

    key: str
    status: Status
    wall_seconds: float = math.nan
    bond_updates_per_second: float = math.nan
    resumed_from_step: int = 0
    note: str = ""


class PointFile(enum.Enum):
    """What a point's file holds (:func:`_point_file`)."""

    NONE = "none"  # no finished point file of the point
    OURS = "ours"  # one labelled with this sweep's coordinates
    OTHER = "other"  # one labelled for another grid: the same result, to relabel


def _point_file(path: Path, key: str, coords: dict) -> PointFile:
    """What ``path`` holds for point ``key`` of a sweep whose grid coordinates there are ``coords``."""
    if not path.exists():
        return PointFile.NONE
    try:
        with xr.open_dataset(path, engine="netcdf4") as ds:
            if ds.attrs.get("point_key") != key:
                return PointFile.NONE
            require_model_units(ds, str(path), "a sweep's point files stay in model units; move this copy out")
            return PointFile.OURS if labelled_as(ds, coords) else PointFile.OTHER
    except UnitsError:
        raise
    except (OSError, ValueError, RuntimeError):
        return PointFile.NONE


def _lock_path(out_dir: Path, key: str) -> Path:
    locks = out_dir / LOCK_DIR
    locks.mkdir(exist_ok=True)
    return locks / f"point-{key}.lock"


def _remove_partials(out_dir: Path, key: str) -> None:
    """Remove the temporary files of point ``key``; only call while holding its lock."""
    prefix = partial_prefix(out_dir / f"point-{key}.nc")  # ".point-KEY.nc."
    for tmp in out_dir.glob(f"{prefix[:-1]}*.part"):
        tmp.unlink(missing_ok=True)


@contextlib.contextmanager
def _local_locks():
    """Let xarray lock its file writes within this process, as it does outside dask.

    On a dask worker xarray takes a ``distributed.Lock`` (a round trip to the scheduler) for
    every write to a netCDF file: measured, 0.5 s per point file instead of 0.03 s. A point file
    is written by one process only (under its point lock), so a process-local lock is enough.
    """
    try:
        import dask
    except ImportError:
        yield
        return
    with dask.config.set(scheduler="synchronous"):
        yield


def run_point(
    cfg: SweepConfig,
    point: Point,
    out_dir: str,
    wait: bool = False,
    checkpoint_every: float | None = None,
    store: str | None = None,
) -> Outcome:
    """Run one grid point and write its dataset to ``out_dir/point-<key>.nc`` (or into ``store``).

    Idempotent and safe for concurrent use: the point is run under an
    exclusive lock (``out_dir/.locks/point-<key>.lock``), so two processes
    (two sweeps into one folder, or dask workers) never run or write the same
    point at once, and temporary files are removed only by the lock's holder.
    Runs in the driver's process or on a dask worker.

    Parameters
    ----------
    cfg : SweepConfig
        The sweep (for the point's grid coordinates and its place in the output).
    point : Point
        The grid point.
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
    store : str, optional
        A Zarr store (``DIR/sweep.zarr``, see ``membrane_nb.sweep.zarrstore``): the point is
        written into its region there, not into a point file. A finished point file of the point
        is copied into the store instead of being run again.

    Returns
    -------
    Outcome
        Its :class:`Status` says what was done; see :class:`Outcome` for the rest.
    """
    from ..io import to_dataset

    key = point.key
    out = Path(out_dir)
    path = out / point.filename
    ckpt = checkpoint_path(path)
    coords = point_coords(cfg, point)
    with file_lock(_lock_path(out, key), blocking=wait) as held:
        if not held:
            return Outcome(key, Status.BUSY)
        # temporary files of killed writes are removed for the whole folder, before and after the
        # sweep (_clean_partials); looking for them here would list the folder once per point
        if store is not None and zarrstore.is_done(cfg, point, Path(store), out):
            discard(ckpt, tidy=False)
            return Outcome(key, Status.EXISTS)
        found = _point_file(path, key, coords)
        if found is not PointFile.NONE:
            discard(ckpt, tidy=False)  # left by a process killed between writing the point and removing it
            if store is None and found is PointFile.OURS:
                return Outcome(key, Status.EXISTS)
            with xr.open_dataset(path, engine="netcdf4") as ds:
                ds = ds.load()
            if found is PointFile.OTHER:  # written by a sweep over other grid keys: the same result
                ds = relabel(ds, coords)
                if store is None:
                    with _local_locks():
                        write_netcdf(ds, path, force=True, classic=True)
                    return Outcome(key, Status.RELABELLED)
            assert store is not None  # without a store, both kinds of point file returned above
            with _local_locks():
                zarrstore.write_point(cfg, point, ds, Path(store), out)
            return Outcome(key, Status.COPIED)
        t0 = time.perf_counter()
        scene = checked_scene(key, point.raw)

        def write(result):  # with check-points, inside the run's signal handling
            wall = time.perf_counter() - t0
            ds = point_dataset(to_dataset(result), coords, key, wall)
            with _local_locks():
                if store is None:
                    write_netcdf(ds, path, force=True, classic=True)
                else:
                    zarrstore.write_point(cfg, point, ds, Path(store), out)
            discard(ckpt, tidy=False)
            return result, wall

        plan = Plan(checkpoint=ckpt, checkpoint_every=checkpoint_every, finish=write, finished_note="", tidy=False)
        note = ""
        try:
            try:
                result, wall = execute(scene, plan)
            except CheckpointError as exc:
                note = f"{exc}; removed, the point ran from t = 0"
                discard(ckpt, tidy=False)
                result, wall = execute(scene, plan)
        except DivergenceError as exc:  # a result, not a fault: dask must not retry it
            return Outcome(key, Status.DIVERGED, note=str(exc))
    return Outcome(
        key,
        Status.RAN,
        wall_seconds=wall,
        bond_updates_per_second=result.stats["bond_updates_per_second"],
        resumed_from_step=result.stats["resumed_from_step"],
        note=note,
    )


def _clean_partials(out_dir: Path) -> None:
    """Remove temporary files that no process is writing (left by a killed run): points and the combine's."""
    for tmp in out_dir.glob(".point-*.part"):
        key = tmp.name[len(".point-") :].split(".nc", 1)[0]
        with file_lock(_lock_path(out_dir, key), blocking=False) as held:
            if held:
                _remove_partials(out_dir, key)
    combined = list(out_dir.glob(f"{partial_prefix(out_dir / SWEEP_FILE)}*.part"))
    if combined:  # a combine holds the folder's lock while it writes: one that is not held was killed
        with file_lock(out_dir / LOCK_FILE, blocking=False) as held:
            if held:
                for tmp in combined:
                    tmp.unlink(missing_ok=True)


def _executor_env(workers: int) -> dict:
    cores = os.cpu_count() or 1
    return {"NUMBA_NUM_THREADS": str(max(1, cores // workers))}


FORMATS = ("netcdf", "zarr")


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


class _Progress:
    """The sweep's bar: points done (of all), points failed, and tqdm's ETA; or nothing."""

    def __init__(self, cfg: SweepConfig, total: int, done: int, enabled: bool):
        self.failed = 0
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done, unit="point", desc=cfg.name)
            self.bar.set_postfix(failed=0)

    def write(self, line: str) -> None:
        if self.bar is not None:
            self.bar.write(line)
        else:
            print(line)

    def done(self) -> None:
        if self.bar is not None:
            self.bar.update(1)

    def fail(self) -> None:
        self.failed += 1
        if self.bar is not None:
            self.bar.set_postfix(failed=self.failed)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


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
    fmt: str = "netcdf",
    zarr_format: int | None = None,
) -> Path:
    r"""Run every unfinished point of a sweep and write ``out_dir/sweep.nc`` (or ``out_dir/sweep.zarr``).

    Several sweeps may run into one folder at once (each point is run by one
    of them, see :func:`~membrane_nb.sweep.driver.run_point`); each waits for the points the others are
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
        tqdm bar over points: done, failed, ETA.
    retries : int
        dask retries per point (a lost worker's point is rerun).
    force : bool
        Replace a ``sweep.nc`` (or ``sweep.zarr``) in ``out_dir`` that belongs to a different sweep.
    checkpoint_every : float, optional
        Check-point every running point every that many seconds of wall time
        (``point-<key>.nc.checkpoint`` in ``out_dir``, see :func:`~membrane_nb.sweep.driver.run_point`), so that a
        killed sweep loses at most that much of each point it was running. A resumed sweep
        continues every point that has a check-point from it.
    fmt : {"netcdf", "zarr"}
        ``netcdf``: a file per point, combined into ``sweep.nc`` at the end (streaming, see
        ``membrane_nb.sweep.combine``). ``zarr``: every point written into its region of
        ``sweep.zarr`` by the process that ran it (``membrane_nb.sweep.zarrstore``), no point
        files.
    zarr_format : {2, 3}, optional
        With ``fmt="zarr"``: the store's Zarr format. By default, an existing store's, else 2
        (``membrane_nb.sweep.zarrstore.DEFAULT_ZARR_FORMAT``: the format zarr-python 2, GDAL and
        netCDF-C read too). A store of the other format is refused unless ``force`` (which
        replaces it).

    Returns
    -------
    Path of ``sweep.nc`` or ``sweep.zarr``.

    Raises
    ------
    FileExistsError
        ``out_dir/sweep.nc`` belongs to a different sweep and ``force`` is false (or
        ``sweep.zarr`` does, or is of another ``zarr_format``).
    DivergenceError
        Points diverged; the message names the first (and how many more). The other points
        all ran first. Like an interruption, it carries ``sweep_note``: how many points are
        complete and kept for a rerun.

    Examples
    --------
    Two values of xi on a small lattice (a few seconds):

    >>> import pathlib, tempfile
    >>> from membrane_nb.sweep import load_sweep, open_sweep, run_sweep
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (folder / "xi.yaml").write_text(
    ...     "scene: demo\n"
    ...     "set: {model.N: 8, model.drive: pm, run.t_end: 10, run.realizations: 2,"
    ...     " observe.row_velocity.times: [10], observe.order_parameter.every: 5}\n"
    ...     "grid: {xi: [2.0, 5.0]}\n"
    ... )
    >>> path = run_sweep(load_sweep(folder / "xi.yaml"), folder / "out", progress=False)
    >>> path.name
    'sweep.nc'
    >>> sw = open_sweep(path)
    >>> sw.order_parameter.dims, sw.xi.values.tolist()
    (('xi', 'realization', 't_order_parameter'), [2.0, 5.0])
    >>> sw.close()
    """
    if fmt not in FORMATS:
        raise SceneError(f"--format: must be one of {', '.join(FORMATS)}, got {fmt!r}")
    if workers is not None and scheduler is not None:
        raise SceneError("--workers and --scheduler: give one, not both")
    if workers is not None and workers < 1:
        raise SceneError(f"--workers: must be an integer >= 1, got {workers}")
    if zarr_format is not None and zarr_format not in zarrstore.ZARR_FORMATS:
        raise SceneError(f"--zarr-format: must be 2 or 3, got {zarr_format!r}")
    if zarr_format is not None and fmt != "zarr":
        raise SceneError("--zarr-format: only with --format zarr")
    if fmt == "zarr":
        zarrstore.require_zarr()
    out_dir = Path(out_dir)
    pts = points(cfg)
    store = out_dir / zarrstore.STORE if fmt == "zarr" else None
    if store is None:
        _check_existing(cfg, out_dir, pts, force)
    else:
        zarr_format = zarrstore.check_store(cfg, store, out_dir, force, zarr_format)
    client = _connect(scheduler) if scheduler is not None else None  # before anything is created
    try:
        pending = _pending(out_dir, pts, cfg, store)
        # in its format (check_store's), before any point: every writer writes in the store's
        if store is not None and zarr_format is not None:
            zarrstore.create_store(store, out_dir, zarr_format)
    except BaseException:
        if client is not None:
            client.close()
        raise
    bar = _Progress(cfg, len(pts), len(pts) - len(pending), progress)
    failures: list[tuple[Point, DivergenceError]] = []
    run: dict[str, Any] = {
        "cfg": cfg,
        "out_dir": out_dir,
        "bar": bar,
        "failures": failures,
        "ckpt": checkpoint_every,
        "store": store,
    }
    try:
        if workers is not None or client is not None:
            _run_dask(pending, workers=workers, client=client, retries=retries, **run)
        else:
            busy = _run_serial(pending, wait=False, **run)
            _run_serial(busy, wait=True, **run)  # points another process was running
        if failures:
            p, exc = failures[0]
            others = len(failures) - 1
            more = f" (and {others} more point{'s' if others > 1 else ''} diverged)" if others else ""
            raise type(exc)(f"{p.label}: {exc}{more}")
    except BaseException as exc:
        n = len(zarrstore.done(cfg, store, out_dir)) if store is not None else _n_complete(out_dir, pts)
        how = (
            "a diverged point diverges again with the same settings (reduce run.dt), the others resume "
            "when the command is run again"
            if isinstance(exc, DivergenceError)
            else "rerun the same command to resume"
        )
        note_on(exc, "sweep_note", f"{n} of {len(pts)} points are complete in {out_dir} and kept; {how}")
        raise
    finally:
        bar.close()
    _clean_partials(out_dir)
    if store is not None:
        with file_lock(out_dir / LOCK_FILE):
            return zarrstore.finish(cfg, store)
    with file_lock(out_dir / LOCK_FILE):
        _check_existing(cfg, out_dir, pts, force)  # a different sweep may have finished meanwhile
        return write_combined(cfg, out_dir, out_dir / SWEEP_FILE)


def _pending(out_dir: Path, pts: list[Point], cfg: SweepConfig, store: Path | None) -> list[Point]:
    """Create ``out_dir`` if needed, remove stale temporary files; the points still to run."""
    out_dir.mkdir(parents=True, exist_ok=True)
    if not os.access(out_dir, os.W_OK | os.X_OK):
        raise PermissionError(f"{out_dir}: folder is not writable")
    _clean_partials(out_dir)
    if store is not None:
        (out_dir / LOCK_DIR).mkdir(exist_ok=True)
        done = zarrstore.done(cfg, store, out_dir)
        return [p for p in pts if p.key not in done]
    return [p for p in pts if _point_file(out_dir / p.filename, p.key, point_coords(cfg, p)) is not PointFile.OURS]


def _report(p: Point, info: Outcome, bar: _Progress) -> None:
    """Say when a point resumed from its check-point, or why its check-point was not used."""
    if info.resumed_from_step:
        bar.write(f"{p.label}: resumed from its check-point at step {info.resumed_from_step}")
    if info.note:
        bar.write(f"{p.label}: {info.note}")


def _run_serial(pending: list[Point], *, cfg, out_dir: Path, bar, failures, ckpt, store, wait: bool) -> list[Point]:
    busy = []
    for p in pending:
        info = run_point(cfg, p, str(out_dir), wait, ckpt, None if store is None else str(store))
        if _account(p, info, bar, failures):
            busy.append(p)
    return busy


def _account(p: Point, info: Outcome, bar: _Progress, failures: list) -> bool:
    """Report a point's outcome on the bar; True when another process holds it (run it later)."""
    if info.status is Status.DIVERGED:
        failures.append((p, DivergenceError(info.note)))
        bar.fail()
        return False
    _report(p, info, bar)
    if info.status is Status.BUSY:
        return True
    bar.done()
    return False


# dask tasks of small points carry several: a task costs the scheduler and the driver about 8 ms
BATCH_BOND_UPDATES = 2e7  # a task holds points until their estimated work reaches this (about 0.1 s)
BATCH_MAX = 32


def _work(p: Point) -> float:
    """Estimated bond updates of a point: 2 N^2 R t_end / dt (an automatic dt counts as 0.01)."""
    m, r = p.raw.get("model", {}), p.raw.get("run", {})
    dt = r.get("dt", 0.01)
    dt = dt if isinstance(dt, (int, float)) and dt > 0 else 0.01
    return 2.0 * m.get("N", 64) ** 2 * r.get("realizations", 1) * float(r.get("t_end", 1.0)) / dt


def batches(pending: list[Point], slots: int) -> list[list[Point]]:
    """Group ``pending`` (in order) into dask tasks: one point per task unless points are small.

    A task takes points until their estimated work reaches :data:`BATCH_BOND_UPDATES` (at most
    :data:`BATCH_MAX`), and there are always at least 4 tasks per worker thread, so that the
    workers stay balanced; a point of real size is a task of its own.
    """
    cap = max(1, min(BATCH_MAX, len(pending) // (4 * slots)))
    out: list[list[Point]] = []
    work = 0.0
    for p in pending:
        if not out or len(out[-1]) >= cap or work >= BATCH_BOND_UPDATES:
            out.append([])
            work = 0.0
        out[-1].append(p)
        work += _work(p)
    return out


def run_points(cfg: SweepConfig, batch: list[Point], out_dir: str, *args) -> list[Outcome]:
    """:func:`run_point` for each point of ``batch`` in turn (one dask task)."""
    return [run_point(cfg, p, out_dir, *args) for p in batch]


def _connect(scheduler: str):
    from dask.distributed import Client, default_client

    try:
        before = default_client()
    except ValueError:
        before = None
    try:
        return Client(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        # the failed client stays the process's default (and dask's scheduler setting) unless closed:
        # every later xarray write in this process would then take a lock on the unreachable scheduler
        with contextlib.suppress(ValueError):
            failed = default_client()
            if failed is not before:
                failed.close()
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise SceneError(f"--scheduler: cannot connect to {scheduler} ({reason[:100]})") from None


def _dashboard(client, bar: _Progress) -> None:
    """Print where the cluster's dashboard is (it needs bokeh, which dask does not install)."""
    try:
        import bokeh  # noqa: F401

        link = client.dashboard_link
    except ImportError:
        link = None
    if link:
        bar.write(f"dask dashboard: {link}")
    else:
        bar.write("dask dashboard: not available (pip install bokeh to get one)")


def _run_dask(
    pending: list[Point], *, cfg, out_dir: Path, bar, failures, ckpt, store, workers, client, retries
) -> None:
    """Run ``pending`` on ``client`` (an existing cluster's, closed at the end) or on a new local cluster."""
    import logging

    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    if client is None:
        try:
            import bokeh  # noqa: F401

            dashboard = ":0"
        except ImportError:
            dashboard = None
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            env=_executor_env(workers),
            dashboard_address=dashboard,
        )
        client = Client(cluster)
    _dashboard(client, bar)
    failed = True
    try:
        todo, wait = pending, False
        where = str(out_dir.resolve())
        zstore = None if store is None else str(store.resolve())
        slots = max(1, sum(client.nthreads().values()))
        while todo:
            futures = {
                client.submit(
                    run_points,
                    cfg,
                    batch,
                    where,
                    wait,
                    ckpt,
                    zstore,
                    key=f"point-{batch[0].key}-{len(batch)}-{int(wait)}",
                    retries=retries,
                    pure=False,
                ): batch
                for batch in batches(todo, slots)
            }
            busy = []
            for fut in as_completed(futures):
                for p, info in zip(futures[fut], fut.result(), strict=True):
                    if _account(p, info, bar, failures):
                        busy.append(p)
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
