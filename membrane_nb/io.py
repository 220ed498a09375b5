"""Datasets and files: ``RunResult`` -> labelled ``xarray.Dataset`` -> netCDF.

Every variable gets the dims, units and long name declared in
:mod:`membrane_nb.observables`; global attributes carry the provenance (seed,
full scene YAML, package, numba and numpy versions). Files are written to a
temporary name in the target folder and renamed, so a file that exists is
always complete.
"""

from __future__ import annotations

import platform
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import xarray as xr

from . import observables as obs
from .files import atomic_write, check_output_file
from .result import RunResult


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
    coords: dict[str, tuple] = {}
    for name, ts in result.times.items():
        td = obs.time_dim(name)
        coords[td] = (td, ts, obs.time_attrs(name))
    dims_used = {d for var in result.data for d in obs.VARIABLES[var].dims}
    for dim, c in obs.COORDINATES.items():
        if dim in dims_used or dim == "realization":
            coords[dim] = (dim, c.values(scene), dict(c.attrs))
            for name, values, attrs in c.extra:
                coords[name] = (dim, values(scene), dict(attrs))
    data_vars = {}
    for var, arr in result.data.items():
        spec = obs.VARIABLES[var]
        data_vars[var] = (spec.dims, arr, spec.attrs)
    ds = xr.Dataset(data_vars, coords=coords)
    ds.attrs.update(_attributes(result, include_timing))
    return ds


def _attributes(result: RunResult, include_timing: bool) -> dict:
    """The global attributes of a run dataset: provenance, the physics settings, notes, timing."""
    scene = result.scene
    o = scene.observe
    prov = provenance()
    created = datetime.now(timezone.utc).isoformat(timespec="seconds") if include_timing else None
    # without timing the history has no time either, so that datasets stay bitwise comparable
    history = f"membrane_nb {prov['membrane_nb_version']}: run of scene {scene.name}"
    attrs: dict = {
        "title": f"membrane_nb run of scene {scene.name}",
        "Conventions": obs.CONVENTIONS,
        "history": history if created is None else f"{created} {history}",
        "scene_name": scene.name,
        "scene_yaml": scene.text,
        "seed": scene.run.seed,
        "drive": scene.model.drive,
        "integrator": scene.run.integrator,
        "precision": scene.run.precision,
        "backend": scene.run.backend,
        "dt": scene.run.dt,
        "velocity_definition": (
            "drift: V = (F_spring + F_ave) / c0, independent of dt"
            if o.velocity == "drift"
            else f"piv: V = (R(t) - R(t - tau)) / tau, tau = {o.piv_interval:g}"
        ),
        "units_system": "model",
        "units_note": obs.MODEL_UNITS_NOTE,
        "model_units_scales": obs.MODEL_UNITS_SCALES,
        "noise_tails": "normals by Box-Muller from 32-bit uniforms: |Z| <= 6.66",
        **prov,
    }
    if result.device is not None:
        attrs["device_name"] = result.device
    if scene.dt_auto:
        attrs["dt_auto"] = scene.dt_auto
    if "velocity_correlation" in result.data:
        attrs["velocity_correlation_note"] = (
            f"rows {o.velocity_correlation.rows[0]}..{o.velocity_correlation.rows[1]} (both included); "
            "velocities used as they are, no mean subtracted; normalised by <v^2> over the strip"
        )
    if o.order_parameter is not None:
        zb = o.order_parameter.zero_below
        attrs["order_parameter_zero_below"] = "off" if zb is None else f"cells with -V_X < {zb:g} set to V = 0"
    if include_timing:
        attrs["created"] = created
        attrs.update({f"stats_{k}": float(v) for k, v in result.stats.items()})
    return attrs


def netcdf_encoding(ds: xr.Dataset) -> dict[str, dict]:
    """Per-variable netCDF encoding of a dataset written by the package.

    - Strings (labels such as ``component``, ``point_key``) become character
      arrays (``char name(n, stringK)``), which every CF tool reads; netCDF-4
      ``string`` variables are CF only from CF-1.8 on and older checkers reject
      them. xarray reads them back as the same strings.
    - 64-bit integers (indices, counts) are stored as 32-bit ``int`` when
      every value fits, as they always do in practice: CF-1.8 (section 2.2)
      has no 64-bit integer type (CF-1.9 added it). They read back as int32
      with the same values; a variable with a value beyond 32 bits (a
      realization index >= 2**31) stays int64.
    - Coordinates get no ``_FillValue``: CF 2.5.1 does not allow missing values
      in coordinate variables, and xarray would otherwise add NaN to every
      float coordinate.
    Data values are not changed; float data variables keep xarray's default
    encoding.
    """
    enc: dict[str, dict] = {}
    for name, var in ds.variables.items():
        e: dict = {}
        if var.dtype.kind in "OUS":
            e["dtype"] = "S1"
        elif narrows_to_int32(var):
            e["dtype"] = "int32"
        if name in ds.coords:
            e["_FillValue"] = None
        if e:
            enc[str(name)] = e
    return enc


def to_netcdf(ds: xr.Dataset, target, **kwargs) -> None:
    """``ds.to_netcdf(target, engine="netcdf4", **kwargs)`` as the package writes every netCDF file.

    With :func:`netcdf_encoding`, and one rule for labels: a string coordinate over two dims or
    more (a sweep's per-point labels ``point_key``, ``integrator``, ``dt_auto`` over the grid
    dims) is not a CF label (CF 6.1: a label variable has one dim and its string length), so no
    variable's ``coordinates`` attribute names it. xarray then lists it in the global attribute
    ``coordinates``, from which it reads it back as a coordinate; CF tools see a string variable.
    """
    wide = {n for n, c in ds.coords.items() if c.dtype.kind in "OUS" and c.ndim > 1}
    if wide:
        aux = [c for c in ds.coords if c not in ds.dims and c not in wide]
        variables = {}
        for name, var in ds.data_vars.items():
            v = var.variable.copy(deep=False)
            own = sorted(str(c) for c in aux if set(ds[c].dims) <= set(v.dims))
            v.encoding = {**v.encoding, "coordinates": " ".join(own) if own else None}
            variables[name] = v
        ds = ds.assign(variables)
    ds.to_netcdf(target, engine="netcdf4", encoding=netcdf_encoding(ds), **kwargs)


def narrows_to_int32(var: xr.Variable) -> bool:
    """True for a 64-bit integer variable whose every value fits 32 bits: it is stored as ``int32``.

    The rule of the package's netCDF files (:func:`netcdf_encoding`) and, so that a variable has
    the same dtype in both, of its Zarr stores.
    """
    if var.dtype.kind != "i" or var.dtype.itemsize <= 4:
        return False
    i32 = np.iinfo(np.int32)
    return var.size == 0 or bool(i32.min <= var.values.min() and var.values.max() <= i32.max)


def _fits_netcdf3(ds: xr.Dataset) -> bool:
    """True when every integer of ``ds`` (variables and attributes) fits netCDF-3's 32 bits."""
    i32 = np.iinfo(np.int32)

    def ok(value) -> bool:
        a = np.asarray(value)
        if a.dtype.kind == "u":
            return a.size == 0 or int(a.max()) <= i32.max
        if a.dtype.kind != "i" or a.size == 0:
            return True
        return i32.min <= int(a.min()) and int(a.max()) <= i32.max

    attrs = [ds.attrs, *(v.attrs for v in ds.variables.values())]
    if not all(ok(v) for a in attrs for v in a.values() if not isinstance(v, str)):
        return False
    return all(ok(v.values) for v in ds.variables.values() if v.dtype.kind in "iu")


def write_netcdf(ds: xr.Dataset, path: str | Path, *, force: bool = True, classic: bool = False) -> Path:
    """Write ``ds`` to ``path`` atomically (see ``membrane_nb.files.atomic_write``).

    ``classic`` writes the netCDF-3 64-bit-offset format instead of netCDF-4 (HDF5): the same
    variables, attributes and values as xarray reads them, about twice as fast for files of
    many small variables (a sweep's point files), without chunking or compression. A dataset
    that netCDF-3 cannot hold (a 64-bit integer beyond 32 bits, in a variable or an attribute,
    such as a seed >= 2**31) is written as netCDF-4 instead.

    Raises
    ------
    FileExistsError
        ``path`` exists and ``force`` is false.
    WriteError
        The write failed (a full disk, for example); nothing was left behind.
    """
    path = check_output_file(path, force=force)
    with atomic_write(path) as tmp:
        fmt = "NETCDF3_64BIT" if classic and _fits_netcdf3(ds) else "NETCDF4"
        to_netcdf(ds, tmp, format=fmt)
    return path


def load_file(path: str | Path) -> xr.Dataset:
    """Any netCDF file, loaded into memory and closed, without a check of what it holds."""
    with xr.open_dataset(path, engine="netcdf4") as ds:
        return ds.load()


def open_run(path: str | Path) -> xr.Dataset:
    """Open a run's netCDF file (loads it into memory and closes the file).

    The file must be a run (or a sweep's point file) written by the package: a file without
    the ``scene_yaml`` attribute, or a sweep's combined ``sweep.nc`` (which
    :func:`membrane_nb.sweep.open_sweep` opens), is a one-line error. The values are returned as
    stored: a copy written from :func:`~membrane_nb.units.to_physical` stays in physical units
    (:func:`~membrane_nb.units.units_system` says which, :func:`~membrane_nb.units.to_model`
    converts back).

    Raises
    ------
    SceneError
        ``path`` is not a run file of the package.
    OSError, ValueError
        ``path`` cannot be read as netCDF.

    Examples
    --------
    >>> import tempfile, pathlib, membrane_nb
    >>> from membrane_nb.io import write_netcdf
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "demo.nc"
    >>> ds = membrane_nb.run("demo", N=8, realizations=2)
    >>> _ = write_netcdf(ds, path)
    >>> again = open_run(path)
    >>> again.attrs["scene_name"], dict(again.sizes)["realization"]
    ('demo', 2)
    >>> bool((again.order_parameter == ds.order_parameter).all())
    True
    """
    from .params import SceneError

    if Path(path).is_dir():
        raise SceneError(f"{path}: is a folder, not a run file (a sweep.zarr opens with membrane_nb.sweep.open_sweep)")
    ds = load_file(path)
    if "sweep_name" in ds.attrs or "sweep_groups" in ds.attrs:
        raise SceneError(f"{path}: is a sweep's combined file, not a run; open it with membrane_nb.sweep.open_sweep")
    if "scene_yaml" not in ds.attrs:
        raise SceneError(f"{path}: is not a run file of membrane_nb (no scene_yaml attribute)")
    return ds
