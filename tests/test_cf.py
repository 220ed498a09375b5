"""CF conventions: the files pass cfchecker with 0 errors, and their units mean what they say.

cfchecker 4.1.0 and cfunits (the ``cf`` extra, installed by ``make setup``) need the UDUNITS-2 C
library (Debian: ``apt-get install libudunits2-0``, which ``.ci/run`` does); without them these
tests are skipped with the reason. UDUNITS reads "a0" and "t0" as dimensionless (powers of zero of
other units) and cannot read "f0", so a quantity in model units is written as ``units = "1"`` with
``model_units`` naming the scale (docs/model.md); ``to_physical`` writes UDUNITS strings.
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
# given files; the package uses no standard names, so empty tables check the same (and offline).
_TABLES = {
    "standard_names": "<standard_name_table><version_number>0</version_number>"
    "<last_modified>none</last_modified></standard_name_table>",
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
