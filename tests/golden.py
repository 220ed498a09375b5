"""Golden datasets: small runs of every built-in scene and scene kind, stored bit for bit.

``tests/data/golden/`` holds one netCDF file per case below (a few kilobytes each) and the
dataset of a small sweep. ``tests/test_golden.py`` reruns every case and requires the same
values, dims, coordinates and units, bit for bit. The files pin what no other test pins at
once: every constant and counter layout of the random streams, the disorder draws, the
kernels' floating-point operation order, the observables and the sweep's common random
numbers.

Regenerate them only when a change is meant to change results, and say so in CHANGELOG.md::

    python -m tests.golden --write      # or: make golden

``python -m tests.golden`` (no flag) compares and lists every difference without writing.

The bits are those of this platform (x86-64 Linux, the pinned NumPy and Numba): the kernels are
compiled without fastmath, but the set-up uses libm's ``exp`` (participatory drive) and
``log``, whose last bit may differ on another C library.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
import xarray as xr
import yaml

DATA = Path(__file__).parent / "data" / "golden"
BUILTINS = (
    "demo",
    "fig2-ldm",
    "fig2-pm",
    "fig3-homogeneous",
    "fig3-heterogeneous",
    "fig4-eps015",
    "fig4-eps045",
    "fig5-swirls",
)
SMALL = {"model.N": 8, "run.t_end": 2.0, "run.realizations": 2}

# scene kinds the built-in scenes do not cover, on top of the shrunken built-ins
EXTRA: dict[str, dict] = {
    "heun-float32-piv": {
        "model": {"N": 8, "drive": "pm", "xi": 3.0, "sigma": 0.2, "epsilon": 0.1, "delta": 0.05},
        "run": {"t_end": 2.0, "dt": 0.1, "integrator": "heun", "precision": "float32", "realizations": 2, "seed": 5},
        "observe": {
            "velocity": "piv",
            "piv_interval": 0.5,
            "row_velocity": {"times": [1.0, 2.0]},
            "order_parameter": {"times": [0.5, 1.0, 1.5, 2.0], "zero_below": 0.01},
            "snapshot": {"times": [2.0]},
            "velocity_correlation": {"rows": [1, 6], "times": [2.0], "max_lag": 3},
        },
    },
    "heun-float64-network-fixed": {
        "model": {"N": 6, "drive": "ldm", "epsilon": 0.2, "kappa": [0.1, 0.9], "far_edge": "fixed"},
        "run": {"t_end": 1.5, "dt": 0.05, "integrator": "heun", "realizations": 3, "seed": 17, "first_realization": 4},
        "observe": {"network": True, "traction": {"layers": [0, 5], "times": [0.0, 1.5]}, "snapshot": {"times": [1.5]}},
    },
    "euler-float32-final-state": {
        "model": {"N": 6, "drive": "pm", "sigma": 0.1, "kappa": [0.25, 0.75], "epsilon": 0.1},
        "run": {"t_end": 1.0, "dt": 0.1, "precision": "float32", "realizations": 2, "seed": 11},
        "observe": {"final_state": True, "row_velocity": {"times": [1.0]}},
    },
    "euler-float32-traction": {
        "model": {"N": 8, "drive": "ldm", "kappa": 0.5, "sigma": 0.1, "delta": 0.1},
        "run": {"t_end": 2.0, "dt": 0.1, "precision": "float32", "realizations": 2, "seed": 3},
        "observe": {"traction": {"layers": [1, 2], "times": [2.0]}, "order_parameter": {"times": [0.0, 2.0]}},
    },
}

SWEEP = {
    "scene": "demo",
    "set": {
        "model.N": 6,
        "model.drive": "pm",
        "run.t_end": 1.0,
        "run.dt": 0.1,
        "run.realizations": 2,
        "observe.row_velocity.times": [1.0],
        "observe.order_parameter.every": 0.5,
        "observe.traction": {"layers": [1, 2], "times": [1.0]},
    },
    "grid": {"xi": [2.0, 5.0], "sigma": [0.1, 0.2], "kappa": [[0.5, 0.5], [0.25, 0.75]], "epsilon": [0.0, 0.15]},
}

# dataset attributes that describe the physics; the rest (versions, history) may change freely
PHYSICS_ATTRS = ("seed", "drive", "integrator", "precision", "dt", "velocity_definition", "order_parameter_zero_below")


def _small_overrides(name: str) -> dict:
    """Overrides that shrink a built-in scene to N = 8, t = 2, 2 realizations, same observables."""
    from membrane_nb.scene import load_scene

    o = load_scene(name).observe
    over = dict(SMALL)
    if o.row_velocity is not None:
        over["observe.row_velocity.times"] = [1.0, 2.0]
    if o.order_parameter is not None:
        over["observe.order_parameter.every"] = 0.5
    if o.traction is not None:
        over["observe.traction.layers"] = [3, 4]
        over["observe.traction.times"] = [2.0]
    if o.velocity_correlation is not None:
        over["observe.velocity_correlation"] = {"rows": [2, 5], "times": [1.0, 2.0], "max_lag": 3}
    if o.snapshot is not None:
        over["observe.snapshot.times"] = [2.0]
    return over


def cases() -> dict[str, tuple]:
    """Every golden case: name -> (scene, overrides)."""
    out = {f"{name}-small": (name, _small_overrides(name)) for name in BUILTINS}
    out.update({name: (scene, {}) for name, scene in EXTRA.items()})
    return out


def _round_trip(ds: xr.Dataset, folder: Path, name: str) -> xr.Dataset:
    """``ds`` written with the package's writer and read back, as a stored file would be."""
    from membrane_nb.io import open_run, write_netcdf

    path = write_netcdf(ds, folder / f"{name}.nc")
    return open_run(path).load()


def compute(name: str, folder: Path) -> xr.Dataset:
    """Run one case (``"sweep"`` for the sweep) and write it under ``folder``."""
    import membrane_nb

    if name == "sweep":
        from membrane_nb.sweep import load_sweep, run_sweep

        work = folder / "sweep-run"
        work.mkdir(parents=True, exist_ok=True)
        spec = work / "golden-sweep.yaml"
        spec.write_text(yaml.safe_dump(SWEEP, sort_keys=False))
        path = run_sweep(load_sweep(spec), work / "out", progress=False)
        with xr.open_dataset(path) as ds:
            ds = ds.load()
        ds = ds.drop_vars([v for v in ds.data_vars if v.startswith("timing_")])
        out = folder / "sweep.nc"
        ds.to_netcdf(out)
        return xr.open_dataset(out).load()
    scene, overrides = cases()[name]
    return _round_trip(membrane_nb.run(scene, overrides, include_timing=False), folder, name)


def differences(new: xr.Dataset, old: xr.Dataset) -> list[str]:
    """Every way ``new`` differs from ``old`` in values, dims, coordinates or units (empty: equal)."""
    out = []
    for kind, a, b in (("variable", new.data_vars, old.data_vars), ("coordinate", new.coords, old.coords)):
        for name in sorted(set(a) ^ set(b)):
            out.append(f"{kind} {name}: only in the {'new' if name in a else 'stored'} dataset")
        for name in sorted(set(a) & set(b)):
            x, y = a[name], b[name]
            if x.dims != y.dims:
                out.append(f"{name}: dims {x.dims} != stored {y.dims}")
            elif x.dtype != y.dtype:
                out.append(f"{name}: dtype {x.dtype} != stored {y.dtype}")
            elif not np.array_equal(x.values, y.values):
                if x.dtype.kind == "f":
                    diff = np.abs(x.values.astype(np.float64) - y.values.astype(np.float64))
                    out.append(
                        f"{name}: values differ, {int((diff > 0).sum())} of {diff.size}, largest {diff.max():.3g}"
                    )
                else:
                    out.append(f"{name}: values differ")
            for attr in ("units", "model_units"):
                if x.attrs.get(attr) != y.attrs.get(attr):
                    out.append(f"{name}: {attr} {x.attrs.get(attr)!r} != stored {y.attrs.get(attr)!r}")
    for attr in PHYSICS_ATTRS:
        if str(new.attrs.get(attr)) != str(old.attrs.get(attr)):
            out.append(f"attribute {attr}: {new.attrs.get(attr)!r} != stored {old.attrs.get(attr)!r}")
    return out


def names() -> list[str]:
    return [*cases(), "sweep"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tests.golden", description=__doc__.split("\n\n")[0])
    ap.add_argument("--write", action="store_true", help="rewrite tests/data/golden (only for intended changes)")
    ap.add_argument("names", nargs="*", help="cases to check or write (default: all)")
    args = ap.parse_args(argv)
    chosen = args.names or names()
    unknown = sorted(set(chosen) - set(names()))
    if unknown:
        print(f"unknown case {unknown[0]} (allowed: {', '.join(names())})", file=sys.stderr)
        return 2
    changed = 0
    with tempfile.TemporaryDirectory() as tmp:
        for name in chosen:
            new = compute(name, Path(tmp))
            stored = DATA / f"{name}.nc"
            if args.write:
                DATA.mkdir(parents=True, exist_ok=True)
                (Path(tmp) / f"{name}.nc").replace(stored)
                print(f"wrote {stored} ({stored.stat().st_size / 1024:.1f} KiB)")
                continue
            if not stored.exists():
                print(f"{name}: no stored file {stored}")
                changed += 1
                continue
            with xr.open_dataset(stored) as old:
                diff = differences(new, old.load())
            changed += bool(diff)
            print(f"{name}: " + ("identical" if not diff else "\n  ".join(["DIFFERENT", *diff])))
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
