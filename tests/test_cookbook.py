"""The cookbook: what a notebook does with an output, done to every kind of output (docs/reading.md).

Every output the package writes is read with the ecosystem's own tools (``xr.open_dataset``,
``xr.open_mfdataset``, ``xr.open_zarr``, ``xr.open_datatree``) and put through the operations a
notebook uses: ``mean``, ``std``, ``var``, ``median``, ``quantile`` and ``count`` over realizations,
``sel`` and ``where`` by grid values, ``groupby``, ``to_dataframe``, ``.plot()`` and
``DataTree.map_over_datasets``. Each result is checked against NumPy on the raw array, read with
netCDF4 or zarr-python, not with xarray.

The output kinds come from the package's own lists (``sweep --format``, ``--zarr-format``, the units
of ``convert``), and the scene observes every registered observable, so a new output kind or a new
variable fails here until it reduces like the others.
"""

from __future__ import annotations

import glob
import warnings
from pathlib import Path

import netCDF4
import numpy as np
import pytest
import xarray as xr
import yaml

from membrane_nb import observables as obs
from membrane_nb.cli import main as cli_main
from membrane_nb.convert import UNITS
from membrane_nb.sweep.driver import FORMATS
from membrane_nb.sweep.zarrstore import DONE, ZARR_FORMATS

pytest.importorskip("zarr")
pytest.importorskip("dask")
matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

R = "realization"
# one entry per registered observable: a scene that observes everything (a new observable fails
# test_the_scene_observes_every_observable until it has an entry here)
OBSERVE = {
    "row_velocity": {"times": [1.0, 2.0]},
    "order_parameter": {"every": 0.5},
    "traction": {"layers": [1, 2], "times": [2.0]},
    "velocity_correlation": {"rows": [1, 4], "times": [2.0], "max_lag": 2},
    "snapshot": {"times": [2.0]},
    "network": True,
    "final_state": True,
}
BASE = {
    "model": {"N": 6, "kappa": [0.25, 0.75], "delta": 0.1, "sigma": 0.2},
    "run": {"t_end": 2.0, "dt": 0.1, "realizations": 3, "seed": 11},
    "observe": OBSERVE,
}
# a flat sweep (dt: auto, so every per-point label is there) and a finite-size tree
GRIDS = {
    "sweep": ({"run.dt": "auto"}, {"xi": [2.0, 5.0], "kappa": [[0.5, 0.5], [0.25, 0.75]]}),
    "tree": ({}, {"N": [6, 8], "sigma": [0.1, 0.2]}),
}
QUANTILE = 0.25


def _cli(*args: str) -> None:
    assert cli_main([*args]) == 0, f"membrane-nb {' '.join(args)} failed"


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    """Every output kind, written by the command line as a user would: name -> path."""
    root = tmp_path_factory.mktemp("cookbook")
    scene = root / "scene.yaml"
    scene.write_text(yaml.safe_dump(BASE))
    out = {"run": root / "run.nc"}
    _cli("run", str(scene), "-o", str(out["run"]))
    for kind, (settings, grid) in GRIDS.items():
        sweep = {"scene": str(scene), "set": settings, "grid": grid}
        for fmt in FORMATS:
            zformats = ZARR_FORMATS if fmt == "zarr" else (None,)
            for zf in zformats:
                tag = f"{kind}-{fmt}" + (f"{zf}" if zf else "")
                (root / f"{tag}.yaml").write_text(yaml.safe_dump(sweep))
                args = ["sweep", str(root / f"{tag}.yaml"), "-o", str(root / tag), "--no-progress", "--format", fmt]
                _cli(*args, *(["--zarr-format", str(zf)] if zf else []))
                out[tag] = root / tag / ("sweep.zarr" if fmt == "zarr" else "sweep.nc")
    for name in list(out):
        for units in UNITS:
            if units != "model":  # every output is in model units; convert gives the others
                copy = root / f"{name}-{units}.nc"
                _cli("convert", str(out[name]), "-o", str(copy), "--units", units)
                out[f"{name}-{units}"] = copy
    return out


def test_the_scene_observes_every_observable():
    assert set(OBSERVE) == set(obs.OBSERVABLES), "give every observable an entry in OBSERVE"


def test_every_format_and_units_gives_an_output_kind(files):
    for kind in GRIDS:
        for fmt in FORMATS:
            assert any(k.startswith(f"{kind}-{fmt}") for k in files), (kind, fmt)
        for zf in ZARR_FORMATS:
            assert f"{kind}-zarr{zf}" in files
    for units in UNITS:
        if units != "model":
            assert {f"{k}-{units}" for k in ("run", "sweep-netcdf", "tree-netcdf")} <= set(files)


# ------------------------------------------------------------------------------------------------
# the raw arrays, read without xarray


def _raw(path: Path, group: str, name: str) -> tuple[tuple[str, ...], np.ndarray]:
    """``(dims, values)`` of variable ``name`` of ``group`` ("" for the root), read with netCDF4 or zarr."""
    if path.suffix == ".zarr":
        import zarr

        g = zarr.open_group(str(path / group) if group else str(path), mode="r")
        a = g[name]
        dims = a.metadata.dimension_names if a.metadata.zarr_format == 3 else a.attrs["_ARRAY_DIMENSIONS"]
        return tuple(dims), np.asarray(a[...])
    with netCDF4.Dataset(path) as nc:
        g = nc[group] if group else nc
        v = g.variables[name]
        v.set_auto_mask(False)
        return tuple(v.dimensions), np.asarray(v[...])


def _numbers(values: np.ndarray) -> np.ndarray:
    return values.astype(np.float64)


# ------------------------------------------------------------------------------------------------
# the datasets a notebook opens, and where their raw arrays live


def _open(name: str, path: Path) -> list[tuple[str, xr.Dataset, Path, str]]:
    """``(label, dataset, file, group)`` of every dataset of output ``name``; a tree gives every node."""
    if name.startswith("tree"):
        tree = xr.open_datatree(path, engine="zarr" if path.suffix == ".zarr" else "netcdf4", chunks={})
        return [(f"{name}:{node.path}", node.to_dataset(), path, node.path.strip("/")) for node in tree.subtree]
    if path.suffix == ".zarr":
        return [(name, xr.open_zarr(path), path, "")]
    return [(name, xr.open_dataset(path), path, "")]


def _all_datasets(files):
    for name, path in files.items():
        yield from _open(name, path)
    # a sweep's point files, one by one and together (the sweep.nc of the netCDF format is their reference)
    folder = files["sweep-netcdf"].parent
    points = sorted(glob.glob(str(folder / "point-*.nc")))
    yield "point", xr.open_dataset(points[0]), Path(points[0]), ""
    together = xr.open_mfdataset(points, combine="by_coords", data_vars="minimal", compat="equals")
    yield "open_mfdataset", together, files["sweep-netcdf"], ""


@pytest.fixture(scope="module")
def datasets(files):
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Consolidated metadata", category=UserWarning)
        out = list(_all_datasets(files))
    yield out
    for _, ds, _, _ in out:
        ds.close()


def _with_realizations(ds: xr.Dataset) -> list[str]:
    return [n for n, v in ds.data_vars.items() if R in v.dims]


def test_every_dataset_has_numbers_as_data_and_strings_as_labels(datasets):
    seen = 0
    for label, ds, _, _ in datasets:
        strings = [n for n, v in ds.data_vars.items() if v.dtype.kind in "OUST"]
        assert not strings, f"{label}: string data variables {strings}; make them coordinates or attributes"
        seen += len(ds.data_vars)
    assert seen


# ------------------------------------------------------------------------------------------------
# reductions over realizations: xarray's against NumPy's on the raw array

REDUCTIONS = {
    "mean": lambda a, ax: np.mean(a, axis=ax),
    "std": lambda a, ax: np.std(a, axis=ax),
    "var": lambda a, ax: np.var(a, axis=ax),
    "median": lambda a, ax: np.median(a, axis=ax),
    "count": lambda a, ax: np.sum(~np.isnan(a), axis=ax),
}


@pytest.mark.parametrize("op", [*REDUCTIONS, "quantile"])
def test_reductions_over_realizations_equal_numpy_on_the_raw_array(datasets, op):
    checked = 0
    for label, ds, path, group in datasets:
        if not _with_realizations(ds):
            continue
        if op == "quantile":
            reduced = ds.quantile(QUANTILE, dim=R)
        else:
            reduced = getattr(ds, op)(R)
        reduced = reduced.compute()
        for name in _with_realizations(ds):
            dims, raw = _raw(path, group, name)
            values = _numbers(raw)
            axis = dims.index(R)
            want = np.quantile(values, QUANTILE, axis=axis) if op == "quantile" else REDUCTIONS[op](values, axis)
            got = reduced[name].transpose(*[d for d in dims if d != R]).values
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-300, err_msg=f"{label}: {op} of {name}")
            checked += 1
        # a variable without realizations is kept, as it is (xarray's rule for a reduction it does not span)
        for name, v in ds.data_vars.items():
            if R not in v.dims and op in ("mean", "median", "quantile"):
                np.testing.assert_array_equal(reduced[name].values, v.values, err_msg=f"{label}: {op} of {name}")
    assert checked > 50


# ------------------------------------------------------------------------------------------------
# selection, grouping, tables, plots


def _grid_dims(ds: xr.Dataset, name: str = "order_parameter") -> list[str]:
    """The grid dims of variable ``name`` (a tree's group also has the root's ``N``, by inheritance)."""
    return [d for d in ds.attrs.get("grid_dims", "").split() if name in ds and d in ds[name].dims]


def test_sel_and_where_by_grid_values_pick_the_raw_slices(datasets):
    checked = 0
    for label, ds, path, group in datasets:
        dims = [d for d in _grid_dims(ds) if d in ds.dims and ds.sizes[d] > 1]
        if not dims or "order_parameter" not in ds:
            continue
        g = dims[0]
        value = ds[g].values[-1]
        raw_dims, raw = _raw(path, group, "order_parameter")
        take = np.take(raw, [ds.sizes[g] - 1], axis=raw_dims.index(g))
        picked = ds.sel({g: value}).order_parameter.transpose(*[d for d in raw_dims if d != g]).values
        np.testing.assert_array_equal(picked, np.squeeze(take, raw_dims.index(g)), err_msg=label)
        kept = ds.where(ds[g] == value, drop=True)
        assert kept.sizes[g] == 1, label
        np.testing.assert_array_equal(kept.order_parameter.transpose(*raw_dims).values, take, err_msg=label)
        checked += 1
    assert checked >= 6


def test_groupby_a_grid_coordinate_equals_numpy_on_the_raw_array(datasets):
    checked = 0
    for label, ds, path, group in datasets:
        dims = [d for d in _grid_dims(ds) if d in ds.dims]
        if not dims or "order_parameter" not in ds:
            continue
        g = dims[0]
        got = ds.groupby(g).mean(...).order_parameter.values
        raw_dims, raw = _raw(path, group, "order_parameter")
        axes = tuple(i for i, d in enumerate(raw_dims) if d != g)
        np.testing.assert_allclose(got, _numbers(raw).mean(axis=axes), rtol=1e-12, err_msg=label)
        # and by a label: the integrator each point ran with
        if "integrator" in ds.coords:
            # a label read lazily (Zarr, open_mfdataset: dask) is loaded first: xarray groups by known values
            ds.coords["integrator"] = ds.integrator.compute()
            means = ds.order_parameter.mean(R).groupby("integrator").mean(...)
            labels = np.asarray(ds.integrator.values).ravel()
            assert set(means.integrator.values) == set(labels), label
        checked += 1
    assert checked >= 6


def test_to_dataframe_has_a_row_per_value_and_the_raw_values(datasets):
    checked = 0
    for label, ds, path, group in datasets:
        for name in _with_realizations(ds)[:3]:
            frame = ds[name].to_dataframe()
            dims, raw = _raw(path, group, name)
            assert len(frame) == raw.size, (label, name)
            values = ds[name].transpose(*dims).to_dataframe()[name].to_numpy()
            np.testing.assert_array_equal(values, raw.ravel(), err_msg=f"{label}: {name}")
            checked += 1
    assert checked > 10


def test_plot_draws_every_variable_reduced_over_realizations(datasets):
    drawn = 0
    try:
        for label, ds, _, _ in datasets:
            for name in _with_realizations(ds):
                da = ds[name].mean(R)
                labels = {d: 0 for d in da.dims if da[d].dtype.kind in "OUST"}  # x and y: one at a time
                artists = da.isel(labels).plot()
                assert artists is not None, (label, name)
                plt.close("all")
                drawn += 1
    finally:
        plt.close("all")
    assert drawn > 20


def test_map_over_datasets_reduces_every_node_of_a_tree(files):
    for name, path in files.items():
        if not name.startswith("tree"):
            continue
        engine = "zarr" if path.suffix == ".zarr" else "netcdf4"
        with xr.open_datatree(path, engine=engine) as tree:
            std = tree.map_over_datasets(lambda d: d.std(R) if R in d.dims else d).compute()
            for node in tree.subtree:
                if "order_parameter" not in node.dataset:
                    continue
                dims, raw = _raw(path, node.path.strip("/"), "order_parameter")
                got = std[node.path].dataset.order_parameter.transpose(*[d for d in dims if d != R]).values
                np.testing.assert_allclose(got, np.std(raw, axis=dims.index(R)), rtol=1e-12, err_msg=name)


# ------------------------------------------------------------------------------------------------
# the same variable has the same dtype in netCDF and Zarr


def test_netcdf_and_zarr_give_the_same_dtypes(files):
    from membrane_nb.sweep import open_sweep

    for kind in GRIDS:
        nc = _open(f"{kind}-netcdf", files[f"{kind}-netcdf"])
        for zf in ZARR_FORMATS:
            zarr_sets = [_open(f"{kind}-zarr{zf}", files[f"{kind}-zarr{zf}"])]
            opened = open_sweep(files[f"{kind}-zarr{zf}"])
            nodes = [opened] if isinstance(opened, xr.Dataset) else [n.to_dataset() for n in opened.subtree]
            zarr_sets.append([(f"open_sweep {zf}", d, None, "") for d in nodes])
            for zs in zarr_sets:
                for (label, a, _, _), (zlabel, b, _, _) in zip(nc, zs, strict=True):
                    for n in a.variables:
                        if zf == 3 and zlabel.startswith(f"{kind}-zarr") and a[n].dtype == object:
                            # xr.open_zarr reads a format-3 store's strings as NumPy's StringDType;
                            # open_sweep gives object, as netCDF does
                            assert b[n].dtype.kind == "T", (zlabel, n)
                            continue
                        assert a[n].dtype == b[n].dtype, (label, zlabel, n, a[n].dtype, b[n].dtype)
                    assert set(b.variables) - {DONE} == set(a.variables), (label, zlabel)


# ------------------------------------------------------------------------------------------------
# stats.tidy: a long table for pandas and seaborn, its numbers against NumPy on the raw array


def _row_index(frame, dims_values: dict):
    """The rows of ``frame`` whose columns equal ``dims_values``."""
    keep = np.ones(len(frame), dtype=bool)
    for column, value in dims_values.items():
        keep &= frame[column].to_numpy() == value
    return frame[keep]


@pytest.mark.parametrize("name", ["sweep-netcdf", "sweep-zarr2", "run", "sweep-netcdf-physical"])
def test_tidy_gives_one_row_per_number_with_numpys_mean_and_standard_error(files, name):
    from membrane_nb.stats import tidy

    path = files[name]
    model = files[name.removesuffix("-physical")]  # the raw numbers in model units
    ds = xr.open_zarr(path) if path.suffix == ".zarr" else xr.open_dataset(path)
    with ds:
        table = tidy(ds, "order_parameter")
        dims, raw = _raw(model, "", "order_parameter")
        phi = table[table.variable == "order_parameter"]
        assert len(phi) == raw.size // raw.shape[dims.index(R)]
        axis = dims.index(R)
        mean, sem = raw.mean(axis=axis), raw.std(axis=axis, ddof=1) / np.sqrt(raw.shape[axis])
        coords = {d: _raw(model, "", d)[1] for d in dims if d != R}
        for index in np.ndindex(mean.shape):
            where = {("t" if d.startswith("t_") else d): coords[d][i] for d, i in zip(coords, index, strict=True)}
            (row,) = _row_index(phi, where).itertuples()
            assert row.value == pytest.approx(mean[index], rel=1e-12)
            assert row.error == pytest.approx(sem[index], rel=1e-10)
            assert row.realizations == raw.shape[axis] and row.statistic == "mean"
        assert set(phi.model_units) == {""}
        # the traction moments, pooled over realizations and columns
        moments = tidy(ds, "traction")
        dims, raw = _raw(model, "", "traction")
        pooled = np.moveaxis(raw, [dims.index(R), dims.index("column")], [-2, -1])
        pooled = pooled.reshape(*pooled.shape[:-2], -1)
        mean, std = pooled.mean(axis=-1), pooled.std(axis=-1)
        kurt = ((pooled - mean[..., None]) ** 4).mean(axis=-1) / std**4 - 3
        for stat, want in (("mean", mean), ("std", std), ("excess_kurtosis", kurt)):
            got = moments[moments.statistic == stat]
            assert len(got) == want.size
            np.testing.assert_allclose(np.sort(got.value.to_numpy()), np.sort(want.ravel()), rtol=1e-10)
            assert np.isfinite(got.error).all()
        assert set(moments[moments.statistic == "std"].model_units) == {"f0"}


def test_tidy_of_a_tree_has_a_column_n_and_every_group(files):
    from membrane_nb.stats import tidy

    with xr.open_datatree(files["tree-netcdf"]) as tree:
        table = tidy(tree, "fit")
        assert sorted(set(table.N)) == [6, 8]
        for n in (6, 8):
            dims, raw = _raw(files["tree-netcdf"], f"N{n}", "order_parameter")
            _, t = _raw(files["tree-netcdf"], f"N{n}", "t_order_parameter")
            mean = raw.mean(axis=dims.index(R))  # (sigma, t)
            for k, sigma in enumerate(_raw(files["tree-netcdf"], f"N{n}", "sigma")[1]):
                y, ok = mean[k], (t > 0) & (mean[k] > 0)
                slope = np.polyfit(np.log(t[ok]), np.log(y[ok]), 1)[0]  # least squares in log-log
                (row,) = _row_index(table, {"N": n, "sigma": sigma, "statistic": "exponent"}).itertuples()
                assert row.value == pytest.approx(slope, rel=1e-9)


def test_tidy_refuses_what_it_cannot_tabulate_in_one_line(files):
    from membrane_nb.stats import TIDY, tidy

    with xr.open_dataset(files["run"]) as ds:
        with pytest.raises(ValueError, match="observable must be one of " + ", ".join(TIDY)):
            tidy(ds, "snapshot")
        with pytest.raises(ValueError, match=r"no velocity_correlation"):
            tidy(ds.drop_vars(["velocity_correlation", "velocity_correlation_pairs"]), "velocity_correlation")


def _labels_read(ds: xr.Dataset) -> xr.Dataset:
    """docs/reading.md's one-liner: a netCDF file's labels read, so that xarray can transpose them."""
    for name in ("point_key", "integrator", "dt_auto"):
        if name in ds.coords:
            ds[name].load()
    return ds


def test_transpose_stack_and_hue_plots_work_once_the_labels_are_read(datasets, files):
    from membrane_nb.sweep import open_sweep

    opened = [(label, _labels_read(ds)) for label, ds, _, _ in datasets]
    for name, path in files.items():  # open_sweep reads them itself
        if name.startswith(("sweep", "tree")) and "physical" not in name:
            data = open_sweep(path)
            nodes = [data] if isinstance(data, xr.Dataset) else [n.to_dataset() for n in data.subtree]
            opened += [(f"open_sweep {name}", ds) for ds in nodes]
    checked = 0
    try:
        for label, ds in opened:
            grid = _grid_dims(ds)
            if len(grid) < 2:
                continue
            da = ds.order_parameter.mean(R).isel(t_order_parameter=-1)
            flipped = da.transpose(*reversed(da.dims))
            np.testing.assert_array_equal(flipped.values, da.values.T, err_msg=label)
            assert flipped.point_key.dims == tuple(reversed(da.point_key.dims)), label
            stacked = da.stack(point=tuple(reversed(grid)))
            assert stacked.sizes["point"] == da.size, label
            line = da.isel({d: 0 for d in grid[2:]})
            line.plot.line(x=grid[1], hue=grid[0])  # hue before x: xarray transposes
            plt.close("all")
            checked += 1
    finally:
        plt.close("all")
    assert checked >= 8
