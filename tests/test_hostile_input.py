"""Hostile input: bounded work whatever a scene or sweep file holds, and the messages that name what was written.

An alias bomb, a 75 MB list, a 1 GB file or an endless device each end in one line on standard error,
exit status 2 and nothing written, in seconds and under 200 MB (measured on a child process, with a
1 GiB address-space limit as a safety net for the machine the tests share).
"""

import json
import os
import subprocess
import sys
import tracemalloc

import pytest
import xarray as xr
import yaml

from membrane_nb import cli, params, yamlfile
from membrane_nb.params import MAX_TIMES, SceneError, short
from membrane_nb.scene import load_scene, parse_assignment, parse_yaml, require_observables
from membrane_nb.sweep import load_sweep, open_sweep, run_sweep
from membrane_nb.sweep.config import parse_sweep
from membrane_nb.sweep.grid import points

TINY = {
    "model": {"N": 6},
    "run": {"t_end": 20.0, "dt": 0.5, "realizations": 1},
    "observe": {"order_parameter": {"times": [2.0]}},
}
TINY_YAML = yaml.safe_dump(TINY)

LIMIT_S = 10.0  # the acceptance bound of issue 27, as a generous timeout
PEAK_MB = 200
ADDRESS_SPACE = 2**30


def _bomb(levels: int = 9) -> str:
    """A flow list of ``levels`` anchored lists, each holding nine aliases of the one before ("billion laughs")."""
    parts = ["&a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    parts += [f"&a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, levels)]
    return "[" + ", ".join(parts) + "]"


# Runs the command of its arguments and prints its exit status, seconds and peak RSS. The tests start
# it rather than the command itself: ru_maxrss survives exec and counts the pages a child shares with
# the process it was forked from (a pytest process of some hundred MB); forked from this small one,
# the command's own peak is what is measured. The address-space limit holds for the command too.
LAUNCHER = """
import json, os, resource, signal, subprocess, sys, time
limit_s, space, argv = float(sys.argv[1]), int(sys.argv[2]), sys.argv[3:]
resource.setrlimit(resource.RLIMIT_AS, (space, space))
t0 = time.monotonic()
proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
while True:
    pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
    if pid:
        break
    if time.monotonic() - t0 > limit_s:
        os.kill(proc.pid, signal.SIGKILL)
        _, status, usage = os.wait4(proc.pid, 0)
        break
    time.sleep(0.02)
proc.returncode = os.waitstatus_to_exitcode(status)
seconds = time.monotonic() - t0
print(json.dumps([proc.returncode, seconds, usage.ru_maxrss / 1024]))
"""


def _bounded(tmp_path, *argv) -> tuple[int, list[str], float, float]:
    """Run ``python -m membrane_nb ARGV`` in ``tmp_path``: (exit status, stderr lines, seconds, peak RSS in MB).

    The command is killed after LIMIT_S and may address at most ADDRESS_SPACE bytes; its peak resident
    size is its own ``ru_maxrss`` (``os.wait4``), taken by LAUNCHER.
    """
    command = [sys.executable, "-m", "membrane_nb", *map(str, argv)]
    launched = subprocess.run(
        [sys.executable, "-c", LAUNCHER, str(LIMIT_S), str(ADDRESS_SPACE), *command],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        errors="replace",
        timeout=LIMIT_S + 60,
    )
    assert launched.returncode == 0, launched.stderr[-2000:]
    code, seconds, peak = json.loads(launched.stdout)
    return code, launched.stderr.strip().splitlines(), seconds, peak


def _sparse(path, header: bytes, size: int = 2**30) -> None:
    path.write_bytes(header)
    os.truncate(path, size)  # a hole: no disk used, but 1 GB to whoever reads it


def _hostile(tmp_path, case: str) -> tuple[list, str]:
    """Write the input of ``case`` under ``tmp_path``: (the command line, a fragment of its message)."""
    bomb = _bomb()
    out = tmp_path / "o.nc"
    aliases = "YAML aliases expand to more than 100000 nodes"
    if case == "bomb-kappa":
        (tmp_path / "s.yaml").write_text(f"model:\n  kappa: {bomb}\nobserve: {{network: true}}\n")
        return ["run", "s.yaml", "-o", out], "s.yaml: line 2: " + aliases
    if case == "bomb-seed":
        (tmp_path / "s.yaml").write_text(f"run:\n  seed: {bomb}\nobserve: {{network: true}}\n")
        return ["run", "s.yaml", "-o", out], "s.yaml: line 2: " + aliases
    if case == "bomb-set-kappa":
        return ["run", "demo", "--set", f"model.kappa={bomb}", "-o", out], "--set model.kappa: value "
    if case == "bomb-set-seed":
        return ["run", "demo", "--set", f"run.seed={bomb}", "-o", out], "--set run.seed: value "
    if case == "bomb-sweep":
        (tmp_path / "sw.yaml").write_text(f"scene: demo\ngrid:\n  xi: {bomb}\n")
        return ["sweep", "sw.yaml", "-o", tmp_path / "o"], "sw.yaml: line 3: " + aliases
    if case == "list-75MB":
        head = "model: {N: 8}\nrun: {t_end: 1, dt: 0.1}\nobserve:\n  order_parameter:\n    times:\n"
        (tmp_path / "s.yaml").write_text(head + "    - 1.0\n" * (75 * 2**20 // 10))
        return ["run", "s.yaml", "-o", out], "s.yaml: is 78643"
    if case == "list-75MB-top":  # 75 MB of "- 1.0" lines, nothing else
        (tmp_path / "s.yaml").write_text("- 1.0\n" * (75 * 2**20 // 6))
        return ["run", "s.yaml", "-o", out], "a scene file may have at most 1048576 bytes"
    if case == "sparse-1GB":
        _sparse(tmp_path / "s.yaml", b"model: {N: 8}\nobserve: {network: true}\n")
        return ["run", "s.yaml", "-o", out], "s.yaml: is 1073741824 bytes; a scene file may have at most 1048576"
    if case == "sparse-1GB-netcdf":  # a run's output given as a scene is still named as such
        _sparse(tmp_path / "s.yaml", b"CDF\x01\x00\x00\x00\x00")
        return ["run", "s.yaml", "-o", out], "s.yaml: is a netCDF file, not a scene YAML file"
    if case == "sparse-1GB-sweep":
        _sparse(tmp_path / "sw.yaml", b"scene: demo\ngrid: {xi: [2.0]}\n")
        return ["sweep", "sw.yaml", "-o", tmp_path / "o"], "sw.yaml: is 1073741824 bytes; a sweep file"
    if case == "dev-zero":  # no size to stat, and no end
        return ["run", "/dev/zero", "-o", out], "/dev/zero: is more than 1048576 bytes"
    raise AssertionError(case)


@pytest.mark.parametrize(
    "case",
    [
        "bomb-kappa",
        "bomb-seed",
        "bomb-set-kappa",
        "bomb-set-seed",
        "bomb-sweep",
        "list-75MB",
        "list-75MB-top",
        "sparse-1GB",
        "sparse-1GB-netcdf",
        "sparse-1GB-sweep",
        "dev-zero",
    ],
)
def test_hostile_inputs_end_in_one_line_in_seconds_and_little_memory(tmp_path, case):
    argv, fragment = _hostile(tmp_path, case)
    before = sorted(p.name for p in tmp_path.iterdir())
    code, err, seconds, peak = _bounded(tmp_path, *argv)
    assert seconds < LIMIT_S and code == 2, (code, seconds, err[-3:])
    assert len(err) == 1 and err[0].startswith("membrane-nb: error: "), err
    assert fragment in err[0], (fragment, err[0][:300])
    assert len(err[0]) < 600, err[0][:300]  # the message quotes a bounded preview, not the value
    assert peak < PEAK_MB, f"peak RSS {peak:.0f} MB"
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


# -- the limits, while parsing -----------------------------------------------------------------------


def test_aliases_count_what_they_repeat_and_are_refused_past_the_node_limit():
    anchor = "[" + ", ".join(["1"] * 999) + "]"  # 1000 nodes
    ok = f"a: &x {anchor}\nb: [{', '.join(['*x'] * 50)}]\n"
    raw = parse_yaml(ok)
    assert len(raw["b"]) == 50 and raw["b"][0] is raw["a"]  # constructed once, shared
    with pytest.raises(SceneError, match=r"^line 2: YAML aliases expand to more than 100000 nodes \(alias \*x"):
        parse_yaml(f"a: &x {anchor}\nb: [{', '.join(['*x'] * 100)}]\n")


def test_a_list_is_refused_while_it_is_composed_at_the_node_limit(monkeypatch):
    monkeypatch.setattr(yamlfile, "MAX_YAML_NODES", 1000)  # the limit parse_yaml reads
    text = "times:\n" + "".join(f"  - {i}\n" for i in range(5000))
    # the root mapping, its key and its list are 3 nodes: item 997 (line 999) is the 1001st
    with pytest.raises(SceneError, match=r"^line 999: has more than 1000 YAML values .* written with every:"):
        parse_yaml(text)
    assert parse_yaml("times:\n" + "".join(f"  - {i}\n" for i in range(997)))["times"][-1] == 996


def test_the_documented_limits_hold_together():
    # a list written in YAML holds fewer than MAX_YAML_NODES times: MAX_TIMES only through every
    assert params.MAX_YAML_BYTES == 2**20 and params.MAX_YAML_NODES == 100_000 < MAX_TIMES
    flow = "[" + ", ".join(f"{0.5 * i:.1f}" for i in range(params.MAX_YAML_NODES)) + "]"
    assert len(flow) < params.MAX_YAML_BYTES  # in flow style the node limit comes first
    with pytest.raises(SceneError, match="more than 100000 YAML values"):
        parse_assignment(f"observe.order_parameter.times={flow}")
    with open(os.path.join(os.path.dirname(__file__), "..", "docs", "scenes.md")) as f:
        doc = f.read()
    assert "## Limits" in doc and "1048576 bytes" in doc and "100 000 nodes" in doc


def test_a_set_value_larger_than_the_size_limit_is_refused_before_it_is_parsed():
    value = "a" * (2**20 + 1)
    with pytest.raises(SceneError, match=r"^--set model.drive: value 'aaaa.*\(1048577 characters\): the YAML text has"):
        parse_assignment(f"model.drive={value}")


def test_an_alias_inside_its_own_anchor_is_refused(tmp_path, capsys):
    code = cli.main(["run", "demo", "--set", "model.kappa=&a [*a, 1]", "-o", str(tmp_path / "o.nc")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert "alias *a is used inside its own anchor &a (line 1)" in err[0]
    (tmp_path / "r.yaml").write_text("model: &m\n  N: 8\n  xi: *m\nobserve: {network: true}\n")
    with pytest.raises(SceneError, match=r"r.yaml: line 3: alias \*m is used inside its own anchor &m \(line 1\)"):
        load_scene(tmp_path / "r.yaml")


def test_an_integer_with_more_digits_than_python_reads_is_one_line(tmp_path, capsys):
    code = cli.main(["run", "demo", "--set", "run.seed=1" + "0" * 5000, "-o", str(tmp_path / "o.nc")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and len(err[0]) < 400, err
    assert "--set run.seed: value '1000" in err[0] and "an integer of 5001 digits; at most 4300" in err[0]
    assert not (tmp_path / "o.nc").exists()


# -- messages quote a bounded preview ------------------------------------------------------------------


def test_short_builds_only_a_bounded_preview_of_a_huge_value():
    x = ["lol"] * 9
    for _ in range(6):
        x = [x] * 9  # 9**7 = 4.8 million strings, shared: its repr would be 33 MB
    tracemalloc.start()
    text = short(x)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert text == "[" * 7 + "'lol', " * 7 + "'" + "... (list of 9 items)"  # the first 57 characters of repr
    assert peak < 100_000, peak
    # what fits is repr itself; a cut value says how long it is
    assert short([1, 2.5, "a", None, (3,), {"k": True}]) == repr([1, 2.5, "a", None, (3,), {"k": True}])
    assert short("x" * 100) == "'" + "x" * 56 + "... (100 characters)"
    loop: list = []
    loop.append(loop)
    assert short(loop) == "[[...]]"
    assert short(10**5000) == "<an integer of about 5001 digits>"  # repr() itself refuses it


def test_the_keys_a_message_names_are_cut(tmp_path):
    # a 500 kB key (written as an explicit key, "? KEY", which has no length limit)
    p = tmp_path / "k.yaml"
    p.write_text(f"model:\n  ? {'x' * 500_000}\n  : 1\nobserve: {{network: true}}\n")
    with pytest.raises(SceneError) as info:
        load_scene(p)
    assert str(info.value).startswith("model.xxxx") and "unknown key" in str(info.value)
    assert len(str(info.value)) < 400


# -- item 7: whole-number grid values of N are integers -------------------------------------------------


def test_whole_float_grid_values_of_n_become_ints(tmp_path):
    (tmp_path / "n.yaml").write_text(
        "scene: demo\n"
        "set: {run.t_end: 1.0, run.dt: 0.5, run.realizations: 2, observe: {order_parameter: {times: [1.0]}}}\n"
        "grid: {N: [8.0, 12]}\n"
    )
    cfg = load_sweep(tmp_path / "n.yaml")
    assert cfg.grid == (("N", (8, 12)),) and [type(v) for v in cfg.grid[0][1]] == [int, int]
    assert [type(p.raw["model"]["N"]) for p in points(cfg)] == [int, int]
    tree = open_sweep(run_sweep(cfg, tmp_path / "out", progress=False))
    assert isinstance(tree, xr.DataTree) and set(tree.children) == {"N8", "N12"}
    root = tree.to_dataset(inherit=False)
    assert root.N.values.tolist() == [8, 12] and root.N.dtype.kind == "i"
    # from Python too, NumPy scalars included; a value that is not whole stays refused
    import numpy as np

    base = {"run.t_end": 1.0, "run.realizations": 1, "observe": {"order_parameter": {"times": [1.0]}}}
    cfg = parse_sweep({"scene": "demo", "set": base, "grid": {"N": [np.float64(16.0), np.int64(8)]}})
    assert cfg.grid == (("N", (16, 8)),) and [type(v) for v in cfg.grid[0][1]] == [int, int]
    with pytest.raises(SceneError, match=r"grid point \(N=16.5\): model.N: expected an integer, got 16.5"):
        parse_sweep({"scene": "demo", "set": base, "grid": {"N": [16.5, 12]}})


# -- item 9: messages that name what was written --------------------------------------------------------


def test_a_duplicate_anchor_names_the_anchor_and_both_lines(tmp_path, capsys):
    text = "model:\n  N: 8\n  xi: &x 2.0\nrun:\n  t_end: 1\nobserve:\n  piv_interval: &x 1.0\n"
    with pytest.raises(SceneError, match=r"^not valid YAML at line 7: anchor &x defined twice \(lines 3 and 7\)"):
        parse_yaml(text)
    (tmp_path / "a.yaml").write_text(text)
    code = cli.main(["run", str(tmp_path / "a.yaml"), "-o", str(tmp_path / "o.nc")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "a.yaml: not valid YAML at line 7: anchor &x defined twice" in err[0]


def test_times_one_step_apart_are_written_with_the_digits_that_differ():
    with pytest.raises(SceneError) as info:
        load_scene(TINY, {"observe.order_parameter.times": [1.0, 1.0000000001]})
    assert "times 1 and 1.0000000001 are the same step of dt = 0.5" in str(info.value)
    with pytest.raises(SceneError, match=r"time 20.0000001 is outside \[0, t_end = 20\]"):
        load_scene(TINY, {"observe.order_parameter.times": [20.0000001]})


def test_a_piv_error_for_times_from_every_names_every():
    with pytest.raises(SceneError) as info:
        load_scene(TINY, {"observe.velocity": "piv", "observe.order_parameter": {"every": 10}})
    msg = str(info.value)
    assert msg.startswith("observe.order_parameter.every: time 0 is earlier than observe.piv_interval = 1"), msg
    assert "every starts at t = 0" in msg
    with pytest.raises(SceneError, match=r"^observe.order_parameter.times: time 0.5 is earlier"):
        load_scene(TINY, {"observe.velocity": "piv", "observe.order_parameter.times": [0.5]})


def test_nothing_to_record_names_the_scene_file_or_built_in_scene(tmp_path, capsys):
    p = tmp_path / "quiet.yaml"
    p.write_text("model: {N: 6}\nrun: {t_end: 1, dt: 0.5}\n")
    code = cli.main(["run", str(p), "-o", str(tmp_path / "o.nc")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith(f"membrane-nb: error: {p}: observe: nothing to record"), err
    code = cli.main(["run", "demo", "--set", "observe={}", "-o", str(tmp_path / "o.nc")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and err[0].startswith("membrane-nb: error: demo: observe: nothing to record"), err
    with pytest.raises(SceneError) as info:
        require_observables(load_scene(p))
    assert info.value.where == str(p)
    assert not (tmp_path / "o.nc").exists()
