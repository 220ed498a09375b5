"""Integrity, round 2 (issue 27): every output of the package through every reader, one output per run.

A. Every output kind (a run file, sweep.nc, a point file, each also in physical units; a sweep over
   N; a Zarr store; a check-point) through every reader (``--continue-from``, resuming a check-point,
   ``figures``, ``movie``, the ``stats`` functions, ``open_run``): read in model units, with the
   numbers the model-units file gives (derived here with NumPy from its raw arrays), or refused in
   one line with nothing written; never exit 0 with numbers in the wrong units.
B. Two ``membrane-nb run`` into one ``-o`` at random offsets: never two exit 0, never a lost result.
C. The numbered items: ``--force`` on what is not a regular file (4), a closed standard output (8),
   the combine's temporary file (6), and the small points of item 9.
"""

from __future__ import annotations

import os
import re
import shutil
import socket
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import yaml
from PIL import Image

import membrane_nb
from membrane_nb import cli, stats
from membrane_nb.engine import Ensemble
from membrane_nb.io import open_run, write_netcdf
from membrane_nb.params import SceneError
from membrane_nb.scene import load_scene
from membrane_nb.sweep import load_sweep, open_sweep, run_sweep
from membrane_nb.units import to_physical

from .helpers import assert_files_equal

CLI = [sys.executable, "-m", "membrane_nb"]

# the physical units of the paper (a0 = 20 um, t0 = 36 s, f0 = 2e-6 N), written out here and not
# taken from membrane_nb.units: what a variable's values must be once its attributes say so
PHYSICAL = {
    "a0": (20.0, "um"),
    "t0": (0.01, "h"),
    "a0/t0": (2000.0, "um/h"),
    "f0": (2e-6, "N"),
    "f0/a0": (0.1, "N/m"),
    "f0 t0/a0": (3.6, "N s/m"),
    "f0^2 t0": (1.44e-10, "N^2 s"),
}
TRACTION_PA = (5000.0, "Pa")  # a traction of 1 f0 over a0^2


def _run_cli(*argv, timeout: float = 300, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *map(str, argv)], capture_output=True, text=True, timeout=timeout, **kwargs)


def _main(capsys, *argv) -> tuple[int, str, str]:
    """The command line in this process: (exit status, stdout, stderr)."""
    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as exc:  # argparse: an unknown option
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def _assert_refused(code: int, err: str, folder: Path | None = None, left: dict | None = None) -> str:
    """Exit status 2, exactly one line on stderr, no traceback; ``folder`` holds only ``left`` (name: bytes)."""
    lines = err.strip().splitlines()
    assert code == 2, (code, err)
    assert "Traceback" not in err, err
    assert len(lines) == 1 and lines[0].startswith("membrane-nb: error: "), err
    if folder is not None:
        assert _contents(folder) == (left or {}), f"something was written into {folder}: {sorted(_contents(folder))}"
    return lines[0]


def _contents(folder: Path) -> dict:
    """Every entry under ``folder`` (hidden lock and temporary files included) with its bytes."""
    if not folder.exists():
        return {}
    return {
        p.relative_to(folder).as_posix(): (p.read_bytes() if p.is_file() else None) for p in sorted(folder.rglob("*"))
    }


def _is_physical(ds) -> bool:
    return any("converted_from_model_units" in v.attrs for v in ds.variables.values())


def _pixels(path: Path) -> list[np.ndarray]:
    """The frames of an image (one for a PNG), as RGB arrays."""
    with Image.open(path) as im:
        frames = []
        for i in range(getattr(im, "n_frames", 1)):
            im.seek(i)
            frames.append(np.asarray(im.convert("RGB")))
        return frames


def _assert_same_pictures(a: Path, b: Path) -> None:
    fa, fb = _pixels(a), _pixels(b)
    assert len(fa) == len(fb), (a, b)
    for x, y in zip(fa, fb, strict=True):
        assert x.shape == y.shape, (a, b)
        differ = float((x != y).any(axis=-1).mean())
        assert differ <= 1e-3, f"{b.name}: {differ:.2%} of the pixels differ from the model-units file's"


# ====================================================================== A. outputs x readers

T_END, T_LONGER = 4.0, 6.0
SCENE = {
    "model": {"N": 16, "drive": "pm", "xi": 3.0, "kappa": [0.25, 0.75], "sigma": 0.2},
    "run": {"t_end": T_END, "dt": 0.1, "realizations": 2, "seed": 11},
    "observe": {
        "row_velocity": {"times": [2.0, 4.0]},
        "order_parameter": {"every": 1.0},
        "traction": {"layers": [3, 4], "times": [2.0, 4.0]},
        "velocity_correlation": {"rows": [4, 12], "times": [4.0], "max_lag": 3},
        "snapshot": {"times": [2.0, 4.0]},
        "final_state": True,
    },
}
# a sweep over N: observables that every N of the grid has
TREE_SCENE = {
    **SCENE,
    "observe": {k: v for k, v in SCENE["observe"].items() if k in ("row_velocity", "order_parameter", "traction")},
}

# kind -> the model-units output whose numbers it must give (None: nothing to compare with)
KINDS = {
    "run": "run",
    "run-physical": "run",
    "sweep": "sweep",
    "sweep-physical": "sweep",
    "point": "point",
    "point-physical": "point",
    "tree": "tree",
    "tree-physical": "tree",
    "zarr": "sweep",
    "checkpoint": None,
}
RUNS = ("run", "run-physical", "point", "point-physical")  # one run each: what a movie and open_run take
READ, REFUSED, EITHER = "read", "refused", "either"


def _expected(reader: str, kind: str) -> str:
    """What the reader does with the kind: read it (model units, the model file's numbers) or refuse it."""
    if reader == "continue":
        return READ if kind == "run" else EITHER if kind == "point" else REFUSED
    if reader == "resume":
        return READ if kind == "checkpoint" else REFUSED
    if reader == "figures":
        return REFUSED if kind == "checkpoint" else READ
    if reader in ("movie", "open_run"):
        return READ if kind in RUNS else REFUSED
    return READ  # the stats functions, on what they apply to


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    """Every output kind, each in a folder of its own: {kind: path}, with "scene" and "direct" (a longer run)."""
    zarr_ok = True
    try:
        import zarr  # noqa: F401
    except ImportError:
        zarr_ok = False
    top = tmp_path_factory.mktemp("outputs")
    (top / "base.yaml").write_text(yaml.safe_dump(SCENE, sort_keys=False))
    (top / "tree-base.yaml").write_text(yaml.safe_dump(TREE_SCENE, sort_keys=False))
    (top / "sw.yaml").write_text(yaml.safe_dump({"scene": "base.yaml", "grid": {"xi": [2.0, 5.0]}}))
    (top / "tree.yaml").write_text(yaml.safe_dump({"scene": "tree-base.yaml", "grid": {"N": [12, 16]}}))
    out = {"scene": top / "base.yaml", "sweep-config": top / "sw.yaml"}
    for k in KINDS:
        (top / k).mkdir()

    # the run, by the command line
    r = _run_cli("run", top / "base.yaml", "-o", top / "run" / "run.nc")
    assert r.returncode == 0, r.stderr
    out["run"] = top / "run" / "run.nc"
    out["run-physical"] = write_netcdf(to_physical(open_run(out["run"])), top / "run-physical" / "run.nc")

    # a sweep over xi: sweep.nc and its point files
    out["sweep"] = run_sweep(load_sweep(top / "sw.yaml"), top / "sweep", progress=False)
    with xr.open_dataset(out["sweep"]) as ds:
        physical = to_physical(ds.load())
    out["sweep-physical"] = write_netcdf(physical, top / "sweep-physical" / "sweep.nc")
    out["point"] = sorted((top / "sweep").glob("point-*.nc"))[0]
    out["point-physical"] = write_netcdf(
        to_physical(open_run(out["point"])), top / "point-physical" / out["point"].name
    )

    # a sweep over N (a tree of groups) and its physical copy, node by node
    out["tree"] = run_sweep(load_sweep(top / "tree.yaml"), top / "tree", progress=False)
    tree = open_sweep(out["tree"])
    tree.load().map_over_datasets(to_physical).to_netcdf(top / "tree-physical" / "sweep.nc")
    tree.close()
    out["tree-physical"] = top / "tree-physical" / "sweep.nc"

    if zarr_ok:
        out["zarr"] = run_sweep(load_sweep(top / "sw.yaml"), top / "zarr", progress=False, fmt="zarr")

    # a check-point of the run at t = 2, as the package writes it (its observations so far included)
    ens = Ensemble(load_scene(top / "base.yaml"))
    ens.run(stop_step=20)
    ens.save_checkpoint(top / "checkpoint" / "state.npz")
    out["checkpoint"] = top / "checkpoint" / "state.npz"

    # the run straight to T_LONGER: what a continuation of the run file must equal bit for bit
    out["direct"] = write_netcdf(
        membrane_nb.run(top / "base.yaml", {"run.t_end": T_LONGER}, include_timing=False), top / "direct.nc"
    )
    return out


def _path(outputs, kind: str) -> Path:
    if kind not in outputs:
        pytest.skip(f"no {kind} output here (zarr is not installed)")
    return outputs[kind]


def _stored_scene(path: Path, fallback: Path) -> str:
    """The scene a file stores (what a continuation of it starts from), else the base scene's text."""
    try:
        with xr.open_dataset(path, engine="netcdf4") as ds:
            text = ds.attrs.get("scene_yaml")
    except (OSError, ValueError):
        text = None
    return text or fallback.read_text()


def _copy(src: Path, dst: Path) -> None:
    (shutil.copytree if src.is_dir() else shutil.copyfile)(src, dst)


# -- --continue-from (a separate process) and resuming a check-point


def _read_back(outputs, tmp_path: Path, kind: str) -> tuple[Path, Path, Path]:
    """The output of ``kind``, a scene file of the scene it stores, and an empty folder for what reads it."""
    source = _path(outputs, kind)
    scene = tmp_path / "scene.yaml"
    scene.write_text(_stored_scene(source, outputs["scene"]))
    folder = tmp_path / "out"
    folder.mkdir()
    return source, scene, folder


@pytest.mark.parametrize("kind", list(KINDS))
def test_continue_from_each_output(outputs, tmp_path, kind):
    source, scene, folder = _read_back(outputs, tmp_path, kind)
    target = folder / "continued.nc"
    r = _run_cli("run", scene, "--set", f"run.t_end={T_LONGER}", "-o", target, "--continue-from", source)
    expected = _expected("continue", kind)
    if r.returncode != 0:
        assert expected != READ, f"{kind}: refused: {r.stderr}"
        line = _assert_refused(r.returncode, r.stderr, folder)
        if kind in RUNS and kind.endswith("-physical"):  # a run in physical units: refused for its units
            assert "to_physical" in line, line
        return
    assert expected != REFUSED, f"{kind}: continued (exit 0) instead of a refusal:\n{r.stdout}"
    assert "Traceback" not in r.stderr and f"wrote {target}" in r.stdout
    if kind == "run":
        direct = outputs["direct"]
    else:  # the stored scene run straight through
        direct = write_netcdf(
            membrane_nb.run(scene, {"run.t_end": T_LONGER}, include_timing=False), tmp_path / "direct.nc"
        )
    # the continuation equals the direct run: bit for bit from a model-units file; a physical copy's
    # numbers, if they are read at all, to the last bits of the round trip (not off by 20 um or 100 t0)
    assert_files_equal(target, direct, exact=not kind.endswith("-physical"))


@pytest.mark.parametrize("kind", list(KINDS))
def test_resume_each_output_put_where_a_checkpoint_goes(outputs, tmp_path, capsys, kind):
    source, scene, folder = _read_back(outputs, tmp_path, kind)
    target = folder / "run.nc"
    _copy(source, folder / "run.nc.checkpoint")
    before = _contents(folder)
    code, out, err = _main(capsys, "run", scene, "-o", target)
    if code != 0:
        assert _expected("resume", kind) != READ, f"{kind}: refused: {err}"
        _assert_refused(code, err, folder, before)  # the foreign "check-point" is left as it was
        return
    assert _expected("resume", kind) != REFUSED, f"{kind}: resumed from (exit 0) instead of a refusal:\n{out}"
    assert "resuming from t = 2 (step 20 of 40)" in out and f"wrote {target}" in out
    assert sorted(p.name for p in folder.iterdir()) == ["run.nc"]
    assert_files_equal(target, outputs["run"])  # the run straight through, bit for bit


# -- figures and movie


_drawn: dict[tuple[str, str], Path] = {}


def _draw(reader: str, kind: str, outputs, folder: Path) -> tuple[int, Path]:
    """Run ``figures`` or ``movie`` in this process on the output ``kind`` into ``folder``: (exit status, output)."""
    source = _path(outputs, kind)
    if reader == "figures":
        target = folder / "figs"
        argv = ["figures", source, "-o", target]
    else:
        target = folder / "sheet.gif"
        argv = ["movie", source, "-o", target, "--max-frames", "2", "--width", "320", "--no-progress"]
    try:
        code = cli.main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    return code, target


def _model_pictures(reader: str, kind: str, outputs, tmp_path_factory, capsys) -> Path:
    """What ``reader`` drew from the model-units output ``kind`` (drawn once)."""
    if (reader, kind) not in _drawn:
        folder = tmp_path_factory.mktemp(f"{reader}-{kind}")
        code, target = _draw(reader, kind, outputs, folder)
        capsys.readouterr()
        assert code == 0, f"{reader} on the model-units {kind} output: exit {code}"
        _drawn[(reader, kind)] = target
    return _drawn[(reader, kind)]


def _model_times(outputs, kind: str) -> set[str]:
    """Every observation time of the model-units output, as figure names write them (t4, t0.5)."""
    path = outputs[KINDS[kind]]
    ds = open_sweep(path) if kind.startswith("tree") else xr.open_dataset(path)
    nodes = [n.dataset for n in ds.subtree] if isinstance(ds, xr.DataTree) else [ds]
    times = {f"{t:g}" for n in nodes for name in n.coords if str(name).startswith("t_") for t in n[name].values}
    ds.close()
    return times


@pytest.mark.parametrize("reader", ["figures", "movie"])
@pytest.mark.parametrize("kind", list(KINDS))
def test_figures_and_movie_on_each_output(outputs, tmp_path, tmp_path_factory, capsys, reader, kind):
    code, target = _draw(reader, kind, outputs, tmp_path)
    out, err = capsys.readouterr()
    expected = _expected(reader, kind)
    if code != 0:
        assert expected != READ, f"{reader} refused {kind}: {err}"
        _assert_refused(code, err, tmp_path)
        return
    assert expected != REFUSED, f"{reader} drew {kind} (exit 0) instead of refusing it:\n{out}"
    assert "Traceback" not in err
    if KINDS[kind] == kind:
        _drawn.setdefault((reader, kind), target)  # what the copies of this output are compared with
    if reader == "figures":
        names = sorted(p.name for p in target.iterdir())
        assert names and all(n.endswith(".png") for n in names)
        assert sorted(line.split("/")[-1] for line in out.splitlines() if line.startswith("wrote ")) == names
        # figure names carry observation times in model units (a traction panel t4, not t0.04 h)
        times = _model_times(outputs, kind)
        for n in names:
            for t in re.findall(r"_t(\d+(?:\.\d+)?)(?=[._])", n):
                assert t in times, f"{n}: t = {t} is not a time of the model-units file ({sorted(times)})"
        if KINDS[kind] != kind:  # a copy: the same pictures as the model-units file's
            model = _model_pictures(reader, KINDS[kind], outputs, tmp_path_factory, capsys)
            assert names == sorted(p.name for p in model.iterdir())
            for n in names:
                _assert_same_pictures(model / n, target / n)
    else:
        assert f"wrote {target} (2 frames)" in out and len(_pixels(target)) == 2
        if KINDS[kind] != kind:
            _assert_same_pictures(_model_pictures(reader, KINDS[kind], outputs, tmp_path_factory, capsys), target)


# -- open_run


def _assert_labels_true(ds: xr.Dataset, model: xr.Dataset) -> int:
    """Every float variable holds what its attributes say: the model file's values, or them times the
    physical factor its ``units`` name (``converted_from_model_units``); returns how many are converted."""
    converted = 0
    for name, var in ds.variables.items():
        if var.dtype.kind != "f":
            continue
        want = model[name].values
        mu = var.attrs.get("converted_from_model_units")
        if mu is None:
            np.testing.assert_array_equal(var.values, want, err_msg=str(name))
            continue
        factor, unit = TRACTION_PA if (name == "traction" and mu == "f0") else PHYSICAL[mu]
        assert var.attrs.get("units") == unit, (name, var.attrs)
        assert "model_units" not in var.attrs, (name, var.attrs)
        np.testing.assert_allclose(var.values, want * factor, rtol=1e-12, atol=0, err_msg=str(name))
        converted += 1
    return converted


@pytest.mark.parametrize("kind", list(KINDS))
def test_open_run_on_each_output(outputs, kind):
    source = _path(outputs, kind)
    try:
        ds = open_run(source)
    except (SceneError, OSError, ValueError) as exc:
        assert _expected("open_run", kind) != READ, f"open_run refused {kind}: {exc}"
        assert "\n" not in str(exc) and str(exc), repr(exc)
        if kind.startswith(("sweep", "tree")):  # a netCDF file of the package that is not a run
            assert isinstance(exc, SceneError) and "open_sweep" in str(exc), repr(exc)
        return
    assert _expected("open_run", kind) != REFUSED, f"open_run returned {kind} instead of refusing it"
    # returned as stored: a physical copy stays physical, and its attributes say so
    model = xr.load_dataset(outputs[KINDS[kind]])
    converted = _assert_labels_true(ds, model)
    if kind.endswith("-physical"):
        assert converted >= 10 and ds.attrs.get("units_system") == "physical"
        assert ds.row_velocity.attrs["units"] == "um/h" and ds.traction.attrs["units"] == "Pa"
    else:
        assert converted == 0 and ds.attrs.get("units_system") == "model"


# -- the stats functions


def _datasets(kind: str, path: Path) -> list[tuple[str, xr.Dataset]]:
    """What a user hands the stats functions for an output: its dataset, or each node of a tree."""
    if kind.startswith("tree"):
        tree = open_sweep(path).load()
        out = [("/", tree.to_dataset())] + [(g, tree[g].to_dataset()) for g in sorted(tree.children)]
        tree.close()
        return out
    if kind == "zarr":
        with open_sweep(path) as ds:
            return [("/", ds.load())]
    return [("/", xr.load_dataset(path))]


FIT = ("exponent", "prefactor", "sqrt_slope")


def _numpy_fit(model: xr.Dataset) -> tuple[list[str], dict[str, np.ndarray]]:
    """Phi = A t^b on the realization mean, by numpy.polyfit in log-log (t > 0), and s of Phi = s t^(1/2)."""
    Phi = model["order_parameter"]
    dims = [d for d in Phi.dims if d not in ("realization", "t_order_parameter")]
    y = Phi.transpose(*dims, "realization", "t_order_parameter").values.mean(axis=-2)
    t = model["t_order_parameter"].values
    fit = {k: np.empty(y.shape[:-1]) for k in FIT}
    for idx in np.ndindex(y.shape[:-1]):
        ok = (t > 0) & (y[idx] > 0)
        b, log_a = np.polyfit(np.log(t[ok]), np.log(y[idx][ok]), 1)
        s = np.sqrt(t[ok])
        fit["exponent"][idx], fit["prefactor"][idx] = b, np.exp(log_a)
        fit["sqrt_slope"][idx] = (s * y[idx][ok]).sum() / (s * s).sum()
    return dims, fit


def _close(got, want, what: str) -> None:
    want = np.asarray(want, dtype=np.float64)
    scale = float(np.nanmax(np.abs(want))) if want.size else 0.0
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * scale, err_msg=what)


def _check_fit(ds, model, where):
    fit = stats.fit_order_parameter(ds)
    dims, want = _numpy_fit(model)
    for k in FIT:
        _close(fit[k].transpose(*dims).values, want[k], f"{where}: {k}")


def _check_traction(ds, model, where):
    m = stats.traction_moments(ds)
    T = model["traction"]
    dims = [d for d in T.dims if d not in ("realization", "column")]
    x = T.transpose(*dims, "realization", "column").values
    mean = x.mean(axis=(-2, -1))
    std = np.sqrt(((x - mean[..., None, None]) ** 2).mean(axis=(-2, -1)))
    for name, want in (("mean", mean), ("std", std)):
        assert m[name].attrs.get("model_units") == "f0" and m[name].attrs.get("units") == "1", m[name].attrs
        _close(m[name].transpose(*dims).values, want, f"{where}: traction {name}")
    _close(m["t_traction"].values, model["t_traction"].values, f"{where}: t_traction")  # the times in t0


def _check_cells(ds, model, where):
    V = model["velocity"]
    dims = [d for d in V.dims if d != "component"]
    v = V.transpose(*dims, "component").values
    components = [str(c) for c in model["component"].values]
    vx, vy = v[..., components.index("x")], v[..., components.index("y")]
    for name, want in (("speed", np.hypot(vx, vy)), ("vx", vx)):
        q = stats.cell_quantity(ds, name)
        assert q.attrs.get("model_units") == "a0/t0" and q.attrs.get("units") == "1", q.attrs
        _close(q.transpose(*dims).values, want, f"{where}: cell {name}")
        _close(q["t_snapshot"].values, model["t_snapshot"].values, f"{where}: t_snapshot")


def _check_crossing(ds, model, where):
    # shifted down by 0.8 so that C_vv crosses zero within the lags (the tiny sheet moves as one)
    z = stats.cvv_zero_crossing(ds.assign(velocity_correlation=ds["velocity_correlation"] - 0.8))
    C = model["velocity_correlation"] - 0.8
    dims = [d for d in C.dims if d != "lag"]
    y = C.transpose(*dims, "lag").values
    lag = model["lag"].values.astype(np.float64)
    want = np.full(y.shape[:-1], np.nan)
    for idx in np.ndindex(y.shape[:-1]):  # linear interpolation between the last lag above zero and the next
        below = np.flatnonzero(y[idx] <= 0)
        if below.size:
            k = below[0]
            want[idx] = (
                lag[0] if k == 0 else lag[k - 1] + (lag[k] - lag[k - 1]) * y[idx][k - 1] / (y[idx][k - 1] - y[idx][k])
            )
    assert np.isfinite(want).any(), "no zero crossing to compare"
    _close(z.transpose(*dims).values, want, f"{where}: C_vv zero crossing")
    _close(
        z["t_velocity_correlation"].values, model["t_velocity_correlation"].values, f"{where}: t_velocity_correlation"
    )


def _check_summary(ds, model, where):
    lines = stats.summary_lines(ds)
    Phi = model["order_parameter"].transpose(..., "realization", "t_order_parameter").values
    y = np.squeeze(Phi.mean(axis=-2))  # a point file's grid dims have length 1
    t = model["t_order_parameter"].values
    ok = (t > 0) & (y > 0)
    b = np.polyfit(np.log(t[ok]), np.log(y[ok]), 1)[0]
    assert any(line.startswith(f"Phi(t) ~ A t^b: b = {b:.3f}, ") for line in lines), (b, lines)
    rv = model["row_velocity"].transpose(..., "realization", "t_row_velocity", "row").values
    edge = np.squeeze(-rv.mean(axis=-3)[..., 0])
    for t_obs, v in zip(model["t_row_velocity"].values, edge, strict=True):
        assert any(line.startswith(f"-<V_X> at t = {t_obs:g}: row 0 {v:.4g} (") for line in lines), (t_obs, lines)


STATS = {
    "fit_order_parameter": ("order_parameter", _check_fit),
    "traction_moments": ("traction", _check_traction),
    "cell_quantity": ("velocity", _check_cells),
    "cvv_zero_crossing": ("velocity_correlation", _check_crossing),
    "summary_lines": ("order_parameter", _check_summary),
}
STATS_PAIRS = [
    pytest.param(kind, fn, id=f"{kind}-{fn}")
    for fn in STATS
    for kind in KINDS
    if kind != "checkpoint"
    and not (fn in ("cell_quantity", "cvv_zero_crossing") and kind.startswith("tree"))
    and not (fn == "summary_lines" and kind not in RUNS)
]


@pytest.mark.parametrize("kind,function", STATS_PAIRS)
def test_stats_on_each_output_give_the_model_units_numbers(outputs, kind, function):
    var, check = STATS[function]
    pairs = list(zip(_datasets(kind, _path(outputs, kind)), _datasets(KINDS[kind], outputs[KINDS[kind]]), strict=True))
    checked = 0
    for (where, ds), (other, model) in pairs:
        assert where == other
        assert _is_physical(ds) == kind.endswith("-physical")
        if var not in model:
            continue
        try:
            check(ds, model, f"{kind} {where}")
        except AssertionError:
            raise
        except Exception as exc:  # a stats function that breaks on an output of the package
            pytest.fail(f"{function} on {kind} {where}: {type(exc).__name__}: {exc}")
        checked += 1
    assert checked, f"nothing to check: no {var} in {kind}"


def test_figures_on_a_small_run_with_snapshots_and_velocity_correlations_draws_or_refuses(tmp_path, capsys):
    # N = 8 and C_vv from row 2: the C_vv panel's inset of 8 x 8 bulk velocities does not fit the sheet
    scene = {**SCENE, "model": {**SCENE["model"], "N": 8}}
    scene["observe"] = {**SCENE["observe"], "velocity_correlation": {"rows": [2, 5], "times": [4.0], "max_lag": 3}}
    path = write_netcdf(membrane_nb.run(scene), tmp_path / "small.nc")
    code, out, err = _main(capsys, "figures", path, "-o", tmp_path / "figs")
    if code != 0:
        _assert_refused(code, err, tmp_path / "figs")
    else:
        assert "small_fig5_cvv.png" in out and (tmp_path / "figs" / "small_fig5_cvv.png").is_file()


# -- a sweep's own reader of its point files


def test_a_sweep_refuses_a_point_file_in_physical_units_in_its_folder(outputs, tmp_path, capsys):
    folder = tmp_path / "sweep"
    shutil.copytree(outputs["sweep"].parent, folder, ignore=shutil.ignore_patterns(".*"))
    (folder / "sweep.nc").unlink()  # the points are done: a rerun combines them
    point = folder / outputs["point"].name
    point.unlink()
    shutil.copyfile(outputs["point-physical"], point)
    before = _contents(folder)
    code, _, err = _main(capsys, "sweep", outputs["sweep-config"], "-o", folder, "--no-progress")
    line = _assert_refused(code, err)
    assert "to_physical" in line and point.name in line, line
    after = _contents(folder)
    assert {k: v for k, v in after.items() if k in before} == before and "sweep.nc" not in after


# ====================================================================== B. one output, two runs


def _seed(path: Path) -> int:
    with xr.open_dataset(path) as ds:
        return int(ds.attrs["seed"])


def _check_pair(pair: dict, earlier: bytes | None) -> None:
    """One pair of runs into one output: at most one exit 0, and the file holds its result (or is as it was)."""
    out, procs, seeds = pair["out"], pair["procs"], pair["seeds"]
    what = (
        f"repetition {pair['rep']} (t_end {pair['t_end']}): output there {earlier is not None}, "
        f"--force {pair['forces']}, second started {pair['offset']:.2f} s after the first"
    )
    winners = []
    for i, p in enumerate(procs):
        stdout, stderr = p.communicate(timeout=300)
        assert "Traceback" not in stderr, f"{what}: {stderr}"
        if p.returncode == 0:
            assert f"wrote {out}" in stdout, f"{what}: exit 0 without 'wrote': {stdout}"
            winners.append(seeds[i])
            continue
        lines = stderr.strip().splitlines()
        assert p.returncode == 2 and len(lines) == 1 and lines[0].startswith("membrane-nb: error: "), (
            f"{what}: process {i}, exit {p.returncode}: {stderr}"
        )
        assert "is writing it" in lines[0] or "exists" in lines[0], f"{what}: {lines[0]}"
        if "is writing it" in lines[0]:  # refused for the other process's claim, which it names
            assert f"process {procs[1 - i].pid}" in lines[0], f"{what}: {lines[0]}"
    assert len(winners) <= 1, f"{what}: both exited 0"
    if earlier is None:
        assert len(winners) == 1, f"{what}: neither wrote the output"
    if winners:
        assert _seed(out) == winners[0], f"{what}: the file holds another run's result"
    else:
        assert out.read_bytes() == earlier, f"{what}: the output changed"
    left = sorted(p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}"))
    assert left == [], f"{what}: left behind {left}"
    assert not Path(f"{out}.checkpoint").exists()


def test_two_runs_into_one_output_never_both_succeed_and_never_lose_a_result(tmp_path):
    demo = [*CLI, "run", "demo", "--set", "model.N=32"]
    earlier = tmp_path / "earlier.nc"  # a finished output of another run (seed 1), there in some repetitions
    warm = subprocess.run(
        [*demo, "--set", "run.t_end=1000", "--set", "run.seed=1", "-o", str(earlier)], capture_output=True, text=True
    )
    assert warm.returncode == 0, warm.stderr  # and the numba cache is warm
    # a claim covers about 1 s of start-up, observation and writing, then the stepping: 1.2 s of it on
    # this machine alone (measured by the run above; about twice that with two pairs at a time), so that
    # the second process of a pair, started up to 1.5 s after the first, finds the first still holding
    # the output (with 0.6 s of stepping, one started 1.3 s later found it released, and rightly ran
    # after it with --force)
    with xr.open_dataset(earlier) as ds:
        step_seconds = ds.attrs["stats_kernel_seconds"] / ds.attrs["stats_steps"]
    t_end = 100 * int(np.clip(1.2 / step_seconds / 1000, 20, 100))  # dt = 0.1: 1000 steps per 100 t0
    rng = np.random.default_rng(27)
    for first in range(0, 20, 2):  # two pairs at a time, each into its own output
        pairs = []
        for rep in (first, first + 1):
            out = tmp_path / f"same{rep % 2}.nc"
            out.unlink(missing_ok=True)
            there = bool(rng.random() < 0.5)
            if there:
                shutil.copyfile(earlier, out)
            forces = (rng.random(2) < 0.5).tolist()
            offset = float(rng.uniform(0.0, 1.5))
            seeds = (100 + 2 * rep, 101 + 2 * rep)
            argv = [
                [*demo, "--set", f"run.t_end={t_end}", "--set", f"run.seed={seeds[i]}", "-o", str(out)]
                + (["--force"] if forces[i] else [])
                for i in range(2)
            ]
            pairs.append(
                {"rep": rep, "out": out, "there": there, "forces": forces, "offset": offset, "seeds": seeds}
                | {"argv": argv, "procs": [None, None], "t_end": t_end}
            )
        before = [p["out"].read_bytes() if p["there"] else None for p in pairs]
        starts = sorted((at, k, i) for k, p in enumerate(pairs) for i, at in enumerate((0.0, p["offset"])))
        t0 = time.monotonic()
        for at, k, i in starts:
            time.sleep(max(0.0, t0 + at - time.monotonic()))
            pairs[k]["procs"][i] = subprocess.Popen(
                pairs[k]["argv"][i], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
            )
        for pair, earlier_bytes in zip(pairs, before, strict=True):
            _check_pair(pair, earlier_bytes)


@pytest.mark.parametrize("command", ["run", "figures", "movie", "bench"])
def test_an_output_another_process_holds_is_refused_at_once(outputs, tmp_path, capsys, command):
    from membrane_nb.files import claim_output

    target = tmp_path / {"run": "r.nc", "figures": "figs", "movie": "m.gif", "bench": "b.json"}[command]
    argv = {
        "run": ["run", outputs["scene"], "-o", target, "--force"],
        "figures": ["figures", outputs["run"], "-o", target],
        "movie": ["movie", outputs["run"], "-o", target, "--max-frames", "2", "--width", "320"],
        "bench": ["bench", "--json", target],
    }[command]
    if command == "figures":  # a folder's lock is inside it
        from membrane_nb.figures import FOLDER_LOCK

        target.mkdir()
        held = claim_output(target, lock=target / FOLDER_LOCK)
    else:
        held = claim_output(target, what="-o" if command != "bench" else "--json")
    with held:  # another open file: flock excludes it
        code, out, err = _main(capsys, *argv)
    line = _assert_refused(code, err)
    assert f"process {os.getpid()}" in line and "is writing it" in line, line
    assert out == ""
    if command == "figures":
        assert list(target.iterdir()) == []  # nothing drawn, and the lock file went with its holder
    else:
        assert not target.exists()
        assert [p.name for p in tmp_path.iterdir()] == []  # and the lock file went with its holder


@pytest.mark.parametrize("spelling", ["link", "dot", "nested"])
def test_figures_lock_their_folder_however_it_is_spelled(outputs, tmp_path, capsys, spelling):
    """The lock is inside the output folder: a link to it, another spelling or a path created on the way all meet it."""
    from membrane_nb.figures import FOLDER_LOCK
    from membrane_nb.files import claim_output

    real = tmp_path / "a" / "b" / "figs"
    real.mkdir(parents=True)
    (tmp_path / "link").symlink_to(real, target_is_directory=True)
    spelled = {"link": tmp_path / "link", "dot": tmp_path / "a" / "." / "b" / ".." / "b" / "figs", "nested": real}
    with claim_output(real, lock=real / FOLDER_LOCK):
        code, _, err = _main(capsys, "figures", outputs["run"], "-o", spelled[spelling])
    _assert_refused(code, err)
    assert list(real.iterdir()) == []


def test_figures_draw_into_a_folder_whose_parent_is_not_writable(outputs, tmp_path, capsys):
    """Nothing is written beside the output folder: its parent may be read-only (as / is for -o /tmp)."""
    parent = tmp_path / "ro"
    (parent / "figs").mkdir(parents=True)
    parent.chmod(0o555)
    try:
        code, out, err = _main(capsys, "figures", outputs["run"], "-o", parent / "figs")
        assert code == 0, err
        assert sorted(p.name for p in parent.iterdir()) == ["figs"]  # no lock file beside the folder
        assert any(p.suffix == ".png" for p in (parent / "figs").iterdir())
        assert not any(p.name.startswith(".") for p in (parent / "figs").iterdir())
    finally:
        parent.chmod(0o755)


@pytest.mark.parametrize("planted", ["symlink", "fifo", "directory"])
def test_a_lock_file_name_taken_by_something_else_is_refused_and_left_alone(tiny, tmp_path, capsys, planted):
    victim = tmp_path / "precious.txt"
    victim.write_text("precious data")
    out = tmp_path / "o.nc"
    lock = tmp_path / ".o.nc.lock"
    if planted == "symlink":
        lock.symlink_to(victim)
    elif planted == "fifo":
        os.mkfifo(lock)
    else:
        lock.mkdir()
    code, _, err = _main(capsys, "run", tiny, "-o", out)
    line = _assert_refused(code, err)
    assert "lock file" in line and "not a regular file" in line, line
    assert victim.read_text() == "precious data" and os.path.lexists(lock) and not out.exists()


def test_temporary_files_of_a_killed_write_are_removed_by_the_next_run(tiny, tmp_path, capsys):
    """Left by a write killed with SIGKILL: removed once the next command into that output holds it."""
    out = tmp_path / "o.nc"
    # the check-point's temporary files go too (restart removes them before it looks for a check-point)
    stale = [tmp_path / ".o.nc.abcd1234.part", tmp_path / ".o.nc.abcd_678.part.gif"]
    stale.append(tmp_path / ".o.nc.checkpoint.abcd1234.part")
    kept = [tmp_path / ".o.nc.x.part", tmp_path / ".o.ncx.abcd1234.part"]
    for p in stale + kept:
        p.write_bytes(b"partial")
    code, _, err = _main(capsys, "run", tiny, "-o", out)
    assert code == 0, err
    assert not any(p.exists() for p in stale)
    assert all(p.exists() for p in kept)  # names that are not temporary files of o.nc
    figs = tmp_path / "figs"
    figs.mkdir()
    (figs / ".o_fig2c_Phi.png.abcd1234.part").write_bytes(b"partial")
    code, _, err = _main(capsys, "figures", out, "-o", figs)
    assert code == 0, err
    assert not any(p.name.endswith(".part") for p in figs.iterdir())


def test_a_run_converted_back_from_physical_units_is_not_continued(outputs, tmp_path, capsys):
    """to_model's round trip is not bit for bit: continuing from it would not equal the longer run."""
    from membrane_nb.units import to_model

    back = write_netcdf(to_model(open_run(outputs["run-physical"])), tmp_path / "back.nc")
    target = tmp_path / "longer.nc"
    code, _, err = _main(
        capsys, "run", outputs["scene"], "--set", f"run.t_end={T_LONGER}", "-o", target, "--continue-from", back
    )
    line = _assert_refused(code, err)
    assert "converted back from physical units" in line and not target.exists(), line


def test_a_stored_scene_with_more_listed_times_than_a_file_may_hold_is_read_back():
    """What a file stores (scene_yaml) is read with room for the 10^6 listed times of a scene from Python."""
    from membrane_nb.params import MAX_YAML_NODES
    from membrane_nb.scene import YAMLLimitError, parse_stored_yaml, parse_yaml

    times = [0.5 * k for k in range(1, MAX_YAML_NODES + 5_001)]
    text = yaml.safe_dump({"observe": {"order_parameter": {"times": times}}}, default_flow_style=None)
    assert parse_stored_yaml(text)["observe"]["order_parameter"]["times"] == times
    with pytest.raises(YAMLLimitError):  # too many for a scene file
        parse_yaml(text)
    bomb = "a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + "".join(
        f"{c}: &{c} [{', '.join([f'*{p}'] * 10)}]\n" for p, c in zip("abcdefgh", "bcdefghi", strict=True)
    )  # 10^9 values once expanded
    with pytest.raises(YAMLLimitError):
        parse_stored_yaml(bomb)


def test_continuing_copies_each_stored_time_by_its_nearest_match():
    """restart._nearest is argmin(|times - t|) (the first of two as near), in O(log n)."""
    from membrane_nb.restart import _nearest

    rng = np.random.default_rng(3)
    times = np.sort(rng.choice(np.arange(0, 1000) * 0.25, size=200, replace=False))
    for t in [*times, *(rng.uniform(-5, 260, size=500)), times[3] + (times[4] - times[3]) / 2]:
        assert _nearest(times, t) == int(np.argmin(np.abs(times - t))), t


@pytest.mark.validate  # two runs with 10^5 observation times and their continuation: about 40 s
def test_a_run_with_more_listed_times_than_a_file_may_hold_is_continued(tmp_path):
    """A scene from Python may list 10^6 times; its stored scene_yaml is read back (bounded, with room for that)."""
    from membrane_nb.params import MAX_YAML_NODES

    n = MAX_YAML_NODES + 5_000
    scene = {
        "model": {"N": 2},
        "run": {"t_end": n * 0.5, "dt": 0.5, "realizations": 1},
        "observe": {"order_parameter": {"times": [0.5 * k for k in range(1, n + 1)]}, "final_state": True},
    }
    first = write_netcdf(membrane_nb.run(scene, include_timing=False), tmp_path / "first.nc")
    longer = {"run.t_end": (n + 2) * 0.5, "observe.order_parameter.times": [0.5 * k for k in range(1, n + 3)]}
    continued = membrane_nb.run(scene, longer, continue_from=first, include_timing=False)
    direct = membrane_nb.run(scene, longer, include_timing=False)
    np.testing.assert_array_equal(continued.order_parameter.values, direct.order_parameter.values)


# ====================================================================== C. the numbered items

TINY = "model: {N: 6}\nrun: {t_end: 2, dt: 0.5, realizations: 1}\nobserve: {order_parameter: {times: [1, 2]}}\n"


@pytest.fixture
def tiny(tmp_path):
    folder = tmp_path / "in"
    folder.mkdir()
    (folder / "s.yaml").write_text(TINY)
    return folder / "s.yaml"


# -- item 4: --force replaces a regular file, nothing else

NODES = ["character-device", "fifo", "socket", "directory", "symlink-to-file", "dangling-symlink"]


def _make_node(kind: str, path: Path):
    """Create ``kind`` at ``path``; return what keeps it alive (a bound socket, a FIFO's reading end)."""
    if kind == "character-device":
        if os.geteuid() != 0:
            pytest.skip("creating a device node needs root")
        os.mknod(path, stat.S_IFCHR | 0o600, os.makedev(1, 3))  # a null device of our own, not /dev/null
    elif kind == "fifo":
        os.mkfifo(path)
        # a reader, so that a write into the FIFO would not block the test but show as data in it
        return os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    elif kind == "socket":
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        s.bind(str(path))
        return s
    elif kind == "directory":
        path.mkdir()
        (path / "inside.txt").write_text("mine")
    elif kind == "symlink-to-file":
        (path.parent / "target.nc").write_bytes(b"the target's bytes")
        path.symlink_to("target.nc")
    else:
        path.symlink_to("nowhere.nc")
    return None


def _node(path: Path) -> tuple:
    """What must not change: the node's type, inode and device, a link's target, a folder's contents."""
    st = os.lstat(path)
    link = os.readlink(path) if stat.S_ISLNK(st.st_mode) else None
    inside = sorted(os.listdir(path)) if stat.S_ISDIR(st.st_mode) else None
    return stat.S_IFMT(st.st_mode), st.st_ino, st.st_rdev, link, inside


def _assert_untouched(kind: str, path: Path, before: tuple, keep) -> None:
    assert _node(path) == before, f"{kind} at {path} was replaced or changed"
    if kind == "fifo":
        try:
            data = os.read(keep, 1)
        except BlockingIOError:
            data = b""
        assert data == b"", "something was written into the FIFO"
    if kind == "symlink-to-file":
        assert (path.parent / "target.nc").read_bytes() == b"the target's bytes"
    if kind == "dangling-symlink":
        assert not (path.parent / "nowhere.nc").exists()


def _close_node(keep) -> None:
    if isinstance(keep, socket.socket):
        keep.close()
    elif keep is not None:
        os.close(keep)


@pytest.mark.parametrize("kind", NODES)
def test_force_refuses_to_replace_what_is_not_a_regular_file(tmp_path, tiny, capsys, kind):
    folder = tmp_path / "o"
    folder.mkdir()
    path = folder / "x.nc"
    keep = _make_node(kind, path)
    try:
        before, listing = _node(path), sorted(os.listdir(folder))
        code, _, err = _main(capsys, "run", tiny, "-o", path, "--force")
        _assert_refused(code, err)
        _assert_untouched(kind, path, before, keep)
        assert sorted(os.listdir(folder)) == listing  # no temporary or lock file left beside it
        # the same through the Python API
        ds = membrane_nb.run(tiny)
        with pytest.raises(OSError) as exc:
            write_netcdf(ds, path)
        assert str(exc.value) and "\n" not in str(exc.value)
        _assert_untouched(kind, path, before, keep)
        assert sorted(os.listdir(folder)) == listing
    finally:
        _close_node(keep)


# -- item 8: a closed standard output after a complete write


@pytest.mark.parametrize(
    "closed,buffered",
    [("at-start", True), ("at-start", False), ("after-10-bytes", False)],
    ids=["closed-at-start-buffered", "closed-at-start-unbuffered", "head-c-10-unbuffered"],
)
def test_a_closed_stdout_after_a_complete_write_is_not_a_failure(tmp_path, closed, buffered):
    scene = tmp_path / "s.yaml"
    scene.write_text(yaml.safe_dump(SCENE, sort_keys=False))
    out = tmp_path / "F.nc"
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    if not buffered:
        env["PYTHONUNBUFFERED"] = "1"
    p = subprocess.Popen(
        [*CLI, "run", str(scene), "-o", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env
    )
    if closed == "after-10-bytes":  # as `| head -c 10`
        got = b""
        while len(got) < 10:
            chunk = os.read(p.stdout.fileno(), 10 - len(got))
            assert chunk, "no output"
            got += chunk
    p.stdout.close()
    err = p.stderr.read().decode()
    p.stderr.close()
    assert p.wait(timeout=300) == 0, err
    assert err == "", err
    assert_files_equal(out, write_netcdf(membrane_nb.run(scene, include_timing=False), tmp_path / "ref.nc"))


# -- item 6: the combine's temporary file of a killed sweep


@pytest.mark.parametrize("force", [False, True], ids=["rerun", "rerun-force"])
def test_a_killed_combines_temporary_file_is_removed_by_the_next_sweep(tmp_path, capsys, force):
    (tmp_path / "base.yaml").write_text(TINY)
    sweep = tmp_path / "sw.yaml"
    sweep.write_text("scene: base.yaml\ngrid:\n  xi: [2.0, 5.0]\n")
    out = tmp_path / "out"
    assert _main(capsys, "sweep", sweep, "-o", out, "--no-progress")[0] == 0
    with xr.open_dataset(out / "sweep.nc") as ds:
        first = ds.order_parameter.values
    stale = out / ".sweep.nc.k1ll3d0a.part"  # what a combine killed mid-write leaves
    stale.write_bytes(b"\x89HDF\r\n\x1a\n half a combined file")
    code, _, err = _main(capsys, "sweep", sweep, "-o", out, "--no-progress", *(["--force"] if force else []))
    assert code == 0, err
    assert not stale.exists() and not list(out.glob(".sweep.nc.*.part"))
    with xr.open_dataset(out / "sweep.nc") as ds:
        np.testing.assert_array_equal(ds.order_parameter.values, first)


# -- item 9, the smaller points


@pytest.mark.parametrize("how", ["membrane-nb", "python -m membrane_nb"])
def test_version(how):
    script = Path(sys.executable).with_name("membrane-nb")
    if how == "membrane-nb" and not script.exists():
        pytest.skip("no membrane-nb script beside this interpreter")
    argv = [str(script)] if how == "membrane-nb" else CLI
    r = subprocess.run([*argv, "--version"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"membrane-nb {membrane_nb.__version__}" and r.stderr == ""


def test_dir_of_the_package_lists_its_lazy_names():
    names = dir(membrane_nb)
    for name in ("run", "open_run", "load_scene"):
        assert name in names, names
        assert callable(getattr(membrane_nb, name))


def test_api_errors_name_the_keyword_continue_from(outputs, tmp_path):
    longer = {"run.t_end": T_LONGER}
    nofinal = write_netcdf(
        membrane_nb.run(outputs["scene"], {"observe.final_state": False}, include_timing=False), tmp_path / "nf.nc"
    )
    (tmp_path / "text.nc").write_text("model: {}")
    xr.Dataset({"a": ("x", np.arange(3.0))}).to_netcdf(tmp_path / "foreign.nc")
    sources = [nofinal, tmp_path / "text.nc", tmp_path / "foreign.nc", outputs["run-physical"], outputs["sweep"]]
    for source in sources:
        with pytest.raises(SceneError) as exc:
            membrane_nb.run(outputs["scene"], longer, continue_from=source)
        message = str(exc.value)
        assert "--continue-from" not in message and f"continue_from {source}" in message, message
        assert "\n" not in message


def test_open_run_refuses_a_sweep_file_and_a_foreign_netcdf_in_one_line(outputs, tmp_path):
    foreign = tmp_path / "foreign.nc"
    xr.Dataset({"a": ("x", np.arange(3.0))}).to_netcdf(foreign)
    for path in (outputs["sweep"], outputs["tree"], foreign):
        with pytest.raises(SceneError) as exc:
            open_run(path)
        assert str(path) in str(exc.value) and "\n" not in str(exc.value), str(exc.value)


def test_progress_and_no_progress_are_both_accepted_by_run_and_sweep(tmp_path, tiny, capsys):
    for flag in ("--no-progress", "--progress"):
        code, _, err = _main(capsys, "run", tiny, "-o", tmp_path / f"r{flag}.nc", flag)
        assert code == 0, (flag, err)
    (tmp_path / "in" / "sw.yaml").write_text("scene: s.yaml\ngrid:\n  xi: [2.0, 5.0]\n")
    for flag in ("--progress", "--no-progress"):
        code, _, err = _main(capsys, "sweep", tmp_path / "in" / "sw.yaml", "-o", tmp_path / f"sw{flag}", flag)
        assert code == 0, (flag, err)


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc")
@pytest.mark.parametrize("command", ["run", "movie"])
def test_an_output_in_a_folder_without_files_does_not_name_the_temporary_file(outputs, tiny, capsys, command):
    target = Path("/proc") / ("x.nc" if command == "run" else "x.gif")
    argv = {
        "run": ["run", tiny, "-o", target],
        "movie": ["movie", outputs["run"], "-o", target, "--max-frames", "2", "--width", "320"],
    }[command]
    code, _, err = _main(capsys, *argv)
    line = _assert_refused(code, err)
    assert f".{target.name}." not in line and ".part" not in line, line  # the hidden temporary file
    assert str(target) in line, line


def test_a_sweep_refuses_a_zarr_store_rewritten_in_physical_units(tmp_path, capsys):
    """A physical copy written over sweep.zarr is not taken for the sweep's own store (it was, exit 0)."""
    pytest.importorskip("zarr")
    (tmp_path / "s.yaml").write_text(TINY)
    (tmp_path / "sw.yaml").write_text(yaml.safe_dump({"scene": "s.yaml", "grid": {"xi": [2.0, 5.0]}}))
    out = tmp_path / "o"
    code, _, err = _main(capsys, "sweep", tmp_path / "sw.yaml", "-o", out, "--format", "zarr")
    assert code == 0, err
    store = out / "sweep.zarr"
    with xr.open_zarr(store) as z:
        ds = z.load()
    to_physical(ds).to_zarr(store, mode="w", zarr_format=2)
    before = _contents(out)
    code, _, err = _main(capsys, "sweep", tmp_path / "sw.yaml", "-o", out, "--format", "zarr")
    line = _assert_refused(code, err, out, before)
    assert "physical units" in line and "to_physical" in line, line
