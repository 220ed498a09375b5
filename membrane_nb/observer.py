"""Recording a scene's observables: the schedule, PIV start states and the records.

An :class:`Observer` reads the state and never changes it (HOOMD-blue's writers, ``hoomd/write/``).
It knows from the scene at which steps something is observed, at which steps a PIV velocity
needs its start state saved, and it records what the registry in
:mod:`membrane_nb.observables` computes. At each observation time a :class:`Sample` evaluates
only what the observables of that time declare they need.
"""

from __future__ import annotations

from collections import defaultdict
from functools import cached_property

import numpy as np

from . import observables as obs
from .dynamics import Clock, drift_velocity, spring_forces, sync
from .params import Scene
from .state import State


class Sample:
    """What observables read at one observation time, each quantity evaluated at most once.

    Parameters
    ----------
    state : State
    needs : set of str
        The quantities (:data:`membrane_nb.observables.NEEDS`) that may be read.
    piv_start : (R, 2, N, N) float64, optional
        The displacements tau earlier, for PIV velocities.
    tau : float
        The PIV interval [t0]; 0 for drift velocities.
    """

    def __init__(
        self,
        state: State,
        needs: set[str],
        piv_start: np.ndarray | None = None,
        tau: float = 0.0,
        clock: Clock | None = None,
    ):
        self.state = state
        self._clock = clock
        self._needs = frozenset(needs)
        self._piv_start = piv_start
        self._tau = tau

    def _allow(self, what: str) -> None:
        if what not in self._needs:
            raise RuntimeError(f"an observable read {what} without declaring it in Observable.needs")

    @cached_property
    def forces(self) -> np.ndarray:
        """(R, 2, N, N) net spring force [f0], in the state's precision."""
        self._allow("forces")
        return spring_forces(self.state, self._clock)

    @cached_property
    def velocity(self) -> np.ndarray:
        """(R, 2, N, N) float64 [a0/t0]: the drift velocity, or the PIV displacement over tau."""
        self._allow("velocity")
        if self._tau:  # PIV: the observer saved the start state tau earlier
            if self._piv_start is None:
                raise ValueError("a PIV velocity (tau > 0) needs the start state piv_start")
            return (self.state.u.astype(np.float64) - self._piv_start) / self._tau
        forces = self.forces if "forces" in self._needs else None
        return drift_velocity(self.state, forces, self._clock)

    @cached_property
    def positions(self) -> np.ndarray:
        """(R, 2, N, N) float64 absolute positions [a0]."""
        self._allow("positions")
        return self.state.positions()


class Observer:
    """The observations of one scene over one run (or several pieces of it, see ``checkpoint``).

    Attributes
    ----------
    at : dict of int to list of str
        Observation step -> the observables recorded there.
    piv_base : dict of int to int
        Step whose state a PIV velocity needs -> the observation step that needs it.
    tau_steps : int
        The PIV interval in steps (0 for drift velocities).
    records : dict of str to list of ndarray
        Per variable, one array per observation so far (one in all for a constant variable).
    times : dict of str to list of float
        Per timed observable, its observation times so far [t0].
    observed : set of int
        Steps whose observations are recorded.
    piv_saved : dict of int to ndarray
        PIV start states waiting for their observation step.
    """

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        run, o = scene.run, scene.observe
        self.at: dict[int, list[str]] = defaultdict(list)
        for name, spec in o.timed().items():
            for t in spec.times:
                self.at[run.step_of(t, f"observe.{name}.times")].append(name)
        self.piv_base: dict[int, int] = {}
        self.tau_steps = 0
        if o.velocity == "piv":
            self.tau_steps = run.step_of(o.piv_interval, "observe.piv_interval")
            for s, names in self.at.items():
                if any("velocity" in obs.OBSERVABLES[n].needs for n in names):
                    self.piv_base[s - self.tau_steps] = s
        self.records: dict[str, list[np.ndarray]] = defaultdict(list)
        self.times: dict[str, list[float]] = defaultdict(list)
        self.observed: set[int] = set()
        self.piv_saved: dict[int, np.ndarray] = {}

    def stops(self, start: int, end: int) -> list[int]:
        """The steps in [start, end] at which the run must stop for the observer, and end."""
        return sorted({s for s in [*self.at, *self.piv_base, end] if start <= s <= end})

    def at_step(self, state: State, clock: Clock | None = None) -> None:
        """Save a PIV start state and record the observations due at the state's step.

        ``clock`` receives the first call of the spring-force kernel as compilation time.
        """
        s = state.step
        if s in self.piv_base or (s in self.at and s not in self.observed):
            sync(state)
        if s in self.piv_base:
            self.piv_saved[self.piv_base[s]] = state.u.astype(np.float64)
        if s in self.at and s not in self.observed:
            self.observe(state, self.at[s], clock)
            self.observed.add(s)

    def observe(self, state: State, names: list[str], clock: Clock | None = None) -> None:
        """Record the observables ``names`` of the state now."""
        needs = set().union(*(obs.OBSERVABLES[n].needs for n in names))
        if self.tau_steps and "velocity" in needs:  # the start state was saved tau_steps ago (schedule)
            sample = Sample(
                state, needs, self.piv_saved.pop(state.step), self.tau_steps * self.scene.run.dt_value, clock
            )
        else:
            sample = Sample(state, needs, clock=clock)
        for name in names:
            o = obs.OBSERVABLES[name]
            self.times[name].append(state.time)
            for var, value in o.compute(sample, self.scene.observe.spec(name)).items():
                if var in o.constant:
                    self.records[var] = [value]
                else:
                    self.records[var].append(value)

    def data(self, state: State) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """The records stacked along their time dims, and the untimed observables of ``state``.

        Returns
        -------
        data : dict of str to ndarray
            Per variable, dims as declared in :data:`membrane_nb.observables.VARIABLES`.
        times : dict of str to (T,) float64
            Per timed observable, its observation times [t0].
        """
        sync(state)
        data: dict[str, np.ndarray] = {}
        for var, items in self.records.items():
            dims = obs.VARIABLES[var].dims
            taxis = next((i for i, d in enumerate(dims) if d.startswith("t_")), None)
            data[var] = items[0] if taxis is None else np.stack(items, axis=taxis)
        for name, o in obs.OBSERVABLES.items():
            if not o.timed and self.scene.observe.spec(name):
                data.update(o.compute(Sample(state, set(o.needs)), self.scene.observe.spec(name)))
        times = {k: np.asarray(v, dtype=np.float64) for k, v in self.times.items()}
        return data, times
