"""Throughput of the step kernels in bond-updates per second, with a NumPy baseline.

bond-updates/s = bonds x steps x realizations / wall seconds, compilation
excluded (one warm-up call first). The NumPy baseline is the vectorised
script a user would write (np.bincount scatter), measured in the same run.

    python benchmarks/throughput.py [--quick] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numba
import numpy as np

from membrane_nb.engine import Ensemble
from membrane_nb.lattice import Lattice
from membrane_nb.scene import load_scene


def scene(N, R, precision, drive, sigma=0.2, integrator="euler", dt=0.05, kappa=(0.25, 0.75), epsilon=0.0):
    return load_scene(
        {
            "model": {
                "N": N,
                "drive": drive,
                "kappa": list(kappa),
                "sigma": sigma,
                "xi": 5.0,
                "delta": 0.025,
                "epsilon": epsilon,
            },
            "run": {"t_end": 1e6 * dt, "dt": dt, "realizations": R, "precision": precision, "integrator": integrator},
        }
    )


def kernel_rate(sc, threads: int, seconds: float = 1.0) -> float:
    numba.set_num_threads(threads)
    ens = Ensemble(sc)
    ens.advance(2)  # compile / warm up
    bonds = Lattice(sc.model.N).n_bonds * sc.run.realizations
    steps = 10
    while True:
        t0 = time.perf_counter()
        ens.advance(steps)
        el = time.perf_counter() - t0
        if el > seconds / 4:
            break
        steps *= 4
    reps = []
    for _ in range(3):
        t0 = time.perf_counter()
        ens.advance(steps)
        reps.append(time.perf_counter() - t0)
    return bonds * steps / float(np.median(reps))


def numpy_rate(N: int, precision: str = "float64", steps: int = 50) -> float:
    """A vectorised NumPy Euler-Maruyama step for one realization, LDM."""
    dtype = np.dtype(precision)
    lat = Lattice(N)
    i, j = lat.bond_cell.T
    st = lat.bond_stencil.astype(dtype)
    rng = np.random.default_rng(0)
    k = (0.25 + 0.5 * rng.random(lat.n_bonds)).astype(dtype)
    u = np.zeros((N * N, 2), dtype)
    drive = np.zeros(N * N, dtype)
    drive[:N] = -1
    dt_c0 = dtype.type(0.05 / 10)
    amp = dtype.type(np.sqrt(2 * 0.2 * 0.05) / 10)

    def step():
        d = st + u[j] - u[i]
        L = np.sqrt((d * d).sum(axis=1))
        f = (k * (L - 1) / L)[:, None] * d
        fx = np.bincount(i, f[:, 0], N * N) - np.bincount(j, f[:, 0], N * N) + drive
        fy = np.bincount(i, f[:, 1], N * N) - np.bincount(j, f[:, 1], N * N)
        u[:, 0] += (dt_c0 * fx).astype(dtype)
        u[:, 1] += (dt_c0 * fy).astype(dtype)
        u[:N] += amp * rng.standard_normal((N, 2)).astype(dtype)

    step()
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    return lat.n_bonds * steps / (time.perf_counter() - t0)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer cases, shorter timings")
    p.add_argument("--json", help="write the results to this file")
    args = p.parse_args(argv)
    ncores = numba.config.NUMBA_NUM_THREADS
    secs = 0.5 if args.quick else 1.5
    rows = []
    # (drive, sigma, integrator, kappa, epsilon); the last three measure the specialised paths
    cases = [
        ("ldm", 0.2, "euler", (0.25, 0.75), 0.0),
        ("pm", 0.2, "euler", (0.25, 0.75), 0.0),
        ("ldm", 0.2, "heun", (0.25, 0.75), 0.0),
        ("ldm", 0.0, "euler", (0.25, 0.75), 0.0),
        ("ldm", 0.2, "euler", (0.5, 0.5), 0.0),
        ("ldm", 0.2, "euler", (0.25, 0.75), 0.3),
    ]
    if args.quick:
        cases = cases[:2]
    for precision in ("float64", "float32"):
        base = numpy_rate(128, precision)
        for drive, sigma, integ, kappa, eps in cases:
            for threads in sorted({1, ncores}):
                sc = scene(128, threads, precision, drive, sigma, integ, kappa=kappa, epsilon=eps)
                rate = kernel_rate(sc, threads, secs)
                rows.append(
                    dict(
                        N=128,
                        realizations=threads,
                        precision=precision,
                        threads=threads,
                        drive=drive,
                        sigma=sigma,
                        integrator=integ,
                        kappa=list(kappa),
                        epsilon=eps,
                        dt=0.05,
                        bond_updates_per_s=rate,
                        per_core=rate / threads,
                        numpy_baseline=base,
                    )
                )
    numba.set_num_threads(ncores)
    try:
        layer = numba.threading_layer()
    except ValueError:
        layer = "?"
    machine = f"{platform.processor() or platform.machine()}, {ncores} threads"
    print(f"# machine: {machine}; numba {numba.__version__}, threading layer {layer}; numpy {np.__version__}")
    print(
        "| R = threads | precision | drive | sigma | kappa | epsilon | integrator | bond-updates/s | per core "
        "| NumPy baseline |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        k = r["kappa"]
        ks = f"{k[0]:g}" if k[0] == k[1] else f"{k[0]:g}-{k[1]:g}"
        print(
            f"| {r['threads']} | {r['precision']} | {r['drive']} | {r['sigma']:g} | {ks} | {r['epsilon']:g} | "
            f"{r['integrator']} | {r['bond_updates_per_s']:.3g} | {r['per_core']:.3g} | {r['numpy_baseline']:.3g} |"
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(
                {"machine": machine, "numba": numba.__version__, "threading_layer": layer, "rows": rows}, fh, indent=1
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
