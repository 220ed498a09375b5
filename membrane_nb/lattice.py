"""Geometry of the tilted square lattice (no randomness, no dynamics).

Rows n = 0 .. N-1 run along X from the wound edge (row 0) with spacing
h = a0 / sqrt(2); each row holds N cells spaced s = sqrt(2) a0 along Y, odd rows
shifted by s / 2. Cell (n, m) has flat index ``i = n * N + m`` and rests at

    X = n h,   Y = (m + (n mod 2) / 2) s.

Each cell of row n < N - 1 owns two bonds to row n + 1: bond ``a`` (family 0)
to column (m + off) mod N and bond ``b`` (family 1) to column
(m + off + 1) mod N, with off = -1 for even n and 0 for odd n. Bond index
``b = (n * 2 + family) * N + m``, matching the (N - 1, 2, N) layout of the
per-bond arrays. The lattice is periodic along Y with period N s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass(frozen=True)
class Lattice:
    """An N x N tilted square lattice with rest length ``a0``.

    Parameters
    ----------
    N : int
        Rows and cells per row, N >= 2.
    a0 : float
        Rest length of a bond on the perfect lattice [length].
    """

    N: int
    a0: float = 1.0

    @property
    def h(self) -> float:
        """Row spacing and half the in-row spacing, a0 / sqrt(2) [length]."""
        return self.a0 / math.sqrt(2.0)

    @property
    def n_bonds(self) -> int:
        return 2 * self.N * (self.N - 1)

    @property
    def period_y(self) -> float:
        """Period of the lattice along Y, N sqrt(2) a0 [length]."""
        return self.N * math.sqrt(2.0) * self.a0

    @cached_property
    def cell_row(self) -> np.ndarray:
        """(N*N,) int: row n of every cell."""
        return np.repeat(np.arange(self.N), self.N)

    @cached_property
    def cell_column(self) -> np.ndarray:
        """(N*N,) int: column m of every cell."""
        return np.tile(np.arange(self.N), self.N)

    @cached_property
    def reference_positions(self) -> np.ndarray:
        """(2, N, N) float64: perfect-lattice positions (X, Y) [length]."""
        n = np.arange(self.N)[:, None]
        m = np.arange(self.N)[None, :]
        x = np.broadcast_to(n * self.h, (self.N, self.N))
        y = (m + (n % 2) / 2.0) * 2.0 * self.h
        return np.stack([x, y]).astype(np.float64)

    @cached_property
    def bond_cell(self) -> np.ndarray:
        """(n_bonds, 2) int: flat cell indices (upper end, lower end) of every bond."""
        N = self.N
        n = np.arange(N - 1)[:, None, None]
        fam = np.arange(2)[None, :, None]
        m = np.arange(N)[None, None, :]
        off = np.where(n % 2 == 0, -1, 0)
        i = n * N + m + 0 * fam
        j = (n + 1) * N + (m + off + fam) % N
        return np.stack([i.ravel(), j.ravel()], axis=1)

    @cached_property
    def bond_stencil(self) -> np.ndarray:
        """(n_bonds, 2) float64: perfect-lattice bond vector, lower minus upper end."""
        fam = np.tile(np.repeat(np.arange(2), self.N), self.N - 1)
        return np.stack([np.full(fam.shape, self.h), np.where(fam == 0, -self.h, self.h)], axis=1)
