"""Disorder realizations, drive profiles and the initial state.

Everything random here is drawn as uniforms on [0, 1) from the counter-based
streams of :mod:`membrane_nb.rng` and then mapped onto the scene's ranges, so
realization r is built from the same numbers at every parameter value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import drives
from .lattice import Lattice
from .params import ModelParams
from .rng import Stream, stream_key


def _uniforms(seed: int, stream: Stream, realization: int, n: int) -> np.ndarray:
    from .kernels._jit import kernel_errstate
    from .kernels.counter_rng import fill_uniform

    out = np.empty(n, dtype=np.float64)
    with kernel_errstate():
        fill_uniform(np.uint64(stream_key(seed, stream, realization)), 0, out)
    return out


@dataclass
class Disorder:
    """Quenched disorder and initial displacements of a batch of realizations.

    Attributes
    ----------
    kappa : (R, N-1, 2, N) float64 or float
        Bond stiffness [f0/a0]; a float when the stiffness is homogeneous.
    rest : (R, N-1, 2, N) float64 or float
        Bond rest length [a0]; a float (a0) when epsilon = 0.
    shift : (R, 2, N, N) float64 or None
        Shift of each cell's equilibrium position from the perfect lattice.
    u0 : (R, 2, N, N) float64
        Initial displacement from the perfect lattice (shift + delta kick).
    """

    kappa: np.ndarray | float
    rest: np.ndarray | float
    shift: np.ndarray | None
    u0: np.ndarray


def draw_disorder(model: ModelParams, seed: int, realizations) -> Disorder:
    """Draw stiffness, rest lengths and initial displacements.

    Parameters
    ----------
    model : ModelParams
    seed : int
    realizations : sequence of int
        Global realization indices.
    """
    lat = Lattice(model.N, model.a0)
    N = model.N
    R = len(realizations)
    kmin, kmax = model.kappa
    if model.homogeneous:
        kappa: np.ndarray | float = float(kmin)
    else:
        kappa = np.empty((R, N - 1, 2, N))
        for i, r in enumerate(realizations):
            u = _uniforms(seed, Stream.KAPPA, r, lat.n_bonds).reshape(N - 1, 2, N)
            kappa[i] = kmin + (kmax - kmin) * u
    u0 = np.zeros((R, 2, N, N))
    shift = None
    rest: np.ndarray | float = float(model.a0)
    if model.epsilon > 0:
        shift = np.empty((R, 2, N, N))
        for i, r in enumerate(realizations):
            u = _uniforms(seed, Stream.SHIFT, r, 2 * N * N).reshape(N, N, 2)
            shift[i] = np.moveaxis(model.epsilon * (2.0 * u - 1.0), 2, 0)
        rest = rest_lengths(lat, shift)
        u0 += shift
    if model.delta > 0:
        for i, r in enumerate(realizations):
            u = _uniforms(seed, Stream.INIT, r, 2 * N * N).reshape(N, N, 2)
            u0[i] += np.moveaxis(model.delta * (2.0 * u - 1.0), 2, 0)
    return Disorder(kappa=kappa, rest=rest, shift=shift, u0=u0)


def rest_lengths(lat: Lattice, shift: np.ndarray) -> np.ndarray:
    """Rest length of every bond: distance between the shifted equilibrium positions.

    Parameters
    ----------
    lat : Lattice
    shift : (R, 2, N, N) float64 [length]

    Returns
    -------
    (R, N-1, 2, N) float64 [length]
    """
    N = lat.N
    R = shift.shape[0]
    flat = shift.reshape(R, 2, N * N)
    i, j = lat.bond_cell.T
    d = lat.bond_stencil.T[None] + flat[:, :, j] - flat[:, :, i]
    # d inherits the transposed layout of the stencil (realizations fastest): copy to C order,
    # or every per-realization kernel loop over these lengths strides across realizations
    return np.ascontiguousarray(np.sqrt((d**2).sum(axis=1)).reshape(R, N - 1, 2, N))


def drive_profile(model: ModelParams) -> np.ndarray:
    """(N,) float64: mean active force along x on each row [f0] (negative: towards the wound).

    The ``model.drive`` entry of :data:`membrane_nb.drives.DRIVES` computes it (:func:`drives.row_force`).
    """
    return drives.row_force(model)


def noise_weight(model: ModelParams) -> np.ndarray:
    """(N,) float64: A_n, the noise variance factor of each row (1 on row 0 for ldm), from the drive's entry."""
    return drives.row_noise_weight(model)


def noise_amplitude(model: ModelParams, dt: float) -> tuple[np.ndarray, int]:
    """Per-row displacement noise sqrt(2 sigma A_n dt) / c0 and the number of noisy rows.

    Rows beyond the last row with a non-zero amplitude draw no random numbers.
    """
    amp = np.sqrt(2.0 * model.sigma * noise_weight(model) * dt) / model.c0
    nz = np.nonzero(amp > 0)[0]
    n_noise = int(nz[-1]) + 1 if nz.size else 0
    return amp, n_noise


def runaway_limit(model: ModelParams, t_end: float) -> float:
    """Displacement beyond which a run is declared divergent [length].

    100 times the lattice size plus the distance the total drive could carry a
    free cell in ``t_end``; a stable overdamped lattice never comes near it.
    """
    return 100.0 * (model.N * model.a0 + model.F0 * max(t_end, 1.0) / model.c0 + math.sqrt(model.sigma + 1.0))
