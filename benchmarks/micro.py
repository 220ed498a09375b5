"""Micro-benchmarks behind docs/performance.md: what one bond and one normal cost on this machine.

    .venv/bin/python benchmarks/micro.py

Prints, per element and best of ``--reps`` timings of an in-kernel loop over 128 elements:

- the IEEE bound: ``1 / sqrt(x)`` (one square root and one division) in float64 and float32, the
  package's ``bench.ieee_bound`` (``kernels.probes.sqrt_divide``), which ``membrane-nb bench``
  reports too;
- a float32-seeded reciprocal square root with one third-order correction (the rejected
  alternative of docs/performance.md), with its error in ulps against a correctly rounded
  reference (``decimal``, 50 digits);
- the noise row: one loop that hashes and transforms each cell (``normal_pair``'s arithmetic)
  against the kernel's two loops (``row_noise``).
"""

from __future__ import annotations

import argparse
import time
from decimal import Decimal, getcontext

import numpy as np

from membrane_nb.bench import ieee_bound
from membrane_nb.kernels._jit import jit
from membrane_nb.kernels.counter_rng import hash_halves, normal_from_bits
from membrane_nb.kernels.step import row_noise

_ONE32 = np.float32(1.0)


@jit(inline="always")
def rsqrt_seeded(x):
    """1/sqrt(x): float32 IEEE seed, then y + y e (1/2 + 3 e / 8) with e = 1 - x y^2 in float64."""
    y = np.float64(_ONE32 / np.sqrt(np.float32(x)))
    e = 1.0 - x * (y * y)
    return y + y * (e * (0.5 + 0.375 * e))


@jit(cache=False)
def _seeded(x, y, reps):
    for _ in range(reps):
        for i in range(x.shape[0]):
            y[i] = rsqrt_seeded(x[i])


@jit(cache=False)
def _noise_one_loop(key, z, reps):
    N = z.shape[1]
    for r in range(reps):
        base = np.uint64(r * N)
        for m in range(N):
            hi, lo = hash_halves(key, base + np.uint64(m))
            a, b = normal_from_bits(hi, lo)
            z[0, m] = a
            z[1, m] = b


@jit(cache=False)
def _noise_two_loops(key, bits, z, reps):
    N = z.shape[1]
    for r in range(reps):
        row_noise(key, r, 0, N, bits, z)


def _best(f, args, reps, n, repeat):
    f(*args, 1)
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        f(*args, reps)
        best = min(best, time.perf_counter() - t0)
    return best / (reps * n) * 1e9


def ulp_error(values: np.ndarray, got: np.ndarray) -> np.ndarray:
    """|got - 1/sqrt(values)| in ulps of the correctly rounded result."""
    getcontext().prec = 50
    exact = np.array([float(1 / Decimal(float(v)).sqrt()) for v in values])
    return np.abs(got - exact) / np.spacing(exact)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    n = 128
    rng = np.random.default_rng(0)
    x = 1.0 + 0.1 * rng.standard_normal(n)
    y = np.empty(n)
    ieee = ieee_bound("float64", n, args.reps, args.repeat)
    ieee32 = ieee_bound("float32", n, args.reps, args.repeat)
    seeded = _best(_seeded, (x, y), args.reps, n, args.repeat)
    print(f"1/sqrt(x), IEEE sqrt + divide (float64): {ieee:.2f} ns per element")
    print(f"1/sqrt(x), IEEE sqrt + divide (float32): {ieee32:.2f} ns per element")
    print(f"1/sqrt(x), float32 seed + third-order correction: {seeded:.2f} ns per element")
    xs = np.concatenate([10 ** rng.uniform(-24, 16, 20_000), 1 + rng.uniform(-0.1, 0.1, 20_000)])
    ys = np.empty_like(xs)
    _seeded(xs, ys, 1)
    e_seed, e_ieee = ulp_error(xs, ys), ulp_error(xs, 1.0 / np.sqrt(xs))
    print(
        f"  error: seeded max {e_seed.max():.0f} ulp, correctly rounded {np.mean(e_seed == 0):.0%}; "
        f"IEEE 1/sqrt max {e_ieee.max():.0f} ulp, correctly rounded {np.mean(e_ieee == 0):.0%}"
    )
    key = np.uint64(12345)
    z = np.empty((2, n), np.float32)
    bits = np.empty((2, n), np.uint32)
    one = _best(_noise_one_loop, (key, z), args.reps // 4, n, args.repeat)
    two = _best(_noise_two_loops, (key, bits, z), args.reps // 4, n, args.repeat)
    print(f"noise row, one loop (hash + transform per cell): {one:.2f} ns per pair of normals")
    print(f"noise row, hash loop + 32-bit transform loop (row_noise): {two:.2f} ns per pair of normals")


if __name__ == "__main__":
    main()
