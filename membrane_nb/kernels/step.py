"""Time-stepping kernels: Euler-Maruyama and stochastic Heun, many realizations.

State ``u`` has shape (R, 2, N, N): displacement [length] of cell (n, m) from
the perfect lattice, component 0 = x, 1 = y. It is updated in place, row by
row: the force on row n needs rows n - 1, n and n + 1, and by the time row n
is written the bond pairs (n - 1, n) and (n, n + 1) have both been evaluated
from the old values, so a one-row lag makes the in-place update exact. Only
row-sized scratch (and, for Heun, four lattices per block of realizations) is
allocated.

The drivers are serial ``nogil`` kernels over a block of realizations r0 .. r1 - 1;
``membrane_nb.threads`` runs blocks on several threads. Each block owns its
scratch, so there are no atomics and the result does not depend on the
thread count.
"""

from __future__ import annotations

import numpy as np

from ._jit import jit, pick
from .bonds import pair_forces, row_correct, row_force, row_predict, row_step
from .counter_rng import hash_halves, normal_from_bits


@jit(inline="always")
def row_noise(key, step, n, N, bits, z):
    """z[0, m], z[1, m] = the standard normals of cell (n, m) at ``step``, m = 0..N-1.

    Equal to ``normal_pair(key, counter)`` with counter = (step N + n) N + m,
    in two loops: the 64-bit hashes into ``bits`` (2, N) uint32, then the
    float32 Box-Muller transform into ``z`` (2, N) float32. Split this way the
    transform vectorises over 32-bit lanes (``benchmarks/micro.py``: 5.4
    against 8.0 ns per pair for one loop over ``normal_pair``).
    """
    base = np.uint64(step) * np.uint64(N * N) + np.uint64(n * N)
    for m in range(N):
        hi, lo = hash_halves(key, base + np.uint64(m))
        bits[0, m] = hi
        bits[1, m] = lo
    for m in range(N):
        z0, z1 = normal_from_bits(bits[0, m], bits[1, m])
        z[0, m] = z0
        z[1, m] = z1


@jit(inline="always")
def _pair_or_zero(u, kap, rest, n, h, tiny, pairs):
    """Bond forces of pair (n, n + 1) into ``pairs[n % 2]``, or zeros for the last row."""
    c = n % 2
    if n < u.shape[1] - 1:
        pair_forces(u, kap, rest, n, h, tiny, pairs, c)
    else:
        _zero_plane(pairs, c, h - h)


@jit(inline="always")
def _zero_plane(pairs, c, zero):
    """pairs[c] = zero, element by element (no view)."""
    for i in range(pairs.shape[1]):
        for m in range(pairs.shape[2]):
            pairs[c, i, m] = zero


@jit
def advance_euler(
    u, kappa, rest, drive, amp, n_noise, n_mobile, keys, step0, nsteps, dt_c0, h, tiny, limit, status, r0, r1
):
    """Advance realizations r0 .. r1 - 1 by ``nsteps`` Euler-Maruyama steps, in place.

    u_n <- u_n + dt/c0 (F_spring + F_ave)_n + sqrt(2 sigma A_n dt)/c0 Z_n, row by row.

    A serial ``nogil`` kernel: ``membrane_nb.threads.over_realizations`` runs disjoint blocks
    (r0, r1) on several threads. The step is written out here rather than called as a function
    of its own, which would be compiled twice (as itself and inside this driver).

    Parameters
    ----------
    u : (R, 2, N, N) array [length]
        Displacements from the perfect lattice; float32 or float64.
    kappa, rest : (R, N - 1, 2, N) array or scalar
        Per-bond stiffness [force/length] and rest length [length], or one value for all bonds.
    drive : (N,) array [force]
        Mean active force along x per row.
    amp : (N,) array of u's dtype [length]
        Noise displacement per step per row, sqrt(2 sigma A_n dt) / c0.
    n_noise : int
        Rows 0 .. n_noise - 1 receive noise.
    n_mobile : int
        Rows 0 .. n_mobile - 1 move (N, or N - 1 for a fixed far edge).
    keys : (R,) uint64
        Noise stream key per realization.
    step0 : int
        Global index of the first step, the noise counter (so that a restart continues the
        noise stream exactly).
    nsteps : int
    dt_c0, h, tiny, limit : scalar of u's dtype
        dt / c0 [length/force], a0 / sqrt(2) [length], floor of a squared bond length
        [length^2], largest allowed |displacement| [length].
    status : (R,) int64, in/out
        Set to the global step index at which a realization first produced a
        non-finite or runaway value; that realization then stops. Must be -1
        on entry for realizations to advance.
    r0, r1 : int
        The block of realizations to advance.
    """
    N = u.shape[2]
    pairs = np.empty((2, 4, N), u.dtype)  # bond forces of two row pairs
    bits = np.empty((2, N), np.uint32)  # one row of noise: hashes, then normals
    z = np.empty((2, N), np.float32)
    zero = dt_c0 - dt_c0
    for r in range(r0, r1):
        if status[r] >= 0:
            continue
        ur = u[r]
        kap_r = pick(kappa, r)
        rest_r = pick(rest, r)
        key = keys[r]
        for s in range(nsteps):
            step = step0 + s
            _zero_plane(pairs, 1, zero)  # "pair -1" above row 0
            bad = False
            for n in range(N):
                _pair_or_zero(ur, kap_r, rest_r, n, h, tiny, pairs)
                if n < n_mobile:
                    if n < n_noise:
                        row_noise(key, step, n, N, bits, z)
                        bad = bad | row_step(n, N, pairs, drive[n], dt_c0, amp[n], z, ur, limit)
                    else:
                        bad = bad | row_step(n, N, pairs, drive[n], dt_c0, zero, zero, ur, limit)
            if bad:
                status[r] = step
                break


@jit
def advance_heun(
    u, kappa, rest, drive, amp, n_noise, n_mobile, keys, step0, nsteps, dt_c0, h, tiny, limit, status, r0, r1
):
    """Advance realizations r0 .. r1 - 1 by ``nsteps`` stochastic Heun steps, in place.

    Predictor-corrector with additive noise and the same increment W in both stages:
    u* = u + dt/c0 F(u) + W;  u <- u + dt/(2 c0) (F(u) + F(u*)) + W.

    Same parameters as :func:`advance_euler`. Scratch per block: the predictor ``ustar``
    (2, N, N), the forces at u ``f`` (2, N, N) and the noise increments ``w`` (2, N, N), whose
    rows at and beyond ``n_noise`` stay zero. The force sums are fused with the updates
    (``row_predict``, ``row_correct``), so the forces at u* are never stored.
    """
    N = u.shape[2]
    half = dt_c0 / (dt_c0 + dt_c0) * dt_c0  # dt_c0 / 2 in u's dtype, exact
    zero = dt_c0 - dt_c0
    pairs = np.empty((2, 4, N), u.dtype)
    ustar = np.empty((2, N, N), u.dtype)
    f = np.empty((2, N, N), u.dtype)
    w = np.zeros((2, N, N), u.dtype)
    bits = np.empty((2, N), np.uint32)
    z = np.empty((2, N), np.float32)
    for r in range(r0, r1):
        if status[r] >= 0:
            continue
        ur = u[r]
        kap_r = pick(kappa, r)
        rest_r = pick(rest, r)
        key = keys[r]
        for s in range(nsteps):
            step = step0 + s
            # predictor: forces at u into f[0:2], u* = u + dt/c0 F(u) + W
            _zero_plane(pairs, 1, zero)
            for n in range(N):
                _pair_or_zero(ur, kap_r, rest_r, n, h, tiny, pairs)
                if n < n_noise:
                    row_noise(key, step, n, N, bits, z)
                    an = amp[n]
                    for m in range(N):
                        w[0, n, m] = an * z[0, m]
                        w[1, n, m] = an * z[1, m]
                if n < n_mobile:
                    row_predict(n, N, pairs, drive[n], dt_c0, ur, f, w, ustar)
                else:
                    for m in range(N):
                        ustar[0, n, m] = ur[0, n, m]
                        ustar[1, n, m] = ur[1, n, m]
            # corrector: forces at u*, u <- u + dt/(2 c0) (F(u) + F(u*)) + W
            _zero_plane(pairs, 1, zero)
            bad = False
            for n in range(N):
                _pair_or_zero(ustar, kap_r, rest_r, n, h, tiny, pairs)
                if n < n_mobile:
                    bad = bad | row_correct(n, N, pairs, drive[n], half, ur, f, w, limit)
            if bad:
                status[r] = step
                break


@jit
def spring_forces(u, kappa, rest, h, tiny, out, r0, r1):
    """Net spring force on every cell of realizations r0 .. r1 - 1.

    Parameters
    ----------
    u : (R, 2, N, N) array [length]
    kappa, rest : (R, N - 1, 2, N) array or scalar
    h, tiny : scalar
    out : (R, 2, N, N) array, output [force]
    r0, r1 : int
        The block of realizations (see :func:`advance_euler`).
    """
    N = u.shape[2]
    pairs = np.empty((2, 4, N), u.dtype)
    zero = h - h
    for r in range(r0, r1):
        ur = u[r]
        kap_r = pick(kappa, r)
        rest_r = pick(rest, r)
        outr = out[r]
        _zero_plane(pairs, 1, zero)
        for n in range(N):
            _pair_or_zero(ur, kap_r, rest_r, n, h, tiny, pairs)
            row_force(n, N, pairs, zero, outr, 0)
