"""float32 against float64 from the same random numbers, with noise and disorder.

Both precisions draw the disorder in float64 (the float32 run stores it rounded) and use the
same float32 standard normals, so a float32 run differs from the float64 run of the same scene
only by float32 rounding. The tolerance is an a-priori bound on that rounding, derived in
:func:`_rounding_bound` from the kernel's operations (``membrane_nb/kernels/bonds.py``); it is
not fitted to the observed difference. Measured with ``pytest -s``: the largest difference is
5e-8 to 1e-7 and the bound 3e-5 to 2e-4 (the worst case counts every rounding at its largest
size and grows with the Jacobian's norm bound, not its actual contraction).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from membrane_nb.engine import Ensemble

from .conftest import tiny_scene
from .helpers import absolute, engine_normals
from .reference import bond_vectors

U32 = 2.0**-24  # float32 unit round-off: |fl(x op y) - x op y| <= U32 |x op y|

SCENE = {
    "model.N": 8,
    "model.c0": 10.0,
    "model.kappa": [0.25, 0.75],
    "model.delta": 0.025,
    "model.epsilon": 0.1,
    "model.sigma": 0.2,
    "model.xi": 3.0,
    "run.dt": 0.1,
    "run.realizations": 3,
    "run.seed": 11,
}
STEPS = 20


def _rounding_bound(sc, run: dict, steps: int, heun: bool) -> float:
    """Upper bound on max |u_float32 - u_float64| after ``steps`` steps [length].

    ``run`` holds what the float64 run met (:func:`_trajectory`): the largest |displacement|
    ``x``, |total force| ``f`` and |normal| ``z``, the bond lengths ``l_min`` .. ``l_max``,
    the rest lengths ``l0_min`` .. ``l0_max`` and the largest noise amplitude ``amp``.

    Local error of one step, per component, counting each float32 rounding at the size of
    the largest value it can apply to (unit round-off U32 each):

    * a bond vector h + u_j - u_i: 2 roundings of at most h + 2 x; its length (two
      squares, a sum, a square root) and k (l - l0) / l d (a subtraction, a product, a
      quotient, a product) add 8 more, each at most k_max (l_max + l0_max); the rounded
      kappa and rest length (from float64) 2 more. So one bond force is off by at most
      e_b = 12 U32 k_max (l_max + l0_max + h + 2 x).
    * the total force on a cell sums the drive and four bonds (4 additions of at most f):
      e_f = 4 e_b + 4 U32 f.
    * the update u + (dt/c0) f + amp z: dt/c0 and amp rounded to float32, two products,
      two sums, each at most x + (dt/c0) f + amp z: 6 U32 (that size), plus (dt/c0) e_f.
      Heun evaluates the force twice and adds one more sum and product: twice the force
      term, 9 U32 instead of 6, with every size raised to cover the predictor
      (|u* - u| <= (dt/c0) f + amp z = s per component, bond lengths change by at most
      2 sqrt(2) s, the force by at most c0 L s).

    Propagation: a difference e in the state changes the next state by at most
    (1 + dt L) e (Euler) or (1 + dt L + (dt L)^2 / 2) e <= exp(dt L) e (Heun), with L the
    infinity-norm bound of the force Jacobian over c0. A bond's Hessian k [n n^T +
    (1 - l0/l)(1 - n n^T)] has row sums at most sqrt(2) k max(1, |1 - l0/l|); a cell has four
    bonds, each counted for itself and for its partner: L = 8 sqrt(2) k_max g / c0. The
    initial displacements are rounded once (U32 x). Hence
    max error <= exp(steps dt L) (U32 x + steps r).
    """
    m, dt = sc.model, sc.run.dt
    k_max = max(m.kappa_min, m.kappa_max)
    h = m.a0 / math.sqrt(2.0)
    dt_c0 = dt / m.c0
    x, f, z, amp = run["x"], run["f"], run["z"], run["amp"]
    l_min, l_max, l0_min, l0_max = run["l_min"], run["l_max"], run["l0_min"], run["l0_max"]

    def jacobian_bound(l_min, l_max):
        g = max(1.0, abs(1.0 - l0_max / l_min), abs(1.0 - l0_min / l_max))
        return 8.0 * math.sqrt(2.0) * k_max * g / m.c0

    if heun:
        move = dt_c0 * f + amp * z
        wide = 2.0 * math.sqrt(2.0) * move
        l_min, l_max = l_min - wide, l_max + wide
        x, f = x + move, f + m.c0 * jacobian_bound(l_min, l_max) * move
    L = jacobian_bound(l_min, l_max)
    e_b = 12 * U32 * k_max * (l_max + l0_max + h + 2.0 * x)
    e_f = 4 * e_b + 4 * U32 * f
    size = x + dt_c0 * f + amp * z
    r = (9 if heun else 6) * U32 * size + (2 if heun else 1) * dt_c0 * e_f
    return math.exp(steps * dt * L) * (U32 * x + steps * r)


def _bond_lengths(ens):
    lat = ens.lattice
    return np.concatenate(
        [np.hypot(*bond_vectors(absolute(ens, r), lat.bond_cell, lat.period_y).T) for r in range(len(ens.realizations))]
    )


def _trajectory(sc):
    """Final state (float64 copy) and the extremes met along the way (see :func:`_rounding_bound`)."""
    ens = Ensemble(sc)
    rest = np.asarray(ens.disorder.rest, dtype=np.float64)
    met = {"x": 0.0, "f": 0.0, "z": 0.0, "l_min": np.inf, "l_max": 0.0}
    met.update(amp=float(ens.amp.max()), l0_min=float(rest.min()), l0_max=float(rest.max()))
    for s in range(STEPS + 1):
        lengths = _bond_lengths(ens)
        f = ens.spring_forces().astype(np.float64)
        f[:, 0] += ens.drive[None, :, None]
        met["x"] = max(met["x"], float(np.abs(ens.u).max()))
        met["f"] = max(met["f"], float(np.abs(f).max()))
        met["l_min"] = min(met["l_min"], float(lengths.min()))
        met["l_max"] = max(met["l_max"], float(lengths.max()))
        if s < STEPS:
            met["z"] = max(
                met["z"], *(float(np.abs(engine_normals(ens, r, s)).max()) for r in range(len(ens.realizations)))
            )
            ens.advance(1)
    return ens.u.astype(np.float64), met


@pytest.mark.parametrize("drive", ["ldm", "pm"])
@pytest.mark.parametrize("integrator", ["euler", "heun"])
def test_float32_follows_float64_within_the_rounding_bound(integrator, drive):
    over = {**SCENE, "model.drive": drive, "run.integrator": integrator, "run.t_end": STEPS * SCENE["run.dt"]}
    u64, met = _trajectory(tiny_scene(**over, **{"run.precision": "float64"}))
    u32, _ = _trajectory(tiny_scene(**over, **{"run.precision": "float32"}))
    bound = _rounding_bound(tiny_scene(**over), met, STEPS, integrator == "heun")
    err = float(np.abs(u32 - u64).max())
    print(f"{integrator} {drive}: max |u32 - u64| = {err:.3g}, bound {bound:.3g}")
    assert err <= bound, (err, bound)
    # the bound is tight enough to mean something: far below what the noise moved the cells
    quiet = {**over, "model.sigma": 0.0}
    u64_quiet, *_ = _trajectory(tiny_scene(**quiet, **{"run.precision": "float64"}))
    u32_quiet, *_ = _trajectory(tiny_scene(**quiet, **{"run.precision": "float32"}))
    noise64 = u64 - u64_quiet
    noise32 = u32 - u32_quiet
    assert float(np.abs(noise64).max()) > 100 * bound
    # and the float32 run has the same noise: equal to the float64 noise to twice the bound
    assert float(np.abs(noise32 - noise64).max()) <= 2 * bound


def test_float32_state_and_disorder_are_the_float64_draws_rounded():
    over = {**SCENE, "run.t_end": 1.0}
    e64 = Ensemble(tiny_scene(**over, **{"run.precision": "float64"}))
    e32 = Ensemble(tiny_scene(**over, **{"run.precision": "float32"}))
    assert e32.u.dtype == np.float32 and e32.kappa.dtype == np.float32 and e32.rest.dtype == np.float32
    np.testing.assert_array_equal(e32.u, e64.u.astype(np.float32))
    np.testing.assert_array_equal(e32.kappa, np.asarray(e64.kappa).astype(np.float32))
    np.testing.assert_array_equal(e32.rest, np.asarray(e64.rest).astype(np.float32))
    np.testing.assert_array_equal(e32.keys, e64.keys)
