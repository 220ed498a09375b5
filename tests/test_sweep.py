"""Sweeps: grid expansion, labelled output, executors, resuming, common random numbers."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import yaml

from membrane_nb.params import SceneError
from membrane_nb.sweep import load_sweep, run_sweep
from membrane_nb.sweep.config import parse_sweep
from membrane_nb.sweep.grid import points

TINY = {
    "scene": "demo",
    "set": {
        "model.N": 6,
        "model.drive": "pm",
        "run.t_end": 2.0,
        "run.dt": 0.1,
        "run.realizations": 2,
        "observe.row_velocity.times": [2.0],
        "observe.order_parameter.every": 1.0,
        "observe.traction": {"layers": [1, 2], "times": [2.0]},
    },
    "grid": {"xi": [2.0, 5.0], "sigma": [0.1, 0.2], "kappa": [[0.5, 0.5], [0.25, 0.75]], "epsilon": [0.0, 0.15]},
}


def _write(tmp_path, sweep=TINY, name="tiny.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(sweep, sort_keys=False))
    return p


def _results(ds):
    """The dataset without per-point timing: what must not depend on the executor."""
    return ds.drop_vars([v for v in ds.data_vars if v.startswith("timing_")])


def test_grid_points_and_stable_keys(tmp_path):
    cfg = load_sweep(_write(tmp_path))
    pts = points(cfg)
    assert cfg.shape == (2, 2, 2, 2) and len(pts) == 16
    assert len({p.key for p in pts}) == 16
    assert pts[5].coords == {"xi": 2.0, "sigma": 0.2, "kappa": (0.5, 0.5), "epsilon": 0.15}
    again = points(load_sweep(_write(tmp_path, name="copy.yaml")))
    assert [p.key for p in pts] == [p.key for p in again]
    changed = dict(TINY, set={**TINY["set"], "run.realizations": 3})
    assert points(parse_sweep(changed))[0].key != pts[0].key


@pytest.mark.parametrize(
    "sweep,fragment",
    [
        ({**TINY, "grid": {"xii": [1.0]}}, "grid.xii: unknown model key; did you mean 'xi'?"),
        ({**TINY, "grid": {"N": [6, 1]}}, "grid point (N=1): model.N"),
        ({**TINY, "grid": {"sigma": []}}, "grid.sigma: expected a non-empty list"),
        ({**TINY, "grid": {"epsilon": [0.1, 0.7]}}, "model.epsilon"),
        ({**TINY, "grdi": {}}, "grdi: unknown key; did you mean 'grid'?"),
        ({**TINY, "scene": "nope"}, "neither a file nor a built-in scene"),
    ],
)
def test_bad_sweeps_name_the_key(sweep, fragment):
    with pytest.raises(SceneError) as exc:
        parse_sweep(sweep)
    assert fragment in str(exc.value) and "\n" not in str(exc.value)


def test_sweep_dataset_dims_coords_units_and_fresh_process(tmp_path):
    cfg = load_sweep(_write(tmp_path))
    path = run_sweep(cfg, tmp_path / "out", progress=False)
    ds = xr.open_dataset(path)
    assert ds["row_order_parameter"].dims == (
        "xi",
        "sigma",
        "kappa",
        "epsilon",
        "realization",
        "t_order_parameter",
        "row",
    )
    assert ds["traction"].dims[:4] == ("xi", "sigma", "kappa", "epsilon")
    np.testing.assert_array_equal(ds.kappa_min.values, [0.5, 0.25])
    np.testing.assert_array_equal(ds.kappa_max.values, [0.5, 0.75])
    for c in ("xi", "sigma", "epsilon", "kappa_min", "kappa_max"):
        assert ds[c].attrs["units"] and ds[c].attrs["long_name"]
    for v in ds.data_vars:
        assert ds[v].attrs["units"], v
    assert "grid" in ds.attrs["sweep_yaml"] and ds.attrs["membrane_nb_version"]
    # a point of the sweep equals the same scene run on its own
    from membrane_nb import run
    from membrane_nb.sweep.grid import points as pts

    p = pts(cfg)[11]
    alone = run(p.raw, include_timing=False)
    sel = ds.isel(xi=p.index[0], sigma=p.index[1], kappa=p.index[2], epsilon=p.index[3])
    np.testing.assert_array_equal(sel["row_order_parameter"].values, alone["row_order_parameter"].values)
    ds.close()
    code = f"import xarray as xr; ds = xr.open_dataset({str(path)!r}); print(dict(ds.sizes))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "'kappa': 2" in out


def test_rerun_skips_finished_points_and_gives_the_same_dataset(tmp_path):
    cfg = load_sweep(_write(tmp_path))
    out = tmp_path / "out"
    path = run_sweep(cfg, out, progress=False)
    first = xr.open_dataset(path).load()
    stamps = {p: p.stat().st_mtime_ns for p in out.glob("point-*.nc")}
    run_sweep(cfg, out, progress=False)
    assert stamps == {p: p.stat().st_mtime_ns for p in out.glob("point-*.nc")}
    xr.testing.assert_identical(first, xr.open_dataset(path).load())
    # a changed parameter is a new point; a half-written file is never taken for a finished one
    (out / ".point-0000.nc.part").write_bytes(b"garbage")
    bad = next(out.glob("point-*.nc"))
    bad.write_bytes(b"not netcdf")
    run_sweep(cfg, out, progress=False)
    xr.testing.assert_identical(_results(first), _results(xr.open_dataset(path).load()))
    assert not list(out.glob(".point-*.part"))
    # a whole point file under another point's name (copied by hand) is not that point's result
    pts = points(cfg)
    a, b = out / pts[0].filename, out / pts[1].filename
    b.write_bytes(a.read_bytes())
    run_sweep(cfg, out, progress=False)
    with xr.open_dataset(b) as ds:
        assert ds.attrs["point_key"] == pts[1].key
    xr.testing.assert_identical(_results(first), _results(xr.open_dataset(path).load()))


def test_serial_and_two_worker_cluster_give_identical_results(tmp_path):
    cfg = load_sweep(_write(tmp_path))
    serial = xr.open_dataset(run_sweep(cfg, tmp_path / "serial", progress=False)).load()
    cluster = xr.open_dataset(run_sweep(cfg, tmp_path / "dask", workers=2, progress=False)).load()
    xr.testing.assert_identical(_results(serial), _results(cluster))


def test_sigkill_at_random_moments_then_resume_equals_uninterrupted(tmp_path):
    # points of about 0.2 s each, so that kills land inside the sweep
    heavier = {
        "model.N": 32,
        "run.t_end": 1000.0,
        "observe.row_velocity.times": [1000.0],
        "observe.order_parameter.every": 100.0,
        "observe.traction": {"layers": [1, 2], "times": [1000.0]},
    }
    sweep_file = _write(tmp_path, {**TINY, "set": {**TINY["set"], **heavier}})

    def cmd(out):
        return [sys.executable, "-m", "membrane_nb", "sweep", str(sweep_file), "-o", str(out), "--no-progress"]

    subprocess.run(cmd(tmp_path / "ref"), check=True, capture_output=True, timeout=600)
    ref = xr.open_dataset(tmp_path / "ref" / "sweep.nc").load()
    out = tmp_path / "killed"

    def n_done():
        return len(list(out.glob("point-*.nc"))) if out.exists() else 0

    rng = np.random.default_rng(4)
    finished = []
    for _ in range(5):
        before = n_done()
        p = subprocess.Popen(cmd(out), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        # wait for this run to finish one new point (however long start-up and compilation take),
        # then kill it at a random moment inside the next points or while it writes one
        deadline = time.monotonic() + 600
        while n_done() == before and p.poll() is None and time.monotonic() < deadline:
            time.sleep(0.005)
        time.sleep(float(rng.uniform(0.0, 0.3)))
        p.send_signal(signal.SIGKILL)
        p.wait()
        finished.append(n_done())
    assert any(0 < n < 16 for n in finished), finished  # kills that hit the sweep part way
    done = subprocess.run(cmd(out), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    xr.testing.assert_identical(_results(ref), _results(xr.open_dataset(out / "sweep.nc").load()))


def test_common_random_numbers_reduce_the_variance_of_differences(tmp_path):
    base = {
        **TINY,
        "set": {
            **TINY["set"],
            "run.realizations": 24,
            "model.N": 8,
            "run.t_end": 5.0,
            "observe.traction": {"layers": [2], "times": [5.0]},
        },
    }
    sweep = {**base, "grid": {"kappa": [[0.4, 0.6], [0.3, 0.7]]}}
    ds = xr.open_dataset(run_sweep(parse_sweep(sweep), tmp_path / "crn", progress=False)).load()
    t = ds["traction"].sel(component="x").std(["column", "layer", "t_traction"])  # (kappa, realization)
    common = (t.isel(kappa=1) - t.isel(kappa=0)).values
    other = {**base, "set": {**base["set"], "run.seed": 777}, "grid": {"kappa": [[0.3, 0.7]]}}
    ds2 = xr.open_dataset(run_sweep(parse_sweep(other), tmp_path / "ind", progress=False)).load()
    t2 = ds2["traction"].sel(component="x").std(["column", "layer", "t_traction"]).isel(kappa=0)
    independent = t2.values - t.isel(kappa=0).values
    assert common.var(ddof=1) < 0.25 * independent.var(ddof=1)


def test_example_sweep_files_are_valid():
    root = Path(__file__).resolve().parents[1] / "sweeps"
    files = sorted(root.glob("*.yaml"))
    assert len(files) >= 3
    for f in files:
        load_sweep(f)
    assert os.path.exists(root / "tiny.yaml")


def test_notebook_example_runs_on_a_tiny_sweep(tmp_path):
    cfg = load_sweep(_write(tmp_path))
    path = run_sweep(cfg, tmp_path / "out", progress=False)
    script = Path(__file__).resolve().parents[1] / "docs" / "examples" / "sweep_analysis.py"
    env = {**os.environ, "MEMBRANE_NB_SWEEP": str(path), "MEMBRANE_NB_FIGURES": str(tmp_path)}
    p = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, timeout=600)
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "sweep_Phi.png").stat().st_size > 1000
    assert (tmp_path / "sweep_traction_kurtosis.png").stat().st_size > 1000
