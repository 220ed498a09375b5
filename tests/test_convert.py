"""``membrane-nb convert``: run files, sweeps and trees in physical units that pint reads right, and back.

The expected dimension of each variable is written here from the physics of the model, not read
from the package: a0 = 20 um (cell spacing), t0 = 36 s, f0 = 2e-6 N (the paper's numerical
estimates); a velocity is a length per time, a traction a force per cell over the cell's area a0^2
(a stress), the drag c0 a force per velocity, the noise strength sigma a force squared times a
time (<eta eta> = 2 sigma delta(t)), a bond stiffness a force per length.
"""

import os
import re
import subprocess
import sys

import numpy as np
import pytest
import xarray as xr
import yaml

import membrane_nb
from membrane_nb import cli
from membrane_nb.files import claim_output
from membrane_nb.io import load_file, write_netcdf
from membrane_nb.sweep import open_sweep
from membrane_nb.units import to_model, to_physical, units_system

A0_M, T0_S, F0_N = 20e-6, 36.0, 2e-6  # the paper's estimates, in SI

# (length, time, force) exponents of each quantity: its value in model units times
# a0^L t0^T f0^F is its value in SI
LENGTH, TIME, FORCE = (1, 0, 0), (0, 1, 0), (0, 0, 1)
VELOCITY = (1, -1, 0)
STRESS = (-2, 0, 1)  # a force per cell over the cell's area a0^2: a pressure
STIFFNESS = (-1, 0, 1)  # a spring constant: force per length
DRAG = (-1, 1, 1)  # c0: force = c0 x velocity, so force x time / length
NOISE = (0, 1, 2)  # sigma: <eta(t) eta(t')> = 2 sigma delta(t - t'), a force squared times a time
DIMENSIONED = {
    **dict.fromkeys(["position", "position0", "final_displacement", "bond_rest_length"], LENGTH),
    **dict.fromkeys(["a0", "delta", "epsilon"], LENGTH),  # model keys as grid coordinates
    **dict.fromkeys(["velocity", "row_velocity"], VELOCITY),
    **dict.fromkeys(["traction", "traction_mean", "traction_std"], STRESS),
    **dict.fromkeys(["bond_stiffness", "kappa_min", "kappa_max"], STIFFNESS),
    "dt": TIME,
    "c0": DRAG,
    "sigma": NOISE,
    "F0": FORCE,
}
# measured quantities, in SI in every file: (dimension exponents, factor 1)
MEASURED = {"timing_wall_seconds": TIME, "timing_kernel_seconds": TIME, "timing_bond_updates_per_second": (0, -1, 0)}
DIMENSIONLESS = {
    "row_order_parameter",  # phi_n = -<V_X>_n / <|V|>_n, a ratio of velocities
    "order_parameter",
    "velocity_correlation",  # normalised by <v^2>
    "velocity_correlation_pairs",  # a count
    "traction_excess_kurtosis",  # a ratio of moments
    "final_step",  # a count of steps
    "xi",  # the PM decay length, counted in rows
    "N",  # rows
    "kappa",  # the index of a stiffness range in a grid over kappa ranges
    *("bond_cell", "realization", "row", "layer", "column", "cell", "cell_row", "cell_column", "bond", "lag"),
}
LABELS = {"component", "direction", "end", "point_key", "integrator", "dt_auto", "drive"}

BASE = {
    "model": {"N": 6, "drive": "pm", "xi": 3.0, "kappa": [0.25, 0.75], "sigma": 0.2, "epsilon": 0.05},
    "run": {"t_end": 2.0, "dt": 0.1, "realizations": 2},
    "observe": {
        "traction": {"layers": [1, 2], "times": [1.0, 2.0]},
        "order_parameter": {"every": 1.0},
        "row_velocity": {"times": [2.0]},
        "velocity_correlation": {"rows": [1, 3], "times": [2.0], "max_lag": 2},
        "snapshot": {"times": [0.0, 2.0]},
        "network": True,
        "final_state": True,
    },
}
# every model key with a unit as a grid coordinate (c0 with two values, so that the grid has a point each)
MODEL_KEYS = {
    "c0": [10.0, 20.0],
    "F0": [1.0],
    "kappa": [0.5],
    "delta": [0.025],
    "epsilon": [0.05],
    "xi": [3.0],
    "a0": [1.0],
    "sigma": [0.2],
    "drive": ["pm"],
}


def _sweep(folder, grid, fmt="netcdf"):
    from membrane_nb.sweep.config import parse_sweep
    from membrane_nb.sweep.driver import run_sweep

    scene = folder / "base.yaml"
    scene.write_text(yaml.safe_dump(BASE))
    name = "_".join(grid) + ("_zarr" if fmt == "zarr" else "")
    return run_sweep(parse_sweep({"scene": str(scene), "grid": grid}), folder / name, progress=False, fmt=fmt)


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    """The model-units files of each kind: a run with every observable, sweeps over the model keys, a tree."""
    top = tmp_path_factory.mktemp("convert")
    write_netcdf(membrane_nb.run(BASE), top / "run.nc")
    files = {
        "run": top / "run.nc",
        "sweep": _sweep(top, MODEL_KEYS),
        # kappa as ranges: the kappa coordinate is an index, kappa_min and kappa_max carry the unit
        "ranges": _sweep(top, {"kappa": [[0.5, 0.5], [0.25, 0.75]]}),
        "tree": _sweep(top, {"N": [6, 8]}),
    }
    try:
        import zarr  # noqa: F401

        files["zarr"] = _sweep(top, {"sigma": [0.1, 0.2]}, fmt="zarr")
        files["zarr_tree"] = _sweep(top, {"N": [6, 8]}, fmt="zarr")
    except ImportError:
        pass
    return top, files


@pytest.fixture(scope="module")
def physical(outputs):
    """Each output converted by ``membrane-nb convert --units physical`` (and the command's output)."""
    top, files = outputs
    out = {}
    for kind, path in files.items():
        target = top / f"{kind}_physical.nc"
        assert cli.main(["convert", str(path), "-o", str(target), "--units", "physical"]) == 0, kind
        out[kind] = target
    return out


def _datasets(path):
    """``{node path: dataset}`` of a file: one entry for a run or sweep, one per group for a tree."""
    data = open_sweep(path) if path.suffix == ".zarr" else load_file(path)
    if "sweep_groups" in data.attrs:  # a sweep over N: every group
        data = open_sweep(path)
    if isinstance(data, xr.DataTree):
        return {node.path: node.to_dataset(inherit=False).load() for node in data.subtree}
    return {"/": data.load()}


def _si_factor(exponents):
    L, T, F = exponents
    return A0_M**L * T0_S**T * F0_N**F


def _dimensionality(ureg, exponents):
    L, T, F = exponents
    return (ureg.meter**L * ureg.second**T * ureg.newton**F).dimensionality


def test_convert_writes_each_kind_in_physical_units(outputs, physical, capsys):
    top, files = outputs
    for kind, path in physical.items():
        data = _datasets(path)
        assert all(units_system(ds) == "physical" for ds in data.values()), kind
        assert all("converted to physical units (membrane-nb convert)" in ds.attrs["history"] for ds in data.values())
    # the tree keeps its structure: the same groups, each with the variables of the model-units group
    model, phys = _datasets(files["tree"]), _datasets(physical["tree"])
    assert sorted(phys) == sorted(model) == ["/", "/N6", "/N8"]
    for node in model:
        assert set(phys[node].variables) == set(model[node].variables), node
    assert xr.open_dataset(physical["tree"], group="N8").t_order_parameter.attrs["units"] == "h"
    if "zarr_tree" in physical:  # a tree in Zarr: the same groups in one netCDF file
        assert sorted(_datasets(physical["zarr_tree"])) == ["/", "/N6", "/N8"]
    # a Zarr store's copy is one netCDF file, with the strings and values of the store
    if "zarr" in physical:
        z, zp = open_sweep(files["zarr"]).load(), xr.load_dataset(physical["zarr"])
        assert zp.point_key.dtype == object and list(zp.point_key.values) == list(z.point_key.values)
        np.testing.assert_allclose(zp.row_velocity.values, z.row_velocity.values * 2000.0, rtol=1e-15)


def test_pint_quantifies_every_variable_with_its_dimension_and_size(outputs, physical):
    pint = pytest.importorskip("pint")
    pytest.importorskip("pint_xarray")
    ureg = pint.get_application_registry()  # what ds.pint.quantify() uses when given none
    top, files = outputs
    seen = set()
    for kind, path in physical.items():
        model = _datasets(files[kind])
        for node, ds in _datasets(path).items():
            q = ds.pint.quantify()  # raises on any variable whose units pint cannot parse: 0 failures
            for name, var in ds.variables.items():
                where = f"{kind}{node}:{name}"
                if var.dtype.kind not in "biuf":
                    assert name in LABELS, f"{where}: a label the table does not know"
                    continue
                assert "units" in var.attrs, f"{where}: a number without units"
                units = q[name].pint.units
                assert units is not None, where
                seen.add(name)
                if name in DIMENSIONLESS:
                    assert units.dimensionless, (where, units)
                    np.testing.assert_array_equal(var.values, model[node][name].values, err_msg=where)
                    continue
                assert name in DIMENSIONED or name in MEASURED or name.startswith("t_"), (
                    f"{where} ({units}): not in the dimension table of this test; add it from the physics"
                )
                exponents = MEASURED.get(name) or DIMENSIONED.get(name, TIME)  # t_*: observation times
                assert units.dimensionality == _dimensionality(ureg, exponents), (where, units)
                factor = 1.0 if name in MEASURED else _si_factor(exponents)
                si = q[name].data.to_base_units().magnitude
                np.testing.assert_allclose(si, model[node][name].values * factor, rtol=1e-13, err_msg=where)
    # every quantity of the table appeared in some file (the fixtures cover them all)
    assert (set(DIMENSIONED) | set(MEASURED)) <= seen, sorted(set(DIMENSIONED) | set(MEASURED) - seen)
    assert {"t_order_parameter", "t_traction", "t_snapshot"} <= seen


def test_pint_reads_each_unit_string_as_udunits_does():
    """ "h" is the hour (not Planck's constant), "um" the micrometre, "N s/m" and "N^2 s" products."""
    pint = pytest.importorskip("pint")
    from membrane_nb.units import CONVERSIONS

    ureg = pint.get_application_registry()
    si = {"um": 1e-6, "h": 3600.0, "N": 1.0, "um/h": 1e-6 / 3600, "N/m": 1.0, "N s/m": 1.0, "N^2 s": 1.0, "Pa": 1.0}
    strings = [phys for _, phys in CONVERSIONS.values()] + ["Pa", "s", "1/s"]
    for s in strings:
        factor = ureg.Quantity(1.0, s).to_base_units().magnitude
        assert factor == pytest.approx(si.get(s, 1.0), rel=1e-15), s
    try:
        import cfunits
    except (ImportError, OSError) as exc:  # cfunits loads libudunits2 when imported
        pytest.skip(f"cfunits or the UDUNITS-2 C library is missing ({exc}); pint's reading was checked")
    base = {"[length]": "m", "[time]": "s", "[mass]": "kg"}
    for s in strings:
        q = ureg.Quantity(1.0, s).to_base_units()
        target = " ".join(f"{base[str(d)]}{p:g}" for d, p in q.dimensionality.items())
        got = cfunits.Units.conform(1.0, cfunits.Units(s), cfunits.Units(target or "1"))
        assert got == pytest.approx(q.magnitude, rel=1e-14), (s, target)


def test_round_trip_gives_the_model_values_and_attributes_back(outputs, physical):
    top, files = outputs
    for kind in ("run", "sweep", "ranges", "tree"):
        back = top / f"{kind}_back.nc"
        assert cli.main(["convert", str(physical[kind]), "-o", str(back), "--units", "model"]) == 0
        model, again = _datasets(files[kind]), _datasets(back)
        assert sorted(again) == sorted(model), kind
        for node, ds in model.items():
            b = again[node]
            assert units_system(b) == "model"
            assert set(b.variables) == set(ds.variables), (kind, node)
            for name, var in ds.variables.items():
                where = f"{kind}{node}:{name}"
                assert b[name].dtype == var.dtype, where
                assert b[name].attrs == var.attrs, where
                if var.dtype.kind == "f":
                    np.testing.assert_allclose(b[name].values, var.values, rtol=1e-15, atol=0, err_msg=where)
                else:
                    np.testing.assert_array_equal(b[name].values, var.values, err_msg=where)
            # the same global attributes, but for a longer history and a note that a round trip was made
            extra = ("history", "units_round_trip")
            attrs = {k: v for k, v in b.attrs.items() if k not in extra}
            assert attrs == {k: v for k, v in ds.attrs.items() if k not in extra}, (kind, node)
            assert b.attrs["history"].startswith(ds.attrs["history"] + "\n"), (kind, node)
            assert b.attrs["history"].endswith("converted to model units (membrane-nb convert)")


def test_to_physical_of_a_tree_converts_every_group_and_to_model_undoes_it(outputs):
    top, files = outputs
    tree = open_sweep(files["tree"]).load()
    phys = to_physical(tree)
    assert isinstance(phys, xr.DataTree) and [n.path for n in phys.subtree] == ["/", "/N6", "/N8"]
    assert all(units_system(n.dataset) == "physical" for n in phys.subtree)
    np.testing.assert_allclose(phys["N8"].traction.values, tree["N8"].traction.values * 5000.0, rtol=1e-15)
    # the root's traction statistics are stresses, like the traction itself (not forces in N)
    assert phys.traction_mean.attrs["units"] == phys.traction_std.attrs["units"] == "Pa"
    np.testing.assert_allclose(phys.traction_std.values, tree.traction_std.values * 5000.0, rtol=1e-15)
    back = to_model(phys)
    np.testing.assert_allclose(back["N6"].row_velocity.values, tree["N6"].row_velocity.values, rtol=1e-15)
    assert back.traction_mean.attrs == tree.traction_mean.attrs


def test_figures_draw_the_converted_files_as_their_originals(outputs, physical, capsys):
    pytest.importorskip("matplotlib")
    top, files = outputs
    for kind in ("run", "tree"):
        names = {}
        for which, path in (("model", files[kind]), ("physical", physical[kind])):
            out = top / f"figs_{kind}_{which}"
            assert cli.main(["figures", str(path), "-o", str(out)]) == 0, (kind, which)
            prefix = f"{path.stem}_" if kind == "run" else ""  # a run's figures are named after its file
            names[which] = sorted(p.name.removeprefix(prefix) for p in out.iterdir())
        assert names["physical"] == names["model"] and names["model"], kind
    capsys.readouterr()


def _leftovers(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".") and p.name.endswith((".part", ".lock")))


def _refused(capsys, argv, match):
    assert cli.main(argv) == 2, argv
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(match, err[0]), err
    return err[0]


def test_bad_input_is_one_line_exit_2_and_nothing_written(outputs, physical, tmp_path, capsys):
    top, files = outputs
    out = tmp_path / "out.nc"
    run = str(files["run"])
    _refused(capsys, ["convert", run, "-o", str(out), "--units", "model"], r"is already in model units")
    _refused(
        capsys, ["convert", str(physical["run"]), "-o", str(out), "--units", "physical"], "already in physical units"
    )
    _refused(capsys, ["convert", str(tmp_path / "none.nc"), "-o", str(out), "--units", "physical"], "no such file")
    _refused(capsys, ["convert", str(files["sweep"].parent), "-o", str(out), "--units", "physical"], "is a folder")
    text = tmp_path / "scene.yaml"
    text.write_text("model: {N: 8}\n")
    _refused(capsys, ["convert", str(text), "-o", str(out), "--units", "physical"], "cannot be read as netCDF")
    foreign = tmp_path / "foreign.nc"
    xr.Dataset({"x": ("t", np.arange(3.0), {"units": "1"})}).to_netcdf(foreign)
    _refused(capsys, ["convert", str(foreign), "-o", str(out), "--units", "physical"], "not written by membrane-nb")
    _refused(capsys, ["convert", run, "-o", str(tmp_path / "x.zarr"), "--units", "physical"], "not a Zarr store")
    _refused(capsys, ["convert", run, "-o", run, "--units", "physical", "--force"], "is the input file")
    _refused(capsys, ["convert", run, "-o", str(tmp_path), "--units", "physical"], "is a folder")
    with pytest.raises(SystemExit) as exc:  # argparse's one line
        cli.main(["convert", run, "-o", str(out), "--units", "SI"])
    assert exc.value.code == 2 and "invalid choice: 'SI'" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["foreign.nc", "scene.yaml"]
    # a physical file whose units are not what to_physical writes: refused, not read with the wrong factor
    odd = load_file(physical["run"])
    odd.row_velocity.attrs["units"] = "km/h"
    write_netcdf(odd, tmp_path / "odd.nc")
    _refused(capsys, ["convert", str(tmp_path / "odd.nc"), "-o", str(out), "--units", "model"], "not what to_physical")
    (tmp_path / "odd.nc").unlink()
    # an existing output: refused without --force, replaced with it
    out.write_text("old")
    _refused(capsys, ["convert", run, "-o", str(out), "--units", "physical"], "exists; pass --force")
    assert out.read_text() == "old"
    assert cli.main(["convert", run, "-o", str(out), "--units", "physical", "--force"]) == 0
    assert units_system(load_file(out)) == "physical"
    assert capsys.readouterr().out.strip() == f"wrote {out} (run, physical units)"
    assert _leftovers(tmp_path) == []


def test_an_output_another_process_writes_is_refused_at_once(outputs, tmp_path, capsys):
    top, files = outputs
    out = tmp_path / "busy.nc"
    with claim_output(out):
        msg = _refused(capsys, ["convert", str(files["run"]), "-o", str(out), "--units", "physical"], "is writing it")
        assert f"process {os.getpid()}" in msg
    assert not out.exists() and _leftovers(tmp_path) == []


def test_the_command_line_entry_point(outputs, tmp_path):
    """The installed command, as a user types it: exit 0 and one line; bad input exit 2, one line."""
    top, files = outputs
    exe = [sys.executable, "-m", "membrane_nb"]
    out = tmp_path / "p.nc"
    ok = subprocess.run(
        [*exe, "convert", str(files["run"]), "-o", str(out), "--units", "physical"], capture_output=True, text=True
    )
    assert ok.returncode == 0 and ok.stdout == f"wrote {out} (run, physical units)\n" and not ok.stderr
    bad = subprocess.run(
        [*exe, "convert", str(out), "-o", str(tmp_path / "q.nc"), "--units", "physical"], capture_output=True, text=True
    )
    assert bad.returncode == 2 and len(bad.stderr.splitlines()) == 1 and "already in physical units" in bad.stderr
    assert not (tmp_path / "q.nc").exists()
