"""Sweeps at scale: self-describing point files, the streaming combine, the Zarr store, N in the grid,
worker loss, the progress bar."""

import json
import os
import random
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import xarray as xr

from membrane_nb.stats import traction_moments
from membrane_nb.sweep import load_sweep, open_sweep, run_sweep
from membrane_nb.sweep.driver import run_point
from membrane_nb.sweep.grid import points
from tests.test_sweep import TINY, _write

zarr = pytest.importorskip("zarr")


def _no_timing(ds):
    return ds.drop_vars([v for v in ds.data_vars if v.startswith("timing_")] + ["point_done"], errors="ignore")


def _same(a: xr.Dataset, b: xr.Dataset, attrs: bool = True) -> None:
    """Equal variables, coordinates, dims, values and variable attributes (global attributes aside)."""
    a, b = _no_timing(a), _no_timing(b)
    xr.testing.assert_equal(a, b)
    assert sorted(a.variables) == sorted(b.variables)
    for name in b.variables:
        if attrs:
            assert a[name].attrs == b[name].attrs, name
        assert a[name].dims == b[name].dims, name
        # integers are int32 in netCDF (CF-1.8 has no 64-bit integer) and int64 in Zarr
        kinds = {a[name].dtype.kind, b[name].dtype.kind}
        assert len(kinds) == 1 or kinds <= {"O", "U", "T"}, (name, a[name].dtype, b[name].dtype)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The 16-point TINY sweep, serial, netCDF: (config, folder)."""
    tmp = tmp_path_factory.mktemp("tiny")
    cfg = load_sweep(_write(tmp))
    run_sweep(cfg, tmp / "nc", progress=False)
    return cfg, tmp


def test_point_files_carry_their_grid_values_and_open_mfdataset_rebuilds_sweep_nc(tiny):
    cfg, tmp = tiny
    p = points(cfg)[5]
    with xr.open_dataset(tmp / "nc" / p.filename) as one:
        for key in ("xi", "sigma", "kappa", "epsilon"):
            assert one.sizes[key] == 1 and one[key].attrs["long_name"], key
        assert one.kappa_min.item() == p.coords["kappa"][0] and one.kappa_max.item() == p.coords["kappa"][1]
        assert one.xi.item() == p.coords["xi"] and one.xi.attrs["units"] == "1"
        assert one.traction.dims[:4] == ("xi", "sigma", "kappa", "epsilon")
        assert str(one.point_key.item()) == p.key
    with (
        xr.open_mfdataset(str(tmp / "nc" / "point-*.nc"), combine="by_coords") as mf,
        open_sweep(tmp / "nc" / "sweep.nc") as ds,
    ):
        mf, ds = mf.load(), ds.load()
        xr.testing.assert_equal(mf, ds)  # timing included: the same files
        for name in ds.variables:
            assert mf[name].attrs == ds[name].attrs and mf[name].dtype == ds[name].dtype, name
        assert list(mf.dims) == list(ds.dims)


def test_the_combined_file_does_not_depend_on_the_order_points_finish(tiny, tmp_path):
    cfg, tmp = tiny
    pts = points(cfg)
    order = list(range(len(pts)))
    random.Random(7).shuffle(order)
    out = tmp_path / "shuffled"
    out.mkdir()
    for i in order:
        assert run_point(cfg, pts[i], str(out)).status == "ran"
    path = run_sweep(cfg, out, progress=False)  # every point is there: only the combine runs
    zout = tmp_path / "shuffled-zarr"
    zout.mkdir()
    for i in order[::-1]:
        assert run_point(cfg, pts[i], str(zout), store=str(zout / "sweep.zarr")).status == "ran"
    zpath = run_sweep(cfg, zout, progress=False, fmt="zarr")
    with xr.open_zarr(zpath) as z, xr.open_dataset(tmp / "nc" / "sweep.nc") as b:
        _same(z.load(), b.load())
    with open_sweep(zpath) as z, xr.open_dataset(tmp / "nc" / "sweep.nc") as b:  # the store, without its marks
        assert "point_done" not in z and set(z.data_vars) == set(b.data_vars)
        np.testing.assert_array_equal(z.traction.values, b.traction.values)
    with xr.open_dataset(path) as a, xr.open_dataset(tmp / "nc" / "sweep.nc") as b:
        _same(a.load(), b.load())
        # and each grid cell holds the point that was run for it (read from its own file)
        for p in pts[:: len(pts) // 4]:
            with xr.open_dataset(out / p.filename) as f:
                cell = a.isel({k: [i] for k, i in zip(("xi", "sigma", "kappa", "epsilon"), p.index, strict=True)})
                np.testing.assert_array_equal(cell.traction.values, f.traction.values)
                assert str(cell.point_key.item()) == p.key


# a point of 33.6 MB: N = 128, 16 realizations, 4 snapshots of positions and velocities (float64)
BIG = {
    "scene": "demo",
    "set": {
        "model.N": 128,
        "run.t_end": 0.8,
        "run.dt": 0.05,
        "run.realizations": 16,
        "observe.snapshot.times": [0.2, 0.4, 0.6, 0.8],
        "observe.row_velocity.times": [0.8],
        "observe.order_parameter.every": 0.4,
    },
    "grid": {"xi": [1.0, 2.0, 3.0, 4.0, 5.0]},
}

_PEAK = """
import json, resource, sys
from membrane_nb.sweep import load_sweep
from membrane_nb.sweep.combine import write_combined
cfg = load_sweep(sys.argv[1])
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
write_combined(cfg, sys.argv[2], sys.argv[3])
print(json.dumps([base, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss]))
"""


def test_the_combine_holds_about_one_point_in_memory(tmp_path):
    # 5 points of 34 MB: holding them all (as the combine did before it streamed) would be 170 MB and more
    cfg = load_sweep(_write(tmp_path, BIG, "big.yaml"))
    run_sweep(cfg, tmp_path / "out", progress=False)
    one = max(f.stat().st_size for f in (tmp_path / "out").glob("point-*.nc"))
    assert one > 30e6
    r = subprocess.run(
        [sys.executable, "-c", _PEAK, str(tmp_path / "big.yaml"), str(tmp_path / "out"), str(tmp_path / "again.nc")],
        capture_output=True,
        text=True,
        check=True,
    )
    base, peak = json.loads(r.stdout)
    assert (peak - base) * 1024 < 2 * one, (peak - base) * 1024 / one
    with xr.open_dataset(tmp_path / "again.nc") as a, xr.open_dataset(tmp_path / "out" / "sweep.nc") as b:
        xr.testing.assert_identical(a.load(), b.load())
        # a point in chunks of 8 MiB along realization: 8 realizations of 4 x 16384 x 2 float64
        assert a.velocity.encoding["chunksizes"] == (1, 8, 4, 128 * 128, 2)


def test_zarr_store_equals_the_netcdf_sweep_is_chunked_by_point_and_reads_lazily(tiny):
    cfg, tmp = tiny
    path = run_sweep(cfg, tmp / "zarr", progress=False, fmt="zarr", zarr_format=3)  # format 2: test_zarr_format.py
    assert path == tmp / "zarr" / "sweep.zarr" and not list((tmp / "zarr").glob("point-*.nc"))
    with xr.open_zarr(path) as z, xr.open_dataset(tmp / "nc" / "sweep.nc") as n:
        assert z.point_done.values.all()
        for name, var in z.data_vars.items():
            assert var.chunks is not None, name  # nothing loaded on opening
            grid = [d for d in var.dims if d in ("xi", "sigma", "kappa", "epsilon")]
            chunks = var.encoding["chunks"]
            assert all(c == 1 for c in chunks[: len(grid)]) and tuple(chunks[len(grid) :]) == var.shape[len(grid) :]
        _same(z.load(), n.load())
    # .sel reads only its slice: spoil every traction chunk of the other xi and the selection still reads
    tr = path / "traction" / "c"
    spoiled = 0
    for chunk in tr.rglob("*"):
        if chunk.is_file() and chunk.relative_to(tr).parts[0] != "1":
            chunk.write_bytes(b"not a zarr chunk")
            spoiled += 1
    assert spoiled == 8
    with xr.open_zarr(path) as z, xr.open_dataset(tmp / "nc" / "sweep.nc") as n:
        assert float(z.sel(xi=5.0).traction.mean()) == float(n.sel(xi=5.0).traction.mean())
        with pytest.raises(Exception):  # noqa: B017 - the codec's error, whatever its type: the chunk was read
            float(z.sel(xi=2.0).traction.mean())


def test_zarr_resume_runs_only_points_not_marked_done_and_ends_equal(tiny, tmp_path, monkeypatch):
    import membrane_nb.sweep.zarrstore as zs

    cfg, tmp = tiny
    real = zs.write_point
    calls = []

    def dies_on_the_fifth(cfg_, point, ds, store, out_dir):
        calls.append(point.key)
        if len(calls) == 5:  # the region is written, the mark is not: as a kill between the two
            arrays = zs._writable(store, "", zs._marker(out_dir, "")).arrays
            real(cfg_, point, ds, store, out_dir)
            arrays[zs.DONE][tuple(s.start for s in zs.region(cfg_, point).values())] = 0
            raise KeyboardInterrupt
        return real(cfg_, point, ds, store, out_dir)

    monkeypatch.setattr(zs, "write_point", dies_on_the_fifth)
    with pytest.raises(KeyboardInterrupt) as exc:
        run_sweep(cfg, tmp_path / "z", progress=False, fmt="zarr")
    assert "4 of 16 points are complete" in exc.value.sweep_note
    monkeypatch.setattr(zs, "write_point", real)
    ran = []
    real_run = run_point

    def counting(*args, **kwargs):
        info = real_run(*args, **kwargs)
        ran.append(info.status)
        return info

    import membrane_nb.sweep.driver as driver

    monkeypatch.setattr(driver, "run_point", counting)
    path = run_sweep(cfg, tmp_path / "z", progress=False, fmt="zarr")
    assert ran == ["ran"] * 12  # the 5th point again, and the 11 never started
    with xr.open_zarr(path) as z, xr.open_dataset(tmp / "nc" / "sweep.nc") as n:
        _same(z.load(), n.load())


def test_zarr_of_a_folder_of_finished_point_files_copies_them(tiny, tmp_path):
    cfg, tmp = tiny
    import shutil

    out = tmp_path / "conv"
    shutil.copytree(tmp / "nc", out)
    path = run_sweep(cfg, out, progress=False, fmt="zarr")
    with xr.open_zarr(path) as z, xr.open_dataset(out / "sweep.nc") as n:
        z, n = z.load(), n.load()
        _same(z, n)
        np.testing.assert_array_equal(z.timing_wall_seconds.values, n.timing_wall_seconds.values)


def test_two_zarr_sweeps_into_one_folder_write_disjoint_regions_and_agree(tiny, tmp_path):
    cfg, tmp = tiny
    sweep = _write(tmp_path)
    cmd = [sys.executable, "-m", "membrane_nb", "sweep", str(sweep), "--no-progress", "--format", "zarr", "-o"]
    out = tmp_path / "shared"
    a = subprocess.Popen([*cmd, str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(1.0)
    b = subprocess.Popen([*cmd, str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for p in (a, b):
        _, err = p.communicate(timeout=600)
        assert p.returncode == 0, err
    with xr.open_zarr(out / "sweep.zarr") as z, xr.open_dataset(tmp / "nc" / "sweep.nc") as n:
        _same(z.load(), n.load())


def test_bad_format_and_missing_zarr_are_one_line_errors(tmp_path, capsys, monkeypatch):
    from membrane_nb.cli import main

    sweep = _write(tmp_path)
    with pytest.raises(SystemExit) as exc:
        main(["sweep", str(sweep), "--format", "hdf5"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--format" in err[0] and "netcdf" in err[0] and "zarr" in err[0], err
    monkeypatch.setitem(sys.modules, "zarr", None)  # as if not installed
    assert main(["sweep", str(sweep), "-o", str(tmp_path / "o"), "--format", "zarr", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["membrane-nb: error: --format zarr: needs zarr (pip install 'membrane_nb[zarr]')"]
    assert not (tmp_path / "o").exists()


# -- N in the grid ----------------------------------------------------------------------------------

# TINY's base scene with velocity correlations too, over xi and N (TINY sets N = 6: dropped)
FINITE = {
    "scene": TINY["scene"],
    "set": {
        **{k: v for k, v in TINY["set"].items() if k != "model.N"},
        "observe.velocity_correlation": {"rows": [1, 4], "times": [2.0], "max_lag": 3},
    },
    "grid": {"xi": [2.0, 5.0], "N": [6, 8]},
}


def test_n_in_the_grid_gives_a_tree_of_ordinary_sweeps_and_a_root_over_n(tmp_path):
    cfg = load_sweep(_write(tmp_path, FINITE, "finite.yaml"))
    path = run_sweep(cfg, tmp_path / "tree", progress=False)
    tree = open_sweep(path)
    assert isinstance(tree, xr.DataTree) and set(tree.children) == {"N6", "N8"}
    root = tree.to_dataset(inherit=False).load()
    for n in (6, 8):
        # the group is the sweep of the other keys at that N, run on its own
        alone = dict(FINITE, set={**FINITE["set"], "model.N": n}, grid={"xi": [2.0, 5.0]})
        ref = xr.open_dataset(
            run_sweep(load_sweep(_write(tmp_path, alone, f"n{n}.yaml")), tmp_path / f"n{n}", progress=False)
        )
        group = tree[f"N{n}"].to_dataset(inherit=True).drop_vars("N").load()
        assert group.attrs["N"] == n and group.row.size == n
        _same(group, ref.load())
        # the root collects what has the same shape at every N, over a dim N
        for name in ("order_parameter", "velocity_correlation", "dt", "integrator", "point_key"):
            xr.testing.assert_equal(root[name].sel(N=n, drop=True), group[name])
        m = traction_moments(group)
        for k in ("mean", "std", "excess_kurtosis"):
            np.testing.assert_array_equal(root[f"traction_{k}"].sel(N=n).values, m[k].values)
    assert "traction" not in root and "row_velocity" not in root  # their shapes change with N
    assert root.N.values.tolist() == [6, 8] and root.N.attrs["long_name"]
    assert root.order_parameter.dims[:2] == ("xi", "N")
    # the same tree in Zarr, computed afresh
    zpath = run_sweep(cfg, tmp_path / "ztree", progress=False, fmt="zarr")
    ztree = xr.open_datatree(zpath, engine="zarr")
    assert set(open_sweep(zpath).children) == {"N6", "N8"}  # open_sweep gives the tree of a store too
    for g in ("/", "/N6", "/N8"):
        _same(ztree[g].to_dataset(inherit=False).load(), tree[g].to_dataset(inherit=False).load())
    # N alone: groups without grid dims, in both formats
    only = dict(FINITE, set={**FINITE["set"], "model.xi": 2.0}, grid={"N": [6, 8]})
    cfg1 = load_sweep(_write(tmp_path, only, "only.yaml"))
    nc1 = xr.open_datatree(run_sweep(cfg1, tmp_path / "only-nc", progress=False))
    z1 = xr.open_datatree(run_sweep(cfg1, tmp_path / "only-z", progress=False, fmt="zarr"), engine="zarr")
    for n in (6, 8):
        g = nc1[f"N{n}"].to_dataset(inherit=False).load()
        assert g.order_parameter.dims == ("realization", "t_order_parameter")
        np.testing.assert_array_equal(g.order_parameter.values, tree[f"N{n}"].order_parameter.sel(xi=2.0).values)
    for g in ("/", "/N6", "/N8"):
        _same(z1[g].to_dataset(inherit=False).load(), nc1[g].to_dataset(inherit=False).load())


# -- faults and progress -----------------------------------------------------------------------------


def test_a_worker_killed_while_it_computes_a_point_is_replaced_and_the_sweep_completes(tmp_path):
    from dask.distributed import Client, LocalCluster

    # points of about a second each on one thread, so that a kill lands inside one
    sweep = {
        "scene": "demo",
        "set": {
            "model.N": 48,
            "model.drive": "pm",
            "run.t_end": 30.0,
            "run.dt": 0.05,
            "run.realizations": 4,
            "observe.row_velocity.times": [30.0],
            "observe.order_parameter.every": 10.0,
        },
        "grid": {"xi": [2.0, 3.0, 5.0, 8.0]},
    }
    cfg = load_sweep(_write(tmp_path, sweep, "kill.yaml"))
    serial = xr.open_dataset(run_sweep(cfg, tmp_path / "serial", progress=False)).load()
    cluster = LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, env={"NUMBA_NUM_THREADS": "1"}
    )
    watcher = Client(cluster)
    killed = []
    try:
        done = {}
        runner = threading.Thread(
            target=lambda: done.setdefault(
                "path", run_sweep(cfg, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False)
            )
        )
        runner.start()
        deadline = time.monotonic() + 120
        while not killed and time.monotonic() < deadline:
            busy = [w for w, tasks in watcher.processing().items() if any(str(t).startswith("point-") for t in tasks)]
            if busy:
                time.sleep(0.5)  # well inside the point
                pid = watcher.run(os.getpid, workers=[busy[0]])[busy[0]]
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
            time.sleep(0.05)
        runner.join(timeout=300)
        assert killed and "path" in done
    finally:
        watcher.close()
        cluster.close()
    with xr.open_dataset(done["path"]) as d:
        _same(d.load(), serial)
    assert not list((tmp_path / "dask").glob(".point-*.part"))


def test_a_diverging_point_does_not_stop_the_others_and_the_bar_counts_it(tmp_path, capsys):
    from membrane_nb.cli import main
    from tests.test_outputs import _sweep_file

    sweep = _sweep_file(
        tmp_path,
        {"kappa": [1.0, 0.1]},  # the first point diverges
        **{"run.dt": 12.5, "run.t_end": 2500.0, "run.allow_unstable_dt": True, "model.sigma": 0.0},
        observe={"order_parameter": {"times": [2500.0]}},
    )
    code = main(["sweep", str(sweep), "-o", str(tmp_path / "out"), "--progress"])  # a bar into a pipe too
    err = capsys.readouterr().err
    assert code == 3
    last = err.strip().splitlines()[-1]
    assert "grid point (kappa=[1.0, 1.0])" in last and "1 of 2 points are complete" in last, err
    assert "failed=1" in err and "1/2" in err, err  # the bar: one point done, one failed
    assert len(list((tmp_path / "out").glob("point-*.nc"))) == 1  # the point after the diverged one ran
    assert not (tmp_path / "out" / "sweep.nc").exists()
    # a divergence is the point's result, not a fault: returned, so that dask does not retry it
    cfg = load_sweep(sweep)
    info = run_point(cfg, points(cfg)[0], str(tmp_path / "out"))
    assert info.status == "diverged" and "diverged" in info.note


def test_a_sweep_on_workers_prints_where_the_dashboard_is(tmp_path):
    small = dict(TINY, grid={"xi": [2.0, 5.0]})
    path = _write(tmp_path, small, "w.yaml")
    r = subprocess.run(
        [sys.executable, "-m", "membrane_nb", "sweep", str(path), "-o", str(tmp_path / "o"), "--workers", "2"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    lines = [line for line in (r.stdout + r.stderr).splitlines() if line.startswith("dask dashboard:")]
    assert len(lines) == 1 and ("http" in lines[0] or "pip install bokeh" in lines[0]), r.stdout + r.stderr


def test_point_files_of_a_sweep_over_other_keys_are_relabelled_not_recomputed(tiny, tmp_path):
    # the same scenes, gridded over xi alone (the other keys at TINY's first values): the point keys
    # are the same, the labels differ
    cfg, tmp = tiny
    sub = dict(TINY, set={**TINY["set"], "model.sigma": 0.1, "model.kappa": [0.5, 0.5], "model.epsilon": 0.0})
    sub["grid"] = {"xi": [2.0, 5.0]}
    sub_cfg = load_sweep(_write(tmp_path, sub, "sub.yaml"))
    out = tmp_path / "shared"
    run_sweep(sub_cfg, out, progress=False)
    shared = {p.key for p in points(sub_cfg)} & {p.key for p in points(cfg)}
    assert len(shared) == 2
    statuses = {}
    real = run_point

    def recording(cfg_, point, *args, **kwargs):
        info = real(cfg_, point, *args, **kwargs)
        statuses[point.key] = info.status
        return info

    import membrane_nb.sweep.driver as driver

    driver.run_point, saved = recording, driver.run_point
    try:
        path = run_sweep(cfg, out, progress=False, force=True)
        assert {statuses[k] for k in shared} == {"relabelled"}
        assert sum(v == "ran" for v in statuses.values()) == len(points(cfg)) - 2
        # into Zarr from the same folder: every point file is copied into the store, none is run
        statuses.clear()
        zpath = run_sweep(cfg, out, progress=False, fmt="zarr")
        assert set(statuses.values()) == {"copied"}
    finally:
        driver.run_point = saved
    with xr.open_dataset(path) as a, xr.open_dataset(tmp / "nc" / "sweep.nc") as b:
        _same(a.load(), b.load())
    with xr.open_zarr(zpath) as z, xr.open_dataset(tmp / "nc" / "sweep.nc") as b:
        _same(z.load(), b.load())


def test_a_seed_beyond_32_bits_writes_netcdf4_point_files(tmp_path):
    import netCDF4

    big = dict(TINY, set={**TINY["set"], "run.seed": 3_000_000_000}, grid={"xi": [2.0, 5.0]})
    cfg = load_sweep(_write(tmp_path, big, "seed.yaml"))
    path = run_sweep(cfg, tmp_path / "o", progress=False)
    for p in points(cfg):
        with netCDF4.Dataset(tmp_path / "o" / p.filename) as nc:
            assert nc.data_model == "NETCDF4" and int(nc.getncattr("seed")) == 3_000_000_000
    small = dict(big, set={**big["set"], "run.seed": 7})
    with netCDF4.Dataset(next((tmp_path / "o").glob("point-*.nc"))) as nc:
        assert nc.data_model == "NETCDF4"
    cfg7 = load_sweep(_write(tmp_path, small, "seed7.yaml"))
    run_sweep(cfg7, tmp_path / "o7", progress=False)
    with netCDF4.Dataset(next((tmp_path / "o7").glob("point-*.nc"))) as nc:
        assert nc.data_model == "NETCDF3_64BIT_OFFSET"
    with xr.open_dataset(path) as ds:
        assert ds.attrs["seed"] == 3_000_000_000


def test_zarr_store_removed_by_hand_and_a_sweep_from_a_running_event_loop(tmp_path):
    import asyncio
    import shutil

    small = dict(TINY, grid={"xi": [2.0, 5.0]})
    cfg = load_sweep(_write(tmp_path, small, "s.yaml"))
    ref = xr.open_dataset(run_sweep(cfg, tmp_path / "nc", progress=False)).load()
    path = run_sweep(cfg, tmp_path / "z", progress=False, fmt="zarr")
    shutil.rmtree(path)  # its template markers in .locks stay behind

    async def in_a_notebook():  # a running loop in this thread, as in Jupyter
        return run_sweep(cfg, tmp_path / "z", progress=False, fmt="zarr")

    path = asyncio.run(in_a_notebook())
    with xr.open_zarr(path) as z:
        _same(z.load(), ref)
