"""Where each grid point goes: grid coordinates, groups of one array shape, point datasets.

A sweep's output is one rectangular dataset over the grid dims, unless the grid
varies a key that changes array shapes (``N``): then it is a tree with one
group per value of those keys (``N32``, ``N64``, ...), each a rectangular
sweep dataset over the other grid dims (the group's ``N`` is its attribute),
and a root that collects, over a dim ``N``, the variables whose shape is the
same in every group.

Every point file carries its grid values as coordinates of length-1 dims (the
same arrays as the combined dataset's, sliced), so that
``xr.open_mfdataset("DIR/point-*.nc", combine="by_coords")`` gives the combined
dataset back.
"""

from __future__ import annotations

import itertools
from collections.abc import Hashable
from dataclasses import dataclass, fields

import numpy as np
import xarray as xr

from ..observables import unit_attrs
from ..params import ModelParams
from .grid import Grid, Point, points

# what point_dataset adds to a run's dataset over the grid dims: labels (strings) and numbers
# the per-point strings are coordinates, not data variables, so that every reduction of a sweep dataset
# (mean, std, quantile over "realization", ...) applies to its numbers only
LABELS = ("point_key", "integrator", "dt_auto")
PER_POINT = (
    "point_key",
    "dt",
    "integrator",
    "dt_auto",
    "timing_wall_seconds",
    "timing_kernel_seconds",
    "timing_bond_updates_per_second",
)
# the folder of a sweep's lock files (one per point) and, for Zarr, its template marks
LOCK_DIR = ".locks"
# model keys that change array shapes: a grid over one of them is a tree of groups
SHAPE_KEYS = ("N",)
# variables that are the same at every grid point of a group (the bond table) are stored once
STATIC = ("bond_cell",)
# netCDF attributes of each model key as a grid coordinate: CF units "1" and the model unit in model_units
# (UDUNITS reads "a0" as dimensionless and cannot read "f0"; see observables.unit_attrs)
_MODEL_META = {
    f.name: {**unit_attrs(f.metadata["units"] or "1"), "long_name": f.metadata["doc"]} for f in fields(ModelParams)
}


@dataclass(frozen=True)
class Group:
    """The grid points of one array shape.

    Attributes
    ----------
    name : str
        ``""`` when the grid varies no shape key (the output is one dataset),
        else the group's path in the tree, e.g. ``"N32"``.
    values : dict
        The shape keys' values of the group, e.g. ``{"N": 32}``.
    points : list of Point
        In C order of the grid axes.
    """

    name: str
    values: dict
    points: list[Point]


def grid_dims(cfg: Grid) -> tuple[str, ...]:
    """The grid dims in file order (``kappa`` is one dim; its pairs are coordinates on it)."""
    return tuple(k for k, _ in cfg.grid)


def shape_keys(cfg: Grid) -> tuple[str, ...]:
    """The grid keys that change array shapes (see :data:`SHAPE_KEYS`)."""
    return tuple(k for k in grid_dims(cfg) if k in SHAPE_KEYS)


def groups(cfg: Grid) -> list[Group]:
    """The sweep's groups, in C order of the shape keys' axes; one unnamed group without them."""
    keys = shape_keys(cfg)
    pts = points(cfg)
    if not keys:
        return [Group("", {}, pts)]
    axes = dict(cfg.grid)
    out = []
    for combo in itertools.product(*(axes[k] for k in keys)):
        values = dict(zip(keys, combo, strict=True))
        members = [p for p in pts if all(p.coords[k] == v for k, v in values.items())]
        out.append(Group(group_name(values), values, members))
    return out


def group_name(values: dict) -> str:
    """``{"N": 32}`` -> ``"N32"``: the group's name in netCDF and Zarr."""
    return "_".join(f"{k}{v}" for k, v in values.items())


def group_of(cfg: Grid, point: Point) -> Group:
    """The group that holds ``point`` (with an empty list of points: enough to place it)."""
    keys = shape_keys(cfg)
    values = {k: point.coords[k] for k in keys}
    return Group(group_name(values) if keys else "", values, [])


def _axes(cfg: Grid) -> dict[str, tuple[str, np.ndarray, dict]]:
    """Every grid coordinate as ``name: (dim, values, attrs)`` (``kappa`` has three)."""
    coords: dict = {}
    for key, values in cfg.grid:
        meta = _MODEL_META[key]
        if key == "kappa":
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
            arr = np.array(values)
            attrs = dict(meta)
            if arr.dtype.kind in "US":  # a label (drive, far_edge): no units
                attrs.pop("units")
            coords[key] = (key, arr, attrs)
    return coords


def full_coords(cfg: Grid) -> xr.Dataset:
    """The coordinates of every grid dim over all its values (a dataset with no data variables)."""
    return xr.Dataset(coords=_axes(cfg))


def group_coords(cfg: Grid, group: Group) -> xr.Dataset:
    """The grid coordinates of ``group``: every axis but the shape keys' (the group has one value of each)."""
    return full_coords(cfg).drop_dims(list(group.values))


def group_dims(cfg: Grid) -> tuple[str, ...]:
    """The grid dims of each group: all but the shape keys'."""
    return tuple(d for d in grid_dims(cfg) if d not in SHAPE_KEYS)


def point_coords(cfg: Grid, point: Point) -> dict[str, tuple[str, np.ndarray, dict]]:
    """The grid coordinates of one point, every grid dim of length 1, as ``name: (dim, values, attrs)``."""
    index = dict(zip(grid_dims(cfg), point.index, strict=True))
    return {
        name: (dim, values[index[dim] : index[dim] + 1], attrs) for name, (dim, values, attrs) in _axes(cfg).items()
    }


def coords_dims(coords: dict) -> tuple[str, ...]:
    """The dims of a point's grid coordinates (:func:`point_coords`), in grid order."""
    return tuple(dict.fromkeys(dim for dim, _, _ in coords.values()))


def region(cfg: Grid, point: Point) -> dict[str, slice]:
    """The point's place in its group's arrays, as ``{dim: slice}`` over :func:`group_dims`."""
    return {d: slice(i, i + 1) for d, i in zip(grid_dims(cfg), point.index, strict=True) if d not in SHAPE_KEYS}


def point_dataset(run: xr.Dataset, coords: dict, key: str, wall_seconds: float) -> xr.Dataset:
    """A run's dataset as one grid point: grid dims of length 1 first, and the per-point variables.

    Parameters
    ----------
    run : xarray.Dataset
        The run's dataset (:func:`membrane_nb.io.to_dataset`).
    coords : dict
        The point's grid coordinates (:func:`point_coords`).
    key : str
        The point's identity (``point-<key>.nc``).
    wall_seconds : float
        Wall time of the point, s.

    Returns
    -------
    xarray.Dataset
        Every variable but the static ones (:data:`STATIC`) gains the grid dims in front. What may
        differ between points is over the grid dims: the labels (:data:`LABELS`, string coordinates)
        ``point_key``, the ``integrator`` the point ran with (and ``dt_auto``, the choice of
        ``run.dt: auto``); the data variables ``dt`` the point ran with, its wall time and
        throughput (``timing_*``). The run's attributes are kept, with ``point_key`` and
        ``point_wall_seconds``.
    """
    gdims = coords_dims(coords)
    ones = dict.fromkeys(gdims, 1)
    attrs = run.attrs
    per_point = {
        "point_key": (key, {"units": "1", "long_name": "file point-<key>.nc of the grid point"}),
        "dt": (float(attrs["dt"]), {**unit_attrs("t0"), "long_name": "time step dt the grid point ran with"}),
        "integrator": (
            str(attrs["integrator"]),
            {"units": "1", "long_name": "integrator the grid point ran with (euler or heun)"},
        ),
    }
    if "dt_auto" in attrs:
        per_point["dt_auto"] = (
            str(attrs["dt_auto"]),
            {"units": "1", "long_name": "how run.dt: auto chose dt and the integrator of the grid point"},
        )
    per_point["timing_wall_seconds"] = (float(wall_seconds), {"units": "s", "long_name": "wall time of the point"})
    per_point["timing_kernel_seconds"] = (
        float(attrs.get("stats_kernel_seconds", float("nan"))),
        {"units": "s", "long_name": "time the point spent in the kernels (its wall time less set-up and output)"},
    )
    per_point["timing_bond_updates_per_second"] = (
        float(attrs.get("stats_bond_updates_per_second", float("nan"))),
        {"units": "1/s", "long_name": "kernel throughput of the point"},
    )
    data_vars: dict[Hashable, xr.Variable] = {}
    labels: dict[Hashable, xr.Variable] = {}
    for name, var in run.data_vars.items():
        data_vars[name] = var.variable if name in STATIC else var.variable.set_dims({**ones, **var.sizes})
    for name, (value, vattrs) in per_point.items():
        (labels if name in LABELS else data_vars)[name] = xr.Variable(gdims, np.full((1,) * len(gdims), value), vattrs)
    ds = xr.Dataset(data_vars, coords={**run.coords, **coords, **labels})
    ds.attrs.update(attrs)
    ds.attrs["point_key"] = key
    ds.attrs["point_wall_seconds"] = float(wall_seconds)
    return ds


def labels_match(file_dims, values_of, coords: dict) -> bool:
    """True when a point file carries exactly the grid coordinates ``coords``.

    ``file_dims`` are the dims of its per-point variables; ``values_of(name, dim)`` returns the
    values of its coordinate ``name`` on ``dim``, or None when it has none. Serves xarray
    (:func:`labelled_as`) and the combine's netCDF4 reads alike.
    """
    if tuple(file_dims) != coords_dims(coords):
        return False
    for name, (dim, values, _) in coords.items():
        got = values_of(name, dim)
        if got is None or not np.array_equal(got, values):
            return False
    return True


def labelled_as(ds: xr.Dataset, coords: dict) -> bool:
    """True when the point dataset ``ds`` carries exactly the grid coordinates ``coords``.

    A point's key depends on its scene only, so a point file written by a sweep over other grid
    keys (sharing the folder) is the same result under other labels.
    """
    if "point_key" not in ds:
        return False

    def values_of(name, dim):
        return ds[name].values if name in ds.coords and ds[name].dims == (dim,) else None

    return labels_match(ds["point_key"].dims, values_of, coords)


def relabel(ds: xr.Dataset, coords: dict) -> xr.Dataset:
    """A point dataset labelled for another grid, with the grid coordinates ``coords`` instead."""
    old = list(ds["point_key"].dims)
    run = ds.drop_vars([v for v in PER_POINT if v in ds])
    run = run.drop_vars([c for c in run.coords if set(run[c].dims) & set(old)]).squeeze(old)
    return point_dataset(run, coords, ds.attrs["point_key"], float(ds.attrs["point_wall_seconds"]))
