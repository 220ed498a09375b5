"""Nothing partial, nothing lost: signals, full disks, concurrent sweeps, file modes, figures' inputs."""

import os
import resource
import signal
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import yaml

import membrane_nb
from membrane_nb import cli
from membrane_nb.io import write_netcdf

TINY = "model: {N: 6}\nrun: {t_end: 2, dt: 0.5, realizations: 1}\nobserve: {order_parameter: {times: [2]}}\n"
# about 20 MB of snapshots: the write takes long enough to be interrupted part way
BIG = {
    "model": {"N": 128},
    "run": {"t_end": 1.0, "dt": 0.5, "realizations": 8},
    "observe": {"snapshot": {"times": [0.5, 1.0]}},
}


def _main(capsys, *argv):
    code = cli.main([str(a) for a in argv])
    return code, capsys.readouterr().err.strip().splitlines()


def _files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


# -- signals --------------------------------------------------------------------------------------

# runs the CLI in a child process that signals itself from inside the netCDF write, while xarray
# holds its file lock and part of the file is on disk: the "during the write" moment, hit every time
# (an interruption raised there used to hang the process in xarray's clean-up)
DURING_WRITE = textwrap.dedent(
    """
    import os, signal, sys
    import netCDF4
    real = netCDF4.Dataset.createVariable
    def createVariable(self, *args, **kwargs):
        if not getattr(createVariable, "fired", False):
            createVariable.fired = True
            os.kill(os.getpid(), getattr(signal, sys.argv[1]))
        return real(self, *args, **kwargs)
    netCDF4.Dataset.createVariable = createVariable
    from membrane_nb.cli import main
    sys.exit(main(sys.argv[2:]))
    """
)


@pytest.mark.parametrize("sig,code", [("SIGTERM", 143), ("SIGHUP", 129), ("SIGINT", 130)])
def test_a_signal_during_the_write_stops_cleanly_and_leaves_nothing(tmp_path, sig, code):
    scene = tmp_path / "in.yaml"
    scene.write_text(TINY)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    p = subprocess.run(
        [sys.executable, "-c", DURING_WRITE, sig, "run", str(scene), "-o", str(out_dir / "r.nc")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == code, p.stderr
    assert "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "nothing was written" in p.stderr
    assert _files(out_dir) == []


@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signals_at_several_moments_of_a_long_write_never_hang(tmp_path, sig, code):
    # a 50 MB write (200 snapshots); the signal lands at several moments after the temporary file
    # appears, inside the netCDF library
    times = "[" + ",".join(str(i) for i in range(1, 201)) + "]"
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    cmd = [sys.executable, "-m", "membrane_nb", "run", "demo", "--set", "model.N=32", "--set", "run.t_end=200"]
    cmd += ["--set", f"observe.snapshot.times={times}", "--set", "observe.row_velocity.times=[100]"]
    cmd += ["-o", str(out_dir / "y.nc")]
    for delay in (0.1, 0.3, 0.45, 0.6):  # measured: without the fix, 0.4 s and later hung the process
        for f in out_dir.iterdir():
            f.unlink()
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 300
        while not list(out_dir.glob(".y.nc.*.part")) and p.poll() is None and time.monotonic() < deadline:
            time.sleep(0.002)
        time.sleep(delay)
        p.send_signal(sig)
        try:
            _, err = p.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            p.kill()
            p.communicate()
            raise AssertionError(f"hung after a signal {delay:.2f} s into the write") from None
        assert "Traceback" not in err, err
        if p.returncode == 0 or _files(out_dir) == ["y.nc"]:  # the write had ended: the file is complete
            assert _files(out_dir) == ["y.nc"]
            xr.open_dataset(out_dir / "y.nc").close()
            if p.returncode != 0:  # interrupted after the rename: the message must not deny the file
                assert p.returncode == code, err
                assert err.strip().endswith(f"{out_dir / 'y.nc'} had been written completely before"), err
        else:
            assert p.returncode == code, err
            assert _files(out_dir) == [], err
            assert err.strip().endswith("nothing was written"), err


@pytest.mark.parametrize("moment", ["rename", "return", "summary"])
def test_a_signal_after_the_file_is_in_place_says_it_was_written(tmp_path, capsys, monkeypatch, moment):
    # deterministic versions of the windows the test above can hit by chance: the signal arrives
    # while the complete file is renamed into place, on the way back from the write (a CI run hit
    # this one: the message said "nothing was written"), or while the summary is printed after it
    import membrane_nb.files
    import membrane_nb.restart
    import membrane_nb.stats

    scene = tmp_path / "in.yaml"
    scene.write_text(TINY)
    out = tmp_path / "r.nc"
    if moment == "rename":
        real = os.replace

        def replace(a, b):
            real(a, b)
            os.kill(os.getpid(), signal.SIGTERM)

        monkeypatch.setattr(membrane_nb.files.os, "replace", replace)
    elif moment == "return":
        real_discard = membrane_nb.restart.discard

        def discard(path):  # called by the command right after write_netcdf returns
            real_discard(path)
            if path.name.endswith(".checkpoint") and out.is_file():
                os.kill(os.getpid(), signal.SIGTERM)

        monkeypatch.setattr(membrane_nb.restart, "discard", discard)
    else:

        def summary_lines(ds):
            os.kill(os.getpid(), signal.SIGTERM)
            return []

        monkeypatch.setattr(membrane_nb.stats, "summary_lines", summary_lines)
    code, err = _main(capsys, "run", scene, "-o", out)
    assert code == 143
    assert err == [f"membrane-nb: terminated by SIGTERM; {out} had been written completely before"]
    assert _files(tmp_path) == ["in.yaml", "r.nc"]
    xr.open_dataset(out).close()


@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129), (signal.SIGINT, 130)])
@pytest.mark.parametrize("moment", ["start-up", "run"])
def test_sigterm_and_sighup_during_start_up_and_run_exit_cleanly(tmp_path, sig, code, moment):
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    cmd = [sys.executable, "-m", "membrane_nb", "run", "demo", "--set", "run.t_end=50000", "-o", str(out_dir / "r.nc")]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if moment == "start-up":
        time.sleep(0.8)  # importing the package, reading the scene
    else:
        time.sleep(6.0)  # kernels compiled (or loaded from the cache) and running
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    assert p.returncode == code, err
    assert "Traceback" not in err, err
    what = "interrupted" if sig == signal.SIGINT else "terminated by " + signal.Signals(sig).name
    assert err.strip().splitlines() == [f"membrane-nb: {what}; nothing was written"], err
    assert _files(out_dir) == []


def test_full_disk_during_a_real_netcdf_write_is_exit_1_and_no_partial_file(tmp_path):
    # RLIMIT_FSIZE makes the write fail in HDF5 exactly as a full disk does (RuntimeError: NetCDF: HDF error)
    scene = tmp_path / "big.yaml"
    scene.write_text(yaml.safe_dump(BIG))
    out_dir = tmp_path / "out"
    out_dir.mkdir()

    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (2_000_000, 2_000_000))

    p = subprocess.run(
        [sys.executable, "-m", "membrane_nb", "run", str(scene), "-o", str(out_dir / "r.nc")],
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=limit,
    )
    assert p.returncode == 1, p.stderr
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert p.stderr.startswith(f"membrane-nb: error: cannot write output {out_dir / 'r.nc'}"), p.stderr
    assert _files(out_dir) == []


# -- file modes -----------------------------------------------------------------------------------


@pytest.mark.parametrize("mask,mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_outputs_honour_the_umask(tmp_path, mask, mode):
    from membrane_nb.engine import Ensemble
    from membrane_nb.figures import draw
    from membrane_nb.scene import load_scene
    from membrane_nb.sweep.driver import run_sweep

    raw = yaml.safe_load(TINY)
    old = os.umask(mask)
    try:
        run_file = write_netcdf(membrane_nb.run(raw), tmp_path / "r.nc")
        ens = Ensemble(load_scene(raw))
        ens.save_checkpoint(tmp_path / "c.npz")
        figs = draw(run_file, tmp_path / "figs")
        sweep = run_sweep(_tiny_sweep(tmp_path, {"xi": [2.0]}), tmp_path / "sw", progress=False)
    finally:
        os.umask(old)
    written = [run_file, tmp_path / "c.npz", *figs, sweep, *sweep.parent.glob("point-*.nc")]
    assert len(written) >= 5
    for p in written:
        assert stat.S_IMODE(p.stat().st_mode) == mode, (p, oct(p.stat().st_mode))


def _tiny_sweep(tmp_path, grid):
    """A parsed sweep of the tiny scene over ``grid``."""
    from membrane_nb.sweep.config import parse_sweep

    base = tmp_path / "tiny.yaml"
    base.write_text(TINY)
    return parse_sweep({"scene": str(base), "grid": grid})


# -- figures on what it cannot draw --------------------------------------------------------------


@pytest.mark.parametrize("kind", ["text", "foreign", "sweep", "nothing", "missing", "folder"])
def test_figures_on_what_it_cannot_draw_says_what_it_needs(tmp_path, capsys, kind):
    from membrane_nb.sweep.driver import run_sweep

    src = tmp_path / "in.nc"
    if kind == "text":
        src.write_text("not netcdf at all")
    elif kind == "foreign":
        xr.Dataset({"a": ("x", np.arange(3.0))}).to_netcdf(src)
    elif kind == "sweep":
        src = run_sweep(_tiny_sweep(tmp_path, {"xi": [2.0, 3.0]}), tmp_path / "sw", progress=False)
    elif kind == "nothing":
        write_netcdf(membrane_nb.run({**yaml.safe_load(TINY), "observe": {"network": True}}), src)
    elif kind == "folder":
        src.mkdir()
    figs = tmp_path / "figs"
    code, err = _main(capsys, "figures", src, "-o", figs)
    assert code == 2
    assert len(err) == 1 and err[0].startswith("membrane-nb: error: "), err
    expected = {
        "text": "cannot be read as netCDF",
        "foreign": "was not written by membrane-nb run",
        "sweep": "the Phi(t) fit needs order_parameter at two or more times t > 0",
        "nothing": "holds nothing a panel can draw: Fig. 2a needs row_velocity (observe.row_velocity)",
        "missing": "no such file",
        "folder": "is a folder",
    }[kind]
    assert expected in err[0], err
    assert not figs.exists()


# -- sweeps: one folder, two processes; a different sweep; what a failure keeps ---------------------

BASE = {
    "model": {"N": 16, "drive": "pm"},
    "run": {"t_end": 20.0, "dt": 0.1, "realizations": 2},
    "observe": {"order_parameter": {"every": 5.0}, "traction": {"layers": [1, 2], "times": [20.0]}},
}


def _sweep_file(tmp_path, grid, name="sw.yaml", observe=None, **overrides):
    """A sweep over ``grid`` of a small PM base scene (written beside it), with dotted overrides."""
    base = {**BASE, "observe": observe or BASE["observe"]}
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(base, sort_keys=False))
    p = tmp_path / name
    p.write_text(yaml.safe_dump({"scene": "base.yaml", "set": overrides, "grid": grid}, sort_keys=False))
    return p


def _results(ds):
    return ds.drop_vars([v for v in ds.data_vars if v.startswith("timing_")]).drop_attrs()


def test_two_sweeps_into_one_folder_share_the_work_and_agree_with_a_serial_run(tmp_path):
    grid = {"xi": [2.0, 3.0, 5.0, 8.0], "sigma": [0.1, 0.2, 0.3]}
    sweep = _sweep_file(tmp_path, grid)
    cmd = [sys.executable, "-m", "membrane_nb", "sweep", str(sweep), "--no-progress", "-o"]
    subprocess.run([*cmd, str(tmp_path / "serial")], check=True, capture_output=True, timeout=600)
    ref = _results(xr.open_dataset(tmp_path / "serial" / "sweep.nc").load())
    for i in range(3):
        out = tmp_path / f"shared{i}"
        a = subprocess.Popen([*cmd, str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(0.6 + 0.4 * i)
        b = subprocess.Popen([*cmd, str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for p in (a, b):
            _, err = p.communicate(timeout=600)
            assert p.returncode == 0, err
        xr.testing.assert_identical(ref, _results(xr.open_dataset(out / "sweep.nc").load()))
        assert not list(out.glob(".point-*.part"))


def test_a_starting_sweep_never_deletes_a_file_another_process_is_writing(tmp_path):
    from membrane_nb.files import file_lock
    from membrane_nb.sweep import load_sweep
    from membrane_nb.sweep.grid import points

    sweep = _sweep_file(tmp_path, {"xi": [2.0, 3.0, 5.0]})
    out = tmp_path / "out"
    (out / ".locks").mkdir(parents=True)
    key = points(load_sweep(sweep))[1].key
    theirs = out / f".point-{key}.nc.x1y2z3.part"  # another process is writing this point
    cmd = [sys.executable, "-m", "membrane_nb", "sweep", str(sweep), "-o", str(out), "--no-progress"]
    with file_lock(out / ".locks" / f"point-{key}.lock"):
        theirs.write_bytes(b"\x89HDF being written")
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 300
        while len(list(out.glob("point-*.nc"))) < 2 and p.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)
        assert p.poll() is None, p.communicate()  # it waits for the point it cannot take
        assert theirs.exists()  # and leaves the other process's file alone
        assert not (out / f"point-{key}.nc").exists()
    # the other process "died" without finishing: the waiting sweep runs the point itself
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    assert len(list(out.glob("point-*.nc"))) == 3 and (out / "sweep.nc").exists()
    assert not list(out.glob(".point-*.part"))  # the stale file is removed once its lock is free


def test_a_different_sweep_does_not_replace_sweep_nc_without_force(tmp_path, capsys):
    first = _sweep_file(tmp_path, {"xi": [2.0, 3.0]}, "a.yaml")
    other = _sweep_file(tmp_path, {"xi": [2.0, 4.0]}, "b.yaml")
    out = tmp_path / "out"
    assert _main(capsys, "sweep", first, "-o", out, "--no-progress")[0] == 0
    before = (out / "sweep.nc").read_bytes()
    code, err = _main(capsys, "sweep", other, "-o", out, "--no-progress")
    assert code == 2 and len(err) == 1 and "holds a different sweep" in err[0] and "--force" in err[0]
    assert (out / "sweep.nc").read_bytes() == before and len(list(out.glob("point-*.nc"))) == 2
    assert _main(capsys, "sweep", first, "-o", out, "--no-progress")[0] == 0  # the same sweep again: fine
    assert _main(capsys, "sweep", other, "-o", out, "--no-progress", "--force")[0] == 0
    ds = xr.open_dataset(out / "sweep.nc")
    assert ds.xi.values.tolist() == [2.0, 4.0]
    ds.close()


def test_a_diverging_point_is_named_and_finished_points_are_kept(tmp_path, capsys):
    sweep = _sweep_file(
        tmp_path,
        {"kappa": [0.1, 1.0]},
        **{"run.dt": 12.5, "run.t_end": 2500.0, "run.allow_unstable_dt": True, "model.sigma": 0.0},
        observe={"order_parameter": {"times": [2500.0]}},
    )
    out = tmp_path / "out"
    code, err = _main(capsys, "sweep", sweep, "-o", out, "--no-progress")
    assert code == 3 and len(err) == 1, err
    assert "grid point (kappa=[1.0, 1.0])" in err[0] and "1 of 2 points are complete" in err[0], err
    assert "nothing was written" not in err[0]
    assert len(list(out.glob("point-*.nc"))) == 1 and not (out / "sweep.nc").exists()


def test_ctrl_c_in_a_sweep_says_which_points_were_kept(tmp_path):
    sweep = _sweep_file(
        tmp_path, {"xi": [2.0, 3.0, 5.0]}, **{"run.t_end": 100000.0}, observe={"order_parameter": {"times": [1e5]}}
    )
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "membrane_nb", "sweep", str(sweep), "-o", str(out), "--no-progress"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(5.0)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("membrane-nb: interrupted; ") and "of 3 points are complete" in last, err
    assert not list(out.glob(".point-*.part"))
