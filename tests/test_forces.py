"""Spring forces: kernel against a NumPy reference, minus the energy gradient, and force balance."""

import numpy as np
import pytest

from membrane_nb.engine import Ensemble

from .conftest import tiny_scene
from .helpers import absolute, cells, per_bond
from .reference import spring_energy, spring_forces


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("kappa,epsilon", [([0.25, 0.75], 0.0), (1.0, 0.3), ([0.0, 1.0], 0.45)])
def test_kernel_forces_match_reference(precision, kappa, epsilon):
    sc = tiny_scene(
        **{
            "model.N": 7,
            "model.kappa": kappa,
            "model.epsilon": epsilon,
            "model.delta": 0.3,
            "run.precision": precision,
            "run.realizations": 3,
        }
    )
    ens = Ensemble(sc)
    R, B = 3, ens.lattice.n_bonds
    k = per_bond(ens.disorder.kappa, R, B)
    l0 = per_bond(ens.disorder.rest, R, B)
    f = ens.spring_forces()
    tol = 1e-12 if precision == "float64" else 2e-5
    for r in range(R):
        ref = spring_forces(absolute(ens, r), ens.lattice.bond_cell, k[r], l0[r], ens.lattice.period_y)
        np.testing.assert_allclose(cells(f[r]), ref, atol=tol, rtol=0)


def test_force_is_minus_energy_gradient(rng):
    sc = tiny_scene(**{"model.N": 6, "model.epsilon": 0.3, "model.delta": 0.3, "run.realizations": 1})
    ens = Ensemble(sc)
    B = ens.lattice.n_bonds
    k = per_bond(ens.disorder.kappa, 1, B)[0]
    l0 = per_bond(ens.disorder.rest, 1, B)[0]
    pos = absolute(ens, 0)
    f = cells(ens.spring_forces()[0])
    h = 1e-6
    grad = np.zeros_like(pos)
    for c in range(pos.shape[0]):
        for a in range(2):
            p, q = pos.copy(), pos.copy()
            p[c, a] += h
            q[c, a] -= h
            grad[c, a] = (
                spring_energy(p, ens.lattice.bond_cell, k, l0, ens.lattice.period_y)
                - spring_energy(q, ens.lattice.bond_cell, k, l0, ens.lattice.period_y)
            ) / (2 * h)
    np.testing.assert_allclose(f, -grad, atol=1e-8)
    assert np.abs(f).max() > 1e-2  # the configuration is really strained


def test_spring_forces_sum_to_zero():
    sc = tiny_scene(**{"model.N": 9, "model.epsilon": 0.45, "model.delta": 0.45, "run.realizations": 4})
    f = Ensemble(sc).spring_forces()
    total = f.sum(axis=(2, 3))
    assert np.abs(f).max() > 0.01
    np.testing.assert_allclose(total, 0.0, atol=1e-12)


def test_coincident_cells_give_finite_bounded_force():
    sc = tiny_scene(**{"model.N": 4, "model.delta": 0.0, "run.realizations": 1})
    ens = Ensemble(sc)
    h = ens.lattice.h
    # put cell (1, 0) exactly onto its bond-a partner (2, 0): a zero-length bond
    ens.u[0, 0, 1, 0] += h
    ens.u[0, 1, 1, 0] -= h
    f = ens.spring_forces()
    assert np.isfinite(f).all()
    kmax = 0.75
    assert np.abs(f).max() <= 4 * kmax * 2.0  # each of at most 4 bonds gives at most kappa (|d| + l0)
