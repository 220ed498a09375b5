"""Glue between the engine's (R, 2, N, N) layout and the reference's (cells, 2) layout."""

from __future__ import annotations

from pathlib import Path

import numba
import numpy as np
import xarray as xr

from membrane_nb.engine import Ensemble
from membrane_nb.kernels._jit import kernel_errstate
from membrane_nb.kernels.counter_rng import normal_pair


def cells(a: np.ndarray) -> np.ndarray:
    """(2, N, N) -> (N*N, 2)."""
    return a.reshape(2, -1).T.copy()


def absolute(ens: Ensemble, r: int) -> np.ndarray:
    """(N*N, 2) absolute positions of realization r."""
    return cells(ens.positions()[r])


def per_bond(x, R: int, B: int) -> np.ndarray:
    """Per-bond parameter as (R, B) float64 whether stored as array or scalar."""
    if isinstance(x, np.ndarray):
        return x.reshape(R, -1).astype(np.float64)
    return np.full((R, B), float(x))


@numba.njit
def fill_normal_pairs(key, counter0, out):
    """out[i, 0], out[i, 1] = normal_pair(key, counter0 + i); out is (n, 2) float64.

    The stream's normals by their definition (one ``normal_pair`` per counter), for comparing
    with what the kernels draw row by row.
    """
    c0 = np.uint64(counter0)
    for i in range(out.shape[0]):
        z0, z1 = normal_pair(key, c0 + np.uint64(i))
        out[i, 0] = z0
        out[i, 1] = z1


def engine_normals(ens: Ensemble, r: int, step: int) -> np.ndarray:
    """(N*N, 2) the standard normals the engine draws for realization r at a step."""
    N = ens.scene.model.N
    out = np.empty((N * N, 2))
    with kernel_errstate():
        fill_normal_pairs(ens.keys[r], step * N * N, out)
    return out


def assert_files_equal(a: Path, b: Path, exact: bool = True) -> None:
    """Every variable and coordinate of two run files equal, with the same dtypes and shapes.

    Bit for bit, or, without ``exact``, floats to rtol 1e-12 (a copy that went through physical
    units and back); strings always exactly.
    """
    with xr.open_dataset(a) as x, xr.open_dataset(b) as y:
        assert set(x.variables) == set(y.variables)
        for k in x.variables:
            u, v = x[k].values, y[k].values
            assert u.dtype == v.dtype and u.shape == v.shape, k
            if u.dtype.kind in "OUS":
                assert (u == v).all(), k
            elif exact:
                assert u.tobytes() == v.tobytes(), k
            else:
                np.testing.assert_allclose(u, v, rtol=1e-12, atol=0, err_msg=k)
