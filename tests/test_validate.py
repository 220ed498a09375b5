"""Paper-scale checks (N = 128, t = 1000): ``make test-all`` or ``pytest -m validate``.

They take minutes, so ``make test`` leaves them out; each asserts an answer derived without the
engine: the exact centre-of-mass law of the full built-in figure scenes (drift and diffusion),
and the exact discrete chain on the paper's lattice.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from membrane_nb.engine import Ensemble
from membrane_nb.scene import load_scene
from membrane_nb.theory import chain_velocity

pytestmark = pytest.mark.validate


@pytest.mark.parametrize("name", ["fig2-ldm", "fig2-pm"])
def test_paper_scale_centre_of_mass_drifts_and_diffuses_exactly(name):
    """The figure scene as shipped (N = 128, heterogeneous springs, noise, t = 1000).

    Spring forces cancel in pairs, so each realization's mean x is x0 + (total drive) t / (c0 N^2)
    plus the mean of the noise: a Gaussian of variance 2 sigma t sum(A) / (c0^2 N^4) per
    component, sum(A) = N sum_n A_n over the cells. Euler adds the noise with exactly that
    variance per step, so the law holds in discrete time as well.
    """
    sc = load_scene(name)
    m, t = sc.model, sc.run.t_end
    N, R = m.N, sc.run.realizations
    ens = Ensemble(sc)
    start = ens.positions().mean(axis=(2, 3))  # (R, 2)
    ens.advance(sc.run.step_of(t, "run.t_end"))
    moved = ens.positions().mean(axis=(2, 3)) - start
    # by hand: LDM pulls row 0 (N cells) with F0; PM pulls row n with F0 exp(-n / xi)
    if m.drive == "ldm":
        rows_force, rows_noise = 1.0, 1.0
    else:
        q = math.exp(-1.0 / m.xi)
        rows_force = rows_noise = (1.0 - q**N) / (1.0 - q)
    drift = -m.F0 * N * rows_force * t / (m.c0 * N**2)
    var = 2.0 * m.sigma * t * N * rows_noise / (m.c0**2 * N**4)
    z = np.concatenate([(moved[:, 0] - drift), moved[:, 1]]) / math.sqrt(var)
    assert stats.kstest(z, "norm").pvalue > 1e-3, z
    chi2 = float((z**2).sum())
    lo, hi = stats.chi2.ppf([1e-4, 1 - 1e-4], 2 * R)
    assert lo < chi2 < hi, (chi2, lo, hi)


@pytest.mark.parametrize("drive", ["ldm", "pm"])
def test_paper_scale_linear_regime_matches_the_exact_chain(drive):
    """N = 128, dt = 0.1 (the paper's), t = 1000: the linear limit (F0 = 1e-4, one stiffness,
    no noise, no kick) against the exact solution of the discrete chain."""
    sc = load_scene(
        f"fig2-{drive}",
        {
            "model.F0": 1e-4,
            "model.kappa": 0.5,
            "model.sigma": 0.0,
            "model.delta": 0.0,
            "run.realizations": 1,
        },
    )
    res = Ensemble(sc).run()
    n = np.arange(sc.model.N)
    force = -1e-4 * (n == 0) if drive == "ldm" else -1e-4 * np.exp(-n / sc.model.xi)
    for i, t in enumerate(res.times["row_velocity"]):
        exact = chain_velocity(sc.model.N, 0.5, sc.model.c0, force, t)
        v = res.data["row_velocity"][0, i]
        assert np.abs(v - exact).max() < 0.01 * np.abs(exact).max(), t
