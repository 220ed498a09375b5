"""The integrator registry: each time-stepping scheme's kernels, buffers, order and cost, declared once.

``run.integrator`` names an entry of :data:`INTEGRATORS`. Everything that depends on the scheme
reads it from here: :mod:`membrane_nb.params` (the allowed values, and the refusal of
``run.backend: cuda`` for a scheme without device kernels), :mod:`membrane_nb.dynamics` (the CPU
kernel it runs), :mod:`membrane_nb.memory` (the per-thread scratch), :mod:`membrane_nb.cuda.backend`
(the displacement buffers it allocates and the launches of one step) and
:mod:`membrane_nb.autodt` (order and cost of the candidates). A new scheme is one entry here (or
one :func:`register` call from outside the package), its CPU kernel (``kernels/step.py``) and,
for the GPU, its device kernels (``cuda/kernels.py``).

This module imports nothing of the package and no numba: kernels are named as
``"module:attribute"`` and imported on first use, so ``import membrane_nb`` compiles nothing.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

# one device step: (displacement buffers, index of the one holding u, global step) ->
# (index of the buffer holding the new u, the launches: (kernel name, arguments) in order)
DeviceStep = Callable[[Any, int, int], tuple[int, tuple[tuple[str, tuple], ...]]]


@dataclass(frozen=True)
class Integrator:
    """One time-stepping scheme.

    Attributes
    ----------
    name : str
        The value of ``run.integrator``.
    order : int
        Order p of the deterministic step error: ``run.dt: auto`` divides a step-doubling
        difference by 2^p - 1.
    cost : float
        Cost of one step in Euler steps (``run.dt: auto`` weighs the candidates by it).
    cpu_kernel : str or callable
        The CPU driver, with the signature and semantics of
        ``membrane_nb.kernels.step.advance_euler`` (``u, kappa, rest, drive, amp, n_noise,
        n_mobile, keys, step0, nsteps, dt_c0, h, tiny, limit, status, r0, r1``: advance
        realizations r0 .. r1 - 1 by ``nsteps`` steps in place, set ``status``); either the
        callable or ``"module:attribute"``, imported when first run.
    scratch : int
        State-sized (2, N, N) lattices the CPU kernel allocates per thread, beyond its row
        buffers (``membrane_nb.memory.estimate`` counts them).
    doc : str
        A few words for docs/scenes.md ("Euler-Maruyama").
    device_kernels : tuple of str
        Names of the kernels in the set of ``membrane_nb.cuda.kernels.kernels`` that a step
        launches; empty when the scheme runs on the CPU only (``run.backend: cuda`` is then
        refused with a one-line SceneError).
    device_step : callable or None
        ``device_step(c, kappa, rest, common, status)`` with the run's
        ``Constants`` ``c`` (``membrane_nb.state``), the block's device bond arrays (or
        scalars), ``common = (drive, amp, n_noise, n_mobile, keys)`` and the status array gives
        a ``DeviceStep`` for one block; None without device kernels.
    device_buffers : int
        Displacement buffers per realization on the device (u and the new u, and any
        intermediate state); the buffer indices a step returns rotate through them.
    auto : bool
        Whether ``run.dt: auto`` considers it.
    """

    name: str
    order: int
    cost: float
    cpu_kernel: str | Callable[..., Any]
    scratch: int
    doc: str
    device_kernels: tuple[str, ...] = ()
    device_step: Callable[..., DeviceStep] | None = None
    device_buffers: int = 2
    auto: bool = True

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise ValueError(f"integrator name {self.name!r} is not an identifier")
        if not (isinstance(self.order, int) and self.order >= 1):
            raise ValueError(f"integrator {self.name}: order must be an integer >= 1, got {self.order!r}")
        if not self.cost > 0:
            raise ValueError(f"integrator {self.name}: cost must be > 0, got {self.cost!r}")
        if not (isinstance(self.scratch, int) and self.scratch >= 0):
            raise ValueError(f"integrator {self.name}: scratch must be an integer >= 0, got {self.scratch!r}")
        if bool(self.device_kernels) != (self.device_step is not None):
            raise ValueError(f"integrator {self.name}: device_kernels and device_step go together")
        if self.device_buffers < 2:
            raise ValueError(f"integrator {self.name}: device_buffers must be >= 2 (u and the new u)")

    @property
    def on_device(self) -> bool:
        """Whether the CUDA backend can run it."""
        return self.device_step is not None

    def kernel(self) -> Callable[..., Any]:
        """The CPU driver (imported the first time when named by a string)."""
        k = self.cpu_kernel
        if isinstance(k, str):
            module, _, attr = k.partition(":")
            return getattr(importlib.import_module(module), attr)
        return k


def register(integrator: Integrator) -> Integrator:
    """Add an integrator to the registry: the one step that adding one takes (beside its kernels).

    ``run.integrator`` accepts it from then on; the engine, the memory estimate, the CUDA
    backend and ``run.dt: auto`` read it from the registry. Returns ``integrator``.
    """
    if integrator.name in INTEGRATORS:
        raise ValueError(f"integrator {integrator.name} is already registered")
    INTEGRATORS[integrator.name] = integrator
    return integrator


def unregister(name: str) -> None:
    """Remove a registered integrator (for tests that register one of their own)."""
    del INTEGRATORS[name]


def on_device() -> list[str]:
    """Names of the registered integrators that the CUDA backend can run."""
    return [i.name for i in INTEGRATORS.values() if i.on_device]


def _euler_on_device(c, kap, rest, common, status) -> DeviceStep:
    """One launch per step, u -> the other of two buffers."""

    def step(u, cur: int, s: int):
        nxt = 1 - cur
        return nxt, (("euler", (u[cur], u[nxt], kap, rest, *common, s, c.dt_c0, c.h, c.tiny, c.limit, status)),)

    return step


def _heun_on_device(c, kap, rest, common, status) -> DeviceStep:
    """Predictor and corrector launches per step; u, u* and the new u rotate through three buffers."""
    half = c.dt_c0 / (c.dt_c0 + c.dt_c0) * c.dt_c0  # as the CPU's advance_heun computes it

    def step(u, cur: int, s: int):
        star, nxt = (cur + 1) % 3, (cur + 2) % 3
        pred = (u[cur], u[star], kap, rest, *common, s, c.dt_c0, c.h, c.tiny, status)
        corr = (u[cur], u[star], u[nxt], kap, rest, *common, s, half, c.h, c.tiny, c.limit, status)
        return nxt, (("heun_predict", pred), ("heun_correct", corr))

    return step


# a Heun step costs this many Euler steps (measured: docs/performance.md)
HEUN_COST = 2.5

INTEGRATORS: dict[str, Integrator] = {
    i.name: i
    for i in (
        Integrator(
            "euler",
            order=1,
            cost=1.0,
            cpu_kernel="membrane_nb.kernels.step:advance_euler",
            scratch=0,
            doc="Euler-Maruyama",
            device_kernels=("euler",),
            device_step=_euler_on_device,
            device_buffers=2,
        ),
        Integrator(
            "heun",
            order=2,
            cost=HEUN_COST,
            cpu_kernel="membrane_nb.kernels.step:advance_heun",
            # u*, F(u) and W are allocated; the estimate counts one lattice more, as it always has
            scratch=4,
            doc="stochastic Heun",
            device_kernels=("heun_predict", "heun_correct"),
            device_step=_heun_on_device,
            device_buffers=3,
        ),
    )
}
