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
from .bonds import add_lower, add_upper, pair_forces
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
def row_force(ux, uy, kap, rest, drive_n, n, h, tiny, cur, prev, fx, fy):
    """Total deterministic force on row n (springs + mean drive) into fx, fy.

    ``cur`` receives the bond forces of pair (n, n + 1); ``prev`` must hold
    those of pair (n - 1, n) from the previous call.
    """
    N = ux.shape[0]
    for m in range(N):
        fx[m] = drive_n
        fy[m] = 0
    if n < N - 1:
        pair_forces(ux, uy, kap, rest, n, h, tiny, cur[0], cur[1], cur[2], cur[3])
        add_upper(cur[0], cur[1], cur[2], cur[3], fx, fy)
    if n > 0:
        add_lower(n - 1, prev[0], prev[1], prev[2], prev[3], fx, fy)


@jit(inline="always")
def _row_bad(x, y, limit):
    bad = False
    for m in range(x.shape[0]):
        bad = bad | (not (abs(x[m]) < limit)) | (not (abs(y[m]) < limit))
    return bad


@jit
def euler_one(u, kap, rest, drive, amp, n_noise, n_mobile, key, step, dt_c0, h, tiny, limit, buf):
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
    buf : (12, N) array; scratch

    Returns
    -------
    bad : bool
        True when a new value is non-finite or exceeds ``limit``.
    """
    ux = u[0]
    uy = u[1]
    N = ux.shape[0]
    cur = buf[0:4]
    prev = buf[4:8]
    fx = buf[8]
    fy = buf[9]
    wx = buf[10]
    wy = buf[11]
    bad = False
    for n in range(N):
        row_force(ux, uy, kap, rest, drive[n], n, h, tiny, cur, prev, fx, fy)
        if n < n_mobile:
            xr = ux[n]
            yr = uy[n]
            if n < n_noise:
                row_noise(key, step, n, N, amp[n], wx, wy)
                for m in range(N):
                    xr[m] = xr[m] + dt_c0 * fx[m] + wx[m]
                    yr[m] = yr[m] + dt_c0 * fy[m] + wy[m]
            else:
                for m in range(N):
                    xr[m] = xr[m] + dt_c0 * fx[m]
                    yr[m] = yr[m] + dt_c0 * fy[m]
            bad = bad | _row_bad(xr, yr, limit)
        cur, prev = prev, cur
    return bad


@jit
def heun_one(u, kap, rest, drive, amp, n_noise, n_mobile, key, step, dt_c0, half, h, tiny, limit, buf, ustar, f0, w):
    """One stochastic Heun step (predictor-corrector, additive noise), in place.

    u* = u + dt/c0 F(u) + W;  u <- u + dt/(2 c0) (F(u) + F(u*)) + W,
    with the same noise increment W in both stages.

    Parameters are those of :func:`euler_one`, plus ``half = dt_c0 / 2``
    and scratch ``ustar``, ``f0`` and ``w`` of shape (2, N, N).
    """
    ux = u[0]
    uy = u[1]
    N = ux.shape[0]
    cur = buf[0:4]
    prev = buf[4:8]
    sx = ustar[0]
    sy = ustar[1]
    for n in range(N):
        fx = f0[0, n]
        fy = f0[1, n]
        row_force(ux, uy, kap, rest, drive[n], n, h, tiny, cur, prev, fx, fy)
        wx = w[0, n]
        wy = w[1, n]
        if n < n_noise:
            row_noise(key, step, n, N, amp[n], wx, wy)
        if n < n_mobile:
            for m in range(N):
                sx[n, m] = ux[n, m] + dt_c0 * fx[m] + wx[m]
                sy[n, m] = uy[n, m] + dt_c0 * fy[m] + wy[m]
        else:
            for m in range(N):
                sx[n, m] = ux[n, m]
                sy[n, m] = uy[n, m]
        cur, prev = prev, cur
    gx = buf[8]
    gy = buf[9]
    bad = False
    for n in range(N):
        row_force(sx, sy, kap, rest, drive[n], n, h, tiny, cur, prev, gx, gy)
        if n < n_mobile:
            xr = ux[n]
            yr = uy[n]
            ax = f0[0, n]
            ay = f0[1, n]
            if n < n_noise:
                wx = w[0, n]
                wy = w[1, n]
                for m in range(N):
                    xr[m] = xr[m] + half * (ax[m] + gx[m]) + wx[m]
                    yr[m] = yr[m] + half * (ay[m] + gy[m]) + wy[m]
            else:
                for m in range(N):
                    xr[m] = xr[m] + half * (ax[m] + gx[m])
                    yr[m] = yr[m] + half * (ay[m] + gy[m])
            bad = bad | _row_bad(xr, yr, limit)
        cur, prev = prev, cur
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
        buf = np.empty((12, N), u.dtype)
        kap_r = pick(kappa, r)
        rest_r = pick(rest, r)
        for s in range(nsteps):
            if euler_one(
                u[r], kap_r, rest_r, drive, amp, n_noise, n_mobile, keys[r], step0 + s, dt_c0, h, tiny, limit, buf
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
        buf = np.empty((12, N), u.dtype)
        kap_r = pick(kappa, r)
        rest_r = pick(rest, r)
        ustar = np.empty((2, N, N), u.dtype)
        f0 = np.empty((2, N, N), u.dtype)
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
                buf,
                ustar,
                f0,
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
    buf = np.empty((4, N), u.dtype)
    out[:] = 0
    for n in range(N - 1):
        pair_forces(u[0], u[1], kap, rest, n, h, tiny, buf[0], buf[1], buf[2], buf[3])
        add_upper(buf[0], buf[1], buf[2], buf[3], out[0, n], out[1, n])
        add_lower(n, buf[0], buf[1], buf[2], buf[3], out[0, n + 1], out[1, n + 1])
