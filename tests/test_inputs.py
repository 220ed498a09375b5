"""Inputs are never destroyed, and the scene that runs is the scene the user wrote.

Every bad input is one line on standard error, the documented exit status, and nothing written.
"""

import errno
import os
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import yaml

import membrane_nb
from membrane_nb import cli
from membrane_nb.params import SceneError
from membrane_nb.scene import load_scene
from membrane_nb.sweep import load_sweep

TINY = "model: {N: 6}\nrun: {t_end: 2, dt: 0.5, realizations: 1}\nobserve: {order_parameter: {times: [2]}}\n"
SWEEP = "scene: base.yaml\ngrid:\n  xi: [2.0, 5.0]\n"


def _main(capsys, *argv):
    """Run the CLI in this process; return (exit status, the stderr lines)."""
    code = cli.main([str(a) for a in argv])
    err = capsys.readouterr().err.strip().splitlines()
    return code, err


def _one_line(err, *fragments):
    assert len(err) == 1, err
    assert err[0].startswith("membrane-nb: error: "), err
    for f in fragments:
        assert f in err[0], (f, err[0])


def _tree(folder: Path) -> dict:
    """Every file under ``folder`` with its bytes: what must not change."""
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture
def scene(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text(TINY)
    return p


# -- an output that is the input ------------------------------------------------------------------


@pytest.mark.parametrize("spelling", ["same", "symlink", "dotdot", "relative"])
def test_run_refuses_to_write_over_its_scene_file_even_with_force(tmp_path, scene, capsys, monkeypatch, spelling):
    (tmp_path / "sub").mkdir()
    out = {
        "same": scene,
        "symlink": tmp_path / "link.yaml",
        "dotdot": tmp_path / "sub" / ".." / "s.yaml",
        "relative": "s.yaml",
    }[spelling]
    if spelling == "symlink":
        (tmp_path / "link.yaml").symlink_to(scene)
    monkeypatch.chdir(tmp_path)
    before = _tree(tmp_path)
    code, err = _main(capsys, "run", scene, "-o", out, "--force")
    assert code == 2
    _one_line(err, "is the input file")
    assert _tree(tmp_path) == before


def test_sweep_and_figures_refuse_their_inputs_as_output(tmp_path, capsys):
    (tmp_path / "base.yaml").write_text(TINY)
    sweep = tmp_path / "sw.yaml"
    sweep.write_text(SWEEP)
    before = _tree(tmp_path)
    for out in (sweep, tmp_path / "base.yaml"):
        code, err = _main(capsys, "sweep", sweep, "-o", out, "--no-progress")
        assert code == 2
        _one_line(err, "is the input file")
    assert _tree(tmp_path) == before
    ds = membrane_nb.run(TINY_MAPPING)
    run_file = tmp_path / "r.nc"
    membrane_nb.io.write_netcdf(ds, run_file)
    before = _tree(tmp_path)
    code, err = _main(capsys, "figures", run_file, "-o", run_file)
    assert code == 2
    _one_line(err, "is the input file")
    assert _tree(tmp_path) == before


TINY_MAPPING = yaml.safe_load(TINY)


# -- duplicate keys ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text,key,line",
    [
        ("model: {N: 8, N: 12}\nobserve: {network: true}\n", "model.N", 1),
        ("model:\n  N: 8\nrun: {t_end: 1}\nmodel:\n  c0: 3\n", "model", 4),
        ("observe:\n  traction:\n    layers: [1]\n    layers: [2]\n", "observe.traction.layers", 4),
    ],
)
def test_duplicate_keys_at_any_depth_are_one_line_errors(tmp_path, capsys, text, key, line):
    p = tmp_path / "d.yaml"
    p.write_text(text)
    with pytest.raises(SceneError, match=rf"line {line}: duplicate key {key} "):
        load_scene(p)
    code, err = _main(capsys, "run", p, "-o", tmp_path / "o.nc")
    assert code == 2
    _one_line(err, f"duplicate key {key}", f"line {line}")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["d.yaml"]


def test_duplicate_keys_in_sweep_files_and_set_values(tmp_path, capsys):
    (tmp_path / "base.yaml").write_text(TINY)
    sweep = tmp_path / "sw.yaml"
    sweep.write_text("scene: base.yaml\ngrid:\n  xi: [2.0]\n  xi: [3.0]\n")
    with pytest.raises(SceneError, match=r"line 4: duplicate key grid.xi \(first written at line 3\)"):
        load_sweep(sweep)
    code, err = _main(capsys, "run", tmp_path / "base.yaml", "--set", "observe.traction={layers: [1], layers: [2]}")
    assert code == 2
    _one_line(err, "duplicate key layers")


def test_yaml_anchors_and_merge_keys_are_not_duplicates(tmp_path):
    p = tmp_path / "m.yaml"
    p.write_text(
        "model: {N: 6}\nrun: {t_end: 1, dt: 0.5, realizations: 1}\n"
        "observe:\n  order_parameter: &op {times: [1]}\n  row_velocity: {<<: *op, times: [0.5]}\n"
    )
    sc = load_scene(p)
    assert sc.observe.row_velocity.times == (0.5,) and sc.observe.order_parameter.times == (1.0,)


# -- empty scenes, scenes that record nothing -----------------------------------------------------


@pytest.mark.parametrize("text", ["", "# only a comment\n", "\n\n"])
def test_an_empty_scene_file_is_an_error(tmp_path, capsys, text):
    p = tmp_path / "empty.yaml"
    p.write_text(text)
    code, err = _main(capsys, "run", p, "-o", tmp_path / "o.nc")
    assert code == 2
    _one_line(err, "empty.yaml: the scene is empty")
    assert not (tmp_path / "o.nc").exists()


def test_a_scene_that_records_nothing_is_an_error(tmp_path, capsys):
    p = tmp_path / "quiet.yaml"
    p.write_text("model: {N: 6}\nrun: {t_end: 1, dt: 0.5}\n")
    code, err = _main(capsys, "run", p, "-o", tmp_path / "o.nc")
    assert code == 2
    _one_line(err, "observe: nothing to record")
    with pytest.raises(SceneError, match="observe: nothing to record"):
        membrane_nb.run({"model": {"N": 6}, "run": {"t_end": 1, "dt": 0.5}})


# -- --set: sections, values and bare keys -------------------------------------------------------


@pytest.mark.parametrize(
    "assignment,fragment",
    [
        ("model=3", "model: is a section; set one of its keys"),
        ("model.N.x=3", "model.N.x: model.N is a value, not a section; set it as model.N=VALUE"),
        ("observe.traction=5", "observe.traction: is a section"),
        ("run.dt=AUTO", "run.dt: write auto in lower case"),
        ("run.dt=fast", "run.dt: expected a number > 0 or auto"),
        ("modle.N=3", "did you mean 'model'?"),
    ],
)
def test_set_errors_say_what_is_wrong(scene, capsys, assignment, fragment):
    code, err = _main(capsys, "run", scene, "--set", assignment)
    assert code == 2
    _one_line(err, fragment)
    assert "(allowed: )" not in err[0]


def test_long_values_are_cut_in_messages(scene, capsys):
    values = ", ".join(str(i / 10) for i in range(20000))  # about 130 KB, echoed whole before
    code, err = _main(capsys, "run", scene, "--set", f"model.kappa=[{values}]")
    assert code == 2
    _one_line(err, "model.kappa: expected a number or [kappa_min, kappa_max], got [0.0, 0.1")
    assert len(err[0]) < 300


# -- numbers from NumPy, ranges of integers ------------------------------------------------------


def test_numpy_scalars_are_accepted_and_mean_the_same():
    plain = membrane_nb.run(TINY_MAPPING, N=8, delta=0.1, include_timing=False)
    numpy = membrane_nb.run(TINY_MAPPING, N=np.int64(8), delta=np.float64(0.1), include_timing=False)
    xr.testing.assert_identical(plain, numpy)
    sc = load_scene(TINY_MAPPING, {"model.sigma": np.float32(0.1), "run.realizations": np.int32(2)})
    assert sc.model.sigma == float(np.float32(0.1)) and sc.run.realizations == 2
    assert isinstance(sc.run.realizations, int)
    sc = load_scene(TINY_MAPPING, {"observe.order_parameter.times": np.array([1.0, 2.0])})
    assert sc.observe.order_parameter.times == (1.0, 2.0)
    assert "times:\n    - 1.0" in sc.text or "times: [1.0, 2.0]" in sc.text


def test_seed_range_is_stated_and_realization_indices_cannot_overflow():
    with pytest.raises(SceneError, match=r"run.seed: must be an integer in \[0, 2\*\*63 - 1"):
        load_scene(TINY_MAPPING, {"run.seed": 2**63})
    load_scene(TINY_MAPPING, {"run.seed": 2**63 - 1})
    load_scene(TINY_MAPPING, {"run.first_realization": 2**63 - 2, "run.realizations": 2})
    with pytest.raises(SceneError, match="run.realizations: first_realization \\+ realizations - 1"):
        load_scene(TINY_MAPPING, {"run.first_realization": 2**63 - 2, "run.realizations": 3})


def test_unknown_builtin_scene_gets_a_suggestion(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, err = _main(capsys, "run", "dem")
    assert code == 2
    _one_line(err, "did you mean 'demo'?")
    code, err = _main(capsys, "run", "fig3-heterogenous")
    _one_line(err, "did you mean 'fig3-heterogeneous'?")
    assert list(tmp_path.iterdir()) == []


def test_yaml_errors_name_the_file_once(tmp_path, capsys):
    p = tmp_path / "bad.yaml"
    p.write_text("model: {N: 6\nrun: [\n")
    code, err = _main(capsys, "run", p)
    assert code == 2
    _one_line(err, "not valid YAML at line")
    assert err[0].count("bad.yaml") == 1


# -- the base scene of a sweep --------------------------------------------------------------------


def test_sweep_base_scene_is_read_relative_to_the_sweep_file(tmp_path, monkeypatch):
    folder = tmp_path / "sweeps"
    folder.mkdir()
    (folder / "base.yaml").write_text(TINY.replace("N: 6", "N: 7"))
    (folder / "sw.yaml").write_text(SWEEP)
    elsewhere = tmp_path / "cwd"
    elsewhere.mkdir()
    (elsewhere / "base.yaml").write_text(TINY.replace("N: 6", "N: 9"))  # a decoy in the working directory
    monkeypatch.chdir(elsewhere)
    cfg = load_sweep(Path("..") / "sweeps" / "sw.yaml")
    assert cfg.base["model"]["N"] == 7
    (folder / "base.yaml").unlink()
    with pytest.raises(SceneError, match="no such file .*base.yaml .*relative path is read from the sweep"):
        load_sweep(Path("..") / "sweeps" / "sw.yaml")


# -- files that are not YAML text ---------------------------------------------------------------


def _netcdf(path):
    xr.Dataset({"a": ("x", np.arange(3.0))}).to_netcdf(path, engine="netcdf4")


@pytest.mark.parametrize("kind", ["binary", "utf16", "netcdf", "folder"])
@pytest.mark.parametrize("command", ["run", "sweep"])
def test_files_that_are_not_yaml_text_are_one_line_errors(tmp_path, capsys, kind, command):
    p = tmp_path / "input.yaml"
    if kind == "binary":
        p.write_bytes(bytes(range(256)) * 4)
    elif kind == "utf16":
        p.write_text(TINY, encoding="utf-16")
    elif kind == "netcdf":
        _netcdf(p)
    else:
        p.mkdir()
    before = _tree(tmp_path)
    code, err = _main(capsys, command, p, "-o", tmp_path / "out")
    assert code == 2
    _one_line(
        err, {"binary": "not a UTF-8", "utf16": "not a UTF-8", "netcdf": "is a netCDF file", "folder": "folder"}[kind]
    )
    assert _tree(tmp_path) == before and not (tmp_path / "out").exists()


# -- sizes the machine cannot hold ----------------------------------------------------------------


@pytest.mark.parametrize(
    "assignment,fragments",
    [
        ("model.N=100000", ("the run needs about", "is available")),
        ("run.realizations=1e11", ("the run needs about", "is available")),
        ("model.N=1e20", ("model.N: must be an integer in [2, 2**31 - 1]",)),
    ],
)
def test_runs_too_large_for_memory_are_refused_before_allocating(scene, capsys, assignment, fragments):
    code, err = _main(capsys, "run", scene, "--set", assignment, "-o", scene.parent / "o.nc")
    assert code == 2
    _one_line(err, *fragments)
    assert not (scene.parent / "o.nc").exists()


@pytest.mark.parametrize(
    "raw",
    [
        {
            "model": {"N": 96, "epsilon": 0.2},
            "run": {"t_end": 1.0, "dt": 0.5, "realizations": 12, "integrator": "heun"},
            "observe": {"snapshot": {"times": [0.5, 1.0]}, "network": True, "order_parameter": {"every": 0.5}},
        },
        {
            "model": {"N": 128},
            "run": {"t_end": 2.0, "dt": 0.5, "realizations": 16},
            "observe": {"traction": {"layers": [3, 4], "times": [1.0, 2.0]}, "order_parameter": {"every": 0.5}},
        },
        {
            "model": {"N": 64, "epsilon": 0.3},
            "run": {"t_end": 5.0, "dt": 0.5, "realizations": 8, "precision": "float32"},
            "observe": {"snapshot": {"times": [1, 2, 3, 4, 5]}},
        },
    ],
    ids=["heun-epsilon-snapshots-network", "kappa-traction", "float32-epsilon-snapshots"],
)
def test_memory_estimate_is_close_to_the_measured_peak(raw):
    # measured: the estimate is 1.03-1.18 times the peak tracemalloc sees (NumPy reports its arrays)
    import tracemalloc

    from membrane_nb.engine import Ensemble
    from membrane_nb.io import to_dataset
    from membrane_nb.memory import estimate

    sc = load_scene(raw)
    Ensemble(load_scene(raw, {"N": 6})).run()  # compile outside the measurement
    tracemalloc.start()
    to_dataset(Ensemble(sc).run())
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    est = estimate(sc)["total"]
    assert 0.9 * peak <= est <= 1.4 * peak, (est, peak)


# -- duplicates in lists ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "override,fragment",
    [
        ({"observe.order_parameter.times": [1, 1]}, "time 1 is listed twice"),
        ({"observe.order_parameter.times": [1.0, 1.0000000001]}, "are the same step"),
        ({"observe.traction": {"layers": [1, 1], "times": [1]}}, "layer 1 is listed twice"),
    ],
)
def test_duplicate_times_and_layers_are_refused(override, fragment):
    with pytest.raises(SceneError, match=fragment):
        load_scene(TINY_MAPPING, override)


def test_duplicate_grid_values_are_refused(tmp_path):
    (tmp_path / "base.yaml").write_text(TINY)
    for grid in ("xi: [2, 2.0]", "kappa: [[0.5, 0.5], 0.5]"):
        sweep = tmp_path / "sw.yaml"
        sweep.write_text(f"scene: base.yaml\ngrid:\n  {grid}\n")
        with pytest.raises(SceneError, match="values must be distinct"):
            load_sweep(sweep)


# -- messages that pointed the wrong way ---------------------------------------------------------

LONG = ["--set", "run.t_end=100000", "--set", "observe.order_parameter.times=[100000]"]


@pytest.mark.parametrize("out,fragment", [("folder", "is a folder"), ("slash", "names a folder"), ("", "empty path")])
def test_run_refuses_a_folder_or_an_empty_output_before_running(tmp_path, scene, capsys, out, fragment):
    (tmp_path / "folder").mkdir()
    target = {"folder": tmp_path / "folder", "slash": f"{tmp_path}/results/", "": ""}[out]
    code, err = _main(capsys, "run", scene, *LONG, "-o", target, "--force")  # would run for minutes
    assert code == 2
    _one_line(err, fragment)
    assert not (tmp_path / "results").exists() and list((tmp_path / "folder").iterdir()) == []


def test_unreachable_scheduler_is_named_as_such(tmp_path, capsys):
    (tmp_path / "base.yaml").write_text(TINY)
    sweep = tmp_path / "sw.yaml"
    sweep.write_text(SWEEP)
    code, err = _main(
        capsys, "sweep", sweep, "-o", tmp_path / "out", "--scheduler", "tcp://127.0.0.1:9", "--no-progress"
    )
    assert code == 2
    _one_line(err, "--scheduler: cannot connect to tcp://127.0.0.1:9")


def test_a_read_only_folder_is_exit_2_for_run_and_sweep(tmp_path, capsys, monkeypatch):
    # a read-only file system (EROFS: root cannot write there either), simulated: os.access says no
    # and creating anything inside fails the way the kernel would
    (tmp_path / "base.yaml").write_text(TINY)
    sweep = tmp_path / "sw.yaml"
    sweep.write_text(SWEEP)
    ro = tmp_path / "ro"
    ro.mkdir()
    real_access, real_mkdir = os.access, Path.mkdir

    def mkdir(self, *args, **kwargs):
        if ro in self.parents:
            raise OSError(errno.EROFS, "Read-only file system", str(self))
        return real_mkdir(self, *args, **kwargs)

    monkeypatch.setattr(os, "access", lambda p, mode, **kw: False if Path(p) == ro else real_access(p, mode, **kw))
    monkeypatch.setattr(Path, "mkdir", mkdir)
    code, err = _main(capsys, "run", tmp_path / "base.yaml", "-o", ro / "r.nc")
    assert code == 2
    _one_line(err, "not writable")
    for out in (ro, ro / "sub"):
        code, err = _main(capsys, "sweep", sweep, "-o", out, "--no-progress")
        assert code == 2
        _one_line(err, "not writable")
    assert list(ro.iterdir()) == []


# -- found by an independent review ---------------------------------------------------------------


@pytest.mark.parametrize("assignment", ["model.N=1e200", f"model.N={10**200}", "model.a0=1e300", "model.c0=1e-300"])
def test_numbers_that_would_overflow_are_input_errors(scene, capsys, assignment):
    code, err = _main(capsys, "run", scene, "--set", assignment, "-o", scene.parent / "o.nc", "--force")
    assert code == 2
    _one_line(err)
    assert not (scene.parent / "o.nc").exists()


def test_an_output_name_that_is_not_utf8_is_refused_before_the_run(tmp_path, scene, capsys):
    bad = os.fsdecode(bytes(tmp_path) + b"/\xff.nc")
    code, err = _main(capsys, "run", scene, *LONG, "-o", bad)
    assert code == 2
    _one_line(err, "not valid UTF-8")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["s.yaml"]


def test_sweep_force_never_replaces_its_own_sweep_file(tmp_path, capsys):
    (tmp_path / "sw").mkdir()
    (tmp_path / "base.yaml").write_text(TINY)
    sweep = tmp_path / "sw" / "sweep.nc"  # a sweep file that happens to be named like the output
    sweep.write_text(f"scene: {tmp_path / 'base.yaml'}\ngrid:\n  xi: [2.0, 5.0]\n")
    before = sweep.read_bytes()
    code, err = _main(capsys, "sweep", sweep, "-o", tmp_path / "sw", "--force", "--no-progress")
    assert code == 2
    _one_line(err, "is the input file")
    assert sweep.read_bytes() == before and sorted(x.name for x in (tmp_path / "sw").iterdir()) == ["sweep.nc"]


def test_a_failed_scheduler_connection_creates_no_folder(tmp_path, capsys):
    (tmp_path / "base.yaml").write_text(TINY)
    sweep = tmp_path / "sw.yaml"
    sweep.write_text(SWEEP)
    code, err = _main(capsys, "sweep", sweep, "-o", tmp_path / "zz", "--scheduler", "garbage", "--no-progress")
    assert code == 2
    _one_line(err, "--scheduler: cannot connect to garbage")
    assert not (tmp_path / "zz").exists()
    # the failed client does not stay the process's default: later netCDF writes take no lock on it
    import dask
    from distributed.client import _get_global_client

    assert _get_global_client() is None and dask.config.get("scheduler", None) != "dask.distributed"
    membrane_nb.io.write_netcdf(membrane_nb.run(TINY_MAPPING), tmp_path / "after.nc")


def test_a_grid_too_large_is_refused_at_once(tmp_path):
    (tmp_path / "base.yaml").write_text(TINY)
    values = "[" + ", ".join(str(1 + i / 100) for i in range(100)) + "]"
    sweep = tmp_path / "huge.yaml"
    sweep.write_text(f"scene: base.yaml\ngrid:\n  xi: {values}\n  sigma: {values}\n  delta: [0.01, 0.02, 0.03]\n")
    with pytest.raises(SceneError, match="grid: has 30000 points"):
        parse_huge = __import__("membrane_nb.sweep.config", fromlist=["MAX_POINTS"])
        parse_huge.MAX_POINTS, old = 20_000, parse_huge.MAX_POINTS
        try:
            load_sweep(sweep)
        finally:
            parse_huge.MAX_POINTS = old


def test_grid_values_that_yaml_reads_as_strings_are_numbers(tmp_path):
    (tmp_path / "base.yaml").write_text(TINY)
    sweep = tmp_path / "sw.yaml"
    sweep.write_text("scene: base.yaml\ngrid:\n  xi: [1e-3, 2.0]\n  kappa: [[1e-1, 5e-1]]\n")
    cfg = load_sweep(sweep)
    assert cfg.grid == (("xi", (0.001, 2.0)), ("kappa", ((0.1, 0.5),)))
    (tmp_path / "same.yaml").write_text("scene: base.yaml\ngrid:\n  xi: [0.001, 2.0]\n  kappa: [[0.1, 0.5]]\n")
    from membrane_nb.sweep.grid import points

    assert [p.key for p in points(cfg)] == [p.key for p in points(load_sweep(tmp_path / "same.yaml"))]


def test_explicit_time_lists_have_the_same_limit_as_every():
    times = (np.arange(1, 1_000_002) * 0.5).tolist()
    raw = {**TINY_MAPPING, "run": {"t_end": times[-1], "dt": 0.5, "realizations": 1}}
    with pytest.raises(SceneError, match="lists 1000001 times; at most 1000000"):
        load_scene(raw, {"observe.order_parameter.times": times})


def test_other_real_number_types_are_accepted():
    from fractions import Fraction

    sc = load_scene(TINY_MAPPING, {"run.t_end": np.longdouble(2), "model.sigma": Fraction(1, 4)})
    assert sc.run.t_end == 2.0 and sc.model.sigma == 0.25 and "sigma: 0.25" in sc.text


def test_one_key_in_two_spellings_is_set_twice(tmp_path):
    with pytest.raises(SceneError, match=r"model.N: set twice \(as N and as model.N\)"):
        load_scene(TINY_MAPPING, {"N": 8, "model.N": 9})
    with pytest.raises(SceneError, match="model.N: set twice"):
        membrane_nb.run(TINY_MAPPING, {"model.N": 8}, N=9)
    with pytest.raises(SceneError, match="N: set twice"):
        membrane_nb.run(TINY_MAPPING, {"N": 8}, N=9)
    (tmp_path / "base.yaml").write_text(TINY)
    (tmp_path / "sw.yaml").write_text("scene: base.yaml\nset: {N: 8, model.N: 9}\ngrid:\n  xi: [2.0]\n")
    with pytest.raises(SceneError, match="model.N: set twice"):
        load_sweep(tmp_path / "sw.yaml")


def test_figures_refuses_an_empty_output_folder_name(tmp_path, capsys, monkeypatch):
    run_file = tmp_path / "r.nc"
    membrane_nb.io.write_netcdf(
        membrane_nb.run({**TINY_MAPPING, "observe": {"row_velocity": {"times": [2]}}}), run_file
    )
    monkeypatch.chdir(tmp_path)
    code, err = _main(capsys, "figures", run_file, "-o", "")
    assert code == 2
    _one_line(err, "empty path")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["r.nc"]
