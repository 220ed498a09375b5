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
from .counter_rng import normal_pair


@jit(inline="always")
def row_noise(key, step, n, N, amp, wx, wy):
    """wx, wy = amp * (standard normals of cells (n, 0..N-1) at ``step``)."""
    base = np.uint64(step) * np.uint64(N * N) + np.uint64(n * N)
    for m in range(N):
        z0, z1 = normal_pair(key, base + np.uint64(m))
        wx[m] = amp * z0
        wy[m] = amp * z1


@jit(inline="always")
def _pair_or_zero(ux, uy, kap, rest, n, h, tiny, pairs):
    """Bond forces of pair (n, n + 1) into ``pairs[n % 2]``, or zeros for the last row."""
    c = n % 2
    if n < ux.shape[0] - 1:
        pair_forces(ux, uy, kap, rest, n, h, tiny, pairs[c, 0], pairs[c, 1], pairs[c, 2], pairs[c, 3])
    else:
        pairs[c] = 0


@jit
def euler_one(u, kap, rest, drive, amp, n_noise, n_mobile, key, step, dt_c0, h, tiny, limit, pairs, w):
    """One Euler-Maruyama step of one realization, in place.

    u_n <- u_n + dt/c0 (F_spring + F_ave)_n + sqrt(2 sigma A_n dt)/c0 Z_n.

    Parameters
    ----------
    u : (2, N, N) array [length]
    kap, rest : (N - 1, 2, N) array or scalar
    drive : (N,) array [force]; mean active force along x per row
    amp : (N,) float64 [length]; noise displacement per step per row
    n_noise : int; rows 0 .. n_noise - 1 receive noise
    n_mobile : int; rows 0 .. n_mobile - 1 move (N, or N - 1 for a fixed far edge)
    key : uint64; noise stream key of this realization
    step : int; global step index (the noise counter)
    dt_c0, h, tiny, limit : scalar
    pairs : (2, 4, N) array; scratch for the bond forces of two row pairs
    w : (2, N) array; scratch for one row of noise

    Returns
    -------
    bad : bool
        True when a new value is non-finite or exceeds ``limit``.
    """
    ux = u[0]
    uy = u[1]
    N = ux.shape[0]
    zero = dt_c0 - dt_c0
    pairs[1] = 0  # "pair -1" above row 0
    bad = False
    for n in range(N):
        _pair_or_zero(ux, uy, kap, rest, n, h, tiny, pairs)
        if n < n_mobile:
            if n < n_noise:
                row_noise(key, step, n, N, amp[n], w[0], w[1])
                bad = bad | row_step(n, N, pairs, drive[n], dt_c0, w, u, limit)
            else:
                bad = bad | row_step(n, N, pairs, drive[n], dt_c0, zero, u, limit)
    return bad


@jit
def heun_one(u, kap, rest, drive, amp, n_noise, n_mobile, key, step, dt_c0, half, h, tiny, limit, pairs, ustar, f, w):
    """One stochastic Heun step (predictor-corrector, additive noise), in place.

    u* = u + dt/c0 F(u) + W;  u <- u + dt/(2 c0) (F(u) + F(u*)) + W,
    with the same noise increment W in both stages.

    Parameters are those of :func:`euler_one`, plus ``half = dt_c0 / 2``,
    scratch ``ustar`` (2, N, N), ``f`` (4, N, N) (forces at u and at u*) and
    ``w`` (2, N, N), whose rows at and beyond ``n_noise`` must be zero.
    """
    ux = u[0]
    uy = u[1]
    N = ux.shape[0]
    sx = ustar[0]
    sy = ustar[1]
    pairs[1] = 0
    for n in range(N):
        _pair_or_zero(ux, uy, kap, rest, n, h, tiny, pairs)
        row_force(n, N, pairs, drive[n], f, 0)
        if n < n_noise:
            row_noise(key, step, n, N, amp[n], w[0, n], w[1, n])
        if n < n_mobile:
            for m in range(N):
                sx[n, m] = ux[n, m] + dt_c0 * f[0, n, m] + w[0, n, m]
                sy[n, m] = uy[n, m] + dt_c0 * f[1, n, m] + w[1, n, m]
        else:
            for m in range(N):
                sx[n, m] = ux[n, m]
                sy[n, m] = uy[n, m]
    pairs[1] = 0
    bad = False
    for n in range(N):
        _pair_or_zero(sx, sy, kap, rest, n, h, tiny, pairs)
        row_force(n, N, pairs, drive[n], f, 2)
        if n < n_mobile:
            for m in range(N):
                x = ux[n, m] + half * (f[0, n, m] + f[2, n, m]) + w[0, n, m]
                y = uy[n, m] + half * (f[1, n, m] + f[3, n, m]) + w[1, n, m]
                ux[n, m] = x
                uy[n, m] = y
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
    amp : (N,) float64 [length]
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
        w = np.empty((2, N), u.dtype)
        kap_r = pick(kappa, r)
        rest_r = pick(rest, r)
        for s in range(nsteps):
            if euler_one(
                u[r], kap_r, rest_r, drive, amp, n_noise, n_mobile, keys[r], step0 + s, dt_c0, h, tiny, limit, pairs, w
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
        _pair_or_zero(u[0], u[1], kap, rest, n, h, tiny, pairs)
        row_force(n, N, pairs, zero, out, 0)
