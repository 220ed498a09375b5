"""Summary helpers against direct numpy/scipy computations."""

import numpy as np
import pytest
import xarray as xr
from scipy import optimize, stats

import membrane_nb
from membrane_nb.stats import (
    cell_quantity,
    cvv_zero_crossing,
    fit_order_parameter,
    mean_sem,
    power_law_fit,
    proportional_fit,
    traction_moments,
)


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


def _jackknife(values):
    """The textbook jackknife standard error of leave-one-out estimates."""
    values = np.asarray(values)
    n = values.size
    return np.sqrt((n - 1) / n * ((values - values.mean()) ** 2).sum())


def test_traction_errors_are_the_jackknife_over_realizations(rng):
    # a slow loop: every moment again with realization i left out, scipy's kurtosis, the textbook formula
    x = rng.laplace(size=(2, 5, 1, 2, 12, 2)) + 0.3  # (kappa, realization, t, layer, column, component)
    da = xr.DataArray(x, dims=("kappa", "realization", "t_traction", "layer", "column", "component"))
    m = traction_moments(xr.Dataset({"traction": da.assign_attrs(units="1", model_units="f0")}), errors=True)
    assert m["std_error"].attrs["model_units"] == "f0" and m["excess_kurtosis_error"].attrs["units"] == "1"
    for k in range(2):
        for layer in range(2):
            for c in range(2):
                sample = x[k, :, 0, layer, :, c]  # (realization, column)
                loo = [np.delete(sample, i, axis=0).ravel() for i in range(5)]
                for name, stat in (("mean", np.mean), ("std", np.std), ("excess_kurtosis", stats.kurtosis)):
                    expected = _jackknife([stat(s) for s in loo])
                    assert float(m[f"{name}_error"][k, 0, layer, c]) == pytest.approx(expected, rel=1e-9), name
                # the mean's jackknife error is the standard error of the realization means
                means = sample.mean(axis=1)
                assert float(m["mean_error"][k, 0, layer, c]) == pytest.approx(means.std(ddof=1) / np.sqrt(5))


def test_traction_errors_need_realizations_pooled(rng):
    da = xr.DataArray(
        rng.normal(size=(3, 1, 1, 4, 2)), dims=("realization", "t_traction", "layer", "column", "component")
    )
    with pytest.raises(ValueError, match="needs 'realization' in over"):
        traction_moments(xr.Dataset({"traction": da}), over=("column",), errors=True)


def test_fit_errors_are_the_jackknife_over_realizations(rng):
    t = np.arange(0, 101, 10.0)
    Phi = 0.02 * t**0.5 * np.exp(rng.normal(scale=0.05, size=(2, 6, t.size)))  # (xi, realization, t)
    ds = xr.Dataset(
        {"order_parameter": (("xi", "realization", "t_order_parameter"), Phi)},
        coords={"xi": [2.0, 5.0], "t_order_parameter": t},
    )
    f = fit_order_parameter(ds, errors=True)
    for k in range(2):
        loo = [power_law_fit(t, np.delete(Phi[k], i, axis=0).mean(axis=0)) for i in range(6)]
        for name in ("exponent", "prefactor", "sqrt_slope"):
            assert float(f[f"{name}_error"][k]) == pytest.approx(_jackknife([x[name] for x in loo]), rel=1e-9)
        assert float(f["exponent"][k]) == pytest.approx(power_law_fit(t, Phi[k].mean(axis=0))["exponent"])
    assert f["exponent_error"].attrs["long_name"] == "jackknife standard error of exponent"


def test_cvv_zero_crossing_of_straight_lines():
    # C = 1 - lag / L is a straight line: its linear interpolation crosses zero exactly at L
    lag = np.arange(8)
    L = np.array([[2.5, 3.2], [6.9, 100.0]])  # (direction, case); L = 100 never crosses within 7 lags
    c = 1 - lag / L[..., None]
    da = xr.DataArray(c, dims=("direction", "t_velocity_correlation", "lag"), coords={"lag": lag})
    z = cvv_zero_crossing(xr.Dataset({"velocity_correlation": da}))
    np.testing.assert_allclose(z.values[:, :2][0], [2.5, 3.2], rtol=1e-12)
    assert float(z[1, 0]) == pytest.approx(6.9, rel=1e-12) and np.isnan(float(z[1, 1]))


def test_proportional_fit_against_curve_fit(rng):
    x = np.linspace(0.01, 0.05, 6)
    err = rng.uniform(0.01, 0.03, size=6)
    y = 2.0 * x + 0.3 * err * rng.normal(size=6)  # scatter below the stated errors
    # errors that describe the scatter: curve_fit's absolute-sigma error
    (c,), cov = optimize.curve_fit(lambda x, c: c * x, x, y, sigma=err, absolute_sigma=True)
    fit = proportional_fit(x, y, err)
    chi2 = (((y - c * x) / err) ** 2).sum() / 5
    assert chi2 < 1  # this draw scatters less than its errors: the error is not scaled down
    assert fit[0] == pytest.approx(c, rel=1e-6) and fit[1] == pytest.approx(np.sqrt(cov[0, 0]), rel=1e-6)
    # errors 10 times too small: scaled up by sqrt(chi^2 / dof), curve_fit's relative-sigma error
    (c,), cov = optimize.curve_fit(lambda x, c: c * x, x, y, sigma=err / 10, absolute_sigma=False)
    fit = proportional_fit(x, y, err / 10)
    assert fit[0] == pytest.approx(c, rel=1e-6) and fit[1] == pytest.approx(np.sqrt(cov[0, 0]), rel=1e-6)
    (c,), cov = optimize.curve_fit(lambda x, c: c * x, x, y)  # unweighted: the error from the residuals
    fit = proportional_fit(x, y)
    assert fit[0] == pytest.approx(c, rel=1e-6) and fit[1] == pytest.approx(np.sqrt(cov[0, 0]), rel=1e-6)


@pytest.mark.parametrize("drive", ["ldm", "pm"])
def test_cell_traction_is_the_traction_observable_by_force_balance(drive):
    ds = membrane_nb.run(
        {
            "model": {"N": 8, "drive": drive, "xi": 3.0, "kappa": [0.25, 0.75], "sigma": 0.1},
            "run": {"t_end": 2.0, "dt": 0.1, "realizations": 2},
            "observe": {"snapshot": {"times": [2.0]}, "traction": {"layers": [0, 3], "times": [2.0]}},
        }
    )
    for comp in ("x", "y"):
        cell = cell_quantity(ds, f"traction_{comp}").isel(t_snapshot=0).values.reshape(2, 8, 8)  # (R, row, column)
        obs = ds["traction"].isel(t_traction=0).sel(component=comp)  # (R, layer, column)
        for i, layer in enumerate(obs["layer"].values):
            np.testing.assert_allclose(cell[:, layer], obs.values[:, i], rtol=1e-9, atol=1e-13)
    v = ds["velocity"].isel(t_snapshot=0).values
    np.testing.assert_allclose(cell_quantity(ds, "speed").isel(t_snapshot=0), np.hypot(v[..., 0], v[..., 1]))
    np.testing.assert_allclose(cell_quantity(ds, "phi").isel(t_snapshot=0), -v[..., 0] / np.hypot(v[..., 0], v[..., 1]))
    with pytest.raises(ValueError, match="must be one of speed, phi"):
        cell_quantity(ds, "pressure")


def test_cell_traction_refuses_piv_velocities():
    ds = membrane_nb.run(
        {
            "model": {"N": 6},
            "run": {"t_end": 1.0, "dt": 0.1, "realizations": 1},
            "observe": {"velocity": "piv", "snapshot": {"times": [1.0]}},
        }
    )
    with pytest.raises(ValueError, match="needs the drift velocity"):
        cell_quantity(ds, "traction_x")


def test_traction_moments_keep_the_coordinates_attributes_and_own_units():
    ds = membrane_nb.run(
        {
            "model": {"N": 6},
            "run": {"t_end": 1.0, "dt": 0.5, "realizations": 2},
            "observe": {"traction": {"layers": [1], "times": [1.0]}},
        }
    )
    m = traction_moments(ds, errors=True)
    assert m["t_traction"].attrs == ds["t_traction"].attrs and m["layer"].attrs == ds["layer"].attrs
    assert m["excess_kurtosis"].attrs == {"units": "1", "long_name": "excess kurtosis"}
    assert m["std_error"].attrs["model_units"] == "f0" and "model_units" not in m["excess_kurtosis_error"].attrs
