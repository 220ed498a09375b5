"""Is this checkout as fast as another commit? Kernel throughput of both, interleaved in one run.

For each case of the reference workload (``membrane_nb.bench.bench_scene``), a fresh process
measures ``bench.kernel_rate`` with this checkout's package and one with the package of REV (a git
worktree), alternating, ``--repeats`` times each; the medians and their ratio are printed. Machines
drift from minute to minute, so only ratios measured side by side mean anything.

    python benchmarks/speed_vs_rev.py --rev HEAD~1
    python benchmarks/speed_vs_rev.py --rev HEAD~1 --paths   # the paths of membrane-nb bench instead

``--paths`` measures LDM Euler and every path of ``membrane_nb.bench.PATHS`` (this checkout's list)
in both precisions on 1 thread with R = 2, and also prints each path's ratio to LDM Euler for both
packages.

``--compile`` times the first ``advance`` of an N = 16 bench scene in a fresh process instead
(imports included, as ``bench.compile_cost``), for the Euler and the Heun kernel: cold (an empty
numba cache) and then from that cache, the two packages alternating ``--repeats`` times.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from _worktree import checkout  # benchmarks/_worktree.py, beside this script

ROOT = Path(__file__).resolve().parents[1]

CASES = [
    {"precision": "float64", "drive": "ldm", "R": 1, "threads": 1},
    {"precision": "float64", "drive": "pm", "R": 1, "threads": 1},
    {"precision": "float32", "drive": "ldm", "R": 1, "threads": 1},
    {"precision": "float64", "drive": "ldm", "R": 1, "threads": 1, "integrator": "heun"},
    {"precision": "float64", "drive": "ldm", "R": 2, "threads": 2},
]


def path_cases() -> list[dict]:
    """LDM Euler and every path of ``membrane-nb bench``, both precisions, 1 thread, R = 2."""
    from membrane_nb.bench import PATH_R, PATHS

    return [
        {"precision": prec, "R": PATH_R, "threads": 1, **case}
        for prec in ("float64", "float32")
        for case in [{}] + [p.case for p in PATHS]
    ]


RUNNER = """
import json, sys
import membrane_nb, membrane_nb.bench as b
case = json.loads(sys.argv[1])
threads = case.pop("threads")
scene = b.bench_scene(**case)
b.kernel_rate(scene, threads, seconds=0.3)  # compile and warm up
print(json.dumps({"rate": b.kernel_rate(scene, threads, seconds=float(sys.argv[2])), "file": membrane_nb.__file__}))
"""


COMPILE = """
import json, sys, time
t0 = time.perf_counter()
import membrane_nb, membrane_nb.bench as b
s = b.init_state(b.bench_scene(N=16, integrator=sys.argv[1]))
b.advance(s, 1)
print(json.dumps({"seconds": time.perf_counter() - t0, "file": membrane_nb.__file__}))
"""


def _child(tree: Path, code: str, args: list[str], cache: Path) -> dict:
    """Run ``code`` with the package of ``tree`` and the numba cache ``cache``; its last JSON line."""
    env = {**os.environ, "PYTHONPATH": str(tree), "NUMBA_CACHE_DIR": str(cache)}
    p = subprocess.run(
        [sys.executable, "-c", code, *args], env=env, capture_output=True, text=True, cwd=cache.parent, check=True
    )
    out = json.loads(p.stdout.strip().splitlines()[-1])
    if not out["file"].startswith(str(tree)):
        raise SystemExit(f"imported {out['file']}, not the package in {tree}")
    return out


def _compile_times(old: Path, tmp: Path, repeats: int) -> None:
    """Cold and cached first-call seconds of both packages, alternating, for Euler and Heun."""
    print("| kernel | package | cold s | cached s |")
    print("|---|---|---|---|")
    for integrator in ("euler", "heun"):
        for i in range(repeats):
            for label, tree in (("old", old), ("new", ROOT)):
                cache = tmp / f"compile-{label}-{integrator}-{i}"
                cold = _child(tree, COMPILE, [integrator], cache)["seconds"]
                cached = _child(tree, COMPILE, [integrator], cache)["seconds"]
                name = "REV" if label == "old" else "this checkout"
                print(f"| {integrator} | {name} | {cold:.2f} | {cached:.2f} |", flush=True)


def _rate(tree: Path, case: dict, seconds: float, cache: Path) -> float:
    return _child(tree, RUNNER, [json.dumps(case), str(seconds)], cache)["rate"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rev", default="HEAD", help="commit to compare with (default HEAD)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=1.0, help="measuring time per call of kernel_rate")
    what = ap.add_mutually_exclusive_group()
    what.add_argument("--paths", action="store_true", help="the paths of membrane-nb bench (see above)")
    what.add_argument("--compile", action="store_true", help="cold and cached compile times (see above)")
    args = ap.parse_args()
    cases = path_cases() if args.paths else CASES
    medians = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        with checkout(args.rev, tmp / "old") as old:
            if args.compile:
                _compile_times(old, tmp, args.repeats)
                return 0
            print(f"| case | {args.rev} (bond-updates/s) | this checkout | ratio |")
            print("|---|---|---|---|")
            for case in cases:
                rates: dict[str, list[float]] = {"old": [], "new": []}
                for _ in range(args.repeats):
                    rates["old"].append(_rate(old, dict(case), args.seconds, tmp / "cache-old"))
                    rates["new"].append(_rate(ROOT, dict(case), args.seconds, tmp / "cache-new"))
                a, b = statistics.median(rates["old"]), statistics.median(rates["new"])
                label = ", ".join(f"{k}={v}" for k, v in case.items())
                medians[label] = (case, a, b)
                print(f"| {label} | {a:.3g} | {b:.3g} | {b / a:.3f} |", flush=True)
    if args.paths:
        print(f"\n| path / LDM Euler | {args.rev} | this checkout |")
        print("|---|---|---|")

        def path(case):  # what the case changes besides precision, R and threads; {} for LDM Euler
            return {k: v for k, v in case.items() if k not in ("precision", "R", "threads")}

        ref = {c["precision"]: (a, b) for c, a, b in medians.values() if not path(c)}
        for case, a, b in medians.values():
            if path(case):
                ra, rb = ref[case["precision"]]
                extra = ", ".join(f"{k}={v}" for k, v in path(case).items())
                print(f"| {extra}, {case['precision']} | {a / ra:.3f} | {b / rb:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
