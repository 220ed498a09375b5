"""Combining the point files of a finished sweep into ``sweep.nc``, one point at a time.

The combined file is created with its full shape and filled point by point, so
a combine holds about one point in memory whatever the number of points:

1. xarray writes the file's layout from the first point: coordinates, the
   static variables, attributes;
2. one pass over the points (each file opened once, with netCDF4) copies each
   point's large variables into their place, variable by variable, exactly as
   the point file stores them (type, attributes, fill value), in pieces of at
   most 8 MiB that are also the chunks (a chunk never spans two points); it
   checks that the coordinates agree between the points and that each file is
   labelled for its place, and collects the small per-point variables;
3. xarray writes those per-point variables.

A grid over ``N`` gives a tree (netCDF groups ``N32``, ``N64``, ...; see
:mod:`membrane_nb.sweep.layout`); the root then collects, over a dim ``N``, the
variables whose dims and coordinates are the same in every group.
"""

from __future__ import annotations

import contextlib
import itertools
import math
from collections.abc import Hashable
from pathlib import Path

import numpy as np
import xarray as xr
import yaml

from ..files import atomic_write, raise_held
from ..io import to_netcdf
from .grid import Point
from .layout import (
    LABELS,
    STATIC,
    Group,
    full_coords,
    grid_dims,
    group_coords,
    group_dims,
    groups,
    labels_match,
    point_coords,
    region,
    shape_keys,
)
from .zarrstore import DONE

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
    "backend",
    "velocity_definition",
    "units_system",
    "units_note",
    "model_units_scales",
    "Conventions",
    "noise_tails",
    "velocity_correlation_note",
    "order_parameter_zero_below",
)
# a point's variable is copied (and chunked) in pieces of at most this many bytes along its leading own
# dims: a netCDF4 write holds a few copies of what it writes, so pieces keep the combine's memory small
PIECE_BYTES = 8 * 2**20


def sweep_attrs(cfg, first: dict, group: str = "", into: str = "sweep.nc") -> dict:
    """Global attributes of a combined sweep (or of one of its groups) from its first point's attributes.

    No time is recorded: the combined data are the same whenever, however and in how many restarts
    the sweep ran (only ``timing_*`` differ); each point file's history has the time its point ran.
    """
    gdims = grid_dims(cfg)
    attrs = {k: first[k] for k in _KEPT_ATTRS if k in first and k not in gdims}
    n = math.prod(cfg.shape)
    how = f"run into point-<key>.nc and combined into {into}" if into.endswith(".nc") else f"written into {into}"
    attrs.update(
        title=f"membrane_nb sweep {cfg.name}" + (f", group {group}" if group else ""),
        history=f"membrane_nb {first.get('membrane_nb_version', '?')}: sweep {cfg.name}, {n} grid points {how}",
        sweep_name=cfg.name,
        sweep_yaml=cfg.text,
        base_scene_yaml=yaml.safe_dump(cfg.base, sort_keys=False, default_flow_style=None),
        grid_dims=" ".join(gdims),
        common_random_numbers="realization r uses the same random numbers at every grid point",
    )
    if group:
        attrs["sweep_group"] = group
    return attrs


def _streamed(var: xr.Variable, gdims: tuple[str, ...]) -> bool:
    """True for the variables copied point by point: numbers with dims besides the grid's."""
    return var.dtype.kind in "biuf" and any(d not in gdims for d in var.dims)


class _Schema:
    """What the first point of a group fixes: variable names and kinds, coordinates, attributes."""

    def __init__(self, ds: xr.Dataset, gdims: tuple[str, ...]):
        # the per-point labels (string coordinates over the grid dims) are collected like the small variables
        self.labels = [n for n in LABELS if n in ds.coords]
        self.names = [*ds.data_vars, *self.labels]
        self.streamed = [n for n in self.names if n not in STATIC and _streamed(ds[n].variable, gdims)]
        self.small = [n for n in self.names if n not in STATIC and n not in self.streamed]
        self.static = {n: ds[n].load() for n in self.names if n in STATIC}
        self.coords = {str(n): c.load() for n, c in ds.coords.items() if not set(c.dims) & set(gdims)}
        self.attrs = dict(ds.attrs)
        self.var_attrs = {n: dict(ds[n].attrs) for n in self.names}


def _write_group(cfg, group: Group, files: list[Path], target: Path, mode: str) -> None:
    """Write one group (or the whole sweep) into ``target``, opening each point file once.

    xarray writes the layout (coordinates, the static variables, attributes) from the first
    point; netCDF4 then creates the large variables as the point files store them and copies
    each point's into its place; the per-point variables over the grid dims, collected on the
    way, are written last with xarray.
    """
    import netCDF4

    gdims = grid_dims(cfg)
    with xr.open_dataset(files[0], engine="netcdf4") as first:
        schema = _Schema(first, gdims)
    coords = group_coords(cfg, group)
    layout = xr.Dataset(dict(schema.static), coords={**schema.coords, **coords.coords})
    layout.attrs.update(sweep_attrs(cfg, schema.attrs, group.name))
    layout.attrs.update(group.values)
    to_netcdf(layout, target, mode=mode, group=group.name or None)
    small: dict[str, list] = {n: [] for n in schema.small}
    with _no_chunk_cache(), netCDF4.Dataset(target, "a") as nc:
        g = nc.groups[group.name] if group.name else nc
        g.set_auto_maskandscale(False)
        reference: dict[str, np.ndarray] = {}
        for k, (p, f) in enumerate(zip(group.points, files, strict=True)):
            with netCDF4.Dataset(f) as src:
                src.set_auto_maskandscale(False)
                if k == 0:
                    _define(g, src, schema.streamed, gdims, group)
                    reference = {n: src.variables[n][...] for n in schema.coords}
                _check(src, p, schema, reference, point_coords(cfg, p))
                where = region(cfg, p)
                for name in schema.streamed:
                    _copy(src.variables[name], g.variables[name], where, gdims)
                for name in schema.small:
                    small[name].append(np.asarray(src.variables[name][...]).reshape(-1))
            raise_held()  # an interruption held during the write takes effect between points
    dims = group_dims(cfg)
    shape = tuple(coords.sizes[d] for d in dims)
    values = {n: (dims, np.concatenate(small[n]).reshape(shape), schema.var_attrs[n]) for n in schema.small}
    per_point = xr.Dataset(
        {n: v for n, v in values.items() if n not in schema.labels},
        coords={**coords.coords, **{n: v for n, v in values.items() if n in schema.labels}},
    )
    to_netcdf(per_point, target, mode="a", group=group.name or None)


@contextlib.contextmanager
def _no_chunk_cache():
    """Open netCDF-4 files without HDF5's chunk cache while the block runs.

    Whole chunks are written, so the cache only holds memory: measured, with netCDF's default
    cache the combine of 67 MB points peaked 145 MB above its start, without it 8 MB.
    """
    import netCDF4

    old = netCDF4.get_chunk_cache()
    netCDF4.set_chunk_cache(size=0, nelems=0)
    try:
        yield
    finally:
        netCDF4.set_chunk_cache(*old)


def _piece(shape: tuple[int, ...], itemsize: int) -> tuple[int, ...]:
    """The block of a variable's own dims (``shape``) that one piece (and chunk) covers.

    The trailing dims are kept whole, and the leading ones cut, so that a piece holds at most
    :data:`PIECE_BYTES` (or one element of the leading dims, when a trailing slab is larger).
    """
    block = list(shape)
    for i in range(len(block)):
        rest = math.prod(block[i + 1 :]) * itemsize
        block[i] = max(1, min(shape[i], PIECE_BYTES // max(rest, 1)))
        if math.prod(block[i:]) * itemsize <= PIECE_BYTES or rest <= PIECE_BYTES:
            break
    return tuple(block)


def _define(g, src, names: list[str], gdims: tuple[str, ...], group: Group) -> None:
    """Create the large variables in group ``g`` as ``src`` (the first point file) stores them.

    A chunk is one point's variable, or a piece of it along its leading own dims when that is
    larger than :data:`PIECE_BYTES` (:func:`_piece`).
    """
    for name in names:
        v = src.variables[name]
        dims = [d for d in v.dimensions if d not in group.values]  # the shape keys' dims are the group's
        for d in dims:
            if d not in g.dimensions:
                g.createDimension(d, len(src.dimensions[d]))
        attrs = {a: v.getncattr(a) for a in v.ncattrs()}
        fill = attrs.pop("_FillValue", False)
        own = tuple(len(src.dimensions[d]) for d in dims if d not in gdims)
        chunks = None  # a variable with an empty dim: netCDF's choice
        if all(own):
            block = iter(_piece(own, v.dtype.itemsize))
            chunks = [1 if d in gdims else next(block) for d in dims]
        out = g.createVariable(name, v.dtype, dims, fill_value=fill, chunksizes=chunks)
        out.setncatts(attrs)


def _copy(src, dst, where: dict[str, slice], gdims: tuple[str, ...]) -> None:
    """Copy one point's variable from its file into its region of ``dst``, a piece at a time."""
    own = [d for d in dst.dimensions if d not in gdims]
    sizes = {d: n for d, n in zip(dst.dimensions, dst.shape, strict=True)}
    if not all(sizes[d] for d in own):
        return  # nothing to copy
    block = dict(zip(own, _piece(tuple(sizes[d] for d in own), dst.dtype.itemsize), strict=True))
    starts = [range(0, sizes[d], block[d]) for d in own]
    for corner in itertools.product(*starts):
        piece = {d: slice(c, min(sizes[d], c + block[d])) for d, c in zip(own, corner, strict=True)}
        s_index = tuple(piece.get(d, slice(None)) for d in src.dimensions)  # its grid dims have length 1
        d_index = tuple(piece[d] if d in piece else where.get(d, slice(None)) for d in dst.dimensions)
        slot = tuple(piece[d].stop - piece[d].start if d in piece else 1 for d in dst.dimensions)
        dst[d_index] = np.reshape(src[s_index], slot)


def _check(src, p: Point, schema: _Schema, reference: dict[str, np.ndarray], coords: dict) -> None:
    """A point file must have the first one's variables and coordinates, and its own grid labels."""
    names = [n for n in src.variables if n in schema.var_attrs]
    if sorted(names) != sorted(schema.names):
        raise ValueError(f"{p.label}: its point file has other variables than the first point's")

    def values_of(name, dim):
        return src.variables[name][...] if name in src.variables else None

    # (the dims of dt: point_key has a string-length dim too)
    if not labels_match(src.variables["dt"].dimensions, values_of, coords):  # relabelled by another sweep
        raise ValueError(f"{p.label}: its point file is labelled for another grid; run the sweep again to relabel it")
    for name, values in reference.items():
        if name not in src.variables or not np.array_equal(src.variables[name][...], values):
            raise ValueError(f"coordinate {name} differs between grid points ({p.label})")


_MOMENTS = ("mean", "std", "excess_kurtosis")


def _traction_moments(ds: xr.Dataset) -> dict[str, xr.DataArray]:
    """The traction's mean, std and excess kurtosis over realizations and columns (stats.traction_moments)."""
    from ..stats import traction_moments

    m = traction_moments(ds)
    out = {}
    for name in _MOMENTS:
        v = m[name]
        out[f"traction_{name}"] = v.assign_attrs(long_name=f"{v.attrs['long_name']} over realizations and columns")
    return out


def _same_shape(name: Hashable, a: xr.Dataset, b: xr.Dataset, gdims: set[str]) -> bool:
    """True when variable ``name`` has the same own dims, sizes and coordinates in groups ``a`` and ``b``."""
    own = [d for d in a[name].dims if d not in gdims]
    if name not in b.data_vars or [d for d in b[name].dims if d not in gdims] != own:
        return False
    return all(
        a.sizes[d] == b.sizes[d] and (d not in a.coords or np.array_equal(a[d].values, b[d].values)) for d in own
    )


def collected(parts: list[xr.Dataset], cfg, names: list[str], into: str = "sweep.nc") -> xr.Dataset:
    """The root of a tree: the variables whose dims and coordinates agree in every group, over the shape key.

    ``parts`` are the groups' datasets (opened lazily: only the kept variables are read),
    ``names`` their names.
    """
    (key,) = shape_keys(cfg)
    gdims = set(grid_dims(cfg))
    first = parts[0]
    keep = [n for n in first.data_vars if n not in STATIC and all(_same_shape(n, first, ds, gdims) for ds in parts[1:])]
    extra = []
    if "traction" in first.data_vars and "traction" not in keep:  # its moments are shape-free
        parts = [ds.assign(_traction_moments(ds)) for ds in parts]
        first = parts[0]
        extra = [f"traction_{m}" for m in _MOMENTS]
    keep += extra
    if keep:
        dims = set().union(*(first[n].dims for n in keep))
        subs = [ds[keep].drop_vars([c for c in ds[keep].coords if not set(ds[c].dims) <= dims]) for ds in parts]
        # the per-point labels are over the shape key too, like the per-point numbers, even where equal
        labels = [n for n in LABELS if n in subs[0].coords]
        subs = [ds.reset_coords(labels) for ds in subs]
        axis = full_coords(cfg)[key]
        root = xr.concat(subs, dim=axis, data_vars="all", coords="different", compat="equals", join="exact")
        root = root.transpose(*grid_dims(cfg), ...).assign_coords({key: axis}).set_coords(labels)
        # C order: zarr 3.1 scrambles an F-ordered array of strings that covers a chunk exactly
        # (zarr-python issue 3558, fixed by pull request 4116)
        root = root.copy(data={n: np.require(v.values, requirements="C") for n, v in root.data_vars.items()})
    else:
        root = xr.Dataset()
    root.attrs = sweep_attrs(cfg, first.attrs, into=into)
    root.attrs["sweep_groups"] = " ".join(names)
    return root


def write_combined(cfg, out_dir: str | Path, path: str | Path) -> Path:
    """Combine the point files in ``out_dir`` into ``path`` (atomically, streaming).

    Parameters
    ----------
    cfg : SweepConfig
    out_dir : path
        Folder of the finished point files ``point-<key>.nc``.
    path : path
        The combined file (``sweep.nc``): one dataset over the grid dims, or, with ``N`` in the
        grid, a tree of one group per ``N`` and a root over ``N`` (see the module's docstring).

    Returns
    -------
    Path of the combined file.
    """
    out_dir, path = Path(out_dir), Path(path)
    gs = groups(cfg)
    with atomic_write(path) as tmp:
        for k, g in enumerate(gs):
            _write_group(cfg, g, [out_dir / p.filename for p in g.points], tmp, "w" if k == 0 else "a")
        if gs[0].name:
            parts = [xr.open_dataset(tmp, group=g.name, engine="netcdf4") for g in gs]
            try:  # only what the root keeps is read
                root = collected(parts, cfg, [g.name for g in gs]).load()
            finally:
                for ds in parts:
                    ds.close()
            to_netcdf(root, tmp, mode="a")
    return path


def open_sweep(path: str | Path) -> xr.Dataset | xr.DataTree:
    """Open a combined sweep: a dataset, or a tree (``xarray.DataTree``) when the grid varies ``N``.

    Parameters
    ----------
    path : path
        ``sweep.nc``, or the folder ``sweep.zarr`` of ``--format zarr``; both open lazily.

    Returns
    -------
    xarray.Dataset or xarray.DataTree
        The grid axes first in every variable (docs/sweeps.md). A Zarr store's completion marks
        (``point_done``) are left out, and its strings have the dtype they have in ``sweep.nc``,
        ``object`` (zarr-python reads a format-3 store's strings as NumPy's ``StringDType``).
        :func:`run_sweep`'s example opens one.
    """
    path = Path(path)
    engine = "zarr" if path.is_dir() or path.suffix == ".zarr" else "netcdf4"
    with xr.open_dataset(path, engine=engine) as root:
        tree = "sweep_groups" in root.attrs
    fix = as_netcdf_strings if engine == "zarr" else _labels_loaded
    if tree:
        return xr.open_datatree(path, engine=engine).map_over_datasets(fix)
    return fix(xr.open_dataset(path, engine=engine).drop_vars(DONE, errors="ignore"))


def _labels_loaded(ds: xr.Dataset) -> xr.Dataset:
    """``ds`` with its per-point labels read into memory (a few bytes per grid point).

    xarray (2026.9) reads a netCDF character array lazily through a wrapper that cannot be
    transposed, so a label over two grid dims or more, read lazily, makes ``transpose``, ``stack``
    and ``plot.line(hue=...)`` of every variable that carries it fail; loaded, it cannot.
    """
    for name in LABELS:
        if name in ds.coords:
            ds[name].load()  # in place: every variable of ds carries the loaded label
    return ds


def as_netcdf_strings(ds: xr.Dataset, kinds: str = "T") -> xr.Dataset:
    """Strings of the dtype ``kinds`` as ``object``, as netCDF gives them.

    By default NumPy's ``StringDType`` (zarr-python's for format 3); ``"TU"`` also fixed-width ``str``.
    """
    strings = {n: v.astype(object) for n, v in ds.variables.items() if v.dtype.kind in kinds}
    if not strings:
        return ds
    return ds.assign_coords({n: v for n, v in strings.items() if n in ds.coords}).assign(
        {n: v for n, v in strings.items() if n not in ds.coords}
    )
