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

from ._jit import jit, pick


@jit(inline="always")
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
def pair_forces(ux, uy, kap, rest, n, h, tiny, ax, ay, bx, by):
    """Forces of the bonds between rows n and n + 1 on their row-n ends.

    Parameters
    ----------
    ux, uy : (N, N) array [length]
        Displacements of one realization.
    kap, rest : (N - 1, 2, N) array or scalar
        Stiffness [force/length] and rest length [length] per bond, or one
        value for every bond.
    n : int
        Upper row of the pair, 0 <= n < N - 1.
    h : scalar
        a0 / sqrt(2) [length].
    tiny : scalar
        Floor of the squared bond length [length^2].
    ax, ay, bx, by : (N,) array, output
        Force of bond a / b of cell (n, m) on that cell; the partner in row
        n + 1 receives the opposite force.
    """
    N = ux.shape[1]
    xi = ux[n]
    yi = uy[n]
    xj = ux[n + 1]
    yj = uy[n + 1]
    kn = pick(kap, n)
    ln = pick(rest, n)
    ka = pick(kn, 0)
    kb = pick(kn, 1)
    la = pick(ln, 0)
    lb = pick(ln, 1)
    if n % 2 == 0:
        # a -> column m - 1 (wraps at m = 0), b -> column m
        for m in range(1, N):
            fx, fy = spring(pick(ka, m), pick(la, m), h + xj[m - 1] - xi[m], yj[m - 1] - yi[m] - h, tiny)
            ax[m] = fx
            ay[m] = fy
        fx, fy = spring(pick(ka, 0), pick(la, 0), h + xj[N - 1] - xi[0], yj[N - 1] - yi[0] - h, tiny)
        ax[0] = fx
        ay[0] = fy
        for m in range(N):
            fx, fy = spring(pick(kb, m), pick(lb, m), h + xj[m] - xi[m], h + yj[m] - yi[m], tiny)
            bx[m] = fx
            by[m] = fy
    else:
        # a -> column m, b -> column m + 1 (wraps at m = N - 1)
        for m in range(N):
            fx, fy = spring(pick(ka, m), pick(la, m), h + xj[m] - xi[m], yj[m] - yi[m] - h, tiny)
            ax[m] = fx
            ay[m] = fy
        for m in range(N - 1):
            fx, fy = spring(pick(kb, m), pick(lb, m), h + xj[m + 1] - xi[m], h + yj[m + 1] - yi[m], tiny)
            bx[m] = fx
            by[m] = fy
        fx, fy = spring(pick(kb, N - 1), pick(lb, N - 1), h + xj[0] - xi[N - 1], h + yj[0] - yi[N - 1], tiny)
        bx[N - 1] = fx
        by[N - 1] = fy


@jit(inline="always")
def add_upper(ax, ay, bx, by, fx, fy):
    """fx, fy += force of the pair's bonds on their upper (row n) ends."""
    for m in range(fx.shape[0]):
        fx[m] += ax[m] + bx[m]
        fy[m] += ay[m] + by[m]


@jit(inline="always")
def add_lower(n, ax, ay, bx, by, fx, fy):
    """fx, fy -= force of pair n's bonds on their lower (row n + 1) ends."""
    N = fx.shape[0]
    if n % 2 == 0:
        # cell j of row n + 1 is the a-partner of m = j + 1 and the b-partner of m = j
        for j in range(N - 1):
            fx[j] -= ax[j + 1] + bx[j]
            fy[j] -= ay[j + 1] + by[j]
        fx[N - 1] -= ax[0] + bx[N - 1]
        fy[N - 1] -= ay[0] + by[N - 1]
    else:
        # cell j of row n + 1 is the a-partner of m = j and the b-partner of m = j - 1
        fx[0] -= ax[0] + bx[N - 1]
        fy[0] -= ay[0] + by[N - 1]
        for j in range(1, N):
            fx[j] -= ax[j] + bx[j - 1]
            fy[j] -= ay[j] + by[j - 1]
