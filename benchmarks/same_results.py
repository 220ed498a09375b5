"""Do two versions of the package give the same numbers? Every built-in scene, bit for bit.

A change that is not meant to change physics must leave every built-in scene's dataset unchanged.
This script runs each built-in scene with the package of this checkout and with the package of
another commit (checked out as a git worktree), each in its own process, and compares every data
variable and coordinate value bit for bit. Attributes may differ (metadata changes are reported,
not counted as failures). All built-in scenes take about 5 minutes on 2 cores.

    python benchmarks/same_results.py                 # against HEAD
    python benchmarks/same_results.py --rev HEAD~3 --scenes demo fig2-ldm

Exit status 0 when every dataset's values are identical, 1 otherwise. A variable that an older
version wrote under another name (``RENAMES``, see CHANGELOG.md) is compared under its new name.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from _worktree import checkout  # benchmarks/_worktree.py, beside this script

ROOT = Path(__file__).resolve().parents[1]

# names an older version of a run dataset used, with the names of this one (CHANGELOG.md, "Names"):
# the old dataset is compared under the new names, so a rename alone is not a difference
RENAMES = {
    "vx_row": "row_velocity",
    "phi": "row_order_parameter",
    "Phi": "order_parameter",
    "cvv": "velocity_correlation",
    "cvv_pairs": "velocity_correlation_pairs",
    "kappa": "bond_stiffness",
    "rest_length": "bond_rest_length",
}

# run in a child process with the package under test first on sys.path
RUNNER = """
import sys
import membrane_nb
from membrane_nb.io import write_netcdf
ds = membrane_nb.run(sys.argv[1], include_timing=False)
write_netcdf(ds, sys.argv[2])
print(membrane_nb.__file__)
"""


def _run(tree: Path, scene: str, out: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(tree), "NUMBA_CACHE_DIR": str(out.parent / f".cache-{tree.name}")}
    cmd = [sys.executable, "-c", RUNNER, scene, str(out)]
    # cwd outside the checkout: "" comes first on sys.path and would shadow PYTHONPATH's package
    p = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=out.parent)
    if p.returncode != 0:
        raise SystemExit(f"{scene} failed with the package in {tree}:\n{p.stderr}")
    if not p.stdout.strip().startswith(str(tree)):
        raise SystemExit(f"{scene}: imported {p.stdout.strip()}, not the package in {tree}")


def _renamed(ds):
    """``ds`` (the older run dataset) with each variable it has under an old name renamed."""
    return ds.rename({k: v for k, v in RENAMES.items() if k in ds.variables})


def compare(a: Path, b: Path) -> tuple[list[str], list[str]]:
    """(value differences, attribute differences) between two netCDF files."""
    import numpy as np
    import xarray as xr

    with xr.open_dataset(a) as x, xr.open_dataset(b) as y:
        y = _renamed(y)
        values, attrs = [], []
        names = sorted(set(x.variables) | set(y.variables))
        for n in names:
            if n not in x.variables or n not in y.variables:
                values.append(f"{n}: only in {'new' if n in x.variables else 'old'}")
                continue
            u, v = x[n].values, y[n].values
            if u.dtype.kind in "OUS" and v.dtype.kind in "OUS":  # labels: netCDF string or char array
                u, v = u.astype(str), v.astype(str)
            if u.shape != v.shape or u.dtype.kind != v.dtype.kind:
                values.append(f"{n}: shape/dtype {u.shape} {u.dtype} vs {v.shape} {v.dtype}")
            elif u.dtype.kind in "fc" and not np.array_equal(u.view(np.uint8), v.view(np.uint8)):
                values.append(f"{n}: values differ (max |diff| {np.nanmax(np.abs(u - v)):.3g})")
            elif u.dtype.kind not in "fc" and not np.array_equal(u, v):
                values.append(f"{n}: values differ")
            if dict(x[n].attrs) != dict(y[n].attrs):
                attrs.append(f"{n}: attributes differ")
        if dict(x.attrs) != dict(y.attrs):
            keys = sorted(k for k in set(x.attrs) | set(y.attrs) if x.attrs.get(k) != y.attrs.get(k))
            attrs.append(f"global attributes differ: {', '.join(keys)}")
    return values, attrs


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rev", default="HEAD", help="commit to compare with (default HEAD)")
    p.add_argument("--scenes", nargs="*", help="built-in scenes or scene files (default: all built-in scenes)")
    args = p.parse_args()
    sys.path.insert(0, str(ROOT))
    from membrane_nb.scene import builtin_names

    scenes = args.scenes or builtin_names()
    failed = 0
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        with checkout(args.rev, tmp / "old") as old_tree:
            for scene in scenes:
                if Path(scene).is_file():  # the runs happen in a temporary folder
                    scene = str(Path(scene).resolve())
                stem = Path(scene).stem  # a built-in name, or a scene file
                new, old = tmp / f"{stem}-new.nc", tmp / f"{stem}-old.nc"
                _run(ROOT, scene, new)
                _run(old_tree, scene, old)
                values, attrs = compare(new, old)
                status = "identical values" if not values else "DIFFERENT VALUES"
                failed += bool(values)
                print(f"{scene:20s} {status}" + (f"; metadata: {'; '.join(attrs)}" if attrs else ""))
                for v in values:
                    print(f"    {v}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
