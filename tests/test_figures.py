"""membrane-nb figures (a run's panels, a sweep's statistics) and membrane-nb movie."""

import re

import matplotlib
import matplotlib.pyplot
import numpy as np
import pytest
import xarray as xr
import yaml
from PIL import Image

import membrane_nb
from membrane_nb import cli, stats
from membrane_nb.figures import draw, sweeps
from membrane_nb.io import write_netcdf

matplotlib.use("Agg")


def test_every_panel_is_drawn(all_panels, tmp_path):
    written = draw(all_panels, tmp_path / "fig")
    names = sorted(p.name for p in written)
    assert names == [
        "all_fig2a_row_velocity.png",
        "all_fig2b_phi_kymograph.png",
        "all_fig2c_Phi.png",
        "all_fig34_traction_t20.png",
        "all_fig5_cvv.png",
    ]
    assert all(p.stat().st_size > 5000 for p in written)


def test_missing_result_is_one_line(tmp_path, capsys):
    assert cli.main(["figures", str(tmp_path / "none.nc")]) == 2
    assert "no such file" in capsys.readouterr().err


# -- sweeps ---------------------------------------------------------------------------------------


# every observable a sweep figure reads, on a lattice small enough for a sweep in seconds
BASE = {
    "model": {"N": 8, "drive": "pm", "xi": 3.0, "kappa": [0.25, 0.75], "sigma": 0.2},
    "run": {"t_end": 4.0, "dt": 0.1, "realizations": 3},
    "observe": {
        "traction": {"layers": [2, 3], "times": [2.0, 4.0]},
        "order_parameter": {"every": 1.0},
        "row_velocity": {"times": [4.0]},
        "velocity_correlation": {"rows": [2, 5], "times": [4.0], "max_lag": 3},
    },
}


def _sweep(tmp_path, grid, name="sw", base=BASE):
    from membrane_nb.sweep.config import parse_sweep
    from membrane_nb.sweep.driver import run_sweep

    scene = tmp_path / f"{name}.yaml"
    scene.write_text(yaml.safe_dump(base))
    return run_sweep(parse_sweep({"scene": str(scene), "grid": grid}), tmp_path / name, progress=False)


@pytest.fixture(scope="module")
def one_dim(tmp_path_factory):
    path = _sweep(tmp_path_factory.mktemp("one"), {"epsilon": [0.0, 0.1, 0.2]})
    return path, xr.load_dataset(path)


@pytest.fixture(scope="module")
def three_dim(tmp_path_factory):
    grid = {"sigma": [0.1, 0.2], "kappa": [[0.5, 0.5], [0.25, 0.75]], "epsilon": [0.0, 0.2]}
    path = _sweep(tmp_path_factory.mktemp("three"), grid)
    return path, xr.load_dataset(path)


def _errorbars(ax):
    """(x, y, error) of each errorbar series of an Axes, as drawn."""
    out = []
    for c in ax.containers:
        line, _, bars = c.lines
        x, y = line.get_xdata(), line.get_ydata()
        err = None
        if bars:
            seg = np.array(bars[0].get_segments())  # (points, 2 ends, xy)
            err = (seg[:, 1, 1] - seg[:, 0, 1]) / 2
        out.append((np.asarray(x), np.asarray(y), err))
    return out


def test_one_grid_dim_draws_the_stats_functions_values_with_jackknife_errors(one_dim):
    _, ds = one_dim
    notes = []
    assert sorted(sweeps.figures(ds, {}, notes=notes)) == ["Phi_fit", "row_velocity_t4", "traction_t4"]
    # the tiny sheet moves as one, C_vv (no mean subtracted) stays near 0.7-0.9: nothing crosses zero
    assert notes == ["the C_vv zero crossing: C_vv stays above zero up to the largest lag (3) everywhere"]
    # shifted down, C_vv crosses zero: the figure draws where stats puts the crossing
    ds = ds.assign(velocity_correlation=ds["velocity_correlation"] - 0.8)
    figs = sweeps.figures(ds, {})
    assert sorted(figs) == ["Phi_fit", "cvv_zero_t4", "row_velocity_t4", "traction_t4"]
    # traction: rows x, y; columns mean, std, excess kurtosis; a line per layer, at the last time
    m = stats.traction_moments(ds, errors=True).isel(t_traction=-1)
    axes = np.array(figs["traction_t4"].axes).reshape(2, 3)
    for ci, comp in enumerate(("x", "y")):
        for si, stat in enumerate(("mean", "std", "excess_kurtosis")):
            ax = axes[ci, si]
            drawn = _errorbars(ax)
            assert len(drawn) == 2
            for (x, y, err), layer in zip(drawn, (2, 3), strict=True):
                at = {"layer": layer, "component": comp}
                np.testing.assert_array_equal(x, [0.0, 0.1, 0.2])
                np.testing.assert_allclose(y, m[stat].sel(at).values, rtol=1e-12)
                np.testing.assert_allclose(err, m[f"{stat}_error"].sel(at).values, rtol=1e-9)
            assert ds["epsilon"].attrs["long_name"].split()[0] in ax.get_xlabel()
            assert "[a0]" in ax.get_xlabel()  # epsilon's model units
    assert axes[0, 1].get_ylabel().replace("\n", " ") == "T_X: traction std [f0]"
    assert axes[1, 2].get_ylabel() == "T_Y: excess kurtosis"  # dimensionless: no unit
    # Phi(t) fits with jackknife errors
    f = stats.fit_order_parameter(ds, errors=True)
    for ax, name in zip(figs["Phi_fit"].axes, ("exponent", "prefactor", "sqrt_slope"), strict=True):
        ((x, y, err),) = _errorbars(ax)
        np.testing.assert_allclose(y, f[name].values, rtol=1e-12)
        np.testing.assert_allclose(err, f[f"{name}_error"].values, rtol=1e-9)
        assert f[name].attrs["long_name"] in ax.get_ylabel().replace("\n", " ")
    # C_vv zero crossing: a line per direction, no error bars (the observable is a realization mean)
    z = stats.cvv_zero_crossing(ds).isel(t_velocity_correlation=-1)
    ax = figs["cvv_zero_t4"].axes[0]
    assert np.isfinite(z.sel(direction="diag_p").values).all()
    for (_x, y, err), d in zip(_errorbars(ax), ds["direction"].values, strict=True):
        np.testing.assert_allclose(y, z.sel(direction=d).values, rtol=1e-12, equal_nan=True)
        assert err is None
    # row velocities at rows 0, N/8, N/4 with standard errors over realizations
    ms = stats.mean_sem(ds["row_velocity"]).isel(t_row_velocity=-1)
    drawn = [_errorbars(ax)[0] for ax in figs["row_velocity_t4"].axes]  # a panel per row
    for (_x, y, err), row in zip(drawn, (0, 1, 2), strict=True):
        np.testing.assert_allclose(y, ms["mean"].sel(row=row).values, rtol=1e-12)
        np.testing.assert_allclose(err, ms["sem"].sel(row=row).values, rtol=1e-12)
    assert "[a0/t0]" in figs["row_velocity_t4"].axes[0].get_ylabel()
    for fig in figs.values():
        matplotlib.pyplot.close(fig)


def test_heat_maps_over_the_last_two_dims_with_small_multiples(three_dim):
    _, ds = three_dim
    figs = sweeps.figures(ds, {})
    assert "traction_std_x_t4" in figs and "Phi_exponent" in figs and "row_velocity_row0_t4" in figs
    m = stats.traction_moments(ds, errors=True).isel(t_traction=-1).sel(component="x")
    fig = figs["traction_std_x_t4"]
    maps = [ax for ax in fig.axes if ax.collections and ax.get_label() != "<colorbar>"]
    assert len(maps) == 4  # sigma 2 x layer 2 panels, each kappa x epsilon
    k = 0
    for isig in range(2):
        for layer in (2, 3):
            ax = maps[k]
            k += 1
            expected = m["std"].isel(sigma=isig).sel(layer=layer).transpose("kappa", "epsilon").values
            np.testing.assert_allclose(np.asarray(ax.collections[0].get_array()).reshape(2, 2), expected, rtol=1e-12)
            assert f"sigma = {ds.sigma.values[isig]:g}" in ax.get_title() and f"layer = {layer}" in ax.get_title()
            assert [t.get_text() for t in ax.get_yticklabels()] == ["[0.5, 0.5]", "[0.25, 0.75]"]
    assert "stiffness range" in maps[0].get_ylabel() and "[a0]" in maps[-1].get_xlabel()
    cbar = [ax for ax in fig.axes if ax.get_label() == "<colorbar>"][0]
    assert cbar.get_ylabel() == "T_X: traction std [f0]"
    # each cell is annotated with its value and jackknife error
    texts = [t.get_text() for t in maps[0].texts]
    first = m.isel(sigma=0).sel(layer=2)
    assert (
        f"{float(first['std'].isel(kappa=0, epsilon=0)):.3g}\n±{float(first['std_error'].isel(kappa=0, epsilon=0)):.2g}"
        in texts
    )
    f = stats.fit_order_parameter(ds, errors=True)
    panels = [ax for ax in figs["Phi_exponent"].axes if ax.get_label() != "<colorbar>"]
    for isig, ax in enumerate(panels):
        got = np.asarray(ax.collections[0].get_array()).reshape(2, 2)
        np.testing.assert_allclose(got, f["exponent"].isel(sigma=isig).transpose("kappa", "epsilon"), rtol=1e-12)
    for fig in figs.values():
        matplotlib.pyplot.close(fig)


def test_select_fixes_dimensions_and_names_what_it_allows(three_dim, tmp_path, capsys):
    path, ds = three_dim
    figs = sweeps.figures(ds, {"sigma": "0.2", "kappa": "1"})  # one dim left: lines against epsilon
    assert "traction_t4" in figs
    ax = figs["traction_t4"].axes[1]
    m = stats.traction_moments(ds.sel(sigma=0.2).isel(kappa=1), errors=True).isel(t_traction=-1)
    np.testing.assert_allclose(_errorbars(ax)[0][1], m["std"].sel(layer=2, component="x"), rtol=1e-12)
    assert "sigma = 0.2, kappa in [0.25, 0.75]" in figs["traction_t4"].get_suptitle()
    for fig in figs.values():
        matplotlib.pyplot.close(fig)
    out = tmp_path / "figs"
    for argv, message in [
        (["--select", "sigma=0.3"], "--select sigma=0.3: no such value (allowed: 0.1, 0.2)"),
        (["--select", "kappa=2"], "--select kappa=2: no such value (allowed: 0 ([0.5, 0.5]), 1 ([0.25, 0.75]))"),
        (
            ["--select", "zeta=1"],
            "--select zeta: not a dimension that can be selected here (allowed: sigma, kappa, epsilon, t_traction",
        ),
        (["--select", "sigma"], "--select 'sigma': expected DIM=VALUE"),
        (["--select", "sigma=0.1", "--select", "kappa=0", "--select", "epsilon=0"], "a single grid point"),
        (["--rows", "9"], "--rows 9: no such row (rows 0..7)"),
    ]:
        assert cli.main(["figures", str(path), "-o", str(out), *argv]) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], (argv, err)
        assert not out.exists()


def test_too_many_panels_ask_for_select(tmp_path, monkeypatch, three_dim):
    _, ds = three_dim
    monkeypatch.setattr(sweeps, "MAX_PANELS", 3)
    with pytest.raises(
        membrane_nb.SceneError,
        match=r"traction: 4 heat-map panels \(sigma 2 x layer 2\) exceed 3; "
        r"fix some with --select, for example --select sigma=0.1",
    ):
        sweeps.figures(ds, {})


def test_cli_writes_the_pngs_of_a_sweep(one_dim, tmp_path, capsys):
    path, _ = one_dim
    out = tmp_path / "figs"
    assert cli.main(["figures", str(path), "-o", str(out), "--rows", "0", "--rows", "4"]) == 0
    printed = capsys.readouterr().out.splitlines()
    names = sorted(p.name for p in out.iterdir())
    assert names == ["sweep_Phi_fit.png", "sweep_rows0-4_row_velocity_t4.png", "sweep_traction_t4.png"]
    assert printed == [
        *(
            f"wrote {out / n}"
            for n in ["sweep_traction_t4.png", "sweep_Phi_fit.png", "sweep_rows0-4_row_velocity_t4.png"]
        ),
        "not drawn: the C_vv zero crossing: C_vv stays above zero up to the largest lag (3) everywhere",
    ]
    for n in names:
        with Image.open(out / n) as im:
            assert im.format == "PNG" and im.size[0] > 400


def test_a_fit_that_the_data_cannot_give_is_reported(tmp_path, capsys):
    base = {**BASE, "observe": {"order_parameter": {"times": [4.0]}, "row_velocity": {"times": [4.0]}}}
    path = _sweep(tmp_path, {"epsilon": [0.0, 0.1]}, base=base)
    assert cli.main(["figures", str(path), "-o", str(tmp_path / "f")]) == 0
    out = capsys.readouterr().out
    assert "not drawn: the Phi(t) fit needs order_parameter at two or more times t > 0" in out
    assert sorted(p.name for p in (tmp_path / "f").iterdir()) == ["sweep_row_velocity_t4.png"]


def test_finite_size_figure_is_the_fit_against_one_over_N(tmp_path):
    base = {**BASE, "observe": {"order_parameter": {"every": 1.0}}}
    path = _sweep(tmp_path, {"N": [6, 8, 10]}, base=base)
    tree = xr.open_datatree(path)
    root = tree.to_dataset()
    f = stats.fit_order_parameter(root, errors=True)
    figs = sweeps.finite_size(root, matplotlib.pyplot, {})
    ax_s, ax_a, ax_b = figs["finite_size"].axes
    ((x, y, err),) = _errorbars(ax_s)
    np.testing.assert_allclose(x, [1 / 6, 1 / 8, 1 / 10], rtol=1e-15)
    np.testing.assert_allclose(y, f["sqrt_slope"].values, rtol=1e-12)
    np.testing.assert_allclose(err, f["sqrt_slope_error"].values, rtol=1e-9)
    c, _ = stats.proportional_fit(x, f["sqrt_slope"].values, f["sqrt_slope_error"].values)
    line = [ln for ln in ax_s.lines if len(ln.get_xdata()) == 50][0]
    np.testing.assert_allclose(line.get_ydata(), c * np.asarray(line.get_xdata()), rtol=1e-12)
    np.testing.assert_allclose(_errorbars(ax_b)[0][1], f["exponent"].values, rtol=1e-12)
    np.testing.assert_allclose(_errorbars(ax_a)[0][1], f["prefactor"].values, rtol=1e-12)
    assert "s in Phi = s t^(1/2) [t0^-1/2]" in ax_s.get_ylabel().replace("\n", " ")
    assert ax_s.get_xlabel().startswith("1 / N")
    matplotlib.pyplot.close(figs["finite_size"])
    written = draw(path, tmp_path / "figs")
    assert sorted(p.name for p in written) == ["sweep_Phi_fit.png", "sweep_finite_size.png"]
    tree.close()


def test_a_sweep_with_nothing_to_draw_says_what_each_figure_needs(tmp_path, capsys):
    path = _sweep(tmp_path, {"epsilon": [0.0, 0.1]}, base={**BASE, "observe": {"network": True}})
    out = tmp_path / "figs"
    assert cli.main(["figures", str(path), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds nothing a sweep figure can draw: traction statistics need traction" in err[0]
    assert "row velocities need row_velocity (observe.row_velocity)" in err[0]
    assert not out.exists()


def test_a_sweep_folder_is_refused_with_the_file_to_give(one_dim, capsys, tmp_path):
    path, _ = one_dim
    assert cli.main(["figures", str(path.parent), "-o", str(tmp_path / "f")]) == 2
    assert f"is a folder; give {path}" in capsys.readouterr().err


# -- movies ---------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def snapshots(tmp_path_factory):
    ds = membrane_nb.run(
        {
            "model": {"N": 8, "kappa": [0.25, 0.75]},
            "run": {"t_end": 2.0, "dt": 0.1, "realizations": 2},
            "observe": {"snapshot": {"times": [0.0, 0.4, 0.8, 1.2, 1.6, 2.0]}},
        }
    )
    return write_netcdf(ds, tmp_path_factory.mktemp("movie") / "run.nc")


def test_a_gif_has_a_frame_per_snapshot_time(snapshots, tmp_path, capsys):
    out = tmp_path / "sheet.gif"
    argv = ["movie", str(snapshots), "-o", str(out), "--no-progress", "--width", "401", "--fps", "5"]
    assert cli.main(argv) == 0
    assert capsys.readouterr().out.strip() == f"wrote {out} (6 frames)"
    with Image.open(out) as im:
        assert im.n_frames == 6 and im.size[0] == 400 and im.size[1] % 2 == 0  # even sizes
        assert im.info["duration"] == 200
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sheet.gif"]  # no temporary file left
    # at most --max-frames, evenly spaced with the first and the last
    assert cli.main([*argv, "--force", "--max-frames", "3", "--color", "traction_x", "--realization", "1"]) == 0
    with Image.open(out) as im:
        assert im.n_frames == 3
    from membrane_nb.figures.movie import frame_indices

    np.testing.assert_array_equal(frame_indices(6, 3), [0, 2, 5])
    np.testing.assert_array_equal(frame_indices(4, 10), [0, 1, 2, 3])


def test_an_mp4_has_a_frame_per_snapshot_time(snapshots, tmp_path, capsys):
    from membrane_nb.figures.movie import ffmpeg_path

    if ffmpeg_path() is None:
        pytest.skip("no ffmpeg: make setup installs imageio-ffmpeg (the movie extra)")
    import subprocess

    out = tmp_path / "sheet.mp4"
    assert cli.main(["movie", str(snapshots), "-o", str(out), "--no-progress", "--color", "phi"]) == 0
    # ffmpeg decodes the file and counts its frames
    p = subprocess.run(
        [ffmpeg_path(), "-i", str(out), "-map", "0:v:0", "-f", "null", "-"], capture_output=True, text=True
    )
    frames = [line for line in p.stderr.replace("\r", "\n").splitlines() if line.startswith("frame=")]
    assert int(frames[-1].split("=")[1].split()[0]) == 6, p.stderr[-500:]


@pytest.mark.parametrize(
    "argv,message",
    [
        (["-o", "{tmp}/sheet.avi"], "a movie is .gif or .mp4, got '.avi'"),
        (["-o", "{tmp}/sheet.gif", "--color", "pressure"], "--color: must be one of speed, phi, vx, vy, traction_x"),
        (["-o", "{tmp}/sheet.gif", "--max-frames", "1"], "--max-frames: must be a whole number in 2..2000"),
        (["-o", "{tmp}/sheet.gif", "--width", "5000"], "--width: must be a whole number of pixels in 320..1920"),
        (["-o", "{tmp}/sheet.gif", "--realization", "7"], "--realization 7: not in this run (realizations 0..1)"),
        (["-o", "{tmp}/sheet.gif", "--fps", "0"], "--fps: must be a number in (0, 60]"),
    ],
)
def test_movie_refuses_bad_input_in_one_line_and_writes_nothing(snapshots, tmp_path, capsys, argv, message):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert cli.main(["movie", str(snapshots), "--no-progress", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert list(tmp_path.iterdir()) == []


def test_movie_needs_two_snapshot_times_of_one_run(tmp_path, capsys, one_dim):
    ds = membrane_nb.run(
        {"model": {"N": 6}, "run": {"t_end": 1.0, "dt": 0.5}, "observe": {"snapshot": {"times": [1.0]}}}
    )
    one = write_netcdf(ds, tmp_path / "one.nc")
    for src, message in [
        (one, "a movie needs at least 2 snapshot times (observe.snapshot.times), this run has 1"),
        (one_dim[0], "is a sweep; a movie shows one run"),
    ]:
        assert cli.main(["movie", str(src), "-o", str(tmp_path / "m.gif"), "--no-progress"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], err
        assert not (tmp_path / "m.gif").exists()


def test_select_refuses_dims_a_statistic_reduces_and_rows_are_deduplicated(one_dim, tmp_path, capsys):
    path, ds = one_dim
    out = tmp_path / "f"
    for dim in ("t_order_parameter=1", "realization=0", "row=0", "lag=1"):
        assert cli.main(["figures", str(path), "-o", str(out), "--select", dim]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "not a dimension that can be selected here" in err[0], err
    figs = sweeps.figures(ds, {"t_traction": "2"}, rows=[0, 0])
    assert "traction_t2" in figs and "row_velocity_t4" in figs  # each at its own time
    assert len(figs["row_velocity_t4"].axes) == 1
    for fig in figs.values():
        matplotlib.pyplot.close(fig)


def test_a_point_file_draws_as_a_run(one_dim, tmp_path):
    path, _ = one_dim
    point = sorted(path.parent.glob("point-*.nc"))[0]
    written = draw(point, tmp_path / "f")
    assert {p.name.split("_fig")[1].split("_")[0] for p in written} >= {"2a", "34", "5"}


def test_jackknife_error_is_nan_when_a_leave_one_out_estimate_is():
    left_out = xr.DataArray([1.0, np.nan, 2.0], dims="jackknife")
    assert np.isnan(float(stats.jackknife_error(left_out.mean(), left_out)))


def test_cvv_heat_maps_have_a_panel_per_direction(three_dim):
    _, ds = three_dim
    ds = ds.assign(velocity_correlation=ds["velocity_correlation"] - 0.8)  # the tiny sheet's C_vv, shifted to cross
    figs = sweeps.figures(ds, {"sigma": "0.1"})
    z = stats.cvv_zero_crossing(ds.sel(sigma=0.1)).isel(t_velocity_correlation=-1)
    panels = [ax for ax in figs["cvv_zero_t4"].axes if ax.get_label() != "<colorbar>"]
    assert len(panels) == 3
    for ax, d in zip(panels, ds["direction"].values, strict=True):
        expected = z.sel(direction=d).transpose("kappa", "epsilon").values
        np.testing.assert_allclose(np.asarray(ax.collections[0].get_array()).reshape(2, 2), expected, rtol=1e-12)
        assert f"direction = {d}" in ax.get_title()
    for fig in figs.values():
        matplotlib.pyplot.close(fig)


def test_a_zarr_sweep_draws_as_its_netcdf_twin(one_dim, tmp_path):
    from membrane_nb.sweep.config import parse_sweep
    from membrane_nb.sweep.driver import run_sweep

    path, ds = one_dim
    scene = tmp_path / "base.yaml"
    scene.write_text(yaml.safe_dump(BASE))
    store = run_sweep(
        parse_sweep({"scene": str(scene), "grid": {"epsilon": [0.0, 0.1, 0.2]}}),
        tmp_path / "z",
        progress=False,
        fmt="zarr",
    )
    assert store.suffix == ".zarr"
    written = draw(store, tmp_path / "f")
    assert sorted(p.name for p in written) == [
        "sweep_Phi_fit.png",
        "sweep_row_velocity_t4.png",
        "sweep_traction_t4.png",
    ]
    from membrane_nb.sweep import open_sweep

    z = open_sweep(store)
    a, b = sweeps.figures(ds, {}), sweeps.figures(z, {})
    for name in a:  # the same numbers drawn from either file
        for ax_a, ax_b in zip(a[name].axes, b[name].axes, strict=True):
            for (_, ya, ea), (_, yb, eb) in zip(_errorbars(ax_a), _errorbars(ax_b), strict=True):
                np.testing.assert_array_equal(ya, yb)
                np.testing.assert_array_equal(ea, eb)
    for fig in [*a.values(), *b.values()]:
        matplotlib.pyplot.close(fig)


# -- file names carry the choices that apply; labels carry units; physical-units files ------------------


def test_a_figure_name_carries_the_select_and_rows_choices_that_apply_to_it(one_dim, three_dim, tmp_path):
    path, _ = three_dim
    out = tmp_path / "f"
    names = sorted(p.name for p in draw(path, out, select=["sigma=0.1", "layer=2"]))
    traction = [n for n in names if "traction" in n]
    others = [n for n in names if "traction" not in n]
    assert traction and all(n.startswith("sweep_sigma0.1_layer2_traction_") for n in traction), names
    # a grid dim applies to every figure, a layer only to the traction's
    assert any(n.startswith("sweep_sigma0.1_Phi_") for n in others), names
    assert "sweep_sigma0.1_row_velocity_row0_t4.png" in others, names
    assert not any("layer" in n for n in others), names
    # a time of one observable is in the names of its figures only
    path, _ = one_dim
    names = sorted(p.name for p in draw(path, tmp_path / "g", select=["t_traction=2"]))
    assert names == ["sweep_Phi_fit.png", "sweep_row_velocity_t4.png", "sweep_t_traction2_traction_t2.png"]
    # two --rows choices (and the default rows) into one folder: three row-velocity figures, none replaced
    out = tmp_path / "h"
    for rows in (None, [0], [4, 0, 4]):
        draw(path, out, rows=rows)
    rv = sorted(p.name for p in out.iterdir() if "row_velocity" in p.name)
    assert rv == ["sweep_row_velocity_t4.png", "sweep_rows0-4_row_velocity_t4.png", "sweep_rows0_row_velocity_t4.png"]
    # a heat map per row is named by its row already: --rows adds nothing to it
    names = [p.name for p in draw(three_dim[0], tmp_path / "i", select=["sigma=0.1"], rows=[0, 3])]
    assert sorted(n for n in names if "row_velocity" in n) == [
        "sweep_sigma0.1_row_velocity_row0_t4.png",
        "sweep_sigma0.1_row_velocity_row3_t4.png",
    ]


@pytest.fixture(scope="module")
def all_panels(tmp_path_factory):
    """A run file with every panel of membrane-nb figures, and a snapshot."""
    ds = membrane_nb.run(
        {
            "model": {"N": 16, "delta": 0.2},
            "run": {"t_end": 20.0, "dt": 0.1, "realizations": 2},
            "observe": {
                "row_velocity": {"times": [10.0, 20.0]},
                "order_parameter": {"every": 2.0},
                "traction": {"layers": [3, 4], "times": [20.0]},
                "velocity_correlation": {"rows": [4, 12], "times": [20.0], "max_lag": 5},
                "snapshot": {"times": [20.0]},
            },
        }
    )
    return write_netcdf(ds, tmp_path_factory.mktemp("all") / "all.nc")


def test_run_figures_label_traction_densities_and_times_with_units(all_panels):
    from membrane_nb.figures import runs

    ds = xr.load_dataset(all_panels)
    figs = runs.figures(ds)
    fig = figs["fig34_traction_t20"]
    assert "t = 20 t0" in fig.get_suptitle()
    for ax, comp in zip(fig.axes, "XY", strict=True):
        assert ax.get_xlabel() == f"T_{comp} [1e-3 f0]"
        # the density of a traction in 1e-3 f0 is per 1e-3 f0
        assert ax.get_ylabel() == "probability density [(1e-3 f0)^-1]"
    legend = [t.get_text() for t in figs["fig2a_row_velocity"].axes[0].get_legend().get_texts()]
    assert "engine, t = 10 t0" in legend and "engine, t = 20 t0" in legend
    assert any(text.startswith("Eq. 4, t = 20 t0") for text in legend), legend
    legend = [t.get_text() for t in figs["fig5_cvv"].axes[0].get_legend().get_texts()]
    assert legend == ["y, t = 20 t0", "diag_p, t = 20 t0", "diag_m, t = 20 t0"]
    for f in figs.values():
        matplotlib.pyplot.close(f)


def _shown(fig):
    """(labels, arrays): every label and every number a Figure shows, in drawing order."""
    texts, arrays = [fig.get_suptitle()], []
    for ax in fig.axes:
        texts += [ax.get_xlabel(), ax.get_ylabel(), ax.get_title()]
        if ax.get_legend() is not None:
            texts += [t.get_text() for t in ax.get_legend().get_texts()]
        for line in ax.lines:
            arrays += [np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)]
        for c in ax.collections:
            for part in (c.get_array(), getattr(c, "U", None), getattr(c, "V", None)):
                if part is not None:
                    arrays.append(np.asarray(part, float))
            if hasattr(c, "get_coordinates"):  # a heat map's cell edges (a kymograph's times)
                arrays.append(np.asarray(c.get_coordinates(), float))
            if hasattr(c, "get_segments"):  # error bars
                arrays += [np.asarray(s, float) for s in c.get_segments()]
            arrays.append(np.asarray(c.get_offsets(), float))
    return texts, arrays


def _draw_shown(monkeypatch, path, out, **kw):
    """``draw(path, out, **kw)``, and what each written figure showed, by file name."""
    import membrane_nb.figures as figures_pkg
    from membrane_nb.figures.common import save_all  # not an earlier call's record

    shown = {}

    def record(figs, out_dir, stem, plt):
        shown.update({f"{stem}_{name}.png": _shown(fig) for name, fig in figs.items()})
        return save_all(figs, out_dir, stem, plt)

    with monkeypatch.context() as patch:
        patch.setattr(figures_pkg, "save_all", record)
        written = draw(path, out, **kw)
    assert sorted(p.name for p in written) == sorted(shown)
    return shown


def _assert_same_figures(model, physical):
    assert sorted(physical) == sorted(model)
    for name, (texts, arrays) in model.items():
        ptexts, parrays = physical[name]
        assert ptexts == texts, name  # the labels: model units
        assert len(parrays) == len(arrays), name
        for a, b in zip(arrays, parrays, strict=True):
            np.testing.assert_allclose(b, a, rtol=1e-12, atol=0, equal_nan=True, err_msg=name)
    labels = " ".join(t for texts, _ in physical.values() for t in texts).replace("\n", " ")
    units = set(re.findall(r"\[([^\[\]]+)\]", labels))  # what the labels put in brackets
    assert units & {"a0", "a0/t0", "f0", "1e-3 f0"}, units
    assert not units & {"um", "h", "um/h", "Pa", "N", "N/m", "N s/m", "1e-3 Pa", "(1e-3 Pa)^-1"}, units
    assert re.search(r"t = [0-9.]+ t0", labels) and not re.search(r"t = [0-9.e+-]+ h\b", labels)


def test_a_physical_units_run_file_draws_as_its_model_units_twin(all_panels, tmp_path, monkeypatch):
    from membrane_nb.units import to_physical

    (tmp_path / "phys").mkdir()
    phys = write_netcdf(to_physical(xr.load_dataset(all_panels)), tmp_path / "phys" / "all.nc")
    model = _draw_shown(monkeypatch, all_panels, tmp_path / "model-figs")
    physical = _draw_shown(monkeypatch, phys, tmp_path / "phys-figs")
    assert len(model) == 5
    _assert_same_figures(model, physical)
    assert "-<V_X> [a0/t0]" in physical["all_fig2a_row_velocity.png"][0]
    assert "T_X [1e-3 f0]" in physical["all_fig34_traction_t20.png"][0]
    assert "Figs. 3/4, traction distributions at t = 20 t0" in physical["all_fig34_traction_t20.png"][0]


@pytest.mark.parametrize("grid,select", [("one_dim", []), ("three_dim", ["sigma=0.1"])])
def test_a_physical_units_sweep_file_draws_as_its_model_units_twin(grid, select, request, tmp_path, monkeypatch):
    from membrane_nb.units import to_physical

    path, ds = request.getfixturevalue(grid)
    (tmp_path / "phys").mkdir()
    phys = write_netcdf(to_physical(ds), tmp_path / "phys" / "sweep.nc")
    model = _draw_shown(monkeypatch, path, tmp_path / "model-figs", select=select)
    physical = _draw_shown(monkeypatch, phys, tmp_path / "phys-figs", select=select)
    _assert_same_figures(model, physical)
    labels = " ".join(t for texts, _ in physical.values() for t in texts)
    assert "[a0/t0]" in labels and "[f0]" in labels


def test_a_movie_of_a_physical_units_run_file_is_that_of_its_model_units_twin(snapshots, tmp_path):
    from membrane_nb.figures.movie import movie
    from membrane_nb.units import to_physical

    phys = write_netcdf(to_physical(xr.load_dataset(snapshots)), tmp_path / "phys.nc")
    frames = {}
    for name, src in (("model", snapshots), ("physical", phys)):
        out, n = movie(src, tmp_path / f"{name}.gif", width=320, progress=False)
        assert n == 6
        with Image.open(out) as im:
            assert im.format == "GIF" and im.n_frames == 6
            frames[name] = []
            for k in range(im.n_frames):
                im.seek(k)
                frames[name].append(np.asarray(im.convert("RGB")))
    for a, b in zip(frames["model"], frames["physical"], strict=True):
        np.testing.assert_array_equal(a, b)
