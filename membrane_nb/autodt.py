"""``run.dt: auto``: choose the time step and integrator from a measured error estimate.

The scene's deterministic dynamics (sigma set to 0, two realizations) are run for a short pilot
time at a ladder of time steps dt_k = G / (n0 2^k), where G is the largest step that divides
``t_end``, every observation time and the PIV interval, and n0 makes dt_0 the largest such step
within the stability bound c0 / (4 kappa_max). Step doubling gives the error of each step for
each integrator of order p (Euler 1, Heun 2; ``Integrator.order``):

    err(dt) = ||V(dt) - V(dt/2)|| / ||V(dt/2)|| / (2^p - 1),

with V the drift velocity field at the end of the pilot, the quantity every velocity observable is
built from. The candidates are the registered integrators (:data:`membrane_nb.integrators.INTEGRATORS`,
those with ``auto`` set and, for ``run.backend: cuda``, device kernels), in registry order; the
cheapest (integrator, dt) with err <= ``run.tolerance`` wins, a step costing ``Integrator.cost``
Euler steps (Heun: ``integrators.HEUN_COST``). The choice and its estimate are recorded in the
dataset attributes.
The pilot measures the time-discretisation error only, not the statistical error of the noise.
"""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction

import numpy as np

from .dynamics import advance, drift_velocity
from .integrators import INTEGRATORS
from .params import ObserveParams, Scene, SceneError
from .state import init_state

PILOT_TIME = 50.0  # [t0]; the fastest transients (relaxation of the initial kicks) are inside it
MAX_HALVINGS = 10


def _times(scene: Scene) -> list[float]:
    """t_end, every observation time (or ``every``) and the PIV interval: what dt must divide."""
    o = scene.observe
    out = [scene.run.t_end]
    for spec in o.timed().values():
        every = getattr(spec, "every", None)
        out += [every] if every is not None else list(spec.times)
    if o.velocity == "piv":
        out.append(o.piv_interval)
    return [float(t) for t in out if t > 0]


def _grid(times: list[float]) -> Fraction:
    fr = [Fraction(t).limit_denominator(10**6) for t in times]
    g = fr[0]
    for f in fr[1:]:
        g = Fraction(math.gcd(g.numerator * f.denominator, f.numerator * g.denominator), g.denominator * f.denominator)
    return g


def _pilot_velocity(scene: Scene, integrator: str, dt: float, t: float) -> np.ndarray:
    """Drift velocity after a noise-free run of ``t`` with ``integrator`` and ``dt`` (two realizations)."""
    pilot = Scene(
        model=dataclasses.replace(scene.model, sigma=0.0),
        run=dataclasses.replace(
            scene.run, dt=dt, t_end=t, integrator=integrator, realizations=min(2, scene.run.realizations)
        ),
        observe=ObserveParams(),
        name="pilot",
    )
    state = init_state(pilot)
    advance(state, pilot.run.n_steps)
    return drift_velocity(state)


def choose(scene: Scene) -> tuple[float, str | None, str]:
    """Choose the time step and integrator of a scene with ``run.dt: auto``.

    Parameters
    ----------
    scene : Scene
        With ``run.dt == "auto"`` (``run.auto_dt``); ``run.tolerance`` is the error target.

    Returns
    -------
    dt : float
    integrator : str or None
        None when ``t_end = 0`` (no pilot: the scene's integrator stays).
    note : str
        One line saying what was chosen and why (stored in the dataset's ``dt_auto``).
    """
    run = scene.run
    tol = run.tolerance
    times = _times(scene)
    G = _grid(times) if times else Fraction(1, 10)
    bound = scene.model.dt_bound
    n0 = max(1, math.ceil(float(G) / bound - 1e-9)) if math.isfinite(bound) else 1
    t_end = run.t_end
    pilot_t = min(t_end, float(G) * math.ceil(PILOT_TIME / float(G))) if t_end > 0 else 0.0
    if pilot_t == 0:
        dt = float(G / n0)
        return dt, None, f"dt = {dt:g} (t_end = 0: no pilot)"
    cache: dict[tuple[str, int], np.ndarray] = {}

    def velocity(integrator: str, n: int) -> np.ndarray:
        if (integrator, n) not in cache:
            cache[integrator, n] = _pilot_velocity(scene, integrator, float(G / n), pilot_t)
        return cache[integrator, n]

    best = None
    notes = []
    candidates = [i for i in INTEGRATORS.values() if i.auto and (run.backend != "cuda" or i.on_device)]
    for integrator, order, cost in ((i.name, i.order, i.cost) for i in candidates):
        for k in range(MAX_HALVINGS):
            n = n0 * 2**k
            coarse, fine = velocity(integrator, n), velocity(integrator, 2 * n)
            err = float(np.linalg.norm(coarse - fine) / max(float(np.linalg.norm(fine)), 1e-300) / (2**order - 1))
            if err <= tol:
                dt = float(G / n)
                work = cost * t_end / dt
                notes.append(f"{integrator} dt = {dt:g} (estimated error {err:.2g})")
                if best is None or work < best[0]:
                    best = (work, integrator, dt, err)
                break
    if best is None:
        raise SceneError(
            f"run.tolerance: {tol:g} is not reached by any integrator with dt down to "
            f"{float(G / (n0 * 2 ** (MAX_HALVINGS - 1))):g}; give run.dt explicitly"
        )
    _, integrator, dt, err = best
    note = (
        f"run.dt auto: chose {integrator} with dt = {dt:g} for tolerance {tol:g} (estimated relative error "
        f"{err:.2g} of the drift velocity after a noise-free pilot of t = {pilot_t:g}; candidates: "
        f"{'; '.join(notes)})"
    )
    return dt, integrator, note
