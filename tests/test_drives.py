"""The drive registry: the built-in entries and a test-only drive registered and run end to end."""

import numpy as np
import pytest

import membrane_nb
from membrane_nb import drives
from membrane_nb.model import drive_profile, noise_amplitude
from membrane_nb.params import ModelParams, SceneError
from membrane_nb.stats import cell_quantity

N, C0, F0, SIGMA, DT = 8, 10.0, 0.3, 0.1, 0.1


def _ramp(model) -> np.ndarray:
    """(N - n) / N on row n: 1 at the wound edge, 1/N on the last row."""
    return (model.N - np.arange(model.N)) / model.N


RAMP = drives.Drive(
    "ramp",
    force=lambda m: -m.F0 * _ramp(m),
    noise_weight=_ramp,
    doc="test only: F0 (N - n)/N on row n",
    edge_rows=2,
)


def _scene(drive="ramp", sigma=SIGMA):
    return {
        "model": {"N": N, "drive": drive, "c0": C0, "F0": F0, "sigma": sigma, "kappa": [0.25, 0.75], "delta": 0.05},
        "run": {"t_end": 2.0, "dt": DT, "realizations": 2},
        "observe": {
            "snapshot": {"times": [0.0, 2.0]},
            "row_velocity": {"times": [1.0, 2.0]},
            "traction": {"layers": [0, 1, 5], "times": [2.0]},
        },
    }


def test_the_built_in_drives_are_the_documented_profiles():
    m = ModelParams(N=6, drive="pm", xi=2.5, F0=0.7)
    n = np.arange(6)
    np.testing.assert_allclose(drive_profile(m), -0.7 * np.exp(-n / 2.5), rtol=1e-15)
    ldm = ModelParams(N=6, drive="ldm", F0=0.7)
    assert drive_profile(ldm).tolist() == [-0.7, 0, 0, 0, 0, 0]
    amp, n_noise = noise_amplitude(ldm, 0.1)
    assert n_noise == 1 and amp[0] == np.sqrt(2 * ldm.sigma * 0.1) / ldm.c0
    assert [d.equation for d in drives.DRIVES.values()] == ["Eq. 4", "Eq. 3"]
    with pytest.raises(ValueError, match="already registered"):
        drives.register(drives.DRIVES["ldm"])


def test_a_toy_drive_is_one_registry_entry():
    """Register a test-only drive; the scene check, engine, stats, theory and docs all follow."""
    from membrane_nb.scene import keys_markdown
    from membrane_nb.theory import continuum_velocity

    with pytest.raises(SceneError, match="model.drive: must be one of ldm, pm, got 'ramp'"):
        membrane_nb.run(_scene())
    drives.register(RAMP)
    try:
        assert "| ldm, pm, ramp | ldm: row 0 only; pm: every row, A_n = exp(-n/xi); ramp: test only" in keys_markdown()
        ds = membrane_nb.run(_scene(), include_timing=False)
        n = np.arange(N)
        force = -F0 * (N - n) / N  # the row forces, written out
        # the engine was handed the entry's arrays
        sc = membrane_nb.load_scene(_scene())
        np.testing.assert_array_equal(drive_profile(sc.model), force)
        amp, n_noise = noise_amplitude(sc.model, DT)
        np.testing.assert_allclose(amp, np.sqrt(2 * SIGMA * (N - n) / N * DT) / C0, rtol=1e-15)
        assert n_noise == N
        # Summed over every cell the spring forces cancel (each bond pulls its two ends equally and
        # oppositely) and the far edge is free, so the drift velocities V = (F_spring + F_ave)/c0 of
        # the N^2 cells average to N sum_n F_n / (N^2 c0) = -F0 (N + 1) / (2 N c0), whatever the
        # noise, the disorder and the time
        v_cm = -F0 * (N + 1) / (2 * N * C0)
        assert force.sum() / (N * C0) == pytest.approx(v_cm, rel=1e-15)
        mean_v = ds["row_velocity"].mean("row").values  # (R, t): rows have N cells each
        np.testing.assert_allclose(mean_v, v_cm, rtol=1e-9)
        v = ds["velocity"].sel(component="x").values  # (R, t, cell)
        np.testing.assert_allclose(v.mean(axis=2)[:, 1], v_cm, rtol=1e-9)
        # without noise the centre of mass moves by v_cm t, every Euler step adding dt/c0 sum F_ave
        quiet = membrane_nb.run(_scene(sigma=0.0), include_timing=False)
        x = quiet["position"].sel(component="x")
        shift = (x.isel(t_snapshot=1) - x.isel(t_snapshot=0)).mean("cell").values
        np.testing.assert_allclose(shift, v_cm * 2.0, rtol=1e-9)
        # stats: T = F_ave - c0 V per cell with the entry's force, equal to the traction observable (-F_spring)
        tx = cell_quantity(ds, "traction_x").isel(t_snapshot=1).values.reshape(2, N, N)
        np.testing.assert_allclose(tx, force[None, :, None] - C0 * v[:, 1].reshape(2, N, N), rtol=1e-12, atol=1e-15)
        obs = ds["traction"].isel(t_traction=0).sel(component="x")
        for i, layer in enumerate(obs["layer"].values):
            np.testing.assert_allclose(tx[:, layer], obs.values[:, i], rtol=1e-9, atol=1e-13)
        # no continuum reference: theory refuses, the Fig. 2a panel draws the exact chain alone
        with pytest.raises(ValueError, match="drive ramp has no continuum reference"):
            continuum_velocity("ramp", n, 1.0, F0, C0, 0.5)
        from membrane_nb.figures.common import plt_
        from membrane_nb.figures.runs import fig2a

        plt = plt_()
        fig = fig2a(ds, plt)["fig2a_row_velocity"]
        legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
        assert "exact chain" in legend and not any(t.startswith("Eq.") for t in legend), legend
        plt.close(fig)
    finally:
        drives.unregister("ramp")
    assert "ramp" not in keys_markdown()
    with pytest.raises(SceneError, match="model.drive: must be one of ldm, pm, got 'ramp'"):
        membrane_nb.load_scene(_scene())


def test_a_drive_entry_of_the_wrong_shape_is_refused():
    drives.register(drives.Drive("short", lambda m: np.zeros(m.N - 1), lambda m: np.zeros(m.N), "test only"))
    try:
        with pytest.raises(ValueError, match="drive short: force must give N = 8 finite values, one per row"):
            membrane_nb.run(_scene("short"))
    finally:
        drives.unregister("short")
