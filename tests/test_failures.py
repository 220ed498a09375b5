"""Runs that fail: interrupted, out of disk, diverging. Nothing half-written is ever left."""

import errno
import signal
import subprocess
import sys
import time

import xarray as xr

from membrane_nb import cli

SCENE = "model: {N: 6}\nrun: {t_end: 50, dt: 0.5, realizations: 1}\nobserve: {order_parameter: {times: [50]}}\n"


def _scene(tmp_path):
    folder = tmp_path / "in"
    folder.mkdir()
    (folder / "s.yaml").write_text(SCENE)
    return str(folder / "s.yaml")


def test_ctrl_c_during_run_exits_cleanly_without_a_file(tmp_path):
    out = tmp_path / "long.nc"
    p = subprocess.Popen(
        [sys.executable, "-m", "membrane_nb", "run", "demo", "--set", "run.t_end=20000", "--progress", "-o", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    first = p.stderr.read(1)  # the progress bar's first output: the run has started
    assert first, "no progress output"
    time.sleep(0.5)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    err = err.replace("\r", "\n")  # the progress bar redraws with carriage returns
    assert p.returncode == 130
    assert "Traceback" not in err and err.strip().splitlines()[-1] == "membrane-nb: interrupted; nothing was written"
    assert list(tmp_path.iterdir()) == []


def test_full_disk_gives_one_line_and_no_partial_file(tmp_path, monkeypatch, capsys):
    def full(self, path, *args, **kwargs):
        with open(path, "wb") as fh:
            fh.write(b"\x89HDF half a file")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(xr.Dataset, "to_netcdf", full)
    scene = _scene(tmp_path)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    code = cli.main(["run", scene, "-o", str(out_dir / "r.nc")])
    err = capsys.readouterr().err
    assert code == 1
    assert err.strip() == "membrane-nb: error: cannot write output: No space left on device"
    assert list(out_dir.iterdir()) == []


def test_unwritable_folder_is_reported_before_the_run(tmp_path, capsys):
    code = cli.main(["run", "demo", "-o", str(tmp_path / "missing" / "r.nc")])
    err = capsys.readouterr().err
    assert code == 2 and "does not exist" in err and len(err.strip().splitlines()) == 1


def test_divergence_on_the_command_line_writes_nothing(tmp_path, capsys):
    out = tmp_path / "d.nc"
    code = cli.main(
        [
            "run",
            _scene(tmp_path),
            "--set",
            "run.dt=12.5",
            "--set",
            "run.t_end=2500",
            "--set",
            "observe.order_parameter.times=[2500]",
            "--set",
            "run.allow_unstable_dt=true",
            "--set",
            "kappa=1.0",
            "-o",
            str(out),
        ]
    )
    err = capsys.readouterr().err
    assert code == 3
    assert "in step" in err and "nothing was written" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()
