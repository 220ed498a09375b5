"""Long runs: check-points from the command line and the API, resumption after a kill, continuation.

Every test compares a run that was interrupted (SIGKILL, SIGTERM, Ctrl-C, a kill during a
check-point write) or continued (``--continue-from``) with the same scene run straight
through, variable by variable and bit for bit: the random streams are pure functions of
(seed, realization, step, cell), so nothing else is acceptable.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import yaml

import membrane_nb
from membrane_nb import checkpoint, restart
from membrane_nb.engine import Ensemble
from membrane_nb.io import to_dataset, write_netcdf
from membrane_nb.params import SceneError
from membrane_nb.scene import load_scene

from .helpers import assert_files_equal

CLI = [sys.executable, "-m", "membrane_nb"]


def every_observable(t_end: float, piv: bool = True) -> dict:
    """An observe section with every observable kind, at times spread over [0, t_end]."""
    times = [round(t_end * f, 6) for f in (0.1, 0.35, 0.6, 1.0)]
    return {
        **({"velocity": "piv", "piv_interval": 0.5} if piv else {}),
        "row_velocity": {"times": times},
        "order_parameter": {"times": times[:3]},
        "traction": {"layers": [0, 2], "times": times[1:]},
        "velocity_correlation": {"rows": [0, 4], "max_lag": 3, "times": [times[0], times[3]]},
        "snapshot": {"times": [times[1], times[3]]},
        "network": True,
        "final_state": True,
    }


def scene_file(tmp_path: Path, name: str, model: dict, run: dict, observe: dict) -> Path:
    p = tmp_path / f"{name}.yaml"
    p.write_text(yaml.safe_dump({"model": model, "run": run, "observe": observe}, sort_keys=False))
    return p


def assert_datasets_equal(x: xr.Dataset, y: xr.Dataset) -> None:
    assert set(x.variables) == set(y.variables)
    for k in x.variables:
        u, v = x[k].values, y[k].values
        assert u.dtype == v.dtype and u.shape == v.shape, k
        assert u.tobytes() == v.tobytes() if u.dtype.kind not in "OUS" else (u == v).all(), k


def reference_file(scene_path: Path, out: Path) -> Path:
    """The uninterrupted run, in this process."""
    return write_netcdf(membrane_nb.run(scene_path, include_timing=False), out)


def checkpoint_step(path: Path) -> int:
    with np.load(path) as z:
        return int(z["step"])


# ------------------------------------------------------------------ SIGKILL at random moments


KILLED = {
    # precision, integrator, t_end: about 8 s of kernel work on 2 cores of the CI machine, so
    # that five kills (each about 1 s of work after the process's first check-point) leave some
    "float64-euler": ("float64", "euler", 2400.0),
    "float32-euler": ("float32", "euler", 2300.0),
    "float64-heun": ("float64", "heun", 1400.0),
    "float32-heun": ("float32", "heun", 1500.0),
}


def _identity(path: Path):
    return (path.stat().st_ino, path.stat().st_mtime_ns) if path.exists() else None


# make test kills the two variants that cover both precisions and both integrators; the other
# two, about 35 s each, run with the validate tests (make test-all), so that CI stays well inside
# its time
_IN_MAKE_TEST = ("float64-euler", "float32-heun")


@pytest.mark.parametrize(
    "variant", [v if v in _IN_MAKE_TEST else pytest.param(v, marks=pytest.mark.validate) for v in KILLED]
)
def test_sigkill_at_five_random_moments_then_the_same_command_equals_an_uninterrupted_run(tmp_path, variant):
    precision, integrator, t_end = KILLED[variant]
    model = {"N": 32, "kappa": [0.25, 0.75], "epsilon": 0.2, "sigma": 0.02, "drive": "pm", "xi": 8.0}
    run = {"t_end": t_end, "dt": 0.05, "realizations": 8, "precision": precision, "integrator": integrator}
    sc = scene_file(tmp_path, "long", model, run, every_observable(t_end))
    out = tmp_path / "out.nc"
    ckpt = restart.checkpoint_path(out)
    # a check-point every 0.3 s and kills within 0.3 s of the first: each process advances the run by
    # at most about 0.6 s, so five kills stay well inside it on a fast machine too (with 1 s, a CI
    # machine twice as fast as usual finished the run before the fifth kill)
    every = 0.3
    cmd = [*CLI, "run", str(sc), "-o", str(out), "--checkpoint-every", str(every)]
    rng = np.random.default_rng(sorted(KILLED).index(variant))
    steps = []
    for moment in rng.uniform(0.0, every, size=5):
        before = _identity(ckpt)
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        # once this process has written a check-point of its own (it is running, whatever its
        # start-up took), kill it at a random moment of the next interval: between two
        # check-points, or while it writes one
        deadline = time.monotonic() + 120
        while _identity(ckpt) == before:
            assert p.poll() is None and time.monotonic() < deadline, "no check-point was written"
            time.sleep(0.002)
        time.sleep(float(moment))
        p.send_signal(signal.SIGKILL)
        p.wait()
        assert not out.exists(), "the run finished before its kill: make it longer"
        steps.append(checkpoint_step(ckpt))
    assert steps == sorted(set(steps)) and steps[0] > 0, steps  # every kill kept more of the run
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert f"resuming from t = {steps[-1] * 0.05:g} (step {steps[-1]} of" in done.stdout
    assert not ckpt.exists() and not checkpoint.stale_partials(ckpt)
    assert_files_equal(out, reference_file(sc, tmp_path / "ref.nc"))
    with xr.open_dataset(out) as ds:
        assert ds.attrs["stats_resumed_from_step"] == steps[-1]
        assert ds.attrs["stats_steps"] == round(t_end / 0.05) - steps[-1]  # only the rest was computed


# ------------------------------------------------------------------ SIGTERM, Ctrl-C, progress


def _wait_for(path: Path, proc: subprocess.Popen, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert proc.poll() is None and time.monotonic() < deadline, "no check-point appeared"
        time.sleep(0.01)


@pytest.fixture(scope="module")
def signalled(tmp_path_factory):
    """A run of about 2.5 s of kernel work (20000 steps) and its uninterrupted file."""
    folder = tmp_path_factory.mktemp("signalled")
    model = {"N": 64, "kappa": [0.25, 0.75], "sigma": 0.02}
    run = {"t_end": 1000.0, "dt": 0.05, "realizations": 8}
    sc = scene_file(folder, "s", model, run, every_observable(1000.0))
    return sc, reference_file(sc, folder / "ref.nc")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_a_signal_writes_a_checkpoint_before_the_run_stops_and_the_rerun_resumes_with_a_progress_bar(
    tmp_path, sig, signalled
):
    sc, ref = signalled
    out = tmp_path / "out.nc"
    ckpt = restart.checkpoint_path(out)
    cmd = [*CLI, "run", str(sc), "-o", str(out), "--checkpoint-every", "0.5"]
    # a new session: SIGINT is not ignored there as it is for background jobs of a shell
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    _wait_for(ckpt, p)
    first = checkpoint_step(ckpt)
    time.sleep(0.2)
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 128 + sig, err
    kept = checkpoint_step(ckpt)
    assert first < kept < 20000  # written on the signal, not only by the interval
    assert f"check-point {ckpt} kept at t = {kept * 0.05:g}; run the same command again to resume" in err
    assert len(err.strip().splitlines()) == 1 and not out.exists()
    if sig != signal.SIGTERM:  # the same check-point as SIGTERM's: resume it once
        return
    done = subprocess.run([*cmd, "--progress"], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert f"resuming from t = {kept * 0.05:g} (step {kept} of 20000)" in done.stdout
    assert f"{kept}/20000" in done.stderr  # the progress bar starts at the resumed step
    assert_files_equal(out, ref)


@pytest.fixture
def ctrl_c_raises():
    """SIGINT as in an interactive session: a shell's background jobs (CI) start with it ignored."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


def test_ctrl_c_in_python_writes_the_checkpoint_and_run_resumes_and_removes_it(tmp_path, capsys, ctrl_c_raises):
    sc = load_scene(
        {
            "model": {"N": 12, "sigma": 0.05, "kappa": [0.25, 0.75]},
            "run": {"t_end": 40.0, "dt": 0.1, "realizations": 3},
            "observe": every_observable(40.0),
        }
    )
    ckpt = tmp_path / "run.ckpt"
    sent = []

    def interrupt_once(step, end):  # Ctrl-C once the run is past step 150
        if step >= 150 and not sent:
            sent.append(step)
            signal.raise_signal(signal.SIGINT)

    with pytest.raises(KeyboardInterrupt) as exc:
        restart.execute(sc, restart.Plan(checkpoint=ckpt, checkpoint_every=3600, progress=interrupt_once))
    saved = checkpoint_step(ckpt)
    assert saved >= 150 and f"check-point {ckpt} kept at t = {saved * 0.1:g}" in exc.value.kept_note
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # handlers put back
    ds = membrane_nb.run(sc, include_timing=True, checkpoint=ckpt)
    assert f"resuming from t = {saved * 0.1:g} (step {saved} of 400)" in capsys.readouterr().err
    assert ds.attrs["stats_resumed_from_step"] == saved and not ckpt.exists()
    direct = membrane_nb.run(sc, include_timing=True)
    assert_datasets_equal(ds.drop_attrs(), direct.drop_attrs())


@pytest.mark.parametrize("stop", [35, 40, 45, 50])
def test_a_checkpoint_inside_a_piv_interval_keeps_the_start_state_it_waits_on(tmp_path, stop):
    """PIV at t = 5 with tau = 1 starts at step 40: stop before, at, inside and at the end of it."""
    obs = {"velocity": "piv", "piv_interval": 1.0, "row_velocity": {"times": [5.0, 10.0]}, "snapshot": {"times": [5.0]}}
    sc = load_scene({"model": {"N": 8, "sigma": 0.1}, "run": {"t_end": 10.0, "dt": 0.1}, "observe": obs})
    first = Ensemble(sc)
    first.run(stop_step=stop)
    first.save_checkpoint(tmp_path / "c.npz")
    assert (40 <= stop < 50) == bool(first.observer.piv_saved)
    resumed = restart.execute(sc, restart.Plan(checkpoint=tmp_path / "c.npz"))
    direct = Ensemble(sc).run()
    for k in direct.data:
        assert direct.data[k].tobytes() == resumed.data[k].tobytes(), k


def test_the_progress_callback_of_a_resumed_run_starts_at_the_resumed_step(tmp_path):
    sc = load_scene({"model": {"N": 8}, "run": {"t_end": 10.0, "dt": 0.1}, "observe": {"final_state": True}})
    first = Ensemble(sc)
    first.run(stop_step=37)
    first.save_checkpoint(tmp_path / "c.npz")
    seen = []
    restart.execute(sc, restart.Plan(checkpoint=tmp_path / "c.npz", progress=lambda s, e: seen.append((s, e))))
    assert seen[0] == (37, 100) and seen[-1] == (100, 100)


# ------------------------------------------------------------------ damaged and foreign check-points


def _short_scene(tmp_path: Path, name: str = "short", **run) -> Path:
    r = {"t_end": 20.0, "dt": 0.1, "realizations": 2, **run}
    return scene_file(tmp_path, name, {"N": 10, "sigma": 0.05}, r, every_observable(20.0))


def _savez(path: Path, **arrays) -> None:
    with open(path, "wb") as fh:  # a file name: np.savez would add .npz to it
        np.savez(fh, **arrays)


def _partial_checkpoint(sc: Path, step: int, path: Path) -> None:
    ens = Ensemble(load_scene(sc))
    ens.run(stop_step=step)
    ens.save_checkpoint(path)


def test_a_kill_during_a_checkpoint_write_leaves_the_previous_checkpoint_in_use(tmp_path, monkeypatch):
    sc = _short_scene(tmp_path)
    out = tmp_path / "out.nc"
    ckpt = restart.checkpoint_path(out)
    _partial_checkpoint(sc, 60, ckpt)
    before = ckpt.read_bytes()
    # a write interrupted inside np.savez (the exception stands for the signal): the file stays
    ens = Ensemble(load_scene(sc))
    ens.run(stop_step=120)
    real = np.savez

    def half_then_interrupted(fh, **arrays):
        real(fh, **dict(list(arrays.items())[:3]))
        raise KeyboardInterrupt

    monkeypatch.setattr(checkpoint.np, "savez", half_then_interrupted)
    with pytest.raises(KeyboardInterrupt):
        ens.save_checkpoint(ckpt)
    monkeypatch.undo()
    assert ckpt.read_bytes() == before and not checkpoint.stale_partials(ckpt)
    # SIGKILL during a write leaves its temporary file: a truncated copy of a later check-point
    later = tmp_path / "later.npz"
    ens.save_checkpoint(later)
    tmp = ckpt.parent / f".{ckpt.name}.abcd1234.part"
    tmp.write_bytes(later.read_bytes()[: later.stat().st_size // 2])
    done = subprocess.run([*CLI, "run", str(sc), "-o", str(out)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "resuming from t = 6 (step 60 of 200)" in done.stdout
    assert not tmp.exists() and not ckpt.exists()
    assert_files_equal(out, reference_file(sc, tmp_path / "ref.nc"))


@pytest.mark.parametrize(
    "damage", ["truncated", "text", "incomplete", "foreign", "other-scene", "other-version", "other-precision"]
)
def test_a_damaged_or_foreign_checkpoint_is_refused_in_one_line_and_fresh_discards_it(tmp_path, damage):
    sc = _short_scene(tmp_path)
    out = tmp_path / "out.nc"
    ckpt = restart.checkpoint_path(out)
    _partial_checkpoint(sc, 60, ckpt)
    if damage == "truncated":
        ckpt.write_bytes(ckpt.read_bytes()[:1000])
    elif damage == "text":
        ckpt.write_text("model: {N: 8}\n")
    elif damage == "incomplete":
        _savez(ckpt, format=np.array(checkpoint.FORMAT))
    elif damage == "foreign":
        _savez(ckpt, u=np.zeros(3))
    elif damage == "other-scene":
        _partial_checkpoint(_short_scene(tmp_path, "other", seed=99), 60, ckpt)
    elif damage == "other-version":
        with np.load(ckpt) as z:
            arrays = dict(z)
        arrays["version"] = np.array("0.0.1")
        _savez(ckpt, **arrays)
    else:
        _partial_checkpoint(_short_scene(tmp_path, "f32", precision="float32"), 60, tmp_path / "f32.npz")
        with np.load(tmp_path / "f32.npz") as z:
            arrays = dict(z)
        with np.load(ckpt) as z:
            arrays["scene_text"] = z["scene_text"]
        _savez(ckpt, **arrays)
    cmd = [*CLI, "run", str(sc), "-o", str(out)]
    bad = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert bad.returncode == 2 and not out.exists()
    assert len(bad.stderr.strip().splitlines()) == 1 and "Traceback" not in bad.stderr
    why = {
        "truncated": "not a readable check-point",
        "text": "not a readable check-point (not an .npz archive)",
        "incomplete": "incomplete check-point (no version, u, step, status, scene_text, scene_name, observed)",
        "foreign": "not a check-point of format",
        "other-scene": "belongs to a different scene",
        "other-version": "written by membrane_nb 0.0.1",
        "other-precision": "does not match this run's float64",
    }[damage]
    assert why in bad.stderr and "pass --fresh to discard it" in bad.stderr and str(ckpt) in bad.stderr
    if damage != "truncated":  # --fresh once (a few seconds each)
        return
    fresh = subprocess.run([*cmd, "--fresh"], capture_output=True, text=True, timeout=300)
    assert fresh.returncode == 0, fresh.stderr
    assert "resuming" not in fresh.stdout and not ckpt.exists()
    assert_files_equal(out, reference_file(sc, tmp_path / "ref.nc"))


def test_checkpoint_every_without_a_value_is_the_default_interval(tmp_path, monkeypatch):
    from membrane_nb import cli

    assert cli._parser().parse_args(["run", "demo", "--checkpoint-every"]).checkpoint_every == "auto"
    assert cli._parser().parse_args(["sweep", "s.yaml", "--checkpoint-every", "2.5"]).checkpoint_every == 2.5
    # the default interval: 300 s, or 100 times the last save when that is longer
    auto, fixed = checkpoint.Periodic(tmp_path / "a.npz"), checkpoint.Periodic(tmp_path / "b.npz", 2.0)
    assert (auto.every, fixed.every) == (checkpoint.DEFAULT_EVERY, 2.0) == (300.0, 2.0)
    ens = Ensemble(load_scene({"model": {"N": 6}, "run": {"t_end": 1.0}, "observe": {"final_state": True}}))
    clock = iter([0.0, 0.5, 10.0, 17.0, 20.0, 20.25, 30.0, 30.5])  # perf_counter before and after each save
    monkeypatch.setattr(checkpoint.time, "perf_counter", lambda: next(clock))
    for p in (auto, fixed):
        p.save(ens.state, ens.observer)
        assert p.every == (300.0 if p is auto else 2.0)  # 0.5 s and 0.25 s: under 1 % of the interval
        p.save(ens.state, ens.observer)
    assert auto.every == 700.0 and fixed.every == 2.0  # a 7 s save stretches only the default


def test_a_scene_written_differently_but_equal_resumes(tmp_path):
    sc = _short_scene(tmp_path)
    _partial_checkpoint(sc, 60, tmp_path / "c.npz")
    same = load_scene(sc, {"run.t_end": 20, "model.N": 10.0})  # 20 for 20.0: other YAML, the same scene
    assert same.text != load_scene(sc).text
    ens = Ensemble(same)
    assert restart.resume(ens, tmp_path / "c.npz") and ens.step == 60


def test_checkpoint_options_are_checked(tmp_path):
    sc = _short_scene(tmp_path)
    for value in ("0", "-1", "soon", "nan", "inf"):
        bad = subprocess.run(
            [*CLI, "run", str(sc), "-o", str(tmp_path / "o.nc"), "--checkpoint-every", value],
            capture_output=True,
            text=True,
        )
        assert bad.returncode == 2 and "--checkpoint-every: must be a number of seconds > 0 or auto" in bad.stderr
    with pytest.raises(SceneError, match="checkpoint_every: needs a check-point file"):
        membrane_nb.run(sc, checkpoint_every=5)


# ------------------------------------------------------------------ --continue-from


def _continued(tmp_path: Path, drive: str, integrator: str, piv: bool):
    model = {"N": 10, "drive": drive, "sigma": 0.05, "kappa": [0.25, 0.75], "epsilon": 0.1}
    run = {"t_end": 30.0, "dt": 0.1, "realizations": 3, "integrator": integrator}
    full = {"model": model, "run": run, "observe": every_observable(30.0, piv)}
    first = {
        "model": model,
        "run": {**run, "t_end": 18.0},
        "observe": {
            **{k: v for k, v in full["observe"].items() if not isinstance(v, dict)},
            **{
                k: {**v, "times": [t for t in v["times"] if t <= 18.0]}
                for k, v in full["observe"].items()
                if isinstance(v, dict) and any(t <= 18.0 for t in v["times"])
            },
            "final_state": True,
        },
    }
    first["observe"].pop("network")
    return first, full


@pytest.mark.parametrize("drive", ["ldm", "pm"])
@pytest.mark.parametrize("integrator", ["euler", "heun"])
def test_continue_from_equals_the_direct_run_bit_for_bit(tmp_path, drive, integrator):
    first, full = _continued(tmp_path, drive, integrator, piv=integrator == "heun")
    part = write_netcdf(membrane_nb.run(first, include_timing=False), tmp_path / "first.nc")
    continued = membrane_nb.run(full, include_timing=False, continue_from=part)
    direct = membrane_nb.run(full, include_timing=False)
    assert_datasets_equal(continued, direct)
    xr.testing.assert_identical(continued, direct)
    a = write_netcdf(continued, tmp_path / "continued.nc")
    b = write_netcdf(direct, tmp_path / "direct.nc")
    assert a.read_bytes() == b.read_bytes()  # the same file, byte for byte (variables in the same order)
    # the copied observations are the first run's, the later ones new
    with xr.open_dataset(part) as ds:
        assert ds.t_row_velocity.values.tolist() == [3.0, 10.5, 18.0]
    assert continued.t_row_velocity.values.tolist() == [3.0, 10.5, 18.0, 30.0]


def test_continue_from_on_the_command_line_and_its_refusals(tmp_path):
    first, full = _continued(tmp_path, "ldm", "euler", piv=True)
    a = scene_file(tmp_path, "first", first["model"], first["run"], first["observe"])
    b = scene_file(tmp_path, "full", full["model"], full["run"], full["observe"])
    part, out = tmp_path / "first.nc", tmp_path / "full.nc"
    assert subprocess.run([*CLI, "run", str(a), "-o", str(part)], capture_output=True).returncode == 0
    done = subprocess.run([*CLI, "run", str(b), "-o", str(out), "--continue-from", str(part)], capture_output=True)
    assert done.returncode == 0, done.stderr
    assert f"continuing {part} from t = 18 to t_end = 30" in done.stdout.decode()
    assert_files_equal(out, reference_file(b, tmp_path / "ref.nc"))

    # a refusal on the command line: one line, exit status 2, nothing written
    other = scene_file(tmp_path, "other", full["model"], {**full["run"], "seed": 3}, full["observe"])
    r = subprocess.run(
        [*CLI, "run", str(other), "-o", str(tmp_path / "x.nc"), "--continue-from", str(part)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and not (tmp_path / "x.nc").exists()
    assert f"run.seed: is 3 here but 2012 in {part}" in r.stderr


def test_continue_from_refuses_what_it_cannot_continue_bit_for_bit(tmp_path):
    first, full = _continued(tmp_path, "ldm", "euler", piv=True)
    part = write_netcdf(membrane_nb.run(first, include_timing=False), tmp_path / "first.nc")

    def refused(scene: dict, source: Path = part) -> str:
        with pytest.raises(SceneError) as exc:
            membrane_nb.run(scene, continue_from=source)
        return str(exc.value)

    def changed(section: str, **kv) -> dict:
        return {**full, section: {**full[section], **kv}}

    assert "model.sigma: is 0.1 here but 0.05 in" in refused(changed("model", sigma=0.1))
    assert "run.precision: is 'float32' here but 'float64'" in refused(changed("run", precision="float32"))
    assert "run.t_end: must be later than" in refused(first)
    rv = {"times": [3.0, 10.0, 30.0]}
    assert "observe.row_velocity.times: t = 10 is within" in refused(changed("observe", row_velocity=rv))
    assert "observe.traction.layers: differs from" in refused(
        changed("observe", traction={"layers": [1], "times": [10.5, 18.0, 30.0]})
    )
    assert "observe.piv_interval: differs from" in refused(changed("observe", piv_interval=1.0))
    assert "needs the PIV start state at t = 17.8" in refused(
        changed("observe", row_velocity={"times": [3.0, 10.5, 18.0, 18.3]})
    )
    no_traction = {**first, "observe": {k: v for k, v in first["observe"].items() if k != "traction"}}
    write_netcdf(membrane_nb.run(no_traction), tmp_path / "nt.nc")
    assert "observe.traction: asks for t = 10.5, within the run of" in refused(full, tmp_path / "nt.nc")
    # a run without its final state, and a file that is not a run
    without = {**first, "observe": {**first["observe"], "final_state": False}}
    write_netcdf(membrane_nb.run(without), tmp_path / "nf.nc")
    assert "holds no final state; run it with observe.final_state: true" in refused(full, tmp_path / "nf.nc")
    (tmp_path / "x.nc").write_text("model: {}")
    assert "cannot be read as a run file" in refused(full, tmp_path / "x.nc")


def test_a_continued_run_can_itself_be_checkpointed_and_resumed(tmp_path):
    first, full = _continued(tmp_path, "pm", "heun", piv=False)
    part = write_netcdf(membrane_nb.run(first, include_timing=False), tmp_path / "first.nc")
    sc = load_scene(full)
    ens = Ensemble(sc)
    restart.continue_from_file(ens, part)
    ens.run(stop_step=250)
    ens.save_checkpoint(tmp_path / "c.npz")
    ds = membrane_nb.run(full, include_timing=False, checkpoint=tmp_path / "c.npz", continue_from=part)
    assert_datasets_equal(ds, membrane_nb.run(full, include_timing=False))


def test_final_state_holds_the_state_in_the_runs_precision_and_the_step():
    sc = {"model": {"N": 6}, "run": {"t_end": 1.0, "dt": 0.1, "realizations": 2, "precision": "float32"}}
    ens = Ensemble(load_scene({**sc, "observe": {"final_state": True}}))
    ds = to_dataset(ens.run(), include_timing=False)
    assert ds.final_displacement.dtype == np.float32 and int(ds.final_step) == 10
    u = ens.u  # (R, 2, N, N): cell n * N + m, component c
    assert np.array_equal(ds.final_displacement.values[1, 2 * 6 + 5], u[1, :, 2, 5])


def test_a_foreign_file_named_like_a_checkpoint_is_never_loaded_by_the_api(tmp_path):
    sc = _short_scene(tmp_path)
    ckpt = tmp_path / "c.npz"
    ckpt.write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(checkpoint.CheckpointError, match="not a readable check-point"):
        membrane_nb.run(sc, checkpoint=ckpt)
    assert ckpt.exists()  # refused, not removed: the user decides


# ------------------------------------------------------------------ sweeps


def _sweep_file(tmp_path: Path, t_end: float, N: int = 32) -> Path:
    base = scene_file(
        tmp_path,
        "base",
        {"N": N, "kappa": [0.25, 0.75], "sigma": 0.02},
        {"t_end": t_end, "dt": 0.05, "realizations": 8},
        {k: v for k, v in every_observable(t_end).items() if k != "final_state"},
    )
    sweep = {"scene": str(base), "grid": {"xi": [4.0, 8.0]}}
    p = tmp_path / "sw.yaml"
    p.write_text(yaml.safe_dump(sweep, sort_keys=False))
    return p


def _without_timing(ds: xr.Dataset) -> xr.Dataset:
    return ds.drop_vars([v for v in ds.data_vars if v.startswith("timing_")])


def test_a_sweep_killed_while_a_point_runs_continues_that_point_from_its_checkpoint(tmp_path):
    from membrane_nb.sweep import load_sweep, run_sweep

    t_end = 1000.0  # about 3 s of kernel work per point
    sw = _sweep_file(tmp_path, t_end, N=64)
    out = tmp_path / "killed"
    cmd = [*CLI, "sweep", str(sw), "-o", str(out), "--checkpoint-every", "1", "--no-progress"]
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while not list(out.glob("point-*.nc.checkpoint")):
        assert p.poll() is None and time.monotonic() < deadline, "no check-point was written"
        time.sleep(0.005)
    time.sleep(0.5)
    p.send_signal(signal.SIGKILL)
    p.wait()
    (ckpt,) = out.glob("point-*.nc.checkpoint")
    kept = checkpoint_step(ckpt)
    point = out / ckpt.name[: -len(".checkpoint")]
    assert kept > 0 and not point.exists()
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert f"resumed from its check-point at step {kept}" in done.stdout
    with xr.open_dataset(point) as ds:  # fewer kernel steps than from scratch: the kept ones were not redone
        assert ds.attrs["stats_resumed_from_step"] == kept
        assert ds.attrs["stats_steps"] == round(t_end / 0.05) - kept
    assert not list(out.glob("*.checkpoint"))
    ref = run_sweep(load_sweep(sw), tmp_path / "ref", progress=False)
    with xr.open_dataset(out / "sweep.nc") as a, xr.open_dataset(ref) as b:
        xr.testing.assert_identical(_without_timing(a.load()), _without_timing(b.load()))


def test_a_sweep_on_dask_workers_continues_from_checkpoints_and_replaces_a_damaged_one(tmp_path, capsys):
    from membrane_nb.sweep import load_sweep, run_sweep
    from membrane_nb.sweep.grid import points

    cfg = load_sweep(_sweep_file(tmp_path, 20.0))
    ref = xr.open_dataset(run_sweep(cfg, tmp_path / "ref", progress=False)).load()
    out = tmp_path / "dask"
    out.mkdir()
    good, bad = points(cfg)
    ens = Ensemble(load_scene(good.raw))
    ens.run(stop_step=150)
    ens.save_checkpoint(restart.checkpoint_path(out / good.filename))
    restart.checkpoint_path(out / bad.filename).write_bytes(b"PK\x03\x04 damaged")
    path = run_sweep(cfg, out, workers=1, progress=False, checkpoint_every=0.001)
    printed = capsys.readouterr().out
    assert f"{good.label}: resumed from its check-point at step 150" in printed
    assert f"{bad.label}: " in printed and "not a readable check-point" in printed and "ran from t = 0" in printed
    with xr.open_dataset(out / good.filename) as ds:
        assert ds.attrs["stats_steps"] == 400 - 150
    with xr.open_dataset(out / bad.filename) as ds:  # the worker wrote check-points as it ran
        assert ds.attrs["stats_steps"] == 400 and ds.attrs["stats_checkpoint_saves"] >= 1
    assert not list(out.glob("*.checkpoint"))
    xr.testing.assert_identical(_without_timing(ref), _without_timing(xr.open_dataset(path).load()))


# ------------------------------------------------------------------ signals after the last step, failed saves


def test_a_signal_while_the_output_is_written_waits_for_it(tmp_path, monkeypatch):
    from membrane_nb import cli, io

    sc = _short_scene(tmp_path)
    out = tmp_path / "out.nc"
    real = io.to_dataset

    def terminated_meanwhile(*args, **kw):
        signal.raise_signal(signal.SIGTERM)  # arrives after the last step, before the file exists
        return real(*args, **kw)

    monkeypatch.setattr(io, "to_dataset", terminated_meanwhile)
    status = cli.main(["run", str(sc), "-o", str(out), "--checkpoint-every", "100"])
    assert status == 128 + signal.SIGTERM
    assert not restart.checkpoint_path(out).exists()  # the output is whole: nothing to resume
    monkeypatch.undo()
    assert_files_equal(out, reference_file(sc, tmp_path / "ref.nc"))


def test_ctrl_c_while_the_dataset_is_built_in_python_keeps_a_checkpoint_of_the_end(
    tmp_path, monkeypatch, capsys, ctrl_c_raises
):
    from membrane_nb import api

    sc = load_scene(_short_scene(tmp_path))
    real = api.to_dataset

    def interrupted_meanwhile(*args, **kw):
        signal.raise_signal(signal.SIGINT)
        return real(*args, **kw)

    monkeypatch.setattr(api, "to_dataset", interrupted_meanwhile)
    ckpt = tmp_path / "c.npz"
    with pytest.raises(KeyboardInterrupt) as exc:
        membrane_nb.run(sc, checkpoint=ckpt, include_timing=False)
    assert checkpoint_step(ckpt) == 200 and "kept at t = 20" in exc.value.kept_note
    monkeypatch.undo()
    ds = membrane_nb.run(sc, checkpoint=ckpt, include_timing=False)
    assert "resuming from t = 20 (step 200 of 200)" in capsys.readouterr().err and not ckpt.exists()
    assert_datasets_equal(ds, membrane_nb.run(sc, include_timing=False))


def test_a_failed_save_is_reported_once_and_the_run_goes_on(tmp_path, monkeypatch, capsys):
    import errno

    sc = load_scene(_short_scene(tmp_path))
    calls = []
    real = checkpoint.save

    def full_disk_after_two(*args):
        calls.append(1)
        if len(calls) > 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(*args)

    monkeypatch.setattr(checkpoint, "save", full_disk_after_two)
    result = restart.execute(sc, restart.Plan(checkpoint=tmp_path / "c.npz", checkpoint_every=1e-9))
    err = capsys.readouterr().err
    assert len(calls) > 3 and err.count("\n") == 1
    assert f"check-point {tmp_path / 'c.npz'} could not be written (No space left on device)" in err
    assert "the previous one is kept and the run goes on" in err
    assert checkpoint_step(tmp_path / "c.npz") > 0  # the second save
    direct = Ensemble(sc).run()
    for k in direct.data:
        assert direct.data[k].tobytes() == result.data[k].tobytes(), k


def test_a_checkpoint_folder_that_does_not_exist_is_refused_before_the_run(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        membrane_nb.run(_short_scene(tmp_path), checkpoint=tmp_path / "nodir" / "c.npz")
    for bad in (True, -1.0, float("nan"), "soon"):
        with pytest.raises(SceneError, match="checkpoint_every: must be a number of seconds > 0 or 'auto'"):
            membrane_nb.run(_short_scene(tmp_path), checkpoint=tmp_path / "c.npz", checkpoint_every=bad)
    ds = membrane_nb.run(_short_scene(tmp_path), checkpoint=tmp_path / "c.npz", checkpoint_every=np.int64(5))
    assert ds.sizes["realization"] == 2


def test_a_checkpoint_left_beside_a_complete_output_is_removed(tmp_path):
    sc = _short_scene(tmp_path)
    out = tmp_path / "out.nc"
    reference_file(sc, out)  # as if killed between writing the output and removing the check-point
    _partial_checkpoint(sc, 60, restart.checkpoint_path(out))
    again = subprocess.run([*CLI, "run", str(sc), "-o", str(out)], capture_output=True, text=True)
    assert again.returncode == 2 and "exists; pass --force" in again.stderr
    assert not restart.checkpoint_path(out).exists()
