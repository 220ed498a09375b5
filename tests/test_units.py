"""Physical units: the paper's numerical estimates, and a dataset converted consistently."""

import numpy as np
import pytest

import membrane_nb
from membrane_nb.units import convert, to_physical


def test_paper_numbers():
    assert convert(1e-3, "f0", traction=True) == pytest.approx((5.0, "Pa"))
    assert convert(10.0, "f0 t0/a0")[0] == pytest.approx(36.0)  # c0 = 10 is 36 N s/m
    assert convert(100.0, "t0") == pytest.approx((1.0, "h"))  # t = 100 is one hour
    assert convert(1e-2, "a0/t0")[0] == pytest.approx(20.0)  # boundary velocity 1e-2 is 20 um/h
    assert convert(0.5, "f0/a0")[0] == pytest.approx(0.05)  # mean stiffness 0.5 is 0.05 N/m
    with pytest.raises(ValueError, match="no physical unit"):
        convert(1.0, "parsec")


def test_dataset_conversion_updates_values_and_units():
    ds = membrane_nb.run(
        {
            "model": {"N": 6},
            "run": {"t_end": 2.0, "dt": 0.1, "realizations": 1},
            "observe": {
                "row_velocity": {"times": [2.0]},
                "traction": {"layers": [1], "times": [2.0]},
                "order_parameter": {"times": [2.0]},
                "network": True,
            },
        }
    )
    ph = to_physical(ds)
    np.testing.assert_allclose(ph["row_velocity"].values, ds["row_velocity"].values * 20 / 0.01)
    np.testing.assert_allclose(ph["traction"].values, ds["traction"].values * 5000.0)
    np.testing.assert_allclose(ph["t_row_velocity"].values, [0.02])
    np.testing.assert_allclose(ph["bond_stiffness"].values, ds["bond_stiffness"].values * 0.1)
    assert ph["row_velocity"].attrs["units"] == "um/h" and ph["traction"].attrs["units"] == "Pa"
    assert ph["t_row_velocity"].attrs["units"] == "h" and ph["position0"].attrs["units"] == "um"
    np.testing.assert_array_equal(
        ph["row_order_parameter"].values, ds["row_order_parameter"].values
    )  # dimensionless: unchanged
    assert (
        ph["row_velocity"].attrs["converted_from_model_units"] == "a0/t0"
        and "model_units" not in ph["row_velocity"].attrs
    )
    assert (
        ds["row_velocity"].attrs["units"] == "1" and ds["row_velocity"].attrs["model_units"] == "a0/t0"
    )  # the original
    again = to_physical(ph)  # nothing is left in model units: converting twice changes nothing
    np.testing.assert_array_equal(again["row_velocity"].values, ph["row_velocity"].values)
    assert again["row_velocity"].attrs["units"] == "um/h"
    # a file written before model_units (model units in units itself) converts the same way
    old = ds.copy(deep=True)
    for var in old.variables.values():
        if "model_units" in var.attrs:
            var.attrs["units"] = var.attrs.pop("model_units")
    assert old["traction"].attrs["units"] == "f0" and old["t_row_velocity"].attrs["units"] == "t0"
    ph_old = to_physical(old)
    for name in ph.variables:
        np.testing.assert_array_equal(ph_old[name].values, ph[name].values)
        assert ph_old[name].attrs == ph[name].attrs, name


def test_theory_module_matches_the_test_reference():
    from membrane_nb.theory import chain_velocity

    from .reference import chain_velocity as ref

    f = -np.exp(-np.arange(30) / 4.0)
    np.testing.assert_allclose(chain_velocity(30, 0.5, 10.0, f, 123.0), ref(30, 0.5, 10.0, f, 123.0), rtol=1e-10)
