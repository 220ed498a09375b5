"""``run.dt: auto``: choose the time step and integrator from a measured error estimate.

The scene's deterministic dynamics (sigma set to 0, two realizations) are run for a short pilot
time at a ladder of time steps dt_k = G / (n0 2^k), where G is the largest step that divides
``t_end``, every observation time and the PIV interval, and n0 makes dt_0 the largest such step
within the stability bound c0 / (4 kappa_max). Step doubling gives the error of each step for
each integrator of order p (Euler 1, Heun 2):

    err(dt) = ||V(dt) - V(dt/2)|| / ||V(dt/2)|| / (2^p - 1),

with V the drift velocity field at the end of the pilot, the quantity every velocity observable is
built from. The cheapest (integrator, dt) with err <= ``run.tolerance`` wins (a Heun step costs
``HEUN_COST`` Euler steps). The choice and its estimate are recorded in the dataset attributes.
The pilot measures the time-discretisation error only, not the statistical error of the noise.
"""

from __future__ import annotations

import copy
import math
from fractions import Fraction

import numpy as np

from .engine import Ensemble
from .params import SceneError

HEUN_COST = 2.5  # measured: docs/performance.md
PILOT_TIME = 50.0  # [t0]; the fastest transients (relaxation of the initial kicks) are inside it
MAX_HALVINGS = 10


def _times(raw: dict) -> list[float]:
    run = raw.get("run", {})
    obs = raw.get("observe", {}) or {}
    out = [float(run.get("t_end", 1000.0))]
    for spec in obs.values():
        if isinstance(spec, dict):
            out += [float(t) for t in spec.get("times", [])]
            if "every" in spec:
                out.append(float(spec["every"]))
    if obs.get("velocity") == "piv":
        out.append(float(obs.get("piv_interval", 1.0)))
    return [t for t in out if t > 0]


def _grid(times: list[float]) -> Fraction:
    fr = [Fraction(t).limit_denominator(10**6) for t in times]
    g = fr[0]
    for f in fr[1:]:
        g = Fraction(math.gcd(g.numerator * f.denominator, f.numerator * g.denominator), g.denominator * f.denominator)
    return g


def choose(raw: dict, build) -> tuple[dict, str]:
    """Resolve ``run.dt: auto`` in a raw scene.

    Parameters
    ----------
    raw : dict
        Scene mapping with ``run.dt == "auto"``.
    build : callable
        ``build(raw, name) -> Scene`` (the scene module's builder).

    Returns
    -------
    (raw with a number for run.dt and the chosen run.integrator, one-line note of the choice)
    """
    raw = copy.deepcopy(raw)
    run = raw.setdefault("run", {})
    tol = float(run.pop("tolerance", 1e-2))
    if not tol > 0:
        raise SceneError(f"run.tolerance: must be a number > 0, got {tol!r}")
    times = _times(raw)
    G = _grid(times) if times else Fraction(1, 10)
    trial = copy.deepcopy(raw)
    trial["run"]["dt"] = float(G) / 2**20
    bound = build(trial, "trial").model.dt_bound
    n0 = max(1, math.ceil(float(G) / bound - 1e-9)) if math.isfinite(bound) else 1
    t_end = float(run.get("t_end", 1000.0))
    pilot_t = min(t_end, float(G) * math.ceil(PILOT_TIME / float(G))) if t_end > 0 else 0.0
    if pilot_t == 0:
        run["dt"] = float(G / n0)
        return raw, f"dt = {run['dt']:g} (t_end = 0: no pilot)"
    cache: dict[tuple[str, int], np.ndarray] = {}

    def velocity(integrator: str, n: int) -> np.ndarray:
        key = (integrator, n)
        if key not in cache:
            p = copy.deepcopy(raw)
            p["model"] = {**p.get("model", {}), "sigma": 0.0}
            p["run"] = {
                **p["run"],
                "dt": float(G / n),
                "t_end": pilot_t,
                "integrator": integrator,
                "realizations": min(2, int(p["run"].get("realizations", 8))),
            }
            p["observe"] = {}
            ens = Ensemble(build(p, "pilot"))
            ens.advance(ens.scene.run.n_steps)
            cache[key] = ens.drift_velocity()
        return cache[key]

    best = None
    notes = []
    for integrator, order, cost in (("euler", 1, 1.0), ("heun", 2, HEUN_COST)):
        for k in range(MAX_HALVINGS):
            n = n0 * 2**k
            coarse, fine = velocity(integrator, n), velocity(integrator, 2 * n)
            err = float(np.linalg.norm(coarse - fine) / max(np.linalg.norm(fine), 1e-300) / (2**order - 1))
            if err <= tol:
                dt = float(G / n)
                work = cost * t_end / dt
                notes.append(f"{integrator} dt = {dt:g} (estimated error {err:.2g})")
                if best is None or work < best[0]:
                    best = (work, integrator, dt, err)
                break
    if best is None:
        raise SceneError(
            f"run.tolerance: {tol:g} is not reached by either integrator with dt down to "
            f"{float(G / (n0 * 2 ** (MAX_HALVINGS - 1))):g}; give run.dt explicitly"
        )
    _, integrator, dt, err = best
    run["dt"] = dt
    run["integrator"] = integrator
    note = (
        f"run.dt auto: chose {integrator} with dt = {dt:g} for tolerance {tol:g} (estimated relative error "
        f"{err:.2g} of the drift velocity after a noise-free pilot of t = {pilot_t:g}; candidates: "
        f"{'; '.join(notes)})"
    )
    return raw, note
