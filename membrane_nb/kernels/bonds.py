"""The spring force law and the bond loop over one pair of rows.

Lattice convention (see ``membrane_nb.lattice``): cell (n, m) is bonded to two
cells of row n + 1, through bond ``a`` to column ``(m + off) mod N`` and bond
``b`` to column ``(m + off + 1) mod N``, with ``off = -1`` for even n and
``0`` for odd n. On the perfect lattice bond a points along (h, -h) and bond b
along (h, +h), h = a0 / sqrt(2). Displacements ``ux, uy`` are measured from
the perfect lattice, so a bond vector is the constant stencil vector plus a
difference of displacements, never a difference of large absolute positions.
"""

from __future__ import annotations

import numpy as np

from ._jit import helper, jit, pick3, scaled


@helper
def spring(k, l0, dx, dy, tiny):
    """Force on the first end of a harmonic bond with extension vector (dx, dy).

    F = k (|d| - l0) d / |d|. ``|d|`` is floored at ``sqrt(tiny)`` so that two
    coincident cells give a zero force instead of 0/0; the magnitude is then
    bounded by ``k (|d| + l0)`` for any ``|d|``.

    Returns
    -------
    fx, fy : scalar [force]
    """
    length = np.sqrt(max(dx * dx + dy * dy, tiny))
    g = k * (length - l0) / length
    return g * dx, g * dy


@jit(inline="always")
def pair_forces(u, kap, rest, n, h, tiny, pairs, c):
    """Forces of the bonds between rows n and n + 1 on their row-n ends.

    Every array is indexed element by element (no row views, see
    :func:`membrane_nb.kernels._jit.pick3`).

    Parameters
    ----------
    u : (2, N, N) array [length]
        Displacements of one realization (x, y).
    kap, rest : (N - 1, 2, N) array or scalar
        Stiffness [force/length] and rest length [length] per bond, or one
        value for every bond.
    n : int
        Upper row of the pair, 0 <= n < N - 1.
    h : scalar
        a0 / sqrt(2) [length].
    tiny : scalar
        Floor of the squared bond length [length^2].
    pairs : (2, 4, N) array, output
        ``pairs[c, 0:2, m]`` = force (x, y) of bond a of cell (n, m) on that
        cell, ``pairs[c, 2:4, m]`` that of bond b; the partner in row n + 1
        receives the opposite force.
    c : int
        Which plane of ``pairs`` to fill.
    """
    N = u.shape[2]
    j = n + 1
    if n % 2 == 0:
        # a -> column m - 1 (wraps at m = 0), b -> column m
        for m in range(1, N):
            fx, fy = spring(
                pick3(kap, n, 0, m),
                pick3(rest, n, 0, m),
                h + u[0, j, m - 1] - u[0, n, m],
                u[1, j, m - 1] - u[1, n, m] - h,
                tiny,
            )
            pairs[c, 0, m] = fx
            pairs[c, 1, m] = fy
        fx, fy = spring(
            pick3(kap, n, 0, 0),
            pick3(rest, n, 0, 0),
            h + u[0, j, N - 1] - u[0, n, 0],
            u[1, j, N - 1] - u[1, n, 0] - h,
            tiny,
        )
        pairs[c, 0, 0] = fx
        pairs[c, 1, 0] = fy
        for m in range(N):
            fx, fy = spring(
                pick3(kap, n, 1, m),
                pick3(rest, n, 1, m),
                h + u[0, j, m] - u[0, n, m],
                h + u[1, j, m] - u[1, n, m],
                tiny,
            )
            pairs[c, 2, m] = fx
            pairs[c, 3, m] = fy
    else:
        # a -> column m, b -> column m + 1 (wraps at m = N - 1)
        for m in range(N):
            fx, fy = spring(
                pick3(kap, n, 0, m),
                pick3(rest, n, 0, m),
                h + u[0, j, m] - u[0, n, m],
                u[1, j, m] - u[1, n, m] - h,
                tiny,
            )
            pairs[c, 0, m] = fx
            pairs[c, 1, m] = fy
        for m in range(N - 1):
            fx, fy = spring(
                pick3(kap, n, 1, m),
                pick3(rest, n, 1, m),
                h + u[0, j, m + 1] - u[0, n, m],
                h + u[1, j, m + 1] - u[1, n, m],
                tiny,
            )
            pairs[c, 2, m] = fx
            pairs[c, 3, m] = fy
        fx, fy = spring(
            pick3(kap, n, 1, N - 1),
            pick3(rest, n, 1, N - 1),
            h + u[0, j, 0] - u[0, n, N - 1],
            h + u[1, j, 0] - u[1, n, N - 1],
            tiny,
        )
        pairs[c, 2, N - 1] = fx
        pairs[c, 3, N - 1] = fy


@helper
def _cell_force(pairs, k, p, drive_n, zero, m, ma, mb):
    """Total force (x, y) on cell m of a row whose own pair is ``pairs[k]``.

    drive + own bonds a and b at column m - bond a of the pair above at
    column ``ma`` - its bond b at column ``mb``.
    """
    fx = drive_n + pairs[k, 0, m] + pairs[k, 2, m] - pairs[p, 0, ma] - pairs[p, 2, mb]
    fy = zero + pairs[k, 1, m] + pairs[k, 3, m] - pairs[p, 1, ma] - pairs[p, 3, mb]
    return fx, fy


# The fused row loops below index one (2, 4, N) array ``pairs`` (bond forces
# of the pair below row n at pairs[n % 2], of the pair above at
# pairs[(n - 1) % 2]) and the whole state array, instead of ten separate row
# views: LLVM then needs a single runtime alias check and the loops vectorise.
#
# Where the pair above ends on row n depends on its parity: for odd n (pair
# n - 1 even) cell m ends bond a of (n - 1, m + 1) and bond b of (n - 1, m),
# wrapping at m = N - 1; for even n cell m ends bond a of (n - 1, m) and bond
# b of (n - 1, m - 1), wrapping at m = 0.


@jit(inline="always")
def row_force(n, N, pairs, drive_n, out, c_out):
    """out[c_out, n, :] (x) and out[c_out + 1, n, :] (y) = total force on row n, one pass.

    Total force = drive + bonds of pair (n, n + 1) - bonds of pair (n - 1, n)
    at the columns where they end on row n. ``pairs[n % 2]`` must be zero for
    the last row and ``pairs[(n - 1) % 2]`` zero for row 0.
    """
    k = n % 2
    p = 1 - k
    zero = drive_n - drive_n
    m0 = np.int64(0)  # column 0 as a typed int: a literal 0 would compile the helper a second time
    if k == 1:
        for m in range(N - 1):
            out[c_out, n, m], out[c_out + 1, n, m] = _cell_force(pairs, k, p, drive_n, zero, m, m + 1, m)
        m = N - 1
        out[c_out, n, m], out[c_out + 1, n, m] = _cell_force(pairs, k, p, drive_n, zero, m, m0, m)
    else:
        for m in range(1, N):
            out[c_out, n, m], out[c_out + 1, n, m] = _cell_force(pairs, k, p, drive_n, zero, m, m, m - 1)
        out[c_out, n, m0], out[c_out + 1, n, m0] = _cell_force(pairs, k, p, drive_n, zero, m0, m0, N - 1)


@helper
def _step_cell(u, n, m, c, fx, fy, amp, z, limit):
    """u[:, n, m] += c * (fx, fy) + amp z[:, m]; True when a new value is non-finite or beyond ``limit``."""
    x = u[0, n, m] + c * fx + scaled(amp, z, 0, m)
    y = u[1, n, m] + c * fy + scaled(amp, z, 1, m)
    u[0, n, m] = x
    u[1, n, m] = y
    return (not (abs(x) < limit)) | (not (abs(y) < limit))


@jit(inline="always")
def row_step(n, N, pairs, drive_n, c, amp, z, u, limit):
    """Fused Euler update of row n of ``u`` (2, N, N): u += c * (total force) + amp * z, one pass.

    ``z`` is the (2, N) float32 array of standard normals of the row and
    ``amp`` their amplitude [length], or ``z`` is the scalar 0 for a row without
    noise (a separate compiled specialisation that ignores ``amp``). Returns
    True when a new value is non-finite or beyond ``limit``.
    """
    k = n % 2
    p = 1 - k
    zero = drive_n - drive_n
    m0 = np.int64(0)  # column 0 as a typed int: a literal 0 would compile the helpers a second time
    bad = False
    if k == 1:
        for m in range(N - 1):
            fx, fy = _cell_force(pairs, k, p, drive_n, zero, m, m + 1, m)
            bad = bad | _step_cell(u, n, m, c, fx, fy, amp, z, limit)
        fx, fy = _cell_force(pairs, k, p, drive_n, zero, N - 1, m0, N - 1)
        return bad | _step_cell(u, n, N - 1, c, fx, fy, amp, z, limit)
    for m in range(1, N):
        fx, fy = _cell_force(pairs, k, p, drive_n, zero, m, m, m - 1)
        bad = bad | _step_cell(u, n, m, c, fx, fy, amp, z, limit)
    fx, fy = _cell_force(pairs, k, p, drive_n, zero, m0, m0, N - 1)
    return bad | _step_cell(u, n, m0, c, fx, fy, amp, z, limit)


@helper
def _predict_cell(u, n, m, c, fx, fy, f, w, ustar):
    """Heun predictor of cell m: keep F(u) in f[0:2] and set u* = u + c F(u) + W."""
    f[0, n, m] = fx
    f[1, n, m] = fy
    ustar[0, n, m] = u[0, n, m] + c * fx + w[0, n, m]
    ustar[1, n, m] = u[1, n, m] + c * fy + w[1, n, m]


@jit(inline="always")
def row_predict(n, N, pairs, drive_n, c, u, f, w, ustar):
    """Fused Heun predictor of row n: f[0:2, n] = F(u), u*[n] = u[n] + c F(u) + W[n], one pass.

    ``pairs`` holds the bond forces at u of the pairs below and above row n (as for
    :func:`row_force`); ``w`` (2, N, N) the noise increments.
    """
    k = n % 2
    p = 1 - k
    zero = drive_n - drive_n
    m0 = np.int64(0)  # column 0 as a typed int: a literal 0 would compile the helpers a second time
    if k == 1:
        for m in range(N - 1):
            fx, fy = _cell_force(pairs, k, p, drive_n, zero, m, m + 1, m)
            _predict_cell(u, n, m, c, fx, fy, f, w, ustar)
        m = N - 1
        fx, fy = _cell_force(pairs, k, p, drive_n, zero, m, m0, m)
        _predict_cell(u, n, m, c, fx, fy, f, w, ustar)
    else:
        for m in range(1, N):
            fx, fy = _cell_force(pairs, k, p, drive_n, zero, m, m, m - 1)
            _predict_cell(u, n, m, c, fx, fy, f, w, ustar)
        fx, fy = _cell_force(pairs, k, p, drive_n, zero, m0, m0, N - 1)
        _predict_cell(u, n, m0, c, fx, fy, f, w, ustar)


@helper
def _correct_cell(u, n, m, half, fx, fy, f, w, limit):
    """Heun corrector of cell m: u += half (F(u) + F(u*)) + W; True when beyond ``limit``."""
    x = u[0, n, m] + half * (f[0, n, m] + fx) + w[0, n, m]
    y = u[1, n, m] + half * (f[1, n, m] + fy) + w[1, n, m]
    u[0, n, m] = x
    u[1, n, m] = y
    return (not (abs(x) < limit)) | (not (abs(y) < limit))


@jit(inline="always")
def row_correct(n, N, pairs, drive_n, half, u, f, w, limit):
    """Fused Heun corrector of row n: u[n] += half (F(u) + F(u*)) + W[n], one pass.

    ``pairs`` holds the bond forces at u*, ``f[0:2]`` the forces at u from :func:`row_predict`.
    Returns True when a new value is non-finite or beyond ``limit``.
    """
    k = n % 2
    p = 1 - k
    zero = drive_n - drive_n
    m0 = np.int64(0)
    bad = False
    if k == 1:
        for m in range(N - 1):
            fx, fy = _cell_force(pairs, k, p, drive_n, zero, m, m + 1, m)
            bad = bad | _correct_cell(u, n, m, half, fx, fy, f, w, limit)
        fx, fy = _cell_force(pairs, k, p, drive_n, zero, N - 1, m0, N - 1)
        return bad | _correct_cell(u, n, N - 1, half, fx, fy, f, w, limit)
    for m in range(1, N):
        fx, fy = _cell_force(pairs, k, p, drive_n, zero, m, m, m - 1)
        bad = bad | _correct_cell(u, n, m, half, fx, fy, f, w, limit)
    fx, fy = _cell_force(pairs, k, p, drive_n, zero, m0, m0, N - 1)
    return bad | _correct_cell(u, n, m0, half, fx, fy, f, w, limit)
