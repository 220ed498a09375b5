"""The full throughput suite: writes docs/throughput.json, docs/performance.md's table and a plot.

    python benchmarks/throughput.py [--out docs]

Takes 4-6 minutes on 2 cores. ``membrane-nb bench`` is the quick version.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numba

from membrane_nb.bench import (
    compile_cost,
    machine,
    memory_ratio,
    paths_suite,
    paths_table,
    run_cases,
    table,
    write_json,
)


def suites(threads):
    both = sorted({1, threads})
    by_n = [
        dict(N=n, precision=p, R=t, threads=t)
        for p in ("float64", "float32")
        for n in (32, 64, 128, 256, 512)
        for t in both
    ]
    by_r = [dict(R=r, threads=t) for r in (1, 2, 8, 32) for t in both]
    knobs = [
        dict(precision=p, R=t, threads=t, **k)
        for p in ("float64", "float32")
        for t in both
        for k in (dict(drive="pm"), dict(sigma=0.0), dict(integrator="heun"), dict(kappa=(0.5, 0.5)), dict(epsilon=0.3))
    ]
    return {"lattice size": by_n, "realizations (N = 128, float64)": by_r, "knobs (N = 128)": knobs}


def plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    for prec in ("float64", "float32"):
        for t in sorted({r["threads"] for r in rows}):
            sel = [r for r in rows if r["precision"] == prec and r["threads"] == t]
            ax.plot(
                [r["N"] for r in sel],
                [r["per_core"] for r in sel],
                marker="o",
                label=f"{prec}, {t} thread{'s' if t > 1 else ''}",
            )
    base = sorted({(r["N"], r["numpy_baseline"]) for r in rows if r["precision"] == "float64"})
    ax.plot([b[0] for b in base], [b[1] for b in base], "k--", label="NumPy baseline (float64)")
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xlabel("N")
    ax.set_ylabel("bond-updates / s per core")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="docs", help="folder for throughput.json, performance_table.md and the plot")
    p.add_argument(
        "--tables-only",
        action="store_true",
        help="rebuild the tables and plot from OUT/throughput.json (re-measuring only memory and compile)",
    )
    args = p.parse_args(argv)
    out = Path(args.out)
    if args.tables_only:
        saved = json.loads((out / "throughput.json").read_text())
        results, m = saved["suites"], machine()  # the same machine
        if saved.get("paths"):
            results["paths"] = saved["paths"]
    else:
        results = {}
        for name, cases in suites(numba.config.NUMBA_NUM_THREADS).items():
            results[name] = run_cases(cases, seconds=1.2)
            print(f"## {name}\n\n{table(results[name])}\n", flush=True)
        results["paths"] = paths_suite(seconds=1.2)
        print(f"## paths\n\n{paths_table(results['paths'])}\n", flush=True)
        m = machine()
    paths = results.pop("paths", None)
    comp = compile_cost()
    mem = [memory_ratio(64, 128, "euler"), memory_ratio(64, 128, "heun")]
    write_json(
        out / "throughput.json",
        [r for rows in results.values() for r in rows],
        {"suites": results, "paths": paths, "compile_seconds": comp, "memory": mem, "machine": m},
    )
    plot(results["lattice size"], out / "throughput_vs_N.png")
    lines = [
        "# Throughput tables",
        "",
        f"Machine: {m['cpu']}, {m['threads']} threads ({m['parallelism']}); numba {m['numba']}; "
        f"numpy {m['numpy']}; Python {m['python']}.",
        "",
    ]
    for name, rows in results.items():
        lines += [f"## {name}", "", table(rows), ""]
    if paths:
        lines += ["## every path against LDM Euler (issue 16)", "", paths_table(paths), ""]
    lines += [
        "## compilation",
        "",
        f"First call in a fresh process: {comp['cold']:.1f} s with an empty cache, "
        f"{comp['cached']:.1f} s from numba's on-disk cache (both include importing the package).",
        "",
        "## memory",
        "",
    ]
    for r in mem:
        lines.append(
            f"- {r['integrator']}, R = {r['R']}, N = {r['N']}: state arrays {r['state_bytes'] / 2**20:.1f} MiB, "
            f"building and stepping added {r['added'] / 2**20:.1f} MiB of peak RSS: "
            f"peak / state = {r['peak_over_state']:.2f}"
        )
    (out / "performance_table.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines[-4:]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
