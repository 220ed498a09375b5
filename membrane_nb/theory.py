"""One-dimensional references for the mean row velocity (linear, homogeneous, noise-free limit).

The lattice then behaves like the chain c0 du_n/dt = kappa0 (u_{n+1} - 2 u_n + u_{n-1}) + F_n with
free ends. ``chain_velocity`` solves that chain exactly; ``continuum_velocity`` evaluates a drive's
continuum reference (``Drive.theory`` of :class:`membrane_nb.drives.Drive`): the paper's Eqs. 3 (PM,
``drives.eq3_pm``) and 4 (LDM, ``drives.eq4_ldm``) with x = n + 1/2 (the free edge is a mirror half a
row outside row 0) and, for PM, the amplitude F0 exp(1/(2 xi)) that puts the row forces at
x = n + 1/2 (docs/model.md).
"""

from __future__ import annotations

import numpy as np

from . import drives


def chain_velocity(N: int, kappa0: float, c0: float, force: np.ndarray, t: float) -> np.ndarray:
    """Exact velocity v_n(t) of the free discrete chain started at rest, by eigendecomposition.

    Parameters
    ----------
    N : int
        Number of rows.
    kappa0 : float
        Stiffness [f0/a0].
    c0 : float
        Substrate friction [f0 t0/a0].
    force : (N,) array
        Mean force on each row [f0].
    t : float
        Time [t0].

    Returns
    -------
    (N,) array
        Velocity of each row [a0/t0].

    Examples
    --------
    A force only on row 0 first moves row 0 alone, at F/c0; a uniform force translates the
    free chain rigidly at F/c0 at all times:

    >>> import numpy as np
    >>> chain_velocity(4, 1.0, 10.0, np.array([-1.0, 0.0, 0.0, 0.0]), 0.0).round(12) + 0.0
    array([-0.1,  0. ,  0. ,  0. ])
    >>> chain_velocity(4, 1.0, 10.0, np.full(4, -1.0), 50.0).round(12) + 0.0
    array([-0.1, -0.1, -0.1, -0.1])
    """
    L = np.diag(np.full(N, -2.0)) + np.diag(np.ones(N - 1), 1) + np.diag(np.ones(N - 1), -1)
    L[0, 0] = L[-1, -1] = -1.0
    lam, vec = np.linalg.eigh(kappa0 / c0 * L)
    return vec @ (np.exp(lam * t) * (vec.T @ (np.asarray(force) / c0)))


def continuum_velocity(
    drive: str, n: np.ndarray, t: float, F0: float, c0: float, kappa0: float, xi: float = 5.0
) -> np.ndarray:
    """The drive's continuum reference at x = n + 1/2 for the infinite sheet [a0/t0]: Eq. 4 (LDM), Eq. 3 (PM).

    Parameters
    ----------
    drive : str
        A registered drive with a ``theory`` (``"ldm"``, ``"pm"``); a ValueError otherwise.
    n : array
        Rows.
    t : float
        Time [t0].
    F0 : float
        Drive amplitude [f0].
    c0 : float
        Substrate friction [f0 t0/a0].
    kappa0 : float
        Stiffness [f0/a0].
    xi : float
        PM decay length [a0] (unused for LDM).

    Returns
    -------
    array like ``n``
        Mean velocity along x [a0/t0].

    Examples
    --------
    With F0 = c0 = kappa0 = t = 1, Eq. 4 at x = 1/2 is -exp(-1/16) / sqrt(pi):

    >>> import numpy as np
    >>> v = continuum_velocity("ldm", np.array([0]), 1.0, F0=1.0, c0=1.0, kappa0=1.0)
    >>> bool(np.isclose(v[0], -np.exp(-1 / 16) / np.sqrt(np.pi), rtol=1e-14))
    True
    """
    entry = drives.get(drive)
    if entry.theory is None:
        raise ValueError(f"drive {drive} has no continuum reference (Drive.theory)")
    return entry.theory(n, t, F0, c0, kappa0, xi)
