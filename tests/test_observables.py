"""Observables against direct loops, and the dataset against the registry."""

import dataclasses
import re

import numpy as np
import pytest
import xarray as xr

import membrane_nb
from membrane_nb import observables as obs
from membrane_nb.engine import DivergenceError, Ensemble
from membrane_nb.io import open_run, write_netcdf

from .conftest import tiny_scene


def _brute_cvv(v, lo, hi, max_lag):
    R, _, N, _ = v.shape
    num = np.zeros((3, max_lag + 1))
    cnt = np.zeros((3, max_lag + 1))
    for r in range(R):
        for n in range(lo, hi + 1):
            for m in range(N):
                a = v[r, :, n, m]
                for k in range(max_lag + 1):
                    num[0, k] += a @ v[r, :, n, (m + k) % N]
                    cnt[0, k] += 1
                    for d, fam in ((1, 1), (2, 0)):
                        nn, mm = n, m
                        for _ in range(k):
                            mm = (mm + (-1 if nn % 2 == 0 else 0) + fam) % N
                            nn += 1
                        if nn <= hi:
                            num[d, k] += a @ v[r, :, nn, mm]
                            cnt[d, k] += 1
    v2 = (v[:, :, lo : hi + 1] ** 2).sum(axis=1).mean()
    return num / np.maximum(cnt, 1) / v2, cnt / R


def test_velocity_correlation_matches_brute_force(rng):
    v = rng.normal(size=(2, 2, 8, 8)) + np.linspace(0, 1, 8)
    c, pairs = obs.velocity_correlation(v, (2, 7), 4)
    ref, cnt = _brute_cvv(v, 2, 7, 4)
    np.testing.assert_allclose(c, ref, rtol=1e-12)
    np.testing.assert_array_equal(pairs, cnt)
    assert c[0, 0] == pytest.approx(1.0)


def test_diagonal_steps_follow_the_bonds():
    from membrane_nb.lattice import Lattice

    lat = Lattice(6)
    i, j = lat.bond_cell.T
    fam = np.tile(np.repeat([0, 1], 6), 5)
    n, m = np.divmod(i, 6)
    np.testing.assert_array_equal(j % 6, obs.diagonal_columns(6, n, m, fam))


def test_order_parameter_direct(rng):
    v = rng.normal(size=(3, 2, 5, 7))
    v[:, 0, 2] -= 3.0
    v[1, :, 4] = 0.0  # a row at rest
    phi, Phi = obs.order_parameter(v)
    for r in range(3):
        for n in range(5):
            vx, vy = v[r, 0, n], v[r, 1, n]
            den = np.mean(np.sqrt(vx**2 + vy**2))
            expect = 0.0 if den == 0 else -np.mean(vx) / den
            assert phi[r, n] == pytest.approx(expect, rel=1e-12, abs=1e-15)
    np.testing.assert_allclose(Phi, phi.mean(axis=1))
    assert phi[0, 2] > 0.8


def test_order_parameter_zero_below_by_hand():
    # one row of four cells: (V_X, V_Y) = (-2, 0), (-0.5, 1), (1, 1), (-3, 4); zero_below = 1
    # zeroes the cells with -V_X < 1, i.e. the second and third, and keeps (-2, 0) and (-3, 4)
    v = np.array([[-2.0, -0.5, 1.0, -3.0], [0.0, 1.0, 1.0, 4.0]]).reshape(1, 2, 1, 4)
    phi, Phi = obs.order_parameter(v, zero_below=1.0)
    # -<V_X> = (2 + 3) / 4, <|V|> = (2 + 5) / 4: phi = 5 / 7
    assert phi[0, 0] == pytest.approx(5 / 7, rel=1e-15) and Phi[0] == phi[0, 0]
    # off: -<V_X> = 4.5 / 4, <|V|> = (2 + sqrt(1.25) + sqrt(2) + 5) / 4
    phi, _ = obs.order_parameter(v)
    assert phi[0, 0] == pytest.approx(4.5 / (7 + np.sqrt(1.25) + np.sqrt(2)), rel=1e-15)


def test_traction_is_minus_spring_force_and_drift_balances():
    sc = tiny_scene(**{"model.delta": 0.2, "observe.traction.layers": [1, 3], "observe.traction.times": [0.5]})
    res = Ensemble(sc).run()
    e2 = Ensemble(sc)  # the same realizations, stopped at the observation time t = 0.5
    e2.advance(5)
    f = e2.spring_forces()
    t = res.data["traction"][:, 0]  # (R, layer, column, component)
    np.testing.assert_array_equal(t[:, 0, :, 0], -f[:, 0, 1, :])
    np.testing.assert_array_equal(t[:, 1, :, 1], -f[:, 1, 3, :])
    # bulk cells (no drive, drift velocity): T = F_ave - c0 V = -F_spring
    v = e2.drift_velocity()
    np.testing.assert_allclose(t[:, 1, :, 0], -sc.model.c0 * v[:, 0, 3, :], rtol=1e-12)


def _mapping(observe):
    return {
        "model": {"N": 8, "kappa": [0.25, 0.75], "delta": 0.1},
        "run": {"t_end": 1.0, "dt": 0.1, "realizations": 2},
        "observe": observe,
    }


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_dataset_follows_the_registry(tmp_path, precision):
    mapping = _mapping(
        {
            "row_velocity": {"times": [0.5, 1.0]},
            "order_parameter": {"every": 0.5},
            "traction": {"layers": [1], "times": [1.0]},
            "velocity_correlation": {"rows": [2, 5], "times": [1.0], "max_lag": 3},
            "snapshot": {"times": [1.0]},
            "network": True,
            "final_state": True,
        }
    )
    mapping["run"]["precision"] = precision
    ds = membrane_nb.run(mapping)
    scene = membrane_nb.load_scene(mapping)
    for name, spec in obs.VARIABLES.items():
        assert name in ds, name
        assert ds[name].dims == spec.dims
        # the declared dtype and the dims' sizes, from which the memory estimate counts its bytes
        assert ds[name].dtype == (precision if spec.dtype == obs.RUN_PRECISION else spec.dtype), name
        assert ds[name].nbytes == obs.variable_bytes(spec, scene), name
        assert all(ds.sizes[d] == obs.dim_size(d, scene) for d in spec.dims), name
        assert ds[name].attrs == spec.attrs and ds[name].attrs["long_name"]
        # CF units: "1" (a pure number); the model scale, if any, in model_units (docs/model.md)
        assert ds[name].attrs["units"] == "1" and ds[name].attrs.get("model_units", "1") == spec.model_units
    assert np.isfinite(ds["row_order_parameter"]).all() and ds.sizes["t_order_parameter"] == 3
    for key in ("seed", "scene_yaml", "membrane_nb_version", "numba_version"):
        assert key in ds.attrs
    assert list(ds.component.values) == ["x", "y"]
    assert list(ds.direction.values) == ["y", "diag_p", "diag_m"]
    assert ds.cell_row.values[9] == 1 and ds.cell_column.values[9] == 1
    path = write_netcdf(ds, tmp_path / "r.nc")
    back = open_run(path)
    xr.testing.assert_identical(back, ds)


def test_only_requested_observables_are_recorded():
    ds = membrane_nb.run(_mapping({"order_parameter": {"times": [1.0]}}))
    assert set(ds.data_vars) == {"row_order_parameter", "order_parameter"}


def test_piv_velocity_approaches_drift_velocity_in_the_noise_free_bulk():
    base = {
        "model.sigma": 0.0,
        "model.delta": 0.0,
        "run.t_end": 20.0,
        "run.dt": 0.05,
        "observe.row_velocity.times": [20.0],
    }
    drift = Ensemble(tiny_scene(**base)).run().data["row_velocity"]
    piv = Ensemble(tiny_scene(**base, **{"observe.velocity": "piv", "observe.piv_interval": 0.05})).run()
    np.testing.assert_allclose(piv.data["row_velocity"], drift, rtol=0.02, atol=1e-6)


def test_divergence_is_reported_with_realization_step_and_time():
    sc = tiny_scene(**{"run.dt": 8.0, "run.allow_unstable_dt": True, "run.t_end": 800.0, "model.kappa": 1.0})
    with pytest.raises(DivergenceError, match=r"realization \d+ diverged .* in step \d+, from t = ") as info:
        Ensemble(sc).run()
    # step n (counted from 1) goes from t = (n - 1) dt to n dt; the message says both ends
    m = re.search(r"in step (\d+), from t = (\S+) to (\S+);", str(info.value))
    n, t_from, t_to = int(m[1]), float(m[2]), float(m[3].rstrip(";"))
    assert (t_from, t_to) == ((n - 1) * 8.0, n * 8.0)
    assert "diverge there again" in str(info.value)  # no advice to rerun a deterministic divergence


def test_observable_reference_is_generated_from_the_registry():
    from pathlib import Path

    doc = Path(__file__).resolve().parents[1] / "docs" / "observables.md"
    assert doc.read_text() == obs.reference_markdown(), "regenerate: python -m membrane_nb.observables"


@pytest.mark.parametrize("integrator", ["euler", "heun"])
def test_piv_velocity_is_the_displacement_over_tau_from_states_saved_by_hand(integrator):
    # tau = 5 steps, with noise and disorder, observation times that share and do not share a start
    sc = tiny_scene(
        **{
            "model.drive": "pm",
            "model.sigma": 0.3,
            "model.epsilon": 0.1,
            "model.delta": 0.1,
            "run.integrator": integrator,
            "run.t_end": 3.0,
            "observe.velocity": "piv",
            "observe.piv_interval": 0.5,
            "observe.snapshot": {"times": [0.5, 2.0, 2.3, 3.0]},
            "observe.row_velocity": {"times": [2.3, 3.0]},
        }
    )
    res = Ensemble(sc).run()
    by_hand = Ensemble(sc)
    states = {0: by_hand.u.astype(np.float64)}
    for step in range(1, 31):
        by_hand.advance(1)
        states[step] = by_hand.u.astype(np.float64)
    R = 2
    for i, t_step in enumerate((5, 20, 23, 30)):
        v = (states[t_step] - states[t_step - 5]) / 0.5  # (R(t) - R(t - tau)) / tau, tau = 0.5 written out
        np.testing.assert_array_equal(res.data["velocity"][:, i], v.reshape(R, 2, -1).transpose(0, 2, 1))
    for i, t_step in enumerate((23, 30)):
        v = (states[t_step] - states[t_step - 5]) / 0.5
        np.testing.assert_array_equal(res.data["row_velocity"][:, i], v[:, 0].mean(axis=2))
    assert np.abs(res.data["velocity"]).max() > 0  # the noise moved things


def test_a_toy_observable_is_one_registry_entry(tmp_path):
    """Register a test-only observable; the scene key, schedule, dataset and file all follow."""
    from membrane_nb.params import SceneError, Times

    toy = obs.Observable(
        key="row_velocity_y",
        variables=(obs.Variable("vy_row_toy", ("realization", "t_row_velocity_y", "row"), "a0/t0", "mean y velocity"),),
        needs=frozenset({"velocity"}),
        compute=lambda sample, spec: {"vy_row_toy": sample.velocity[:, 1].mean(axis=2)},
        spec=Times,
        doc="mean y velocity per row",
        form="`{times: [...]}`",
    )
    obs.register(toy)
    try:
        scene = {
            "model": {"N": 6, "sigma": 0.2},
            "run": {"t_end": 1.0, "dt": 0.1, "realizations": 2},
            "observe": {"row_velocity_y": {"times": [0.5, 1.0]}, "snapshot": {"times": [1.0]}},
        }
        ds = membrane_nb.run(scene, include_timing=False)
        # by hand from the snapshot's velocities at t = 1: the mean over the N cells of each row
        v = ds["velocity"].isel(t_snapshot=0).sel(component="y").values.reshape(2, 6, 6)
        np.testing.assert_array_equal(ds["vy_row_toy"].isel(t_row_velocity_y=1).values, v.mean(axis=2))
        assert ds["vy_row_toy"].attrs["model_units"] == "a0/t0"
        assert ds["t_row_velocity_y"].values.tolist() == [0.5, 1.0]
        back = xr.open_dataset(write_netcdf(ds, tmp_path / "toy.nc"))
        np.testing.assert_array_equal(back["vy_row_toy"].values, ds["vy_row_toy"].values)
        with pytest.raises(SceneError, match="observe.row_velocity_y.time: unknown key; did you mean 'times'"):
            membrane_nb.run({**scene, "observe": {"row_velocity_y": {"time": [1.0]}}})
        # an observable reading what it did not declare is refused, not silently computed
        obs.unregister("row_velocity_y")
        obs.register(dataclasses.replace(toy, needs=frozenset()))
        with pytest.raises(RuntimeError, match="without declaring it in Observable.needs"):
            membrane_nb.run(scene)
    finally:
        obs.unregister("row_velocity_y")
    from membrane_nb.scene import schema

    assert "row_velocity_y" not in schema()["observe"]


def test_a_registered_observable_raises_the_memory_estimate_by_its_bytes():
    """memory.estimate counts an observable from the registry: a new one is not left out."""
    from membrane_nb.memory import estimate
    from membrane_nb.params import Times

    raw = {
        "model": {"N": 64},
        "run": {"t_end": 2.0, "dt": 0.5, "realizations": 8},
        "observe": {"order_parameter": {"every": 0.5}},
    }
    before = estimate(membrane_nb.load_scene(raw))
    big = obs.Variable("cell_toy", ("realization", "t_cell_toy", "cell", "component"), "a0", "a big toy variable")
    pairs = obs.Variable("cell_toy_pairs", ("cell", "end"), "1", "a constant toy variable", "int32")
    toy = obs.Observable(
        key="cell_toy",
        variables=(big, pairs),
        needs=frozenset({"positions"}),
        compute=lambda sample, spec: {},
        spec=Times,
        doc="a toy observable",
        form="`{times: [...]}`",
        constant=("cell_toy_pairs",),
    )
    obs.register(toy)
    try:
        scene = membrane_nb.load_scene({**raw, "observe": {**raw["observe"], "cell_toy": {"times": [1.0, 1.5, 2.0]}}})
        after = estimate(scene)
        by_key = obs.record_bytes(scene)
    finally:
        obs.unregister("cell_toy")
    held = 8 * 3 * 64 * 64 * 2 * 8 + 64 * 64 * 2 * 4  # (R, T, cell, component) float64 + (cell, end) int32
    stacked = 8 * 3 * 64 * 64 * 2 * 8  # the time-dependent one is also held as its per-time arrays
    assert by_key == {"order_parameter": 8 * 5 * (64 + 1) * 8, "cell_toy": held}
    assert after["records"] - before["records"] == held + stacked
    # the peak grows by the records at the end, or by the run's records if scratch is the larger part
    assert before["total"] + held <= after["total"] <= before["total"] + held + stacked
    assert after["state"] == before["state"] and after["scratch"] == before["scratch"]
    assert "cell_toy" not in obs.OBSERVABLES and estimate(membrane_nb.load_scene(raw)) == before
