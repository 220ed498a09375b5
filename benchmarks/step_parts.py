"""What one Euler step spends its time on, per bond, by lattice size and precision.

    .venv/bin/python benchmarks/step_parts.py [--reps 5]

For one realization, LDM, random kappa, one noisy row (the reference workload), times in
nanoseconds per bond (best of ``--reps``, loops interleaved so that the machine's drift hits every
part alike):

- ``bonds``: ``pair_forces`` over every row pair (the bond loops only);
- ``rows``: ``row_step`` over every row with precomputed bond forces (the force sums, the update
  and the runaway check);
- ``step``: the shipped kernel, ``advance_euler``;
- ``rest``: step - bonds - rows (noise of row 0, loop control, the "pair -1" zeroing).

A fit of ns per row pair = a + b N over the sizes separates what a row costs whatever its length
(a: loop set-up, runtime alias checks, scalar remainders, the wrap-around bond) from the cost per
bond (b / 2 per bond); the cost per bond is then (a + b N) / (2 N), which is why small lattices are dearer per
bond.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from membrane_nb.kernels._jit import jit
from membrane_nb.kernels.bonds import pair_forces, row_step
from membrane_nb.kernels.step import advance_euler


@jit(cache=False)
def _bonds(u, kap, rest, h, tiny, pairs, reps):
    N = u.shape[1]
    for _ in range(reps):
        for n in range(N - 1):
            pair_forces(u, kap, rest, n, h, tiny, pairs, n % 2)


@jit(cache=False)
def _rows(u, pairs, drive, c, limit, reps):
    N = u.shape[1]
    zero = c - c
    bad = False
    for _ in range(reps):
        for n in range(N):
            bad = bad | row_step(n, N, pairs, drive[n], c, zero, zero, u, limit)
    return bad


def measure(N: int, precision: str, reps: int, budget: float = 0.3) -> dict:
    """ns per bond of the bond loops, the row updates and the whole step at one size."""
    d = np.dtype(precision)
    rng = np.random.default_rng(1)
    u = (0.05 * rng.standard_normal((1, 2, N, N))).astype(d)
    kap = rng.uniform(0.25, 0.75, (1, N - 1, 2, N)).astype(d)
    h, tiny, limit, c = d.type(1 / np.sqrt(2)), d.type(1e-24 if d == np.float64 else 1e-12), d.type(1e6), d.type(0.005)
    drive = np.zeros(N, d)
    drive[0] = 1
    amp = np.zeros(N, d)
    amp[0] = d.type(0.01)
    pairs = np.zeros((2, 4, N), d)
    status = np.full(1, -1, np.int64)
    keys = np.full(1, 7, np.uint64)
    nb = 2 * N * (N - 1)
    steps = max(1, int(3e6 / nb))
    parts = {
        "bonds": lambda k: _bonds(u[0], kap[0], d.type(1), h, tiny, pairs, k),
        "rows": lambda k: _rows(u[0], pairs, drive, d.type(0), limit, k),
        "step": lambda k: advance_euler(
            u, kap, d.type(1), drive, amp, 1, N, keys, 0, k, c, h, tiny, limit, status, 0, 1
        ),
    }
    for f in parts.values():
        f(1)
    best = dict.fromkeys(parts, np.inf)
    for _ in range(reps):
        for name, f in parts.items():
            t0 = time.perf_counter()
            f(steps)
            best[name] = min(best[name], (time.perf_counter() - t0) / (steps * nb) * 1e9)
    best["rest"] = best["step"] - best["bonds"] - best["rows"]
    return best


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--sizes", type=int, nargs="+", default=[32, 64, 128, 256, 512])
    args = ap.parse_args(argv)
    for precision in ("float64", "float32"):
        print(f"{precision}: ns per bond (best of {args.reps})")
        print("     N   bonds   rows   rest   step   step/step(N=512)")
        rows = {N: measure(N, precision, args.reps) for N in args.sizes}
        ref = rows[max(args.sizes)]["step"]
        for N, r in rows.items():
            cols = " ".join(f"{r[k]:6.2f}" for k in ("bonds", "rows", "rest", "step"))
            print(f"  {N:4d}  {cols}   {r['step'] / ref:.2f}")
        Ns = np.array(args.sizes, float)
        per_pair = np.array([rows[N]["step"] * 2 * (N - 1) for N in args.sizes])  # ns per row pair
        b, a = np.polyfit(Ns, per_pair, 1)
        print(f"  fit: ns per row pair = {a:.0f} + {b:.2f} N (fixed cost of a row pair: {2 * a / b:.0f} bonds' worth)")


if __name__ == "__main__":
    main()
