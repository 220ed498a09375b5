"""The ensemble engine: runs the kernels and records the observables a scene asks for.

:class:`Ensemble` holds the state of R realizations (displacements from the
perfect lattice, in the scene's precision), advances it with one kernel call
per chunk of steps, and at each observation time evaluates only what is
needed there: spring forces (for the drift velocity or the traction), the
velocity, and the reductions of :mod:`membrane_nb.observables`.
"""

from __future__ import annotations

import math
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import memory
from . import observables as obs
from .files import atomic_write
from .lattice import Lattice
from .model import Disorder, draw_disorder, drive_profile, noise_amplitude, runaway_limit
from .params import Scene
from .rng import Stream, stream_keys
from .threads import over_realizations

# Work per kernel call, in bond updates: keeps Ctrl-C and progress responsive
# (about 0.1 s per call) without measurable call overhead.
_CHUNK_BOND_UPDATES = 5e7


class DivergenceError(RuntimeError):
    """A realization produced a non-finite or runaway displacement."""


class InstabilityError(DivergenceError):
    """A realization oscillates with period two: the explicit step is unstable there."""


# D/S above which the first rows are taken to oscillate with period two (see Ensemble._check_period_two)
PERIOD_TWO_RATIO = 10.0


def _as(dtype, x):
    return x.astype(dtype, copy=False) if isinstance(x, np.ndarray) else dtype.type(x)


@dataclass
class RunResult:
    """Raw output of a run, before it becomes an ``xarray.Dataset`` (see ``io``).

    Attributes
    ----------
    scene : Scene
    realizations : (R,) int
        Global realization indices.
    data : dict of str to ndarray
        One array per recorded variable, dims as in ``observables.VARIABLES``.
    times : dict of str to (T,) float64
        Observation times [t0] of each recorded observable.
    stats : dict
        Wall time, steps and throughput of the kernel calls.
    """

    scene: Scene
    realizations: np.ndarray
    data: dict[str, np.ndarray]
    times: dict[str, np.ndarray]
    stats: dict = field(default_factory=dict)


class Ensemble:
    """R realizations of one scene, advanced together.

    Parameters
    ----------
    scene : Scene
    disorder : Disorder, optional
        Pre-drawn disorder (default: drawn from the scene's seed).
    """

    def __init__(self, scene: Scene, disorder: Disorder | None = None) -> None:
        memory.check(scene)  # refuse what cannot fit before allocating anything
        self.scene = scene
        m, r = scene.model, scene.run
        self.lattice = Lattice(m.N, m.a0)
        self.dtype = np.dtype(r.precision)
        self.realizations = np.arange(r.first_realization, r.first_realization + r.realizations)
        own = disorder is None
        self.disorder = draw_disorder(m, r.seed, self.realizations) if own else disorder
        d = self.dtype
        # the state and the per-bond arrays are the disorder's own arrays where the dtype allows
        # (no second copy); a disorder passed in by the caller is never modified
        self.kappa = _as(d, self.disorder.kappa)
        self.rest = _as(d, self.disorder.rest)
        self.u = self.disorder.u0.astype(d, copy=not own)
        self.step = 0
        self.status = np.full(len(self.realizations), -1, dtype=np.int64)
        self.drive = drive_profile(m)
        self.amp, self.n_noise = noise_amplitude(m, r.dt)
        self.n_mobile = m.N - 1 if m.far_edge == "fixed" else m.N
        self.keys = (
            stream_keys(r.seed, Stream.NOISE, self.realizations)
            if self.n_noise
            else np.zeros(len(self.realizations), np.uint64)
        )
        self._scalars = (
            d.type(r.dt / m.c0),
            d.type(self.lattice.h),
            d.type((1e-12 if d == np.float64 else 1e-6) ** 2 * m.a0**2),
            d.type(runaway_limit(m, r.t_end)),
        )
        self._drive_d = self.drive.astype(d)
        self._amp_d = self.amp.astype(d)
        self.records: dict[str, list[np.ndarray]] = defaultdict(list)
        self.record_times: dict[str, list[float]] = defaultdict(list)
        self.kernel_seconds = 0.0
        self.kernel_steps = 0
        self._observed: set[int] = set()  # steps whose observations are recorded
        self._piv_saved: dict[int, np.ndarray] = {}  # PIV start states waiting for their end step

    # -- dynamics ---------------------------------------------------------
    @property
    def time(self) -> float:
        return self.step * self.scene.run.dt

    def advance(self, nsteps: int) -> None:
        """Advance every realization by ``nsteps`` steps (in chunks); raise on divergence.

        With a time step above the bound c0/(4 kappa_max) (``run.allow_unstable_dt``), the last
        step of every chunk is also checked for a period-2 oscillation of the first rows (see
        :meth:`_check_period_two`).
        """
        chunk = max(1, int(_CHUNK_BOND_UPDATES / (self.lattice.n_bonds * len(self.realizations))))
        probe = self.scene.run.dt > self.scene.model.dt_bound
        done = 0
        while done < nsteps:
            k = min(chunk, nsteps - done)
            if probe and k >= 2:
                self._kernel(k - 1)
                before = self._edge_velocity()
                self._kernel(1)
                self._check_period_two(before, self._edge_velocity())
            else:
                self._kernel(k)
            done += k

    def _kernel(self, k: int) -> None:
        from .kernels._jit import kernel_errstate
        from .kernels.step import advance_euler, advance_heun

        kernel = advance_heun if self.scene.run.integrator == "heun" else advance_euler
        dt_c0, h, tiny, limit = self._scalars
        t0 = time.perf_counter()
        with kernel_errstate():
            over_realizations(
                kernel,
                len(self.realizations),
                self.u,
                self.kappa,
                self.rest,
                self._drive_d,
                self._amp_d,
                self.n_noise,
                self.n_mobile,
                self.keys,
                self.step,
                k,
                dt_c0,
                h,
                tiny,
                limit,
                self.status,
            )
        self.kernel_seconds += time.perf_counter() - t0
        self.kernel_steps += k
        self.step += k
        bad = np.nonzero(self.status >= 0)[0]
        if bad.size:
            i = bad[np.argmin(self.status[bad])]
            s = int(self.status[i])
            raise DivergenceError(
                f"realization {int(self.realizations[i])} diverged (non-finite or runaway displacement) "
                f"at step {s}, t = {(s + 1) * self.scene.run.dt:g}; reduce run.dt "
                f"(stability bound c0/(4 kappa_max) = {self.scene.model.dt_bound:g})"
            )

    def _edge_velocity(self) -> np.ndarray:
        """(R, 2, rows, N) drift velocity of the first (up to) three rows."""
        return self.drift_velocity()[:, :, : min(3, self.scene.model.N)]

    def _check_period_two(self, before: np.ndarray, after: np.ndarray) -> None:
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
            s = self.step - 1
            raise InstabilityError(
                f"realization {int(self.realizations[i])}: period-2 oscillation of the first rows "
                f"(D/S = {ratio[i]:.3g}) at step {s}, t = {self.step * self.scene.run.dt:g}; run.dt = "
                f"{self.scene.run.dt:g} is above the stable step of the stretched lattice "
                f"(bound c0/(4 kappa_max) = {self.scene.model.dt_bound:g})"
            )

    def spring_forces(self) -> np.ndarray:
        """(R, 2, N, N) net spring force on every cell [f0], in the state's precision."""
        from .kernels._jit import kernel_errstate
        from .kernels.step import spring_forces

        out = np.empty_like(self.u)
        with kernel_errstate():
            over_realizations(
                spring_forces, len(self.realizations), self.u, self.kappa, self.rest, *self._scalars[1:3], out
            )
        return out

    def drift_velocity(self, f_spring: np.ndarray | None = None) -> np.ndarray:
        """(R, 2, N, N) float64: V = (F_spring + F_ave) / c0 [a0/t0]; zero on a fixed far edge."""
        f = (self.spring_forces() if f_spring is None else f_spring).astype(np.float64)
        f[:, 0] += self.drive[None, :, None]
        v = f / self.scene.model.c0
        v[:, :, self.n_mobile :, :] = 0.0
        return v

    def positions(self) -> np.ndarray:
        """(R, 2, N, N) float64: absolute positions R = reference lattice + u [a0]."""
        return self.lattice.reference_positions[None] + self.u.astype(np.float64)

    # -- the run ----------------------------------------------------------
    def _schedule(self) -> tuple[dict[int, list[str]], dict[int, int], int]:
        run, o = self.scene.run, self.scene.observe
        at: dict[int, list[str]] = defaultdict(list)
        for name, spec in o.timed().items():
            for t in spec.times:
                at[run.step_of(t, f"observe.{name}.times")].append(name)
        piv_base: dict[int, int] = {}
        tau_steps = 0
        if o.velocity == "piv":
            tau_steps = run.step_of(o.piv_interval, "observe.piv_interval")
            for s, names in at.items():
                if any(n != "traction" for n in names):
                    piv_base[s - tau_steps] = s
        return at, piv_base, tau_steps

    def run(self, progress: bool = False, stop_step: int | None = None) -> RunResult:
        """Run from the current step to ``t_end`` and record the scene's observables.

        Parameters
        ----------
        progress : bool
            Show a tqdm bar over steps.
        stop_step : int, optional
            Stop after this step instead (observations up to it are recorded),
            for example to write a check-point and continue later.
        """
        at, piv_base, tau_steps = self._schedule()
        end = self.scene.run.n_steps if stop_step is None else min(stop_step, self.scene.run.n_steps)
        stops = sorted({s for s in list(at) + list(piv_base) + [end] if self.step <= s <= end})
        saved: dict[int, np.ndarray] = dict(self._piv_saved)
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=end, initial=self.step, unit="step", desc=self.scene.name, leave=False)
        wall0 = time.perf_counter()
        try:
            for s in stops:
                while self.step < s:
                    before = self.step
                    self.advance(min(s - self.step, max(1, end // 100)))
                    if bar is not None:
                        bar.update(self.step - before)
                if s in piv_base:
                    saved[piv_base[s]] = self.u.astype(np.float64)
                if s in at and s not in self._observed:
                    self._observe(at[s], saved.pop(s, None), tau_steps)
                    self._observed.add(s)
        finally:
            if bar is not None:  # also on an error or Ctrl-C: the bar's line is cleared for the message
                bar.close()
        self._piv_saved = saved
        return self.result(wall=time.perf_counter() - wall0)

    def _observe(self, names: list[str], piv_start: np.ndarray | None, tau_steps: int) -> None:
        o = self.scene.observe
        t = self.time
        needs_v = any(n != "traction" for n in names)
        f = self.spring_forces() if ("traction" in names or (needs_v and o.velocity == "drift")) else None
        v = None
        if needs_v:
            if o.velocity == "drift":
                v = self.drift_velocity(f)
            else:
                v = (self.u.astype(np.float64) - piv_start) / (tau_steps * self.scene.run.dt)
        for name in names:
            self.record_times[name].append(t)
            if name == "row_velocity":
                self.records["vx_row"].append(obs.row_velocity(v))
            elif name == "order_parameter":
                phi, Phi = obs.order_parameter(v, o.order_parameter.zero_below)
                self.records["phi"].append(phi)
                self.records["Phi"].append(Phi)
            elif name == "traction":
                self.records["traction"].append(obs.traction(f, o.traction.layers))
            elif name == "velocity_correlation":
                c = o.velocity_correlation
                cvv, pairs = obs.velocity_correlation(v, c.rows, c.max_lag)
                self.records["cvv"].append(cvv)
                self.records["cvv_pairs"] = [pairs]
            elif name == "snapshot":
                R = len(self.realizations)
                self.records["position"].append(self.positions().reshape(R, 2, -1).transpose(0, 2, 1))
                self.records["velocity"].append(v.reshape(R, 2, -1).transpose(0, 2, 1))

    def result(self, wall: float = math.nan) -> RunResult:
        """The recorded observables so far, stacked along their time axes."""
        data: dict[str, np.ndarray] = {}
        for var, items in self.records.items():
            dims = obs.VARIABLES[var].dims
            if var == "cvv_pairs":
                data[var] = items[0]
                continue
            taxis = next(i for i, d in enumerate(dims) if d.startswith("t_"))
            data[var] = np.stack(items, axis=taxis)
        if self.scene.observe.network:
            data.update(self.network())
        bonds = self.lattice.n_bonds * len(self.realizations) * self.kernel_steps
        stats = {
            "wall_seconds": wall,
            "kernel_seconds": self.kernel_seconds,
            "steps": self.kernel_steps,
            "bond_updates_per_second": bonds / self.kernel_seconds if self.kernel_seconds > 0 else math.nan,
        }
        times = {k: np.asarray(v, dtype=np.float64) for k, v in self.record_times.items()}
        return RunResult(self.scene, self.realizations.copy(), data, times, stats)

    def network(self) -> dict[str, np.ndarray]:
        """The quenched network: bond ends, stiffness, rest length and equilibrium positions."""
        R = len(self.realizations)
        B = self.lattice.n_bonds
        kappa = np.broadcast_to(
            np.asarray(self.disorder.kappa, dtype=np.float64).reshape(R, -1)
            if isinstance(self.disorder.kappa, np.ndarray)
            else self.disorder.kappa,
            (R, B),
        )
        rest = np.broadcast_to(
            np.asarray(self.disorder.rest, dtype=np.float64).reshape(R, -1)
            if isinstance(self.disorder.rest, np.ndarray)
            else self.disorder.rest,
            (R, B),
        )
        pos0 = self.lattice.reference_positions[None].repeat(R, axis=0)
        if self.disorder.shift is not None:
            pos0 = pos0 + self.disorder.shift
        return {
            "bond_cell": self.lattice.bond_cell,
            "kappa": np.array(kappa),
            "rest_length": np.array(rest),
            "position0": pos0.reshape(R, 2, -1).transpose(0, 2, 1),
        }

    # -- check-points -----------------------------------------------------
    def save_checkpoint(self, path: str | Path) -> None:
        """Write the state, step counter and records so far to an ``.npz`` file (atomically)."""
        path = Path(path)
        arrays = {
            "u": self.u,
            "step": np.int64(self.step),
            "status": self.status,
            "scene_text": np.array(self.scene.text),
            "scene_name": np.array(self.scene.name),
        }
        for var, items in self.records.items():
            arrays[f"rec:{var}"] = np.stack(items)
        for name, ts in self.record_times.items():
            arrays[f"time:{name}"] = np.asarray(ts, dtype=np.float64)
        arrays["observed"] = np.array(sorted(self._observed), dtype=np.int64)
        for s, u in self._piv_saved.items():
            arrays[f"piv:{s}"] = u
        with atomic_write(path) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, **arrays)

    def load_checkpoint(self, path: str | Path) -> None:
        """Restore the state saved by :meth:`save_checkpoint` into this ensemble (same scene)."""
        with np.load(path) as z:
            if str(z["scene_text"]) != self.scene.text:
                raise ValueError(f"{path}: check-point belongs to a different scene")
            self.u[...] = z["u"]
            self.step = int(z["step"])
            self.status[...] = z["status"]
            self.records = defaultdict(list)
            self.record_times = defaultdict(list)
            self._observed = set(int(s) for s in z["observed"])
            self._piv_saved = {}
            for key in z.files:
                if key.startswith("piv:"):
                    self._piv_saved[int(key[4:])] = z[key]
                elif key.startswith("rec:"):
                    self.records[key[4:]] = list(z[key])
                elif key.startswith("time:"):
                    self.record_times[key[5:]] = [float(t) for t in z[key]]
