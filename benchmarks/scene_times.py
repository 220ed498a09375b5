"""Wall time of every figure scene (what ``make reproduce`` runs), this checkout against REV.

    python benchmarks/scene_times.py --rev HEAD~3 [--scenes fig3-heterogeneous fig4-eps015]

For each scene, ``membrane-nb run SCENE`` runs in a fresh process with the package of REV (a git
worktree) and with this checkout's, one after the other (alternating which goes first), each
package with its own numba cache. Printed per scene and package: the run's seconds (the dataset's
``stats_wall_seconds`` less ``stats_compile_seconds``: stepping, observing and writing, with
imports and compilation excluded), its kernel seconds, its bond-updates (bonds x steps x
realizations) and nanoseconds of run time per bond-update. Scenes of one size should cost the same per
bond-update; the last column compares each scene with fig3-heterogeneous.
Takes about twice the time of ``make reproduce``'s runs.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from _worktree import checkout  # benchmarks/_worktree.py, beside this script

ROOT = Path(__file__).resolve().parents[1]
SCENES = ["fig2-ldm", "fig2-pm", "fig3-homogeneous", "fig3-heterogeneous", "fig4-eps015", "fig4-eps045", "fig5-swirls"]
REFERENCE = "fig3-heterogeneous"

RUNNER = """
import json, sys
import xarray as xr
import membrane_nb
from membrane_nb.cli import main
scene, out = sys.argv[1], sys.argv[2]
rc = main(["run", scene, "-o", out, "--force"])
with xr.open_dataset(out) as ds:
    a = {k[6:]: float(v) for k, v in ds.attrs.items() if k.startswith("stats_")}
print(json.dumps({"rc": rc, "file": membrane_nb.__file__, **a}))
"""


def _run(tree: Path, scene: str, tmp: Path, cache: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree), "NUMBA_CACHE_DIR": str(cache)}
    p = subprocess.run(
        [sys.executable, "-c", RUNNER, scene, str(tmp / "x.nc")],
        env=env,
        capture_output=True,
        text=True,
        cwd=tmp,
    )
    if p.returncode != 0:
        raise SystemExit(f"{scene} failed with {tree}:\n{p.stderr[-2000:]}")
    out = json.loads(p.stdout.strip().splitlines()[-1])
    if not out["file"].startswith(str(tree)):
        raise SystemExit(f"imported {out['file']}, not the package in {tree}")
    out["bond_updates"] = out["bond_updates_per_second"] * out["kernel_seconds"]
    out["run_seconds"] = out["wall_seconds"] - out["compile_seconds"]
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rev", default="HEAD", help="commit to compare with (default HEAD)")
    ap.add_argument("--scenes", nargs="+", default=SCENES)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        rows = {}
        with checkout(args.rev, tmp / "old") as old:
            for i, scene in enumerate(args.scenes):
                trees = [("old", old), ("new", ROOT)]
                for label, tree in trees if i % 2 == 0 else trees[::-1]:
                    rows[scene, label] = _run(tree, scene, tmp, tmp / f"cache-{label}")
                a, b = rows[scene, "old"], rows[scene, "new"]
                print(
                    f"{scene}: {args.rev} {a['run_seconds']:.2f} s, this checkout {b['run_seconds']:.2f} s "
                    f"({b['run_seconds'] / a['run_seconds']:.2f}x)",
                    flush=True,
                )
    print()
    print(
        f"| scene | bond-updates | {args.rev}: run s | kernel s | ns per bond-update | this checkout: run s "
        f"| kernel s | ns per bond-update | new / old | ns per bond-update vs {REFERENCE} (old, new) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for scene in args.scenes:
        cells = [scene, f"{rows[scene, 'new']['bond_updates']:.3g}"]
        per = {}
        for label in ("old", "new"):
            r = rows[scene, label]
            per[label] = r["run_seconds"] / r["bond_updates"] * 1e9
            cells += [f"{r['run_seconds']:.2f}", f"{r['kernel_seconds']:.2f}", f"{per[label]:.2f}"]
        cells.append(f"{rows[scene, 'new']['run_seconds'] / rows[scene, 'old']['run_seconds']:.2f}")
        if (REFERENCE, "old") in rows:
            ref = {k: rows[REFERENCE, k]["run_seconds"] / rows[REFERENCE, k]["bond_updates"] * 1e9 for k in per}
            cells.append(f"{per['old'] / ref['old']:.2f}, {per['new'] / ref['new']:.2f}")
        else:
            cells.append("")
        print("| " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
