"""Dynamics against independent references: NumPy stepping, the exact chain, scipy, noise statistics."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.special import erf, erfc

from membrane_nb.engine import Ensemble
from membrane_nb.lattice import Lattice
from membrane_nb.model import drive_profile

from .conftest import tiny_scene
from .helpers import absolute, cells, engine_normals, per_bond
from .reference import chain_velocity, drive_and_weight, euler, heun, spring_forces


@pytest.mark.parametrize("integrator", ["euler", "heun"])
@pytest.mark.parametrize("drive", ["ldm", "pm"])
def test_kernel_matches_numpy_reference_with_noise(integrator, drive):
    sc = tiny_scene(
        **{
            "model.N": 6,
            "model.drive": drive,
            "model.xi": 2.0,
            "model.epsilon": 0.2,
            "model.delta": 0.1,
            "model.sigma": 0.3,
            "run.dt": 0.2,
            "run.t_end": 60.0,
            "run.integrator": integrator,
            "run.realizations": 2,
        }
    )
    ens = Ensemble(sc)
    m = sc.model
    lat = ens.lattice
    R, B = 2, lat.n_bonds
    k = per_bond(ens.disorder.kappa, R, B)
    l0 = per_bond(ens.disorder.rest, R, B)
    fdrive, A = drive_and_weight(m.N, m.drive, m.F0, m.xi)
    step = euler if integrator == "euler" else heun
    pos = [absolute(ens, r) for r in range(R)]
    nsteps = 300
    for s in range(nsteps):
        for r in range(R):
            pos[r] = step(
                pos[r],
                lat.bond_cell,
                k[r],
                l0[r],
                lat.period_y,
                fdrive,
                A,
                m.sigma,
                m.c0,
                sc.run.dt,
                engine_normals(ens, r, s),
            )
    ens.advance(nsteps)
    for r in range(R):
        moved = np.abs(pos[r] - absolute(Ensemble(sc), r)).max()
        assert moved > 0.05
        np.testing.assert_allclose(absolute(ens, r), pos[r], atol=1e-12, rtol=0)


@pytest.mark.parametrize("drive,far_edge", [("ldm", "free"), ("pm", "free")])
def test_centre_of_mass_moves_at_total_force_over_c0_cells(drive, far_edge):
    sc = tiny_scene(
        **{
            "model.N": 10,
            "model.drive": drive,
            "model.xi": 3.0,
            "model.sigma": 0.0,
            "model.epsilon": 0.3,
            "model.delta": 0.2,
            "run.dt": 0.1,
            "run.realizations": 2,
        }
    )
    ens = Ensemble(sc)
    x0 = ens.positions()[:, 0].mean(axis=(1, 2))
    ens.advance(500)
    x1 = ens.positions()[:, 0].mean(axis=(1, 2))
    # by hand: the springs' forces cancel in pairs, so the mean x moves at (total drive) / (c0 N^2).
    # LDM: -F0 on the N cells of row 0; PM: -F0 exp(-n / xi) on every cell of row n, a geometric sum.
    # N = 10, c0 = 10, F0 = 1, xi = 3, t = 500 steps of 0.1 = 50
    q = math.exp(-1 / 3)
    total = -10.0 if drive == "ldm" else -10.0 * (1 - q**10) / (1 - q)
    expected = total / (10.0 * 100.0) * 50.0  # LDM: -0.5 exactly; PM: -1.700939...
    assert expected == -0.5 if drive == "ldm" else abs(expected + 1.700939) < 1e-6
    np.testing.assert_allclose(x1 - x0, expected, rtol=1e-10)


def _chain_scene(drive, N, t_end, dt):
    return tiny_scene(
        **{
            "model.N": N,
            "model.drive": drive,
            "model.xi": 5.0,
            "model.F0": 1e-4,
            "model.kappa": 0.5,
            "model.sigma": 0.0,
            "model.delta": 0.0,
            "run.dt": dt,
            "run.t_end": t_end,
            "run.realizations": 1,
            "observe.row_velocity.times": [100.0, t_end],
        }
    )


@pytest.mark.parametrize("drive", ["ldm", "pm"])
def test_linear_regime_matches_exact_discrete_chain(drive):
    N, t_end = 48, 400.0
    sc = _chain_scene(drive, N, t_end, 0.05)
    res = Ensemble(sc).run()
    force = drive_profile(sc.model)
    for i, t in enumerate(res.times["row_velocity"]):
        v = res.data["row_velocity"][0, i]
        exact = chain_velocity(N, 0.5, sc.model.c0, force, t)
        err = np.abs(v - exact).max() / np.abs(exact).max()
        assert err < 0.01, (t, err)


def _continuum(drive, x, t, F0, c0, k0, xi, N):
    """Eqs. 3 and 4 for the infinite sheet. No v_CM is added: while the front is far from the far
    edge the finite lattice moves like the infinite one (v_CM = F0/(c0 N) is reached only once the
    whole lattice moves, t >> c0 N^2 / kappa0)."""
    if drive == "ldm":
        return -F0 / np.sqrt(c0 * np.pi * k0) * np.exp(-c0 * x**2 / (4 * k0 * t)) / np.sqrt(t)
    # row n carries -F0 exp(-n/xi) = -F0' exp(-(n + 1/2)/xi) with F0' = F0 exp(1/(2 xi))
    F0p = F0 * np.exp(0.5 / xi)
    xt, tau = x / xi, k0 * t / (c0 * xi**2)
    v = (
        -(F0p / (2 * c0))
        * np.exp(tau - xt)
        * (1 + erf((xt - 2 * tau) / (2 * np.sqrt(tau))) + np.exp(2 * xt) * erfc((xt + 2 * tau) / (2 * np.sqrt(tau))))
    )
    return v


@pytest.mark.parametrize("drive", ["ldm", "pm"])
def test_linear_regime_matches_continuum_formula_with_half_row_mirror(drive):
    N, t_end = 96, 400.0
    sc = _chain_scene(drive, N, t_end, 0.05)
    res = Ensemble(sc).run()
    x = np.arange(N) + 0.5
    for i, t in enumerate(res.times["row_velocity"]):
        v = res.data["row_velocity"][0, i]
        cont = _continuum(drive, x, t, 1e-4, sc.model.c0, 0.5, 5.0, N)
        big = np.abs(cont) > 0.1 * np.abs(cont).max()
        err = (np.abs(v - cont)[big] / np.abs(cont)[big]).max()
        assert err < 0.03, (t, err)


@pytest.mark.parametrize("drive", ["ldm", "pm"])
def test_noise_variance_of_one_step_from_rest(drive):
    N, R = 16, 64
    sc_overrides = {
        "model.N": N,
        "model.drive": drive,
        "model.xi": 4.0,
        "model.F0": 0.0,
        "model.sigma": 0.3,
        "model.delta": 0.0,
        "run.dt": 0.2,
        "run.realizations": R,
    }
    sc = tiny_scene(**sc_overrides)
    ens = Ensemble(sc)
    ens.advance(1)
    u = ens.u  # (R, 2, N, N): displacement after one step from the perfect lattice at rest
    A = np.exp(-np.arange(N) / 4.0) if drive == "pm" else (np.arange(N) == 0).astype(float)
    expected = 2 * 0.3 * A * 0.2 / 10.0**2
    var = (u**2).mean(axis=(0, 1, 3))  # per row, both components pooled
    samples = R * 2 * N
    quiet = Ensemble(tiny_scene(**{**dict(sc_overrides), "model.sigma": 0.0}))
    quiet.advance(1)  # the same step without noise: rows with A_n = 0 must agree bit for bit
    for n in range(N):
        if expected[n] == 0:
            np.testing.assert_array_equal(u[:, :, n], quiet.u[:, :, n])
        else:
            assert abs(var[n] / expected[n] - 1) < 5 * np.sqrt(2 / samples), (n, var[n], expected[n])
    assert np.abs(u.mean()) < 5 * np.sqrt(expected.max() / samples)


def _scipy_solution(sc, t_end):
    ens = Ensemble(sc)
    m = sc.model
    lat = Lattice(m.N, m.a0)
    k = per_bond(ens.disorder.kappa, 1, lat.n_bonds)[0]
    l0 = per_bond(ens.disorder.rest, 1, lat.n_bonds)[0]
    fdrive, _ = drive_and_weight(m.N, m.drive, m.F0, m.xi)

    def rhs(_, y):
        f = spring_forces(y.reshape(-1, 2), lat.bond_cell, k, l0, lat.period_y)
        f[:, 0] += fdrive
        return (f / m.c0).ravel()

    y0 = absolute(ens, 0).ravel()
    sol = solve_ivp(rhs, (0, t_end), y0, method="DOP853", rtol=1e-12, atol=1e-13)
    return sol.y[:, -1].reshape(-1, 2)


@pytest.mark.parametrize("integrator,order", [("euler", 1), ("heun", 2)])
def test_convergence_order_against_scipy(integrator, order):
    t_end = 4.0
    base = {
        "model.N": 6,
        "model.sigma": 0.0,
        "model.epsilon": 0.3,
        "model.delta": 0.2,
        "model.kappa": [0.5, 1.5],
        "model.c0": 1.0,
        "run.t_end": t_end,
        "run.realizations": 1,
        "run.integrator": integrator,
    }
    ref = _scipy_solution(tiny_scene(**base, **{"run.dt": 0.1}), t_end)
    errors = []
    for dt in (0.1, 0.05, 0.025):
        sc = tiny_scene(**base, **{"run.dt": dt})
        ens = Ensemble(sc)
        ens.advance(sc.run.n_steps)
        errors.append(np.abs(absolute(ens, 0) - ref).max())
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert errors[0] > 1e-6  # far from round-off
    np.testing.assert_allclose(ratios, 2.0**order, rtol=0.15)


@pytest.mark.parametrize("integrator", ["euler", "heun"])
def test_clamped_far_edge_matches_the_numpy_reference_with_the_row_held(integrator):
    # PM with noise on every row, disorder in stiffness and rest length: the clamped row must keep
    # its bonds (dropping them, or letting the row feel noise or force, changes row N - 2 at once)
    sc = tiny_scene(
        **{
            "model.N": 5,
            "model.drive": "pm",
            "model.xi": 2.0,
            "model.epsilon": 0.2,
            "model.delta": 0.15,
            "model.sigma": 0.3,
            "model.far_edge": "fixed",
            "run.dt": 0.2,
            "run.integrator": integrator,
            "run.realizations": 2,
        }
    )
    ens = Ensemble(sc)
    m, lat = sc.model, ens.lattice
    R, B = 2, lat.n_bonds
    k, l0 = per_bond(ens.disorder.kappa, R, B), per_bond(ens.disorder.rest, R, B)
    fdrive, A = drive_and_weight(m.N, m.drive, m.F0, m.xi)
    held = np.repeat(np.arange(m.N), m.N) == m.N - 1
    step = euler if integrator == "euler" else heun
    pos = [absolute(ens, r) for r in range(R)]
    start = [p.copy() for p in pos]
    for s in range(200):
        for r in range(R):
            args = (lat.bond_cell, k[r], l0[r], lat.period_y, fdrive, A, m.sigma, m.c0, sc.run.dt)
            pos[r] = step(pos[r], *args, engine_normals(ens, r, s), held=held)
    ens.advance(200)
    for r in range(R):
        np.testing.assert_array_equal(pos[r][held], start[r][held])
        assert np.abs(pos[r][~held] - start[r][~held]).max() > 0.05
        np.testing.assert_allclose(absolute(ens, r), pos[r], atol=1e-12, rtol=0)


def test_at_steady_state_the_clamped_row_holds_the_total_drive():
    # no noise: every mobile cell comes to rest, F_spring + F_drive = 0 there; the spring forces sum
    # to zero over all cells, so the clamped row's springs carry the whole drive: -F0 N (LDM, N = 6)
    sc = tiny_scene(
        **{
            "model.N": 6,
            "model.sigma": 0.0,
            "model.delta": 0.1,
            "model.far_edge": "fixed",
            "run.dt": 0.5,
            "run.t_end": 8000.0,
        }
    )
    ens = Ensemble(sc)
    ens.advance(16000)
    f = ens.spring_forces()  # (R, 2, N, N)
    reaction = f[:, :, -1, :].sum(axis=2)  # net spring force on the clamped row, per realization
    # = -(sum of the mobile cells' spring forces) = the mobile cells' drive: -F0 N = -6, towards the wound
    np.testing.assert_allclose(reaction[:, 0], -6.0, rtol=1e-9)
    np.testing.assert_allclose(reaction[:, 1], 0.0, atol=1e-9)
    v = ens.drift_velocity()
    assert np.abs(v).max() < 1e-10


def test_fixed_far_edge_does_not_move():
    sc = tiny_scene(**{"model.far_edge": "fixed", "model.delta": 0.1})
    ens = Ensemble(sc)
    before = ens.u[:, :, -1].copy()
    ens.advance(50)
    np.testing.assert_array_equal(ens.u[:, :, -1], before)
    assert np.abs(ens.u[:, :, 0] - Ensemble(sc).u[:, :, 0]).max() > 1e-3


def test_drift_velocity_is_force_over_c0():
    sc = tiny_scene(**{"model.delta": 0.2, "model.drive": "pm", "model.xi": 2.0})
    ens = Ensemble(sc)
    v = ens.drift_velocity()
    # the forces from the slow NumPy reference, the drive from the PM law written out here
    N, c0, xi = sc.model.N, sc.model.c0, 2.0
    drive = np.array([-math.exp(-n / xi) for n in range(N)])
    for r in range(len(ens.realizations)):
        kappa = per_bond(ens.kappa, len(ens.realizations), ens.lattice.n_bonds)[r]
        rest = per_bond(ens.rest, len(ens.realizations), ens.lattice.n_bonds)[r]
        f = spring_forces(absolute(ens, r), ens.lattice.bond_cell, kappa, rest, ens.lattice.period_y)
        f[:, 0] += np.repeat(drive, N)
        np.testing.assert_allclose(cells(v[r]), f / c0, rtol=1e-12, atol=1e-15)
    # the springs cancel in the sum: total velocity = total drive / c0
    np.testing.assert_allclose(cells(v[0]).sum(axis=0)[0], drive.sum() * N / c0, rtol=1e-12)
