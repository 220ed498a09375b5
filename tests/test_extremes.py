"""Numerical extremes: each test asserts a number."""

import numpy as np
import pytest

from membrane_nb.dynamics import edge_velocity
from membrane_nb.engine import DivergenceError, Ensemble, InstabilityError
from membrane_nb.model import drive_profile

from .conftest import tiny_scene
from .helpers import per_bond


def _edge_ratio(ens):
    """D/S of the drift velocity of the first rows over one step (see dynamics.check_period_two)."""
    a = edge_velocity(ens.state)
    ens.advance(1)
    b = edge_velocity(ens.state)
    return ((b - a) ** 2).sum() / ((b + a) ** 2).sum()


@pytest.mark.parametrize("kappa", [[0.25, 0.75], [0.5, 0.5], [1.0, 1.0]])
def test_dt_at_the_bound_is_stable_without_period_two_oscillation(kappa):
    bound = 10.0 / (4 * kappa[1])
    sc = tiny_scene(
        **{
            "model.N": 24,
            "model.kappa": kappa,
            "model.sigma": 0.0,
            "run.dt": bound,
            "run.t_end": 400 * bound,
            "run.realizations": 2,
        }
    )
    ens = Ensemble(sc)
    ens.advance(399)
    assert _edge_ratio(ens) < 1e-3
    assert np.isfinite(ens.u).all()


def test_dt_above_the_bound_is_refused_then_detected_with_the_override():
    from membrane_nb.params import SceneError

    over = {
        "model.N": 24,
        "model.kappa": 1.0,
        "model.sigma": 0.0,
        "run.dt": 3.75,
        "run.t_end": 1500.0,
        "run.realizations": 2,
    }
    with pytest.raises(SceneError, match="exceeds the stability bound c0/\\(4 kappa_max\\) = 2.5"):
        tiny_scene(**over)
    sc = tiny_scene(**over, **{"run.allow_unstable_dt": True})
    with pytest.raises(InstabilityError, match=r"period-2 oscillation .* after step \d+, at t = "):
        Ensemble(sc).advance(400)
    # far above: the displacement runs away and is reported as a divergence
    far = tiny_scene(**{**over, "run.dt": 12.5, "run.t_end": 5000.0, "run.allow_unstable_dt": True})
    with pytest.raises(DivergenceError):
        Ensemble(far).advance(400)


@pytest.mark.parametrize("epsilon,kappa", [(0.49, 1.0), (0.45, [0.0, 1.0])])
def test_extreme_disorder_stays_finite_and_bounded(epsilon, kappa):
    sc = tiny_scene(
        **{
            "model.N": 16,
            "model.epsilon": epsilon,
            "model.kappa": kappa,
            "model.delta": 0.45,
            "run.realizations": 3,
            "run.dt": 0.1,
        }
    )
    ens = Ensemble(sc)
    rest = per_bond(ens.disorder.rest, 3, ens.lattice.n_bonds)
    assert rest.min() < 0.05  # rest lengths close to zero really occur
    f0 = ens.spring_forces()
    ens.advance(2000)
    f1 = ens.spring_forces()
    assert np.isfinite(ens.u).all() and np.isfinite(f1).all()
    # each cell has at most 4 bonds, each bond force at most kappa (|d| + l0)
    d_max = 2.0 + 2 * 0.45 + 2 * epsilon
    bound = 4 * 1.0 * (d_max + rest.max())
    assert np.abs(f0).max() < bound
    assert np.abs(f1).max() < np.abs(f0).max()  # the pre-strain relaxes


def test_xi_to_zero_is_the_leader_driven_model_bit_for_bit():
    pm = Ensemble(tiny_scene(**{"model.drive": "pm", "model.xi": 1e-3}))
    ldm = Ensemble(tiny_scene(**{"model.drive": "ldm"}))
    np.testing.assert_array_equal(drive_profile(pm.scene.model), drive_profile(ldm.scene.model))
    pm.advance(50)
    ldm.advance(50)
    np.testing.assert_array_equal(pm.u, ldm.u)


def test_very_large_xi_is_a_uniform_drive_with_exact_centre_of_mass():
    sc = tiny_scene(
        **{
            "model.drive": "pm",
            "model.xi": 1e12,
            "model.sigma": 0.0,
            "model.delta": 0.0,
            "model.kappa": 0.5,
            "run.dt": 0.1,
        }
    )
    ens = Ensemble(sc)
    ens.advance(1000)  # t = 100
    # a uniform pull on a perfect lattice: every cell moves by -F0 t / c0 and no bond stretches
    np.testing.assert_allclose(ens.u[:, 0], -1.0 * 100 / 10.0, rtol=1e-9)
    np.testing.assert_allclose(ens.u[:, 1], 0.0, atol=1e-12)


def test_no_noise_homogeneous_no_kick_gives_identical_realizations():
    sc = tiny_scene(**{"model.sigma": 0.0, "model.kappa": 0.5, "model.delta": 0.0, "run.realizations": 4})
    ens = Ensemble(sc)
    ens.advance(100)
    for r in range(1, 4):
        np.testing.assert_array_equal(ens.u[r], ens.u[0])
    again = Ensemble(sc)
    again.advance(100)
    np.testing.assert_array_equal(again.u, ens.u)


def test_smallest_lattice_and_zero_duration():
    import membrane_nb

    ds = membrane_nb.run(
        {
            "model": {"N": 2},
            "run": {"t_end": 5.0, "dt": 0.1, "realizations": 2},
            "observe": {
                "order_parameter": {"every": 1.0},
                "row_velocity": {"times": [5.0]},
                "traction": {"layers": [0, 1], "times": [5.0]},
            },
        }
    )
    assert np.isfinite(ds["row_order_parameter"]).all() and np.isfinite(ds["traction"]).all()
    # spring forces cancel: the mean drift velocity is the total drive over c0 N^2 = -1 * 2 / (10 * 4)
    np.testing.assert_allclose(ds["row_velocity"].mean("row"), -0.05, rtol=1e-12)
    zero = membrane_nb.run(
        {
            "model": {"N": 8},
            "run": {"t_end": 0.0, "dt": 0.1, "realizations": 1},
            "observe": {"row_velocity": {"times": [0.0]}},
        }
    )
    assert zero.sizes["t_row_velocity"] == 1 and zero["row_velocity"].values[0, 0, 0] == pytest.approx(
        -1.0 / 10.0, rel=0.05
    )


def test_long_run_float32_drift_is_within_the_documented_bound():
    over = {
        "model.N": 8,
        "model.sigma": 0.0,
        "model.delta": 0.0,
        "model.kappa": 0.5,
        "run.dt": 1.0,
        "run.t_end": 1e5,
        "run.realizations": 1,
    }
    runs = {}
    for p in ("float64", "float32"):
        ens = Ensemble(tiny_scene(**over, **{"run.precision": p}))
        ens.advance(100_000)
        runs[p] = ens.u.astype(np.float64)
    com64 = runs["float64"][:, 0].mean()
    com32 = runs["float32"][:, 0].mean()
    expected = -1.0 / (10.0 * 8) * 1e5  # free lattice: sum(F) / (c0 N) per unit time, per cell mean
    assert com64 == pytest.approx(expected, rel=1e-3)
    # docs/model.md: float32 positions drift by at most 1e-3 of the distance travelled over 1e5 t0
    assert abs(com32 - com64) <= 1e-3 * abs(com64)
