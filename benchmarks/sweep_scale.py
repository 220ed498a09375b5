"""Sweeps at scale: per-point overhead, realistic points, the streaming combine's memory, Zarr reads.

Each part prints one table row per case; nothing is asserted (tests assert, benchmarks measure).

    python benchmarks/sweep_scale.py overhead    # 400 points of N = 8: (wall - kernel time) / points
    python benchmarks/sweep_scale.py realistic   # N = 128, 16 realizations, t = 300: wall vs kernel time
    python benchmarks/sweep_scale.py combine     # peak RSS of the combine of 40 points of 67 MB
    python benchmarks/sweep_scale.py zarr        # open time and bytes read of xr.open_zarr and one slice

The sweep command runs in a fresh process (``python -m membrane_nb sweep``), so the wall time includes
the interpreter's start-up, the imports and loading the Numba cache.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml


def _sweep_file(folder: Path, base: dict, grid: dict, name: str) -> Path:
    p = folder / f"{name}.yaml"
    p.write_text(yaml.safe_dump({"scene": "demo", "set": base, "grid": grid}, sort_keys=False))
    return p


def _run(sweep: Path, out: Path, *extra: str, checkout: str | None = None) -> float:
    """Wall time of ``membrane-nb sweep`` in a fresh process (of another checkout's package, if given)."""
    env = dict(os.environ)
    if checkout:  # python -m puts the working directory first on sys.path: run from the checkout
        env["PYTHONPATH"] = checkout
    t0 = time.perf_counter()
    cmd = [sys.executable, "-m", "membrane_nb", "sweep", str(sweep), "-o", str(out), "--no-progress", *extra]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, env=env, cwd=checkout)
    return time.perf_counter() - t0


def _kernel_seconds(out: Path, wall: bool = False):
    """Sum of the points' kernel times and the number of points (and the sum of their wall times)."""
    import xarray as xr

    path = out / "sweep.zarr" if (out / "sweep.zarr").exists() else out / "sweep.nc"
    ds = xr.open_zarr(path) if path.suffix == ".zarr" else xr.open_dataset(path)
    k = ds["timing_kernel_seconds"].values
    w = float(np.nansum(ds["timing_wall_seconds"].values))
    ds.close()
    return (float(np.nansum(k)), int(k.size), w) if wall else (float(np.nansum(k)), int(k.size))


def overhead(folder: Path, baseline: str | None = None) -> None:
    base = {"model.N": 8, "run.t_end": 1.0, "run.dt": 0.1, "run.realizations": 1}
    base |= {"observe.row_velocity.times": [1.0], "observe.order_parameter.every": 0.5}
    grid = {"xi": [float(x) for x in np.linspace(1, 20, 20)], "sigma": [float(s) for s in np.linspace(0.05, 1, 20)]}
    sweep = _sweep_file(folder, base, grid, "overhead")
    _run(sweep, folder / "warm")  # compiles the kernels into the Numba cache: not measured
    print("| executor | format | points | wall s | kernel s | overhead per point ms |")
    print("|---|---|---:|---:|---:|---:|")
    if baseline:  # another checkout (git worktree add DIR REV), netCDF only, measured first
        _run(sweep, folder / "warm-base", checkout=baseline)
        for label, extra in (("serial", ()), ("--workers 2", ("--workers", "2"))):
            out = folder / f"b-{label[-1]}"
            wall = _run(sweep, out, *extra, checkout=baseline)
            import xarray as xr

            with xr.open_dataset(out / "sweep.nc") as ds:  # that version recorded the wall time only
                n = int(ds.point_key.size)
            print(f"| {label} (baseline {baseline}) | netcdf | {n} | {wall:.2f} | - | {1e3 * wall / n:.1f} (wall) |")
            shutil.rmtree(out)
    for label, extra in (("serial", ()), ("--workers 2", ("--workers", "2"))):
        for fmt in ("netcdf", "zarr"):
            out = folder / f"o-{label[-1]}-{fmt}"
            wall = _run(sweep, out, "--format", fmt, *extra)
            kernel, n = _kernel_seconds(out)
            print(f"| {label} | {fmt} | {n} | {wall:.2f} | {kernel:.2f} | {1e3 * (wall - kernel) / n:.1f} |")
            shutil.rmtree(out)


def realistic(folder: Path, points: int) -> None:
    base = {"model.N": 128, "run.t_end": 300.0, "run.realizations": 16, "observe.row_velocity.times": [100, 300]}
    grid = {"xi": [float(x) for x in np.linspace(2, 10, points)]}
    sweep = _sweep_file(folder, base, grid, "realistic")
    # a point's wall time (timing_wall_seconds): its scene, set-up, kernels and observations, before the write
    print(
        "| format | points | sweep wall s | sum of point wall s | sum of kernel s | wall / point wall | wall / kernel |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|")
    for fmt in ("netcdf", "zarr"):
        out = folder / f"r-{fmt}"
        wall = _run(sweep, out, "--format", fmt)
        kernel, n, points_wall = _kernel_seconds(out, wall=True)
        print(
            f"| {fmt} | {n} | {wall:.1f} | {points_wall:.1f} | {kernel:.1f} | {wall / points_wall:.3f} "
            f"| {wall / kernel:.3f} |"
        )
        shutil.rmtree(out)


def _big_sweep(folder: Path, points: int, fmt: str) -> Path:
    # a point: N = 128, 16 realizations, 8 snapshots of positions and velocities = 67 MB
    base = {
        "model.N": 128,
        "run.t_end": 0.8,
        "run.dt": 0.05,
        "run.realizations": 16,
        "observe.snapshot.times": [round(0.1 * i, 1) for i in range(1, 9)],
        "observe.row_velocity.times": [0.8],
        "observe.order_parameter.every": 0.4,
    }
    grid = {"xi": [float(x) for x in np.linspace(1, 10, points)]}
    sweep = _sweep_file(folder, base, grid, f"big{points}")
    out = folder / f"big{points}-{fmt}"
    _run(sweep, out, "--format", fmt)
    return out


_RSS = """
import json, resource, sys, time
from membrane_nb.sweep import load_sweep
from membrane_nb.sweep.combine import write_combined
cfg = load_sweep(sys.argv[1])
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
write_combined(cfg, sys.argv[2], sys.argv[3])
print(json.dumps({"baseline_kib": base, "peak_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                  "seconds": time.perf_counter() - t0}))
"""


def combine(folder: Path, points: int) -> None:
    out = _big_sweep(folder, points, "netcdf")
    one = max(p.stat().st_size for p in out.glob("point-*.nc"))
    sweep = folder / f"big{points}.yaml"
    r = subprocess.run(
        [sys.executable, "-c", _RSS, str(sweep), str(out), str(folder / "again.nc")],
        check=True,
        capture_output=True,
        text=True,
    )
    m = json.loads(r.stdout)
    above = (m["peak_kib"] - m["baseline_kib"]) * 1024
    total = (folder / "again.nc").stat().st_size
    print("| points | one point MB | sweep.nc MB | RSS before MB | peak RSS MB | peak above baseline / one point | s |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    print(
        f"| {points} | {one / 1e6:.1f} | {total / 1e6:.0f} | {m['baseline_kib'] / 1024:.0f} | "
        f"{m['peak_kib'] / 1024:.0f} | {above / one:.2f} | {m['seconds']:.1f} |"
    )
    shutil.rmtree(out)


_READS = """
import json, sys, time
def rchar():  # bytes this process has read with read() and friends, the page cache included
    with open("/proc/self/io") as fh:
        return int(next(line for line in fh if line.startswith("rchar")).split()[1])
import xarray as xr
# the imports an open and a computation make (zarr, numcodecs, dask) would count as reads: make them
# first, on a store of 2 tiny points, so that what is counted is the store's data and metadata
with xr.open_zarr(sys.argv[3]) as warm:
    float(warm.velocity.mean())
r0 = rchar(); t0 = time.perf_counter()
ds = xr.open_zarr(sys.argv[1])
t_open, r_open = time.perf_counter() - t0, rchar() - r0
r0 = rchar(); t0 = time.perf_counter()
m = float(ds.sel(xi=float(sys.argv[2])).velocity.mean())
t_sel, r_sel = time.perf_counter() - t0, rchar() - r0
print(json.dumps({"open_s": t_open, "open_bytes": r_open, "sel_s": t_sel, "sel_bytes": r_sel,
                  "point_bytes": int(ds.velocity.isel(xi=0).nbytes), "store_bytes": int(ds.nbytes)}))
"""


def zarr(folder: Path, points: int) -> None:
    out = folder / f"big{points}-zarr"
    kept = any((out / "sweep.zarr" / name).exists() for name in ("zarr.json", ".zgroup"))  # format 3 or 2
    if not kept:  # kept with --dir: measure again without rerunning
        out = _big_sweep(folder, points, "zarr")
    store = out / "sweep.zarr"
    warm = folder / "warm"
    if not (warm / "sweep.zarr").exists():
        tiny = {"model.N": 8, "run.t_end": 0.1, "run.dt": 0.05, "run.realizations": 1}
        tiny |= {"observe.snapshot.times": [0.1], "observe.row_velocity.times": [0.1]}
        tiny |= {"observe.order_parameter.every": 0.1}
        _run(_sweep_file(folder, tiny, {"xi": [1.0, 2.0]}, "warm"), warm, "--format", "zarr")
    on_disk = sum(f.stat().st_size for f in store.rglob("*") if f.is_file())
    import xarray as xr

    with xr.open_zarr(store) as ds:
        xi = float(ds.xi.values[points // 2])
    cmd = [sys.executable, "-c", _READS, str(store), str(xi), str(warm / "sweep.zarr")]
    r = subprocess.run(cmd, check=True, capture_output=True, text=True)
    m = json.loads(r.stdout)
    print(
        "| points | store GB (in memory) | on disk GB | open s | bytes read to open "
        "| .sel(xi).velocity.mean() s | bytes read | one point's velocity MB |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    print(
        f"| {points} | {m['store_bytes'] / 1e9:.2f} | {on_disk / 1e9:.2f} | {m['open_s']:.3f} | {m['open_bytes']} | "
        f"{m['sel_s']:.3f} | {m['sel_bytes'] / 1e6:.1f} MB | {m['point_bytes'] / 1e6:.1f} |"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("part", choices=("overhead", "realistic", "combine", "zarr"))
    ap.add_argument("--points", type=int, help="grid points (realistic: 8, combine: 40, zarr: 100)")
    ap.add_argument("--dir", help="scratch folder (default: a temporary one, removed)")
    ap.add_argument("--baseline", help="overhead: also time the checkout in this folder (e.g. a git worktree)")
    args = ap.parse_args()
    folder = Path(args.dir) if args.dir else Path(tempfile.mkdtemp(prefix="sweep_scale-"))
    folder.mkdir(parents=True, exist_ok=True)
    print(f"# {os.cpu_count()} cores; {args.part}")
    try:
        if args.part == "overhead":
            overhead(folder, args.baseline)
        elif args.part == "realistic":
            realistic(folder, args.points or 8)
        elif args.part == "combine":
            combine(folder, args.points or 40)
        else:
            zarr(folder, args.points or 100)
    finally:
        if not args.dir:
            shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
