"""CF conventions: the files pass cfchecker with 0 errors, and their units mean what they say.

cfchecker 4.1.0 and cfunits (the ``cf`` extra, installed by ``make setup``) need the UDUNITS-2 C
library (Debian: ``apt-get install libudunits2-0``, which ``.ci/run`` does); without them these
tests are skipped with the reason. UDUNITS reads "a0" and "t0" as dimensionless (powers of zero of
other units) and cannot read "f0", so a quantity in model units is written as ``units = "1"`` with
``model_units`` naming the scale (docs/model.md); ``to_physical`` writes UDUNITS strings.

The last tests read the files with cf-xarray (also in the ``cf`` extra; skipped without it): every
observable's time coordinate is a T axis there (``cartesian_axis = "T"``, because CF's ``axis`` and
``standard_name`` would make it a CF time coordinate, which needs a reference date), and
``guess_coord_axis`` guesses by name only.
"""

import dataclasses
import math
import re

import netCDF4
import numpy as np
import pytest
import xarray as xr

import membrane_nb
from membrane_nb import observables as obs
from membrane_nb.io import load_file, open_run, write_netcdf
from membrane_nb.params import ModelParams
from membrane_nb.sweep import open_sweep
from membrane_nb.units import A0_UM, CONVERSIONS, F0_N, T0_S, to_physical

# The checker reads the standard name, area type and region tables from cfconventions.org unless
# given files; the package uses one standard name, realization, so a table of its entry (as the CF
# table has it, canonical units 1) checks the same (and offline).
_STANDARD_NAMES = {"realization": "1", "time": "s"}  # time: for the test that shows why the files do not use it
_TABLES = {
    "standard_names": "<standard_name_table><version_number>0</version_number>"
    "<last_modified>none</last_modified>"
    + "".join(
        f'<entry id="{name}"><canonical_units>{units}</canonical_units><description></description></entry>'
        for name, units in _STANDARD_NAMES.items()
    )
    + "</standard_name_table>",
    "area_types": "<area_type_table><version_number>0</version_number><date>none</date></area_type_table>",
    "region_names": "<standardized_region_list><version_number>0</version_number><date>none</date>"
    "</standardized_region_list>",
}
# what a model unit is, in SI (UDUNITS strings), and the factor from the model unit to it
_SI = {
    "a0": ("m", A0_UM * 1e-6),
    "t0": ("s", T0_S),
    "f0": ("N", F0_N),
    "a0/t0": ("m/s", A0_UM * 1e-6 / T0_S),
    "f0/a0": ("N/m", F0_N / (A0_UM * 1e-6)),
    "f0 t0/a0": ("N s/m", F0_N * T0_S / (A0_UM * 1e-6)),
    "f0^2 t0": ("N^2 s", F0_N**2 * T0_S),
}
_ALLOWED_WARNINGS = (
    r"WARN: \(5\): variable (component|direction|end): Possible incorrect declaration of a coordinate variable\."
)
_EVERY_OBSERVABLE = {
    "row_velocity": {"times": [0.5, 1.0]},
    "order_parameter": {"every": 0.5},
    "traction": {"layers": [1, 3], "times": [1.0]},
    "velocity_correlation": {"rows": [2, 5], "times": [1.0], "max_lag": 3},
    "snapshot": {"times": [1.0]},
    "network": True,
    "final_state": True,
}
# run.dt: auto; kappa_max = 5 lowers the stability bound c0/(4 kappa_max) below 1, so the points differ in dt
_SWEEP = {
    "scene": "demo",
    "set": {
        "model.N": 6,
        "run.t_end": 2.0,
        "run.dt": "auto",
        "run.realizations": 1,
        "observe.row_velocity.times": [1.0, 2.0],
        "observe.order_parameter.every": 1.0,
        "observe.traction": {"layers": [1, 2], "times": [2.0]},
        "observe.velocity_correlation": {"rows": [1, 4], "times": [2.0], "max_lag": 2},
        "observe.snapshot": {"times": [2.0]},
        "observe.network": True,
        "observe.final_state": True,
    },
    "grid": {"sigma": [0.2], "kappa": [[0.5, 0.5], [0.5, 5.0]]},
}


@pytest.fixture(scope="module")
def cf():
    """(cfunits, cfchecker.cfchecks), or a skip that says what is missing."""
    try:
        import cfunits
        from cfchecker import cfchecks
    except ImportError as exc:
        pytest.skip(f"cfchecker/cfunits not installed ({exc}); `make setup` installs them (pip install -e '.[cf]')")
    except OSError as exc:  # cfunits loads libudunits2 when imported
        pytest.skip(f"the UDUNITS-2 C library is missing ({exc}); on Debian: apt-get install libudunits2-0")
    return cfunits, cfchecks


@pytest.fixture(scope="module")
def tables(tmp_path_factory):
    d = tmp_path_factory.mktemp("cf_tables")
    out = {}
    for name, text in _TABLES.items():
        (d / f"{name}.xml").write_text(f'<?xml version="1.0"?>\n{text}\n')
        out[name] = str(d / f"{name}.xml")
    return out


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    ds = membrane_nb.run(
        {
            "model": {"N": 8, "kappa": [0.25, 0.75], "delta": 0.1},
            "run": {"t_end": 1.0, "dt": 0.1, "realizations": 2},
            "observe": _EVERY_OBSERVABLE,
        }
    )
    return ds, write_netcdf(ds, tmp_path_factory.mktemp("cf_run") / "run.nc")


@pytest.fixture(scope="module")
def sweep_file(tmp_path_factory):
    from membrane_nb.sweep import run_sweep
    from membrane_nb.sweep.config import parse_sweep

    cfg = parse_sweep(_SWEEP)
    out = tmp_path_factory.mktemp("cf_sweep")
    return cfg, out, run_sweep(cfg, out, progress=False)


def _cfcheck(cf, tables, path):
    """cfchecker's counts and messages for one file, checked against the version its Conventions names."""
    _, cfchecks = cf
    checker = cfchecks.CFChecker(
        cfStandardNamesXML=tables["standard_names"],
        cfAreaTypesXML=tables["area_types"],
        cfRegionNamesXML=tables["region_names"],
        version=cfchecks.CFVersion(),  # auto: the version the file's Conventions attribute names
        silent=True,
    )
    checker.checker(str(path))
    counts = checker.get_counts()
    assert str(checker.version) == obs.CONVENTIONS, checker.version
    return counts, [m for m in checker.all_messages if m.startswith(("ERROR:", "WARN:", "FATAL:"))]


def _assert_passes(cf, tables, path):
    counts, messages = _cfcheck(cf, tables, path)
    print(f"cfchecker {cf[1].__version__} on {path.name}: {counts['ERROR']} errors, {counts['WARN']} warnings")
    for m in messages:
        print("   ", m)
    assert counts["FATAL"] == 0 and counts["ERROR"] == 0, messages
    # the warnings that remain are documented in docs/model.md: the string labels component, direction
    # and end share their dimension's name, like every xarray index (5)
    for m in messages:
        assert re.fullmatch(_ALLOWED_WARNINGS, m), m
    return counts


def test_run_file_with_every_observable_passes_cfchecker(cf, tables, run_file):
    ds, path = run_file
    assert set(obs.VARIABLES) <= set(ds.data_vars)
    _assert_passes(cf, tables, path)


def test_sweep_file_passes_cfchecker(cf, tables, sweep_file):
    _assert_passes(cf, tables, sweep_file[2])


def test_physical_file_passes_cfchecker(cf, tables, run_file, tmp_path):
    _, path = run_file
    _assert_passes(cf, tables, write_netcdf(to_physical(open_run(path)), tmp_path / "physical.nc"))


def _expected_model_units(f: netCDF4.Dataset) -> dict[str, str]:
    """The model unit every numeric variable of a file must carry, from the registries ("1": dimensionless)."""
    want = {name: spec.model_units for name, spec in obs.VARIABLES.items()}
    want.update({obs.time_dim(o): "t0" for o in obs.OBSERVABLES})
    want.update({p.name: p.metadata["units"] or "1" for p in dataclasses.fields(ModelParams)})
    # in a sweep the kappa axis is an index (dimensionless) whose stiffness ranges are kappa_min, kappa_max
    want.update(kappa="1", kappa_min="f0/a0", kappa_max="f0/a0", dt="t0")
    return {name: want.get(name, "1") for name in f.variables}


def _check_units(cf, path):
    cfunits, _ = cf
    with netCDF4.Dataset(path) as f:
        want = _expected_model_units(f)
        for name, var in f.variables.items():
            attrs = {a: var.getncattr(a) for a in var.ncattrs()}
            if var.dtype.kind == "S":  # a label: no unit, or "1"
                assert attrs.get("units", "1") == "1" and "model_units" not in attrs, name
                continue
            assert "units" in attrs, f"{name} has no units"
            u = cfunits.Units(attrs["units"])
            assert u.isvalid, f"{name}: units {attrs['units']!r} do not parse in UDUNITS"
            if name.startswith("timing_"):  # measured on the machine: SI
                assert not u.equivalent(cfunits.Units("1")), name
                continue
            # the value is a pure number; the scale it is a number of is model_units
            assert attrs["units"] == "1", f"{name}: units {attrs['units']!r}"
            assert attrs.get("model_units", "1") == want[name], (name, attrs)
            assert attrs.get("model_units", "1") in obs.MODEL_UNITS
        assert f.getncattr("Conventions") == obs.CONVENTIONS
        assert "membrane_nb" in f.getncattr("history")
        assert f.getncattr("model_units_scales") == obs.MODEL_UNITS_SCALES
        for c in ("component", "direction", "end"):
            if c in f.variables:
                assert f.variables[c].long_name
        for name, var in f.variables.items():
            if name in f.dimensions or name in ("cell_row", "cell_column", "kappa_min", "kappa_max"):
                assert "_FillValue" not in var.ncattrs(), name
            assert var.dtype.kind not in "iu" or var.dtype.itemsize <= 4, (name, var.dtype)  # no int64 in CF-1.8


def test_run_file_units_parse_and_model_units_are_as_declared(cf, run_file):
    _check_units(cf, run_file[1])


def test_sweep_file_units_parse_and_model_units_are_as_declared(cf, sweep_file):
    _check_units(cf, sweep_file[2])


def test_model_units_are_not_in_units_because_udunits_misreads_them(cf):
    cfunits, _ = cf
    for mu in obs.MODEL_UNITS[1:]:
        u = cfunits.Units(mu)
        assert not u.isvalid or u.equivalent(cfunits.Units("1")), mu  # what the files used to say


def test_to_physical_gives_udunits_strings_of_the_right_dimension_and_size(cf, run_file, sweep_file):
    cfunits, _ = cf
    seen = set()
    for path in (run_file[1], sweep_file[2]):
        ds = load_file(path)  # a run file and a sweep.nc
        ph = to_physical(ds)
        for name in ph.variables:
            attrs = ph[name].attrs
            assert "model_units" not in attrs, name  # nothing is left in model units
            if "converted_from_model_units" not in attrs:
                assert ds[name].attrs.get("model_units") is None, name
                continue
            mu = attrs["converted_from_model_units"]
            assert mu == ds[name].attrs["model_units"]
            seen.add(mu)
            u = cfunits.Units(attrs["units"])
            si, factor = ("Pa", F0_N / (A0_UM * 1e-6) ** 2) if name == "traction" else _SI[mu]
            assert u.isvalid and u.equivalent(cfunits.Units(si)), (name, attrs["units"], si)
            # the factor to_physical applied, read in UDUNITS, is the model unit's size in SI
            v, p = ds[name].values.astype(float), ph[name].values
            k = np.flatnonzero(v.ravel() != 0)[0]
            ratio = p.ravel()[k] / v.ravel()[k]
            assert float(cfunits.Units.conform(ratio, u, cfunits.Units(si))) == pytest.approx(factor, rel=1e-12), name
        again = to_physical(ph)  # converting twice changes nothing
        for name in ph.variables:
            np.testing.assert_array_equal(again[name].values, ph[name].values)
    assert seen == {"a0", "t0", "a0/t0", "f0", "f0/a0", "f0^2 t0"}, seen  # f0 t0/a0 (c0) is never gridded here


def test_sweep_records_dt_and_integrator_per_point(sweep_file):
    from membrane_nb.sweep.grid import points

    cfg, out, path = sweep_file
    ds = open_sweep(path)
    assert "dt" not in ds.attrs and "integrator" not in ds.attrs  # they are not the same for every point
    gdims = tuple(ds.attrs["grid_dims"].split())
    assert ds["dt"].dims == gdims and ds["integrator"].dims == gdims and ds["dt_auto"].dims == gdims
    for p in points(cfg):
        point = open_run(out / p.filename)
        sel = dict(zip(gdims, p.index, strict=True))
        assert float(ds["dt"].isel(sel)) == point.attrs["dt"]
        assert str(ds["integrator"].isel(sel).values) == point.attrs["integrator"]
        assert str(ds["dt_auto"].isel(sel).values) == point.attrs["dt_auto"]
        assert str(ds["point_key"].isel(sel).values) == p.key
    assert len(set(ds["dt"].values.ravel())) > 1  # what a global attribute used to hide
    bound = ModelParams(kappa=(0.5, 5.0)).dt_bound
    assert (ds["dt"].sel(kappa=1) <= bound).all() and math.isfinite(bound)


def test_values_read_back_unchanged_and_labels_as_strings(run_file):
    ds, path = run_file
    with netCDF4.Dataset(path) as f:
        assert f.variables["component"].dtype == np.dtype("S1")
        assert f.variables["component"].dimensions == ("component", "string1")
    back = open_run(path)
    assert set(back.variables) == set(ds.variables)
    for name in ds.variables:  # char arrays and 32-bit integers on disk; the same values in memory
        np.testing.assert_array_equal(back[name].values, ds[name].values, strict=ds[name].dtype.kind == "f")
    assert list(back.component.values) == ["x", "y"]
    assert list(back.direction.values) == list(obs.DIRECTIONS) and list(back.end.values) == ["upper", "lower"]
    np.testing.assert_array_equal(back["traction"].sel(component="x").values, ds["traction"].sel(component="x"))


def test_integers_beyond_32_bits_stay_int64():
    from membrane_nb.io import netcdf_encoding

    ds = xr.Dataset(
        {"n": ("realization", np.array([0, 5], dtype=np.int64))},
        coords={"realization": np.array([2**31, 2**31 + 1], dtype=np.int64)},
    )
    enc = netcdf_encoding(ds)
    assert enc["n"] == {"dtype": "int32"} and enc["realization"] == {"_FillValue": None}


def test_the_scales_in_the_files_are_those_to_physical_uses():
    assert f"a0 = {A0_UM:g} um" in obs.MODEL_UNITS_SCALES
    assert f"t0 = {T0_S:g} s" in obs.MODEL_UNITS_SCALES
    assert f"f0 = {F0_N:g} N" in obs.MODEL_UNITS_SCALES
    assert set(obs.MODEL_UNITS[1:]) == set(CONVERSIONS)


# -- time, index and grid coordinates as cf-xarray and the CF checkers read them (docs/model.md) ------


@pytest.fixture(scope="module")
def cf_xarray():
    return pytest.importorskip("cf_xarray", reason="cf-xarray is not installed (pip install -e '.[cf]')")


@pytest.fixture(scope="module")
def tree_and_store(sweep_file, tmp_path_factory):
    """A sweep over N (a tree of groups) and the test sweep as a Zarr store."""
    from membrane_nb.sweep import run_sweep
    from membrane_nb.sweep.config import parse_sweep

    out = tmp_path_factory.mktemp("cf_tree")
    tree = parse_sweep({**_SWEEP, "grid": {"N": [6, 8], "sigma": [0.2]}})
    store = run_sweep(parse_sweep(_SWEEP), out / "zarr", progress=False, fmt="zarr")
    return run_sweep(tree, out / "tree", progress=False), store


def _assert_time_axes(ds: xr.Dataset, where: str) -> None:
    """Every observable's time coordinate is a T axis to cf-xarray, as numbers; nothing is an X, Y or Z."""
    times = sorted(obs.time_dim(k) for k in obs.OBSERVABLES if obs.time_dim(k) in ds.coords)
    assert times, where
    assert ds.cf.axes == {"T": times}, (where, ds.cf.axes)
    for name, var in ds.data_vars.items():  # each variable finds its own time: var.cf["T"]
        own = [d for d in var.dims if d in times]
        if own:
            assert var.cf["T"].name == own[0], (where, name)
        else:
            assert "T" not in var.cf.axes, (where, name)
    for t in times:
        # not decoded into dates, and none of the attributes that make a CF time coordinate (see below)
        assert ds[t].dtype == np.float64, (where, t, ds[t].dtype)
        assert ds[t].attrs["cartesian_axis"] == "T" and not {"axis", "standard_name", "calendar"} & set(ds[t].attrs)
    assert ds.cf["realization"].name == "realization", where  # by its CF standard name


def test_every_time_coordinate_is_a_t_axis_in_every_kind_of_file(cf_xarray, run_file, sweep_file, tree_and_store):
    ds, path = run_file
    tree, store = tree_and_store
    _assert_time_axes(ds, "the run's dataset")
    _assert_time_axes(xr.open_dataset(path), "a run file, as xarray opens it")
    _assert_time_axes(to_physical(open_run(path)), "its to_physical copy (times in h)")
    _assert_time_axes(xr.open_dataset(sweep_file[2]), "sweep.nc")
    _assert_time_axes(open_sweep(store), "sweep.zarr")
    nodes = open_sweep(tree)
    for node in nodes.subtree:
        _assert_time_axes(node.to_dataset(), f"{tree} {node.path}")
    assert to_physical(ds)["t_order_parameter"].attrs["units"] == "h"


def test_the_checkers_refuse_axis_t_and_standard_name_time_on_times_without_a_reference_date(
    cf, tables, run_file, tmp_path
):
    """Why the time coordinates say T with cartesian_axis: the CF marks would make them CF time coordinates.

    A coordinate with ``axis = "T"`` or ``standard_name = "time"`` is a time coordinate (CF-1.8 4.4),
    whose units must be "<time unit> since <datetime>": model time has units "1", a physical copy's
    "h" (since the start of the run, which has no date).
    """
    _, path = run_file
    physical = write_netcdf(to_physical(open_run(path)), tmp_path / "physical.nc")
    for src, attrs in ((path, {"axis": "T"}), (physical, {"axis": "T"}), (physical, {"standard_name": "time"})):
        copy = tmp_path / "marked.nc"
        copy.write_bytes(src.read_bytes())
        with netCDF4.Dataset(copy, "a") as f:
            f.variables["t_order_parameter"].setncatts(attrs)
        counts, messages = _cfcheck(cf, tables, copy)
        assert "ERROR: (4.4): variable t_order_parameter: Invalid units and/or reference time" in messages, (
            src.name,
            attrs,
            messages,
        )


def test_guess_coord_axis_guesses_by_name_only_and_leaves_time_and_lattice_alone(cf_xarray, run_file, sweep_file):
    """cf-xarray's guess_coord_axis: nothing in a run file; in a sweep, grid axes by their names alone.

    It matches names against cf_xarray.criteria.regex ("sigma" as the atmosphere's sigma coordinate is
    Z, a name that starts with x or i is X) and adds ``axis``, skipping only a coordinate that already
    is an axis; an attribute cannot keep ``xi`` or ``sigma`` out without making it one. The files need
    no guesses: their axes are in their attributes (docs/model.md).
    """
    from cf_xarray.criteria import regex

    ds = open_run(run_file[1])
    guessed = ds.cf.guess_coord_axis()
    assert {n: guessed[n].attrs for n in ds.coords} == {n: ds[n].attrs for n in ds.coords}
    sweep = open_sweep(sweep_file[2])
    guessed = sweep.cf.guess_coord_axis()
    changed = {n for n in sweep.coords if guessed[n].attrs != sweep[n].attrs}
    by_name = {n for n in sweep.coords if any(p.match(str(n).lower()) for p in regex.values())}
    assert "sigma" in changed and changed == by_name, (changed, by_name)
    assert not changed & ({obs.time_dim(k) for k in obs.OBSERVABLES} | set(obs.COORDINATES))
