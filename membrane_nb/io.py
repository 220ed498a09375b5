"""Datasets and files: ``RunResult`` -> labelled ``xarray.Dataset`` -> netCDF.

Every variable gets the dims, units and long name declared in
:mod:`membrane_nb.observables`; global attributes carry the provenance (seed,
full scene YAML, package, numba and numpy versions). Files are written to a
temporary name in the target folder and renamed, so a file that exists is
always complete.
"""

from __future__ import annotations

import os
import platform
import tempfile
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import xarray as xr

from . import observables as obs
from .engine import RunResult

_COORD_DOCS = {
    "realization": ("1", "global realization index"),
    "row": ("1", "row n, counted from the wound edge"),
    "layer": ("1", "row n of a traction layer"),
    "column": ("1", "column m within the row"),
    "cell": ("1", "flat cell index n * N + m"),
    "bond": ("1", "bond index (n * 2 + family) * N + m"),
    "lag": ("1", "lag in cells along Y or in bonds along a diagonal"),
}


def provenance() -> dict[str, str]:
    """Versions of the package and of what it runs on."""
    import numba

    from . import __version__
    from .threads import PARALLELISM, n_threads

    return {
        "membrane_nb_version": __version__,
        "numba_version": numba.__version__,
        "numpy_version": np.__version__,
        "xarray_version": xr.__version__,
        "python_version": platform.python_version(),
        "numba_num_threads": str(n_threads()),
        "parallelism": PARALLELISM,
        "jit": "disabled" if numba.config.DISABLE_JIT else "enabled",
    }


def to_dataset(result: RunResult, *, include_timing: bool = True) -> xr.Dataset:
    """Build the labelled dataset of a run.

    Parameters
    ----------
    result : RunResult
    include_timing : bool
        Record wall time and throughput in the attributes. Off when datasets
        must be bitwise comparable across runs.
    """
    scene = result.scene
    N = scene.model.N
    coords: dict[str, tuple] = {"realization": ("realization", result.realizations)}
    for name, ts in result.times.items():
        td = obs.time_dim(name)
        coords[td] = (td, ts, {"units": "t0", "long_name": f"observation time of {name}"})
    dims_used = {d for var in result.data for d in obs.VARIABLES[var].dims}
    if "row" in dims_used:
        coords["row"] = ("row", np.arange(N))
    if "layer" in dims_used:
        coords["layer"] = ("layer", np.array(scene.observe.traction.layers))
    if "column" in dims_used:
        coords["column"] = ("column", np.arange(N))
    if "component" in dims_used:
        coords["component"] = ("component", np.array(["x", "y"]))
    if "direction" in dims_used:
        coords["direction"] = ("direction", np.array(obs.DIRECTIONS))
    if "lag" in dims_used:
        coords["lag"] = ("lag", np.arange(scene.observe.velocity_correlation.max_lag + 1))
    if "cell" in dims_used:
        coords["cell"] = ("cell", np.arange(N * N))
        coords["cell_row"] = ("cell", np.repeat(np.arange(N), N), {"units": "1", "long_name": "row of the cell"})
        coords["cell_column"] = ("cell", np.tile(np.arange(N), N), {"units": "1", "long_name": "column of the cell"})
    if "bond" in dims_used:
        coords["bond"] = ("bond", np.arange(2 * N * (N - 1)))
    if "end" in dims_used:
        coords["end"] = ("end", np.array(["upper", "lower"]))
    data_vars = {}
    for var, arr in result.data.items():
        spec = obs.VARIABLES[var]
        data_vars[var] = (spec.dims, arr, {"units": spec.units, "long_name": spec.long_name})
    ds = xr.Dataset(data_vars, coords=coords)
    for c, (units, long_name) in _COORD_DOCS.items():
        if c in ds.coords:
            ds[c].attrs.update(units=units, long_name=long_name)
    o = scene.observe
    attrs = {
        "title": f"membrane_nb run of scene {scene.name}",
        "scene_name": scene.name,
        "scene_yaml": scene.text,
        "seed": scene.run.seed,
        "drive": scene.model.drive,
        "integrator": scene.run.integrator,
        "precision": scene.run.precision,
        "dt": scene.run.dt,
        "velocity_definition": (
            "drift: V = (F_spring + F_ave) / c0, independent of dt"
            if o.velocity == "drift"
            else f"piv: V = (R(t) - R(t - tau)) / tau, tau = {o.piv_interval:g}"
        ),
        "units_note": "model units: length a0, time t0, force f0",
        "noise_tails": "normals by Box-Muller from 32-bit uniforms: |Z| <= 6.66",
        **provenance(),
    }
    if scene.dt_auto:
        attrs["dt_auto"] = scene.dt_auto
    if "cvv" in result.data:
        attrs["cvv_note"] = (
            f"rows {o.velocity_correlation.rows[0]}..{o.velocity_correlation.rows[1]} (both included); "
            "velocities used as they are, no mean subtracted; normalised by <v^2> over the strip"
        )
    if o.order_parameter is not None:
        zb = o.order_parameter.zero_below
        attrs["phi_zero_below"] = "off" if zb is None else f"cells with -V_X < {zb:g} set to V = 0"
    if include_timing:
        attrs["created"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
        attrs.update({f"stats_{k}": float(v) for k, v in result.stats.items()})
    ds.attrs.update(attrs)
    return ds


def check_writable(path: str | Path, force: bool = False) -> Path:
    """Fail early (before a run) when ``path`` cannot be written.

    Raises
    ------
    FileExistsError
        When the file exists and ``force`` is false.
    PermissionError, FileNotFoundError
        When its folder is missing or not writable.
    """
    path = Path(path)
    if path.exists() and not force:
        raise FileExistsError(f"{path}: exists; pass --force to overwrite")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise FileNotFoundError(f"{path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise PermissionError(f"{path}: folder {folder} is not writable")
    return path


def write_netcdf(ds: xr.Dataset, path: str | Path, *, force: bool = True) -> Path:
    """Write ``ds`` to ``path`` atomically (temporary file in the same folder, then rename)."""
    path = check_writable(path, force=force)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent or ".")
    os.close(fd)
    try:
        ds.to_netcdf(tmp, engine="netcdf4")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def open_run(path: str | Path) -> xr.Dataset:
    """Open a run's netCDF file (loads it into memory and closes the file)."""
    with xr.open_dataset(path, engine="netcdf4") as ds:
        return ds.load()
