"""The ensemble engine: a state, the dynamics that advance it and an observer that records it.

:class:`Ensemble` ties the pieces of one run together: :func:`membrane_nb.state.init_state`
builds the state of R realizations, :func:`membrane_nb.dynamics.advance` advances it with one
kernel call per chunk of steps, an :class:`~membrane_nb.observer.Observer` records, at each
observation time, only what the scene's observables need, and :mod:`membrane_nb.checkpoint`
saves and restores it. Progress is reported through a callback, so the engine draws no bars.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from . import checkpoint, dynamics
from .dynamics import PERIOD_TWO_RATIO, Clock, DivergenceError, InstabilityError
from .model import Disorder
from .observer import Observer
from .params import Scene
from .result import RunResult
from .state import init_state

__all__ = ["Ensemble", "RunResult", "DivergenceError", "InstabilityError", "PERIOD_TWO_RATIO"]


def _of_state(name: str, synced: bool = False) -> property:
    def get(self):
        if synced:  # current on the host also when the state lives on a GPU
            dynamics.sync(self.state)
        return getattr(self.state, name)

    return property(get, doc=f"``state.{name}`` (see :class:`~membrane_nb.state.State`)")


class Ensemble:
    """R realizations of one scene, advanced together.

    Parameters
    ----------
    scene : Scene
    disorder : Disorder, optional
        Pre-drawn disorder (default: drawn from the scene's seed).

    Attributes
    ----------
    state : State
        What the kernels advance (``membrane_nb.state``).
    observer : Observer
        The schedule and the records (``membrane_nb.observer``).
    clock : Clock
        Kernel and compilation time so far.
    u, status, step, time
        The state's displacements (R, 2, N, N) [a0], status per realization, step and time [t0]
        (``u`` and ``status`` copied back first when the state is on a GPU).

    Examples
    --------
    Advance 3 realizations of a small scene by hand, then record a run's observables:

    >>> from membrane_nb import Ensemble, load_scene
    >>> ens = Ensemble(load_scene("demo", {"model.N": 8, "run.realizations": 3}))
    >>> ens.u.shape, ens.step
    ((3, 2, 8, 8), 0)
    >>> ens.advance(10)
    >>> ens.step, ens.time
    (10, 1.0)
    >>> result = Ensemble(load_scene("demo", {"model.N": 8, "run.realizations": 3})).run()
    >>> sorted(result.data), result.times["order_parameter"][:3].tolist()
    (['order_parameter', 'row_order_parameter', 'row_velocity'], [0.0, 5.0, 10.0])
    """

    def __init__(self, scene: Scene, disorder: Disorder | None = None) -> None:
        self.scene = scene
        self.state = init_state(scene, disorder)
        if scene.run.backend == "cuda":  # the optional layer, loaded only when a scene asks for it
            from .cuda.backend import attach

            attach(self.state)
        self.observer = Observer(scene)
        self.clock = Clock()

    # the state's parts, read-only, for callers that think of one ensemble
    u = _of_state("u", synced=True)
    step = _of_state("step")
    status = _of_state("status", synced=True)
    kappa = _of_state("kappa")
    rest = _of_state("rest")
    keys = _of_state("keys")
    lattice = _of_state("lattice")
    disorder = _of_state("disorder")
    realizations = _of_state("realizations")
    drive = _of_state("drive")
    amp = _of_state("amp")

    @property
    def time(self) -> float:
        return self.state.time

    def advance(self, nsteps: int) -> None:
        """Advance every realization by ``nsteps`` steps; raise on divergence (see ``membrane_nb.dynamics.advance``)."""
        dynamics.advance(self.state, nsteps, self.clock)

    def spring_forces(self) -> np.ndarray:
        """(R, 2, N, N) net spring force on every cell [f0], in the state's precision."""
        return dynamics.spring_forces(self.state, self.clock)

    def drift_velocity(self, f_spring: np.ndarray | None = None) -> np.ndarray:
        """(R, 2, N, N) float64: V = (F_spring + F_ave) / c0 [a0/t0]; zero on a fixed far edge."""
        return dynamics.drift_velocity(self.state, f_spring, self.clock)

    def positions(self) -> np.ndarray:
        """(R, 2, N, N) float64: absolute positions R = reference lattice + u [a0]."""
        dynamics.sync(self.state)
        return self.state.positions()

    def run(
        self,
        progress: Callable[[int, int], None] | bool | None = None,
        stop_step: int | None = None,
        checkpoints: checkpoint.Periodic | None = None,
    ) -> RunResult:
        """Run from the current step to ``t_end`` and record the scene's observables.

        Parameters
        ----------
        progress : callable or bool, optional
            Called as ``progress(step, end)`` at the start and after every piece of work (at
            most about 100 per run without check-points); True draws a tqdm bar
            (``membrane_nb.progress.bar``). A resumed run starts at its resumed step.
        stop_step : int, optional
            Stop after this step instead (observations up to it are recorded),
            for example to write a check-point and continue later.
        checkpoints : membrane_nb.checkpoint.Periodic, optional
            Writes check-points during the run: the pieces of work are then at most one kernel
            chunk (about 0.1 s), so that a signal is answered with a check-point within that.
        """
        if progress is False:
            progress = None
        if progress is True:
            from .progress import bar

            with bar(self.scene.name) as report:
                return self.run(report, stop_step, checkpoints)
        state, observer = self.state, self.observer
        end = self.scene.run.n_steps if stop_step is None else min(stop_step, self.scene.run.n_steps)
        piece = max(1, end // 100)
        if checkpoints is not None:
            piece = min(piece, dynamics.chunk_steps(state))
        wall0 = time.perf_counter()
        start = state.step
        if progress is not None:
            progress(state.step, end)
        with checkpoints if checkpoints is not None else contextlib.nullcontext():
            for s in observer.stops(state.step, end):
                while state.step < s:
                    self.advance(min(s - state.step, piece))
                    if progress is not None:
                        progress(state.step, end)
                    if checkpoints is not None:
                        checkpoints.poll(state, observer)
                observer.at_step(state, self.clock)
                if checkpoints is not None:
                    checkpoints.poll(state, observer)
        result = self.result(wall=time.perf_counter() - wall0)
        result.stats["resumed_from_step"] = start
        if checkpoints is not None:
            result.stats["checkpoint_saves"] = checkpoints.saves
            result.stats["checkpoint_seconds"] = checkpoints.save_seconds
        return result

    def result(self, wall: float = math.nan) -> RunResult:
        """The recorded observables so far, stacked along their time axes."""
        data, times = self.observer.data(self.state)
        c = self.clock
        bonds = self.state.lattice.n_bonds * len(self.state.realizations) * c.steps
        stats = {
            "wall_seconds": wall,
            "kernel_seconds": c.kernel_seconds,
            "compile_seconds": c.compile_seconds,
            "steps": c.steps,
            "bond_updates_per_second": bonds / c.kernel_seconds if c.kernel_seconds > 0 else math.nan,
        }
        device = None if self.state.device is None else self.state.device.name
        return RunResult(self.scene, self.state.realizations.copy(), data, times, stats, device)

    def save_checkpoint(self, path: str | Path) -> None:
        """Write the state, step counter and records so far to an ``.npz`` file (atomically)."""
        checkpoint.save(path, self.state, self.observer)

    def load_checkpoint(self, path: str | Path) -> None:
        """Restore the state saved by :meth:`save_checkpoint` into this ensemble (same scene)."""
        checkpoint.load(path, self.state, self.observer)
