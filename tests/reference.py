"""Slow, obvious NumPy versions of the engine's physics, written from docs/model.md.

Nothing here imports the kernels: positions are absolute, the bond list is
built by a brute-force neighbour search, forces are accumulated with
``np.add.at``. Tests feed both implementations the same random numbers.
"""

from __future__ import annotations

import math

import numpy as np


def reference_positions(N: int, a0: float = 1.0) -> np.ndarray:
    """(N*N, 2) absolute positions of the perfect lattice, cell i = n*N + m."""
    h = a0 / math.sqrt(2)
    n, m = np.divmod(np.arange(N * N), N)
    return np.stack([n * h, (m + (n % 2) / 2.0) * 2 * h], axis=1)


def brute_force_bonds(N: int, a0: float = 1.0) -> set[tuple[int, int]]:
    """All pairs (i < j) at distance a0 with Y periodic, found by checking every pair."""
    pos = reference_positions(N, a0)
    period = N * math.sqrt(2) * a0
    d = pos[None, :, :] - pos[:, None, :]
    d[..., 1] -= period * np.round(d[..., 1] / period)
    dist = np.hypot(d[..., 0], d[..., 1])
    i, j = np.nonzero(np.isclose(dist, a0, atol=1e-9) & (np.arange(N * N)[:, None] < np.arange(N * N)[None, :]))
    return set(zip(i.tolist(), j.tolist(), strict=True))


def bond_vectors(pos: np.ndarray, bonds: np.ndarray, period: float) -> np.ndarray:
    """Minimum-image vectors R_j - R_i along Y-periodic boundaries; pos is (C, 2), bonds (B, 2)."""
    d = pos[bonds[:, 1]] - pos[bonds[:, 0]]
    d[:, 1] -= period * np.round(d[:, 1] / period)
    return d


def spring_energy(pos, bonds, kappa, rest, period) -> float:
    d = bond_vectors(pos, bonds, period)
    L = np.hypot(d[:, 0], d[:, 1])
    return float(0.5 * np.sum(kappa * (L - rest) ** 2))


def spring_forces(pos, bonds, kappa, rest, period) -> np.ndarray:
    """(C, 2) net spring force F_i = sum_j kappa_ij (|R_j - R_i| - a0_ij) e_ij."""
    d = bond_vectors(pos, bonds, period)
    L = np.hypot(d[:, 0], d[:, 1])
    f = (kappa * (L - rest) / L)[:, None] * d
    out = np.zeros_like(pos)
    np.add.at(out, bonds[:, 0], f)
    np.add.at(out, bonds[:, 1], -f)
    return out


def drive_and_weight(N, drive, F0, xi):
    n = np.repeat(np.arange(N), N)
    if drive == "ldm":
        A = (n == 0).astype(float)
        return -F0 * A, A
    A = np.exp(-n / xi)
    return -F0 * A, A


def euler(pos, bonds, kappa, rest, period, fdrive, A, sigma, c0, dt, normals, held=None):
    """One Euler-Maruyama step; normals is (C, 2) standard normal deviates.

    ``held`` (C,) bool marks clamped cells: they feel no force and no noise, so they stay put.
    """
    f = spring_forces(pos, bonds, kappa, rest, period)
    f[:, 0] += fdrive
    w = (np.sqrt(2 * sigma * A * dt) / c0)[:, None] * normals
    if held is not None:
        f[held], w[held] = 0.0, 0.0
    return pos + dt / c0 * f + w


def heun(pos, bonds, kappa, rest, period, fdrive, A, sigma, c0, dt, normals, held=None):
    """One stochastic Heun step with the same noise increment in both stages (``held`` as in euler)."""
    w = (np.sqrt(2 * sigma * A * dt) / c0)[:, None] * normals
    f1 = spring_forces(pos, bonds, kappa, rest, period)
    f1[:, 0] += fdrive
    if held is not None:
        f1[held], w[held] = 0.0, 0.0
    star = pos + dt / c0 * f1 + w
    f2 = spring_forces(star, bonds, kappa, rest, period)
    f2[:, 0] += fdrive
    if held is not None:
        f2[held] = 0.0
    return pos + dt / (2 * c0) * (f1 + f2) + w


def chain_velocity(N: int, kappa0: float, c0: float, force: np.ndarray, t: float) -> np.ndarray:
    """Exact velocity of the discrete chain c0 du_n/dt = kappa0 (u_{n+1} - 2u_n + u_{n-1}) + F_n.

    Free ends (u_{-1} = u_0, u_N = u_{N-1}), u(0) = 0, solved by eigen-decomposition:
    du/dt = A u + b with A = (kappa0/c0) L, so v(t) = exp(A t) b.
    """
    L = np.zeros((N, N))
    for n in range(N):
        if n > 0:
            L[n, n - 1] += 1
            L[n, n] -= 1
        if n < N - 1:
            L[n, n + 1] += 1
            L[n, n] -= 1
    lam, vec = np.linalg.eigh(kappa0 / c0 * L)
    b = force / c0
    return vec @ (np.exp(lam * t) * (vec.T @ b))
