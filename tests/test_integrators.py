"""The integrator registry: a toy integrator registered from here runs end to end."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest

import membrane_nb
from membrane_nb import integrators as integ
from membrane_nb.engine import Ensemble
from membrane_nb.memory import estimate
from membrane_nb.params import SceneError
from membrane_nb.scene import load_scene

from .helpers import absolute, per_bond
from .reference import drive_and_weight, euler


def euler_halves(
    u, kappa, rest, drive, amp, n_noise, n_mobile, keys, step0, nsteps, dt_c0, h, tiny, limit, status, r0, r1
):
    """A toy scheme: every step is two Euler-Maruyama steps of dt/2, made by the Euler kernel.

    Plain Python around ``advance_euler``: the half-steps' noise counters are 2 s and 2 s + 1
    and the amplitude is amp / sqrt(2); a divergence is reported at the full step it falls in.
    """
    from membrane_nb.kernels.step import advance_euler

    half = dt_c0 / (dt_c0 + dt_c0) * dt_c0
    amp_half = amp / np.sqrt(amp.dtype.type(2))
    advance_euler(
        u,
        kappa,
        rest,
        drive,
        amp_half,
        n_noise,
        n_mobile,
        keys,
        2 * step0,
        2 * nsteps,
        half,
        h,
        tiny,
        limit,
        status,
        r0,
        r1,
    )
    s = status[r0:r1]
    s[s >= 0] //= 2


TOY = integ.Integrator(
    "euler_halves",
    order=1,
    cost=2.0,
    cpu_kernel=euler_halves,
    scratch=0,  # advance_euler allocates row buffers only
    doc="two Euler half steps",
)

SCENE = {
    "model": {"N": 8, "c0": 10.0, "sigma": 0.0, "kappa": [0.25, 0.75], "epsilon": 0.1, "delta": 0.05},
    "run": {"t_end": 1.0, "dt": 0.1, "realizations": 2, "seed": 3, "integrator": "euler_halves"},
    "observe": {"snapshot": {"times": [1.0]}},
}


@pytest.fixture
def toy():
    integ.register(TOY)
    try:
        yield TOY
    finally:
        integ.unregister(TOY.name)
    assert TOY.name not in integ.INTEGRATORS


def _with(scene: dict, **run) -> dict:
    return {**scene, "run": {**scene["run"], **run}}


def test_a_toy_integrator_runs_end_to_end_against_the_numpy_reference(toy):
    ds = membrane_nb.run(SCENE, include_timing=False)
    assert ds.attrs["integrator"] == "euler_halves"
    final = ds["position"].isel(t_snapshot=0).values  # (R, cell, component)

    # independent: tests/reference.py's NumPy Euler with dt/2 for twice the steps, no noise
    sc = load_scene(SCENE)
    ens, m = Ensemble(sc), sc.model
    lat, R = ens.lattice, sc.run.realizations
    k, l0 = per_bond(ens.disorder.kappa, R, lat.n_bonds), per_bond(ens.disorder.rest, R, lat.n_bonds)
    fdrive, A = drive_and_weight(m.N, m.drive, m.F0, m.xi)
    zero = np.zeros((m.N * m.N, 2))
    for r in range(R):
        pos = absolute(ens, r)
        for _ in range(2 * sc.run.n_steps):
            pos = euler(pos, lat.bond_cell, k[r], l0[r], lat.period_y, fdrive, A, 0.0, m.c0, sc.run.dt / 2, zero)
        assert np.abs(pos - absolute(ens, r)).max() > 1e-3  # it moved
        np.testing.assert_allclose(final[r], pos, atol=1e-12, rtol=0)

    # and the engine's own Euler at dt/2: the same kernel calls, so the same bits
    halved = membrane_nb.run(_with(SCENE, integrator="euler", dt=0.05), include_timing=False)
    np.testing.assert_array_equal(halved["position"].values, ds["position"].values)


def test_the_memory_estimate_counts_an_integrators_scratch(toy):
    sc = load_scene(SCENE)
    assert estimate(sc) == estimate(load_scene(_with(SCENE, integrator="euler")))
    integ.register(dataclasses.replace(TOY, name="toy_scratch", scratch=3))
    try:
        more = estimate(load_scene(_with(SCENE, integrator="toy_scratch")))
    finally:
        integ.unregister("toy_scratch")
    lattice = 2 * sc.model.N**2 * 8  # one (2, N, N) float64 lattice per thread
    assert more["scratch"] - estimate(sc)["scratch"] == max(1, os.cpu_count() or 1) * 3 * lattice
    # heun's declared scratch is what the estimate always counted for it: 4 lattices
    heun = estimate(load_scene(_with(SCENE, integrator="heun")))
    assert heun["scratch"] - estimate(sc)["scratch"] == max(1, os.cpu_count() or 1) * 4 * lattice


def test_cuda_refuses_an_integrator_without_device_kernels_in_one_line(toy):
    with pytest.raises(SceneError) as err:
        load_scene(_with(SCENE, backend="cuda"))
    msg = str(err.value)
    assert "\n" not in msg
    assert msg == (
        "run.backend: cuda has no kernels for run.integrator: euler_halves; use run.backend: cpu, "
        "or an integrator with device kernels (euler, heun)"
    )
    assert integ.on_device() == ["euler", "heun"]


def test_run_integrator_accepts_the_registered_names_only(toy):
    with pytest.raises(SceneError, match=r"^run.integrator: must be one of euler, heun, euler_halves, got 'rk4'$"):
        load_scene(_with(SCENE, integrator="rk4"))
    integ.unregister(TOY.name)
    try:
        with pytest.raises(SceneError, match=r"must be one of euler, heun, got 'euler_halves'"):
            load_scene(SCENE)
    finally:
        integ.register(TOY)


def test_autodt_chooses_among_the_registered_integrators(toy):
    auto = _with(SCENE, dt="auto", tolerance=1e-3, integrator="euler")
    chosen = load_scene(auto)
    # a candidate: its estimate is in the note; at its true cost it cannot beat Euler at dt/2
    assert "euler_halves dt = " in chosen.dt_auto
    assert chosen.run.integrator in ("euler", "heun")
    with_toy_off = dataclasses.replace(TOY, auto=False)
    integ.unregister(TOY.name)
    integ.register(with_toy_off)
    try:
        without = load_scene(auto)
        assert "euler_halves" not in without.dt_auto
        assert (without.run.dt, without.run.integrator) == (chosen.run.dt, chosen.run.integrator)
        # declared cheaper than it is, it wins
        integ.unregister(TOY.name)
        integ.register(dataclasses.replace(TOY, cost=0.1))
        cheap = load_scene(auto)
        assert cheap.run.integrator == "euler_halves", cheap.dt_auto
        # on a GPU only integrators with device kernels are candidates
        gpu = load_scene(_with(auto, backend="cuda"))
        assert "euler_halves" not in gpu.dt_auto and gpu.run.integrator in integ.on_device()
    finally:
        integ.unregister(TOY.name)
        integ.register(TOY)


def test_builtin_integrators_and_registry_checks():
    assert list(integ.INTEGRATORS) == ["euler", "heun"]
    e, h = integ.INTEGRATORS["euler"], integ.INTEGRATORS["heun"]
    assert (e.order, e.cost, e.device_buffers, e.scratch) == (1, 1.0, 2, 0)
    assert (h.order, h.cost, h.device_buffers, h.scratch) == (2, 2.5, 3, 4)
    from membrane_nb.kernels import step

    assert e.kernel() is step.advance_euler and h.kernel() is step.advance_heun
    with pytest.raises(ValueError, match="already registered"):
        integ.register(e)
    with pytest.raises(ValueError, match="device_kernels and device_step go together"):
        dataclasses.replace(TOY, device_kernels=("euler",))
    with pytest.raises(ValueError, match="order must be an integer >= 1"):
        dataclasses.replace(TOY, order=0)
