"""The quenched disorder and the initial state, checked against numbers derived here.

What is pinned (docs/model.md "Disorder", the ``membrane_nb.rng`` stream table and the
``membrane_nb.model.Disorder`` docstring):

- stiffness: kappa uniform on [kappa_min, kappa_max] (KS test over bonds and realizations), and
  exactly ``kmin + (kmax - kmin) * u`` with u the KAPPA-stream uniform whose counter is the bond
  index b = (n * 2 + family) * N + m, i.e. the (N - 1, 2, N) bond layout;
- equilibrium shifts: uniform on [-epsilon, epsilon] per component, exactly
  ``epsilon * (2 u - 1)`` with u the SHIFT-stream uniform of counter 2 * cell + component;
- initial kick: uniform on [-delta, delta] per component from the INIT stream (same counters),
  and u0 = shift + kick, bit for bit;
- rest lengths: the distance between the shifted equilibrium positions of a bond's ends, with
  the ends found here by a brute-force search over cells and periodic images (not the package's
  bond table or stencil);
- the shifted equilibrium is an equilibrium: with delta = F0 = sigma = 0 the spring forces vanish
  to round-off and 50 steps leave the state unchanged; with epsilon = delta = 0, u0 is exactly 0.

The stream's uniforms are taken from ``fill_uniform`` (the generator itself is pinned by
tests/test_rng.py); every mapping, layout, position and distance is recomputed in NumPy here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from membrane_nb.kernels._jit import kernel_errstate
from membrane_nb.kernels.counter_rng import fill_uniform
from membrane_nb.model import draw_disorder
from membrane_nb.params import ModelParams
from membrane_nb.rng import Stream, stream_key

from .conftest import tiny_scene

SEED = 20240611
KS_P_MIN = 1e-3


def stream_uniforms(seed: int, stream: Stream, r: int, n: int) -> np.ndarray:
    """The first n uniforms (counters 0 .. n-1) of one stream of realization r."""
    out = np.empty(n)
    with kernel_errstate():
        fill_uniform(np.uint64(stream_key(seed, stream, r)), 0, out)
    return out


def per_cell_component(u: np.ndarray, N: int) -> np.ndarray:
    """(2, N, N) array whose [c, n, m] is u[2 * (n * N + m) + c] (rng.py: counter 2 * cell + component)."""
    out = np.empty((2, N, N))
    for n in range(N):
        for m in range(N):
            for c in range(2):
                out[c, n, m] = u[2 * (n * N + m) + c]
    return out


def positions_from_docs(N: int, a0: float) -> np.ndarray:
    """(2, N, N) perfect-lattice positions, docs/model.md: X = n h, Y = (m + (n mod 2)/2) sqrt(2) a0."""
    h = a0 / math.sqrt(2.0)
    pos = np.empty((2, N, N))
    for n in range(N):
        for m in range(N):
            pos[0, n, m] = n * h
            pos[1, n, m] = (m + (n % 2) / 2.0) * math.sqrt(2.0) * a0
    return pos


def lower_neighbours(N: int, a0: float) -> dict[tuple[int, int], list[tuple[int, float]]]:
    """Brute force: for every cell (n, m) of rows 0 .. N-2, the (column, Y-image offset) of each cell
    of row n + 1 at distance a0, over all cells and the periodic images k = -1, 0, 1 (period N sqrt(2) a0),
    sorted by the Y component of the bond vector (first the -Y neighbour, then the +Y one)."""
    pos = positions_from_docs(N, a0)
    period = N * math.sqrt(2.0) * a0
    found: dict[tuple[int, int], list[tuple[int, float]]] = {}
    for n in range(N - 1):
        for m in range(N):
            hits = []
            for mm in range(N):
                for k in (-1, 0, 1):
                    dx = pos[0, n + 1, mm] - pos[0, n, m]
                    dy = pos[1, n + 1, mm] + k * period - pos[1, n, m]
                    if abs(math.hypot(dx, dy) - a0) < 1e-9 * a0:
                        hits.append((dy, mm, k * period))
            hits.sort()
            found[(n, m)] = [(mm, off) for _, mm, off in hits]
    return found


# -- stiffness ------------------------------------------------------------------------------------


def test_kappa_is_uniform_on_its_range():
    N, kmin, kmax = 16, 0.3, 1.1
    model = ModelParams(N=N, kappa=(kmin, kmax), epsilon=0.0, delta=0.0)
    d = draw_disorder(model, SEED, range(8))
    k = np.asarray(d.kappa)
    assert k.shape == (8, N - 1, 2, N)
    assert k.min() >= kmin and k.max() < kmax
    res = stats.kstest(k.ravel(), stats.uniform(loc=kmin, scale=kmax - kmin).cdf)
    assert res.pvalue > KS_P_MIN, res


def test_kappa_is_the_affine_map_of_the_kappa_stream_in_bond_layout():
    # The counter of a bond is b = (n * 2 + family) * N + m (rng.py stream table, lattice.py module
    # docstring), and the Disorder docstring gives kappa the shape (R, N-1, 2, N): kappa[r, n, family, m]
    # is therefore the uniform of counter (n * 2 + family) * N + m. Index it out element by element.
    N, kmin, kmax = 5, 0.25, 0.75
    reals = [0, 3, 11]
    model = ModelParams(N=N, kappa=(kmin, kmax), epsilon=0.0, delta=0.0)
    d = draw_disorder(model, SEED, reals)
    for i, r in enumerate(reals):
        u = stream_uniforms(SEED, Stream.KAPPA, r, 2 * N * (N - 1))
        for n in range(N - 1):
            for fam in range(2):
                for m in range(N):
                    expected = kmin + (kmax - kmin) * u[(n * 2 + fam) * N + m]
                    assert d.kappa[i, n, fam, m] == expected, (r, n, fam, m)


def test_homogeneous_kappa_is_a_scalar():
    d = draw_disorder(ModelParams(N=4, kappa=(0.5, 0.5), epsilon=0.0, delta=0.0), SEED, [0])
    assert d.kappa == 0.5 and isinstance(d.kappa, float)


# -- shifts and kicks -----------------------------------------------------------------------------

EPS, DELTA = 0.15, 0.04


def _disorder(N: int, reals, epsilon=EPS, delta=DELTA, a0=1.0):
    return draw_disorder(ModelParams(N=N, a0=a0, epsilon=epsilon, delta=delta), SEED, list(reals))


def test_shift_and_kick_are_uniform_per_component():
    N, reals = 16, range(6)
    d = _disorder(N, reals)
    kick = d.u0 - d.shift
    for c in range(2):
        s = d.shift[:, c].ravel()
        assert np.abs(s).max() <= EPS
        res = stats.kstest(s, stats.uniform(loc=-EPS, scale=2 * EPS).cdf)
        assert res.pvalue > KS_P_MIN, ("shift", c, res)
        # the kick from the definition u0 = shift + kick; tolerance of one rounding of the sum
        kc = kick[:, c].ravel()
        assert np.abs(kc).max() <= DELTA * (1 + 1e-12) + 1e-15
        res = stats.kstest(kc, stats.uniform(loc=-DELTA, scale=2 * DELTA).cdf)
        assert res.pvalue > KS_P_MIN, ("kick", c, res)


def test_shift_kick_and_u0_follow_their_streams_exactly():
    N, reals = 6, [0, 2, 9]
    d = _disorder(N, reals)
    assert d.shift.shape == d.u0.shape == (len(reals), 2, N, N)
    for i, r in enumerate(reals):
        shift = EPS * (2.0 * per_cell_component(stream_uniforms(SEED, Stream.SHIFT, r, 2 * N * N), N) - 1.0)
        kick = DELTA * (2.0 * per_cell_component(stream_uniforms(SEED, Stream.INIT, r, 2 * N * N), N) - 1.0)
        np.testing.assert_array_equal(d.shift[i], shift)
        # u0 = shift + kick: the shifted equilibrium position plus the delta displacement
        np.testing.assert_array_equal(d.u0[i], shift + kick)


def test_zero_epsilon_and_delta_give_an_exactly_zero_start_without_shifts():
    d = _disorder(5, [0, 1], epsilon=0.0, delta=0.0)
    assert d.shift is None
    assert d.rest == 1.0
    assert d.u0.shape == (2, 2, 5, 5)
    assert not d.u0.any()
    assert np.all(np.signbit(d.u0) == 0)  # +0.0, not -0.0


def test_delta_alone_gives_the_kick_without_a_shift():
    N = 4
    d = _disorder(N, [5], epsilon=0.0)
    assert d.shift is None
    kick = DELTA * (2.0 * per_cell_component(stream_uniforms(SEED, Stream.INIT, 5, 2 * N * N), N) - 1.0)
    np.testing.assert_array_equal(d.u0[0], kick)


# -- rest lengths ---------------------------------------------------------------------------------


@pytest.mark.parametrize("N, a0", [(3, 1.0), (4, 1.0), (6, 1.7)])
def test_rest_lengths_are_distances_between_shifted_equilibrium_positions(N, a0):
    eps = 0.2 * a0
    reals = [0, 4]
    d = _disorder(N, reals, epsilon=eps, delta=0.0, a0=a0)
    rest = np.asarray(d.rest)
    assert rest.shape == (len(reals), N - 1, 2, N)
    pos = positions_from_docs(N, a0)
    nb = lower_neighbours(N, a0)
    for i, r in enumerate(reals):
        # the shift from its stream (pinned above), so the positions do not come from the code under test
        shift = eps * (2.0 * per_cell_component(stream_uniforms(SEED, Stream.SHIFT, r, 2 * N * N), N) - 1.0)
        eq = pos + shift
        for n in range(N - 1):
            for m in range(N):
                assert len(nb[(n, m)]) == 2, (n, m)
                # family 0 (bond a) is the neighbour towards -Y, family 1 (bond b) towards +Y (lattice.py)
                for fam, (mm, yoff) in enumerate(nb[(n, m)]):
                    dx = eq[0, n + 1, mm] - eq[0, n, m]
                    dy = eq[1, n + 1, mm] + yoff - eq[1, n, m]
                    assert rest[i, n, fam, m] == pytest.approx(math.hypot(dx, dy), abs=1e-12), (r, n, fam, m)
    # the disorder matters: rest lengths are not all a0
    assert np.abs(rest - a0).max() > 0.05 * a0


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_per_bond_arrays_are_c_contiguous_in_the_disorder_and_the_state(precision):
    """The kernels index a realization's bonds as one contiguous block; a layout with the
    realizations fastest (what NumPy's broadcasting gave the rest lengths once) made the epsilon
    path 1.6x (float64) to 2.6x (float32) slower for two or more realizations, with equal numbers."""
    from membrane_nb.state import init_state

    d = _disorder(6, [0, 3, 5], epsilon=0.1, delta=0.01)
    for name in ("kappa", "rest", "shift", "u0"):
        assert getattr(d, name).flags.c_contiguous, name
    scene = tiny_scene(**{"model.N": 6, "model.epsilon": 0.1, "run.realizations": 3, "run.precision": precision})
    st = init_state(scene)
    for name in ("u", "kappa", "rest"):
        arr = getattr(st, name)
        assert arr.flags.c_contiguous and arr.dtype == np.dtype(precision), name


# -- the shifted equilibrium is at rest ------------------------------------------------------------


def test_shifted_equilibrium_has_no_force_and_does_not_move():
    from membrane_nb.engine import Ensemble

    eps, kmax = 0.2, 0.75
    sc = tiny_scene(
        **{
            "model.N": 8,
            "model.epsilon": eps,
            "model.delta": 0.0,
            "model.F0": 0.0,
            "model.sigma": 0.0,
            "model.kappa": [0.25, kmax],
            "run.dt": 0.5,
            "run.realizations": 3,
        }
    )
    ens = Ensemble(sc)
    assert ens.u.dtype == np.float64
    np.testing.assert_array_equal(ens.u, ens.disorder.shift)
    u_start = ens.u.copy()
    f = ens.spring_forces()
    assert np.abs(f).max() < 1e-12 * kmax * eps
    ens.advance(50)
    assert ens.step == 50
    assert np.abs(ens.u - u_start).max() < 1e-13
