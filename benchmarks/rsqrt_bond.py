"""The float64 bond loop with fewer IEEE operations: does it get past the divider?

    .venv/bin/python benchmarks/rsqrt_bond.py [--repeat 9]

The shipped force law computes |d| with one IEEE square root and divides by it. The variants
below replace both by a reciprocal square root y ~ 1/|d|, so that F = k (1 - l0 y) d needs no
divide, and refine y to full float64 precision:

- ``ieee``: the shipped ``spring`` (sqrt + divide);
- ``f32 seed``: y0 = 1 / sqrt(float32(x)) in float32 IEEE arithmetic (half the divider time of
  float64), then one third-order correction y + y e (1/2 + 3 e / 8), e = 1 - x y^2;
- ``magic seed``: y0 from the integer "magic constant" bit trick (no divider at all), two Newton
  steps, then a fourth-order correction;
- ``... + fma``: the same with explicit fused multiply-adds (``llvm.fma``; numba does not
  contract a * b + c without fastmath). An FMA is exactly rounded, so JIT-off runs could still
  match bit for bit, but only through a software FMA: Python 3.11 has no ``math.fma``.

Each variant runs the same loop over every bond of an N = 128 lattice (the kernel's bond loop
without the wrap-around bonds), interleaved, best of ``--repeat``; the error is measured in ulps
of the correctly rounded 1/sqrt(x) (``decimal``, 50 digits) over 40,000 arguments.
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np
from llvmlite import ir
from micro import rsqrt_seeded as rs_f32  # the float32-seeded 1/sqrt, and the ulp measure, of micro.py
from micro import ulp_error
from numba.core import cgutils
from numba.extending import intrinsic

from membrane_nb.kernels._jit import _bitcast, jit, pick3
from membrane_nb.kernels.bonds import spring

_f2i = _bitcast(numba.types.float64, numba.types.int64)
_i2f = _bitcast(numba.types.int64, numba.types.float64)
_MAGIC = np.int64(0x5FE6EB50C7B537A9)
_ONE32 = np.float32(1.0)


@intrinsic
def fma(typingctx, a, b, c):
    """a * b + c with one rounding (``llvm.fma.f64``)."""
    if not (a == b == c == numba.types.float64):
        return None

    def codegen(context, builder, sig, args):
        d = ir.DoubleType()
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(d, [d, d, d]), "llvm.fma.f64")
        return builder.call(fn, args)

    return numba.types.float64(a, b, c), codegen


@jit(inline="always", cache=False)
def rs_f32_fma(x):
    y = np.float64(_ONE32 / np.sqrt(np.float32(x)))
    e = fma(-x, y * y, 1.0)
    return fma(y, e * fma(0.375, e, 0.5), y)


@jit(inline="always", cache=False)
def rs_magic(x):
    y = _i2f(_MAGIC - (_f2i(x) >> 1))
    hx = 0.5 * x
    y = y * (1.5 - hx * (y * y))
    y = y * (1.5 - hx * (y * y))
    e = 1.0 - x * (y * y)
    return y + y * (e * (0.5 + e * (0.375 + 0.3125 * e)))


@jit(inline="always", cache=False)
def rs_magic_fma(x):
    y = _i2f(_MAGIC - (_f2i(x) >> 1))
    hx = -0.5 * x
    y = y * fma(hx, y * y, 1.5)
    y = y * fma(hx, y * y, 1.5)
    e = fma(-x, y * y, 1.0)
    return fma(y, e * fma(fma(0.3125, e, 0.375), e, 0.5), y)


@jit(inline="always", cache=False)
def rs_ieee(x):
    return 1.0 / np.sqrt(x)


def _spring_with(rs, use_fma):
    if use_fma:

        @jit(inline="always", cache=False)
        def f(k, l0, dx, dy, tiny):
            g = k * fma(-l0, rs(max(fma(dx, dx, dy * dy), tiny)), 1.0)
            return g * dx, g * dy

    else:

        @jit(inline="always", cache=False)
        def f(k, l0, dx, dy, tiny):
            g = k * (1.0 - l0 * rs(max(dx * dx + dy * dy, tiny)))
            return g * dx, g * dy

    return f


def _bond_loop(force):
    @jit(cache=False)
    def loop(u, kap, rest, h, tiny, pairs, reps):
        N = u.shape[2]
        for _ in range(reps):
            for n in range(N - 1):
                j, c = n + 1, n % 2
                for m in range(N):
                    fx, fy = force(
                        pick3(kap, n, 0, m),
                        pick3(rest, n, 0, m),
                        h + u[0, j, m] - u[0, n, m],
                        u[1, j, m] - u[1, n, m] - h,
                        tiny,
                    )
                    pairs[c, 0, m] = fx
                    pairs[c, 1, m] = fy
                for m in range(N):
                    fx, fy = force(
                        pick3(kap, n, 1, m),
                        pick3(rest, n, 1, m),
                        h + u[0, j, m] - u[0, n, m],
                        h + u[1, j, m] - u[1, n, m],
                        tiny,
                    )
                    pairs[c, 2, m] = fx
                    pairs[c, 3, m] = fy

    return loop


def _vector(rs):
    @jit(cache=False)
    def apply(x, y):
        for i in range(x.shape[0]):
            y[i] = rs(x[i])

    return apply


VARIANTS = {
    "ieee": (rs_ieee, None),
    "f32 seed": (rs_f32, False),
    "f32 seed + fma": (rs_f32_fma, True),
    "magic seed": (rs_magic, False),
    "magic seed + fma": (rs_magic_fma, True),
}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=9)
    ap.add_argument("--reps", type=int, default=300)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    xs = np.concatenate([10 ** rng.uniform(-24, 30, 20_000), 1 + rng.uniform(-0.5, 0.5, 20_000)])
    N = 128
    u = 0.05 * rng.standard_normal((2, N, N))
    kap = rng.uniform(0.25, 0.75, (N - 1, 2, N))
    h, tiny = 1 / np.sqrt(2), 1e-24
    pairs = np.zeros((2, 4, N))
    loops, errors = {}, {}
    for name, (rs, use_fma) in VARIANTS.items():
        ys = np.empty_like(xs)
        _vector(rs)(xs, ys)
        e = ulp_error(xs, ys)
        errors[name] = (e.max(), np.mean(e == 0))
        loops[name] = _bond_loop(spring if use_fma is None else _spring_with(rs, use_fma))
        loops[name](u, kap, 1.0, h, tiny, pairs, 1)
    nb = 2 * N * (N - 1)
    best = dict.fromkeys(loops, np.inf)
    for _ in range(args.repeat):
        for name, loop in loops.items():
            t0 = time.perf_counter()
            loop(u, kap, 1.0, h, tiny, pairs, args.reps)
            best[name] = min(best[name], (time.perf_counter() - t0) / (args.reps * nb) * 1e9)
    print(f"bond loop over an N = {N} lattice, float64, best of {args.repeat} (interleaved)")
    print("  variant            ns/bond   vs ieee   1/sqrt error: max ulp, correctly rounded")
    for name in loops:
        emax, exact_share = errors[name]
        print(f"  {name:17s}  {best[name]:7.2f}   {best[name] / best['ieee']:6.2f}   {emax:.0f}, {exact_share:.1%}")


if __name__ == "__main__":
    main()
