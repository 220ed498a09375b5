"""Summary helpers against direct numpy/scipy computations."""

import numpy as np
import pytest
import xarray as xr
from scipy import optimize, stats

from membrane_nb.stats import fit_order_parameter, mean_sem, power_law_fit, traction_moments


def test_mean_sem(rng):
    x = rng.normal(size=(7, 5))
    da = xr.DataArray(x, dims=("realization", "row"))
    out = mean_sem(da)
    np.testing.assert_allclose(out["mean"], x.mean(0))
    np.testing.assert_allclose(out["sem"], x.std(0, ddof=1) / np.sqrt(7))


def test_traction_moments_match_scipy(rng):
    x = rng.laplace(size=(2, 4, 1, 2, 30, 2))  # (kappa, realization, t, layer, column, component)
    da = xr.DataArray(x, dims=("kappa", "realization", "t_traction", "layer", "column", "component"))
    m = traction_moments(xr.Dataset({"traction": da}))
    assert m["excess_kurtosis"].dims == ("kappa", "t_traction", "layer", "component")
    for k in range(2):
        for layer in range(2):
            for c in range(2):
                sample = x[k, :, 0, layer, :, c].ravel()
                assert m["mean"][k, 0, layer, c] == pytest.approx(sample.mean())
                assert m["std"][k, 0, layer, c] == pytest.approx(sample.std())
                assert m["excess_kurtosis"][k, 0, layer, c] == pytest.approx(stats.kurtosis(sample))


def test_power_law_fit_against_curve_fit(rng):
    t = np.linspace(5, 500, 60)
    y = 0.02 * t**0.47 * np.exp(rng.normal(scale=0.01, size=t.size))
    fit = power_law_fit(np.r_[0.0, t], np.r_[0.0, y])  # t = 0 is ignored
    (a, b), _ = optimize.curve_fit(lambda lt, la, b: la + b * lt, np.log(t), np.log(y))
    assert fit["exponent"] == pytest.approx(b, rel=1e-9) and fit["prefactor"] == pytest.approx(np.exp(a), rel=1e-9)
    s, *_ = np.linalg.lstsq(np.sqrt(t)[:, None], y, rcond=None)
    assert fit["sqrt_slope"] == pytest.approx(s[0], rel=1e-12)
    assert fit["points"] == 60


def test_fit_Phi_over_sweep_dims():
    t = np.arange(0, 101, 10.0)
    Phi = np.stack([0.01 * t**0.5, 0.003 * t**1.0])[:, None, :] * np.ones((2, 3, 1))
    ds = xr.Dataset(
        {"order_parameter": (("xi", "realization", "t_order_parameter"), Phi)},
        coords={"xi": [2.0, 5.0], "t_order_parameter": t},
    )
    f = fit_order_parameter(ds)
    np.testing.assert_allclose(f["exponent"], [0.5, 1.0], rtol=1e-12)
    np.testing.assert_allclose(f["prefactor"], [0.01, 0.003], rtol=1e-10)
