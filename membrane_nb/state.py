"""The state of R realizations and the constants of their run.

A :class:`State` is what the kernels advance: the displacements ``u`` from the perfect lattice,
the step counter, a status per realization, the quenched per-bond arrays and the noise keys, in
the scene's precision. :func:`init_state` builds it from a scene (drawing the disorder unless
one is given); :mod:`membrane_nb.dynamics` advances it; observers only read it. The layout
follows JAX-MD's ``init_fn`` / ``step_fn`` over a state dataclass (``jax_md/simulate.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from . import memory
from .lattice import Lattice
from .model import Disorder, draw_disorder, drive_profile, noise_amplitude, runaway_limit
from .params import Scene
from .rng import Stream, stream_keys


class Constants(NamedTuple):
    """What every kernel call of a run shares, in the state's dtype where it is a float.

    Attributes
    ----------
    drive : (N,) array [f0]
        Mean active force along x per row.
    amp : (N,) array [a0]
        Noise displacement per step per row, sqrt(2 sigma A_n dt) / c0.
    n_noise : int
        Rows 0 .. n_noise - 1 draw noise.
    n_mobile : int
        Rows 0 .. n_mobile - 1 move (N - 1 with a fixed far edge).
    dt_c0 : scalar [a0/f0]
        dt / c0.
    h : scalar [a0]
        a0 / sqrt(2), the half-diagonal of the lattice.
    tiny : scalar [a0^2]
        Floor of a squared bond length (coincident cells give a zero force).
    limit : scalar [a0]
        Largest allowed |displacement| before a run counts as diverged.
    """

    drive: np.ndarray
    amp: np.ndarray
    n_noise: int
    n_mobile: int
    dt_c0: np.floating
    h: np.floating
    tiny: np.floating
    limit: np.floating


@dataclass
class State:
    """R realizations of one scene at one step.

    Attributes
    ----------
    scene : Scene
    lattice : Lattice
    realizations : (R,) int64
        Global realization indices (they key the random streams).
    disorder : Disorder
        The float64 draws: stiffness, rest lengths, shifts, initial displacements.
    u : (R, 2, N, N) float32 or float64 [a0]
        Displacements from the perfect lattice, updated in place.
    kappa, rest : (R, N - 1, 2, N) array or scalar, u's dtype
        Per-bond stiffness [f0/a0] and rest length [a0], or one value for all bonds.
    keys : (R,) uint64
        Noise stream key per realization (zeros when nothing is noisy).
    step : int
        Steps done; also the noise counter of the next step.
    status : (R,) int64
        -1 while a realization is running, else the step at which it diverged.
    const : Constants
    drive, amp : (N,) float64
        The drive [f0] and noise amplitude [a0] in float64 (for velocities and tests).
    device : membrane_nb.cuda.backend.DeviceState or None
        The copy on a CUDA device that the kernels advance (``run.backend: cuda``), else None.
        ``u`` and ``status`` are then current on the host only after
        :func:`membrane_nb.dynamics.sync`.
    """

    scene: Scene
    lattice: Lattice
    realizations: np.ndarray
    disorder: Disorder
    u: np.ndarray
    kappa: np.ndarray | np.floating
    rest: np.ndarray | np.floating
    keys: np.ndarray
    step: int
    status: np.ndarray
    const: Constants
    drive: np.ndarray
    amp: np.ndarray
    device: Any = None

    @property
    def dtype(self) -> np.dtype:
        return self.u.dtype

    @property
    def time(self) -> float:
        """t = step dt [t0]."""
        return self.step * self.scene.run.dt_value

    def positions(self) -> np.ndarray:
        """(R, 2, N, N) float64: absolute positions R = reference lattice + u [a0]."""
        return self.lattice.reference_positions[None] + self.u.astype(np.float64)


def _as(dtype: np.dtype, x):
    """``x`` in ``dtype``: a C-contiguous array (what the kernels are compiled for), or a scalar."""
    return np.asarray(x, dtype=dtype, order="C") if isinstance(x, np.ndarray) else dtype.type(x)


def init_state(scene: Scene, disorder: Disorder | None = None) -> State:
    """The state at step 0: the disorder drawn from the scene's seed (or ``disorder``).

    Refuses a scene whose estimated memory does not fit (:func:`membrane_nb.memory.check`)
    before allocating anything. A disorder passed in is never modified; one drawn here gives
    its arrays to the state without a copy where the precision allows.
    """
    memory.check(scene)
    m, r = scene.model, scene.run
    lattice = Lattice(m.N, m.a0)
    d = np.dtype(r.precision)
    realizations = np.arange(r.first_realization, r.first_realization + r.realizations)
    own = disorder is None
    if disorder is None:
        disorder = draw_disorder(m, r.seed, realizations)
    drive = drive_profile(m)
    amp, n_noise = noise_amplitude(m, r.dt_value)
    keys = stream_keys(r.seed, Stream.NOISE, realizations) if n_noise else np.zeros(len(realizations), np.uint64)
    const = Constants(
        drive=drive.astype(d),
        amp=amp.astype(d),
        n_noise=n_noise,
        n_mobile=m.N - 1 if m.far_edge == "fixed" else m.N,
        dt_c0=d.type(r.dt_value / m.c0),
        h=d.type(lattice.h),
        tiny=d.type((1e-12 if d == np.float64 else 1e-6) ** 2 * m.a0**2),
        limit=d.type(runaway_limit(m, r.t_end)),
    )
    return State(
        scene=scene,
        lattice=lattice,
        realizations=realizations,
        disorder=disorder,
        u=disorder.u0.astype(d, copy=not own),
        kappa=_as(d, disorder.kappa),
        rest=_as(d, disorder.rest),
        keys=keys,
        step=0,
        status=np.full(len(realizations), -1, dtype=np.int64),
        const=const,
        drive=drive,
        amp=amp,
    )
