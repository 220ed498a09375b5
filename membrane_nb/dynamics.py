"""Advancing a :class:`~membrane_nb.state.State`: kernel calls, divergence, forces and velocities.

:func:`advance` runs the time-stepping kernel of the scene's integrator in chunks (so that
Ctrl-C and progress stay responsive), raises :class:`DivergenceError` when a realization
produced a non-finite or runaway value, and above the stable time step probes for a period-2
oscillation. :func:`spring_forces` and :func:`drift_velocity` evaluate the state without
changing it. A :class:`Clock` keeps the first call of each compiled kernel (compilation, or
loading it from Numba's cache) apart from the time spent stepping.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .integrators import INTEGRATORS
from .state import State
from .threads import over_realizations

# Work per kernel call, in bond updates: keeps Ctrl-C and progress responsive
# (about 0.1 s per call) without measurable call overhead.
CHUNK_BOND_UPDATES = 5e7

# D/S above which the first rows are taken to oscillate with period two (see check_period_two)
PERIOD_TWO_RATIO = 10.0


class DivergenceError(RuntimeError):
    """A realization produced a non-finite or runaway displacement."""


class InstabilityError(DivergenceError):
    """A realization oscillates with period two: the explicit step is unstable there."""


@dataclass
class Clock:
    """Where a run's kernel time went [s].

    ``compile_seconds`` is the first call of each kernel for each argument type in this process,
    made with zero steps (so it is compilation, or loading from the cache, and nothing else);
    ``kernel_seconds`` and ``steps`` count the stepping calls only.
    """

    kernel_seconds: float = 0.0
    compile_seconds: float = 0.0
    steps: int = 0


_warmed: set[tuple] = set()  # (kernel, argument types) already called once in this process


def _types(args) -> tuple:
    return tuple((type(a).__name__, getattr(a, "dtype", None), getattr(a, "ndim", None)) for a in args)


def _first_call(kernel, args: tuple, clock: Clock | None) -> None:
    """Call ``kernel(*args, 0, 0)`` (no realizations) the first time these types meet it."""
    key = (kernel, _types(args))
    if key in _warmed:
        return
    t0 = time.perf_counter()
    kernel(*args, 0, 0)
    _warmed.add(key)
    if clock is not None:
        clock.compile_seconds += time.perf_counter() - t0


def _call(kernel, state: State, args: tuple, clock: Clock | None) -> float:
    """Run ``kernel(*args, r0, r1)`` over every realization; returns the stepping seconds."""
    from .kernels._jit import kernel_errstate

    with kernel_errstate():
        _first_call(kernel, args, clock)
        t0 = time.perf_counter()
        over_realizations(kernel, len(state.realizations), *args)
        return time.perf_counter() - t0


def _cpu_steps(state: State, nsteps: int, clock: Clock | None) -> float:
    kernel = INTEGRATORS[state.scene.run.integrator].kernel()
    c = state.const
    args = (
        state.u,
        state.kappa,
        state.rest,
        c.drive,
        c.amp,
        c.n_noise,
        c.n_mobile,
        state.keys,
        state.step,
        nsteps,
        c.dt_c0,
        c.h,
        c.tiny,
        c.limit,
        state.status,
    )
    return _call(kernel, state, args, clock)


def _step_kernel(state: State, nsteps: int, clock: Clock | None) -> None:
    if state.device is None:
        seconds = _cpu_steps(state, nsteps, clock)
    else:
        seconds = state.device.advance(state, nsteps, clock)
    if clock is not None:
        clock.kernel_seconds += seconds
        clock.steps += nsteps
    state.step += nsteps
    bad = np.nonzero(state.status >= 0)[0]
    if bad.size:
        i = bad[np.argmin(state.status[bad])]
        s = int(state.status[i])
        raise DivergenceError(
            f"realization {int(state.realizations[i])} diverged (non-finite or runaway displacement) "
            f"in step {s + 1}, from t = {s * state.scene.run.dt:g} to {(s + 1) * state.scene.run.dt:g}; "
            "the same scene and seed diverge there again: reduce run.dt "
            f"(stability bound c0/(4 kappa_max) = {state.scene.model.dt_bound:g})"
        )


def chunk_steps(state: State) -> int:
    """Steps per kernel call: about :data:`CHUNK_BOND_UPDATES` bond updates (more on a GPU), at least one."""
    if state.device is None:
        return max(1, int(CHUNK_BOND_UPDATES / (state.lattice.n_bonds * len(state.realizations))))
    d = state.device
    return max(1, min(d.max_chunk_steps, int(d.chunk_bond_updates / (state.lattice.n_bonds * len(state.realizations)))))


def sync(state: State) -> None:
    """Make ``state.u`` and ``state.status`` current on the host (a no-op unless the state is on a GPU).

    Everything that reads the displacements on the host (the observer, check-points) calls this
    first; with ``run.backend: cuda`` it is the only copy of the state back from the device.
    """
    if state.device is not None:
        state.device.pull(state)


def host_changed(state: State) -> None:
    """Say that ``state.u`` or ``state.status`` was written on the host (a check-point or a stored state)."""
    if state.device is not None:
        state.device.host_changed()


def advance(state: State, nsteps: int, clock: Clock | None = None) -> None:
    """Advance every realization by ``nsteps`` steps (in chunks); raise on divergence.

    With a time step above the bound c0/(4 kappa_max) (``run.allow_unstable_dt``), the last
    step of every chunk is also checked for a period-2 oscillation of the first rows (see
    :func:`check_period_two`).

    Raises
    ------
    DivergenceError
        A realization produced a non-finite or runaway displacement (the state then holds the
        step at which it did in ``status``).
    InstabilityError
        The first rows oscillate with period two.
    """
    chunk = chunk_steps(state)
    probe = state.scene.run.dt_value > state.scene.model.dt_bound
    done = 0
    while done < nsteps:
        k = min(chunk, nsteps - done)
        if probe and k >= 2:
            _step_kernel(state, k - 1, clock)
            before = edge_velocity(state, clock)
            _step_kernel(state, 1, clock)
            check_period_two(state, before, edge_velocity(state, clock))
        else:
            _step_kernel(state, k, clock)
        done += k


def spring_forces(state: State, clock: Clock | None = None) -> np.ndarray:
    """(R, 2, N, N) net spring force on every cell [f0], in the state's precision."""
    if state.device is not None:
        return state.device.spring_forces(state, clock)
    from .kernels.step import spring_forces as kernel

    out = np.empty_like(state.u)
    _call(kernel, state, (state.u, state.kappa, state.rest, state.const.h, state.const.tiny, out), clock)
    return out


def drift_velocity(state: State, f_spring: np.ndarray | None = None, clock: Clock | None = None) -> np.ndarray:
    """(R, 2, N, N) float64: V = (F_spring + F_ave) / c0 [a0/t0]; zero on a fixed far edge.

    ``f_spring`` is the state's spring force if already computed (:func:`spring_forces`).
    """
    f = (spring_forces(state, clock) if f_spring is None else f_spring).astype(np.float64)
    f[:, 0] += state.drive[None, :, None]
    v = f / state.scene.model.c0
    v[:, :, state.const.n_mobile :, :] = 0.0
    return v


def edge_velocity(state: State, clock: Clock | None = None) -> np.ndarray:
    """(R, 2, rows, N) drift velocity of the first (up to) three rows."""
    return drift_velocity(state, None, clock)[:, :, : min(3, state.scene.model.N)]


def check_period_two(state: State, before: np.ndarray, after: np.ndarray) -> None:
    """Raise when the drift velocity of the first rows flips sign from one step to the next.

    D = sum |V(s+1) - V(s)|^2 and S = sum |V(s+1) + V(s)|^2 over the first three rows: a
    smooth trajectory has D << S, a period-2 oscillation D >> S. Measured
    (tests/test_extremes.py): D/S <= 0.7 at the bound with noise, 0 without noise, and 70 to
    1800 once the stretched edge oscillates; the threshold is 10.
    """
    D = ((after - before) ** 2).sum(axis=(1, 2, 3))
    S = ((after + before) ** 2).sum(axis=(1, 2, 3))
    ratio = np.divide(D, S, out=np.zeros_like(D), where=S > 0)
    flagged = np.nonzero(ratio > PERIOD_TWO_RATIO)[0]
    if flagged.size:
        i = int(flagged[0])
        raise InstabilityError(
            f"realization {int(state.realizations[i])}: period-2 oscillation of the first rows "
            f"(D/S = {ratio[i]:.3g}) seen after step {state.step}, at t = {state.time:g}; run.dt = "
            f"{state.scene.run.dt:g} is above the stable step of the stretched lattice "
            f"(bound c0/(4 kappa_max) = {state.scene.model.dt_bound:g})"
        )
