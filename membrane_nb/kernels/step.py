"""Time-stepping kernels: Euler-Maruyama and stochastic Heun, many realizations.

State ``u`` has shape (R, 2, N, N): displacement [length] of cell (n, m) from
the perfect lattice, component 0 = x, 1 = y. It is updated in place, row by
row: the force on row n needs rows n - 1, n and n + 1, and by the time row n
is written the bond pairs (n - 1, n) and (n, n + 1) have both been evaluated
from the old values, so a one-row lag makes the in-place update exact. Only
row-sized scratch (and, for Heun, two per-thread lattices) is allocated.

The parallel loop runs over realizations; each thread owns its scratch, so
there are no atomics and the result does not depend on the thread count.
"""

from __future__ import annotations

import numpy as np

from ._jit import jit, pick, pjit, prange
from .bonds import pair_forces, row_force, row_step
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
def euler_one(u, kap, rest, drive, amp, n_noise, n_mobile, key, step, dt_c0, h, tiny, limit, pairs, bits, z):
    """One Euler-Maruyama step of one realization, in place.

    u_n <- u_n + dt/c0 (F_spring + F_ave)_n + sqrt(2 sigma A_n dt)/c0 Z_n.

    Parameters
    ----------
    u : (2, N, N) array [length]
    kap, rest : (N - 1, 2, N) array or scalar
    drive : (N,) array [force]; mean active force along x per row
    amp : (N,) array of u's dtype [length]; noise displacement per step per row
    n_noise : int; rows 0 .. n_noise - 1 receive noise
    n_mobile : int; rows 0 .. n_mobile - 1 move (N, or N - 1 for a fixed far edge)
    key : uint64; noise stream key of this realization
    step : int; global step index (the noise counter)
    dt_c0, h, tiny, limit : scalar
    pairs : (2, 4, N) array; scratch for the bond forces of two row pairs
    bits, z : (2, N) uint32 and float32 arrays; scratch for one row of noise

    Returns
    -------
    bad : bool
        True when a new value is non-finite or exceeds ``limit``.
    """
    N = u.shape[1]
    zero = dt_c0 - dt_c0
    _zero_plane(pairs, 1, zero)  # "pair -1" above row 0
    bad = False
    for n in range(N):
        _pair_or_zero(u, kap, rest, n, h, tiny, pairs)
        if n < n_mobile:
            if n < n_noise:
                row_noise(key, step, n, N, bits, z)
                bad = bad | row_step(n, N, pairs, drive[n], dt_c0, amp[n], z, u, limit)
            else:
                bad = bad | row_step(n, N, pairs, drive[n], dt_c0, zero, zero, u, limit)
    return bad


@jit
def heun_one(
    u, kap, rest, drive, amp, n_noise, n_mobile, key, step, dt_c0, half, h, tiny, limit, pairs, ustar, f, w, bits, z
):
    """One stochastic Heun step (predictor-corrector, additive noise), in place.

    u* = u + dt/c0 F(u) + W;  u <- u + dt/(2 c0) (F(u) + F(u*)) + W,
    with the same noise increment W in both stages.

    Parameters are those of :func:`euler_one`, plus ``half = dt_c0 / 2``,
    scratch ``ustar`` (2, N, N), ``f`` (4, N, N) (forces at u and at u*) and
    ``w`` (2, N, N), whose rows at and beyond ``n_noise`` must be zero, and
    ``bits``, ``z`` as for :func:`euler_one`.
    """
    N = u.shape[1]
    _zero_plane(pairs, 1, h - h)
    for n in range(N):
        _pair_or_zero(u, kap, rest, n, h, tiny, pairs)
        row_force(n, N, pairs, drive[n], f, 0)
        if n < n_noise:
            row_noise(key, step, n, N, bits, z)
            an = amp[n]
            for m in range(N):
                w[0, n, m] = an * z[0, m]
                w[1, n, m] = an * z[1, m]
        if n < n_mobile:
            for m in range(N):
                ustar[0, n, m] = u[0, n, m] + dt_c0 * f[0, n, m] + w[0, n, m]
                ustar[1, n, m] = u[1, n, m] + dt_c0 * f[1, n, m] + w[1, n, m]
        else:
            for m in range(N):
                ustar[0, n, m] = u[0, n, m]
                ustar[1, n, m] = u[1, n, m]
    _zero_plane(pairs, 1, h - h)
    bad = False
    for n in range(N):
        _pair_or_zero(ustar, kap, rest, n, h, tiny, pairs)
        row_force(n, N, pairs, drive[n], f, 2)
        if n < n_mobile:
            for m in range(N):
                x = u[0, n, m] + half * (f[0, n, m] + f[2, n, m]) + w[0, n, m]
                y = u[1, n, m] + half * (f[1, n, m] + f[3, n, m]) + w[1, n, m]
                u[0, n, m] = x
                u[1, n, m] = y
                bad = bad | (not (abs(x) < limit)) | (not (abs(y) < limit))
    return bad


@pjit
def advance_euler(u, kappa, rest, drive, amp, n_noise, n_mobile, keys, step0, nsteps, dt_c0, h, tiny, limit, status):
    """Advance every realization by ``nsteps`` Euler-Maruyama steps, in place.

    Parameters
    ----------
    u : (R, 2, N, N) array [length]
        Displacements from the perfect lattice; float32 or float64.
    kappa, rest : (R, N - 1, 2, N) array or scalar
        Per-bond stiffness and rest length, or one value for all bonds.
    drive : (N,) array [force]
    amp : (N,) array of u's dtype [length]
    n_noise, n_mobile : int
    keys : (R,) uint64
        Noise stream key per realization.
    step0 : int
        Global index of the first step (so that a restart continues the
        noise stream exactly).
    nsteps : int
    dt_c0, h, tiny, limit : scalar of u's dtype
    status : (R,) int64, in/out
        Set to the global step index at which a realization first produced a
        non-finite or runaway value; that realization then stops. Must be -1
        on entry for realizations to advance.
    """
    N = u.shape[2]
    for r in prange(u.shape[0]):
        if status[r] >= 0:
            continue
        pairs = np.empty((2, 4, N), u.dtype)
        bits = np.empty((2, N), np.uint32)
        z = np.empty((2, N), np.float32)
        kap_r = pick(kappa, r)
        rest_r = pick(rest, r)
        for s in range(nsteps):
            if euler_one(
                u[r],
                kap_r,
                rest_r,
                drive,
                amp,
                n_noise,
                n_mobile,
                keys[r],
                step0 + s,
                dt_c0,
                h,
                tiny,
                limit,
                pairs,
                bits,
                z,
            ):
                status[r] = step0 + s
                break


@pjit
def advance_heun(u, kappa, rest, drive, amp, n_noise, n_mobile, keys, step0, nsteps, dt_c0, h, tiny, limit, status):
    """Advance every realization by ``nsteps`` stochastic Heun steps, in place.

    Same parameters as :func:`advance_euler`.
    """
    N = u.shape[2]
    half = dt_c0 / (dt_c0 + dt_c0) * dt_c0  # dt_c0 / 2 in u's dtype, exact
    for r in prange(u.shape[0]):
        if status[r] >= 0:
            continue
        pairs = np.empty((2, 4, N), u.dtype)
        kap_r = pick(kappa, r)
        rest_r = pick(rest, r)
        ustar = np.empty((2, N, N), u.dtype)
        f = np.empty((4, N, N), u.dtype)
        w = np.zeros((2, N, N), u.dtype)
        bits = np.empty((2, N), np.uint32)
        z = np.empty((2, N), np.float32)
        for s in range(nsteps):
            if heun_one(
                u[r],
                kap_r,
                rest_r,
                drive,
                amp,
                n_noise,
                n_mobile,
                keys[r],
                step0 + s,
                dt_c0,
                half,
                h,
                tiny,
                limit,
                pairs,
                ustar,
                f,
                w,
                bits,
                z,
            ):
                status[r] = step0 + s
                break


@pjit
def spring_forces(u, kappa, rest, h, tiny, out):
    """Net spring force on every cell, every realization.

    Parameters
    ----------
    u : (R, 2, N, N) array [length]
    kappa, rest : (R, N - 1, 2, N) array or scalar
    h, tiny : scalar
    out : (R, 2, N, N) array, output [force]
    """
    for r in prange(u.shape[0]):
        _spring_forces_r(u[r], pick(kappa, r), pick(rest, r), h, tiny, out[r])


@jit
def _spring_forces_r(u, kap, rest, h, tiny, out):
    N = u.shape[1]
    pairs = np.zeros((2, 4, N), u.dtype)
    zero = h - h
    for n in range(N):
        _pair_or_zero(u, kap, rest, n, h, tiny, pairs)
        row_force(n, N, pairs, zero, out, 0)
