import math

import numpy as np
import pytest

from membrane_nb.lattice import Lattice

from .reference import bond_vectors, brute_force_bonds, reference_positions


@pytest.mark.parametrize("N", [2, 3, 4, 7, 8])
def test_bond_table_matches_brute_force_neighbour_search(N):
    lat = Lattice(N)
    assert lat.n_bonds == 2 * N * (N - 1)
    got = {tuple(sorted(b)) for b in lat.bond_cell.tolist()}
    assert len(got) == lat.n_bonds  # also at N = 2: cell (0, m) reaches columns m - 1 and m, two cells
    assert got == brute_force_bonds(N)


def test_coordination_and_rest_lengths():
    N = 6
    lat = Lattice(N, a0=1.7)
    deg = np.bincount(lat.bond_cell.ravel(), minlength=N * N).reshape(N, N)
    assert (deg[1:-1] == 4).all()
    assert (deg[0] == 2).all() and (deg[-1] == 2).all()
    pos = reference_positions(N, 1.7)
    d = bond_vectors(pos, lat.bond_cell, lat.period_y)
    np.testing.assert_allclose(np.hypot(d[:, 0], d[:, 1]), 1.7, rtol=1e-14)
    # the stencil vectors are the minimum-image bond vectors, seam bonds included
    np.testing.assert_allclose(d, lat.bond_stencil, atol=1e-12)


def test_seam_bonds_cross_the_periodic_boundary():
    N = 6
    lat = Lattice(N)
    i, j = lat.bond_cell.T
    mi, mj = i % N, j % N
    seam = np.abs(mi - mj) > 1
    # one seam bond per row pair: even rows from column 0, odd rows from column N-1
    assert seam.sum() == N - 1
    rows = i[seam] // N
    assert (mi[seam][rows % 2 == 0] == 0).all() and (mj[seam][rows % 2 == 0] == N - 1).all()
    assert (mi[seam][rows % 2 == 1] == N - 1).all() and (mj[seam][rows % 2 == 1] == 0).all()
    pos = lat.reference_positions.reshape(2, -1).T
    d = bond_vectors(pos, lat.bond_cell[seam], lat.period_y)
    np.testing.assert_allclose(np.hypot(*d.T), 1.0, rtol=1e-14)


def test_reference_positions_follow_model_md():
    lat = Lattice(4, a0=2.0)
    X, Y = lat.reference_positions
    assert X[3, 0] == pytest.approx(3 * 2.0 / math.sqrt(2))
    assert Y[1, 2] == pytest.approx((2 + 0.5) * math.sqrt(2) * 2.0)
    assert lat.period_y == pytest.approx(4 * math.sqrt(2) * 2.0)


def test_n2_bond_table_matches_brute_force_with_multiplicity():
    # With N = 2 the period along Y is 2 sqrt(2) a0 = 4 h, so the in-row spacing 2 h is exactly half a
    # period: a minimum-image search is ambiguous for in-row pairs (a tie at +-2 h; harmless, they are at
    # sqrt(2) a0, not a0), and a set of cell pairs could hide a pair that is joined twice (through two
    # periodic images). So enumerate every pair of cells and every image k = -1, 0, 1 and count each
    # (pair, bond vector) at distance a0, then compare the multiset with the bond table and its stencil.
    # Result: the four pairs between rows 0 and 1 are each joined exactly once (cell (0, m) reaches
    # column m - 1 mod 2 towards -Y and column m towards +Y, two different cells), so multiplicity is 1
    # and there is no double bond; the comment on N = 2 in the test above does not hold.
    N, a0 = 2, 1.0
    h = a0 / math.sqrt(2)
    period = N * math.sqrt(2) * a0
    pos = reference_positions(N, a0)
    found = []
    for i in range(N * N):
        for j in range(N * N):
            for k in (-1, 0, 1):
                d = pos[j] + np.array([0.0, k * period]) - pos[i]
                if d[0] > 0 and abs(math.hypot(*d) - a0) < 1e-9:  # j in the row below i (larger X)
                    found.append((i, j, round(d[1] / h)))
    lat = Lattice(N, a0)
    assert lat.n_bonds == 4
    table = [(i, j, round(s[1] / h)) for (i, j), s in zip(lat.bond_cell.tolist(), lat.bond_stencil, strict=True)]
    assert sorted(table) == sorted(found)
    assert len(found) == 4 and len({(i, j) for i, j, _ in found}) == 4  # multiplicity 1 for every pair
    np.testing.assert_allclose(lat.bond_stencil[:, 0], h, rtol=1e-15)
