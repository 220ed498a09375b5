"""The drive registry: each ``model.drive`` value, what it pushes and how the rest of the package reads it.

A drive is the mean active force on each row and the weight A_n of each row's noise, both computed on
the host from the model parameters and handed to the kernels as (N,) arrays (the kernels know no
drive). The engine (:mod:`membrane_nb.model`), the scene check (``model.drive``, the tables of
docs/scenes.md), the traction of :func:`membrane_nb.stats.cell_quantity`, the figures (the force of
the exact chain, the continuum curve and its equation's name, the movie's colour scale) and
:func:`membrane_nb.theory.continuum_velocity` all read the entry, so a new drive is one
:func:`register` call (or one entry of :data:`DRIVES`).

This module imports nothing of the package: ``params`` looks it up to validate ``model.drive``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Drive:
    """One value of ``model.drive``.

    Attributes
    ----------
    name : str
        The scene value (``model.drive: <name>``).
    force : callable
        ``force(model) -> (N,) float64``: the mean active force along x on each row [f0], negative
        towards the wound; ``model`` is a :class:`~membrane_nb.params.ModelParams`. Row n's cells
        all feel ``force[n]``.
    noise_weight : callable
        ``noise_weight(model) -> (N,) float64``: A_n, the noise variance of row n is 2 sigma A_n.
        Rows from the last non-zero weight on draw no random numbers.
    doc : str
        Its meaning, for the ``model.drive`` row of docs/scenes.md (``<name>: <doc>``).
    theory : callable or None
        ``theory(n, t, F0, c0, kappa0, xi) -> array like n``: the continuum mean row velocity of
        the linear, homogeneous, noise-free sheet [a0/t0], or None where there is none (the Fig. 2a
        panel then draws the exact discrete chain alone).
    equation : str
        What ``theory`` evaluates, for the legend of Fig. 2a (``"Eq. 4"``).
    edge_rows : int
        Rows at the wound edge that carry a concentrated drive: their traction is the drive's own,
        so the movie scales its traction colours by the rows beyond them (0: scale by every row).
    """

    name: str
    force: Callable[[Any], np.ndarray]
    noise_weight: Callable[[Any], np.ndarray]
    doc: str
    theory: Callable[..., np.ndarray] | None = None
    equation: str = ""
    edge_rows: int = 0


def decay(n: np.ndarray, xi: float) -> np.ndarray:
    """exp(-n / xi) for each row, from the C library's ``exp`` one value at a time.

    Not ``np.exp``: NumPy picks its float64 ``exp`` by the processor (an AVX-512 loop of its own
    where the CPU has it, the C library's elsewhere), and the two differ in the last bit for some
    arguments, so that the same seed gave other numbers on an AVX-512 machine. The C library's
    ``exp`` is the one every machine has; N calls cost microseconds.
    """
    return np.array([math.exp(-float(k) / xi) for k in n], dtype=np.float64)


def _ldm_force(model) -> np.ndarray:
    n = np.arange(model.N)
    return np.where(n == 0, -model.F0, 0.0)


def _ldm_noise(model) -> np.ndarray:
    n = np.arange(model.N)
    return np.where(n == 0, 1.0, 0.0)


def _pm_force(model) -> np.ndarray:
    n = np.arange(model.N)
    return -model.F0 * decay(n, model.xi)


def _pm_noise(model) -> np.ndarray:
    n = np.arange(model.N)
    return decay(n, model.xi)


def eq4_ldm(n: np.ndarray, t: float, F0: float, c0: float, kappa0: float, xi: float = 5.0) -> np.ndarray:
    """The paper's Eq. 4 (LDM) at x = n + 1/2 for the infinite sheet [a0/t0] (``xi`` unused)."""
    x = np.asarray(n, dtype=float) + 0.5
    return -F0 / np.sqrt(c0 * np.pi * kappa0) * np.exp(-c0 * x**2 / (4 * kappa0 * t)) / np.sqrt(t)


def eq3_pm(n: np.ndarray, t: float, F0: float, c0: float, kappa0: float, xi: float = 5.0) -> np.ndarray:
    """The paper's Eq. 3 (PM) at x = n + 1/2 with the amplitude F0 exp(1/(2 xi)) [a0/t0].

    The amplitude puts the row forces F0 exp(-n/xi) at x = n + 1/2 (docs/model.md).
    """
    from scipy.special import erf, erfc  # here: importing the package loads no scipy

    x = np.asarray(n, dtype=float) + 0.5
    F0p = F0 * np.exp(0.5 / xi)
    xt, tau = x / xi, kappa0 * t / (c0 * xi**2)
    return (
        -(F0p / (2 * c0))
        * np.exp(tau - xt)
        * (1 + erf((xt - 2 * tau) / (2 * np.sqrt(tau))) + np.exp(2 * xt) * erfc((xt + 2 * tau) / (2 * np.sqrt(tau))))
    )


def _per_row(model, what: str, values) -> np.ndarray:
    """An entry's (N,) float64 array of one value per row, or a ValueError naming the entry."""
    a = np.asarray(values, dtype=np.float64)
    if a.shape != (model.N,) or not np.isfinite(a).all():
        raise ValueError(f"drive {model.drive}: {what} must give N = {model.N} finite values, one per row")
    return a


def row_force(model) -> np.ndarray:
    """(N,) float64: the mean active force along x on each row [f0] of ``model`` (a ModelParams)."""
    return _per_row(model, "force", get(model.drive).force(model))


def row_noise_weight(model) -> np.ndarray:
    """(N,) float64: A_n of each row of ``model`` (a ModelParams), each >= 0."""
    a = _per_row(model, "noise_weight", get(model.drive).noise_weight(model))
    if (a < 0).any():
        raise ValueError(f"drive {model.drive}: noise_weight must be >= 0 on every row")
    return a


def register(drive: Drive) -> Drive:
    """Add a drive to the registry: the one step that adding one takes. Returns ``drive``."""
    if drive.name in DRIVES:
        raise ValueError(f"drive {drive.name} is already registered")
    if not drive.name.isidentifier():
        raise ValueError(f"drive name {drive.name!r}: must be a word (letters, digits, _)")
    DRIVES[drive.name] = drive
    return drive


def unregister(name: str) -> None:
    """Remove a registered drive (for tests that register one of their own)."""
    DRIVES.pop(name)


def get(name: str) -> Drive:
    """The registered drive ``name``; a ValueError naming the registered ones otherwise."""
    try:
        return DRIVES[name]
    except (KeyError, TypeError):
        raise ValueError(f"drive must be one of {', '.join(DRIVES)}, got {name!r}") from None


DRIVES: dict[str, Drive] = {
    d.name: d
    for d in (
        Drive("ldm", _ldm_force, _ldm_noise, "row 0 only", eq4_ldm, "Eq. 4", edge_rows=1),
        Drive("pm", _pm_force, _pm_noise, "every row, A_n = exp(-n/xi)", eq3_pm, "Eq. 3"),
    )
}
