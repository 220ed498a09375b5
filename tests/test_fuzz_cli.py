"""Random bytes, random YAML documents and random ``--set`` lists through ``cli.main``.

For ``run``, ``sweep`` and ``figures``: never a traceback (``main`` returns a status and prints
one line), never a file left behind, and the input never modified. Inputs that happen to be valid
(and would start a real run) are set aside: what is tested is how the command fails.
"""

import hashlib
import io
import re
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from membrane_nb import cli
from membrane_nb.params import SceneError
from membrane_nb.scene import SCHEMA, load_scene, parse_assignment, require_observables
from membrane_nb.sweep import load_sweep

SETTINGS = settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow]
)
BASE = "model: {N: 6}\nrun: {t_end: 1, dt: 0.5, realizations: 1}\nobserve: {order_parameter: {times: [1]}}\n"

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=6),
    st.sampled_from(["auto", "AUTO", "pm", "ldm", "1e-3", "heun", "float32", "fixed", "[1, 1]"]),
)
values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=3),
    max_leaves=6,
)
keys = st.sampled_from(
    list(SCHEMA)
    + [f"{s}.{k}" for s, ks in SCHEMA.items() for k in ks]
    + [f"observe.{k}.{x}" for k, v in SCHEMA["observe"].items() if isinstance(v, dict) for x in v]
    + ["N", "dt", "modle.N", "model.N.x", "", "run..dt", "observe.traction.layers.0"]
)
sections = st.dictionaries(
    st.sampled_from(["model", "run", "observe", "scene", "grid", "set", "extra"]),
    st.dictionaries(st.sampled_from([k for ks in SCHEMA.values() for k in ks] + ["xi", "times"]), values, max_size=4)
    | values,
    max_size=4,
)


def _digest(folder: Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir()) if p.is_file()}


def _call(argv) -> tuple[int, str]:
    err, out = io.StringIO(), io.StringIO()
    with redirect_stderr(err), redirect_stdout(out):
        try:
            code = cli.main([str(a) for a in argv])
        except SystemExit as exc:  # argparse usage errors
            code = exc.code
    return code, err.getvalue()


def _check(folder: Path, argv, before: dict) -> None:
    code, err = _call(argv)
    assert isinstance(code, int) and code != 0, (code, err)
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert re.match(r"membrane-nb( \w+)?: error: ", err), err
    assert _digest(folder) == before  # input untouched, nothing new written
    assert sorted(p.name for p in folder.iterdir()) == sorted(before)


def _valid_scene(path: Path, sets=()) -> bool:
    try:
        require_observables(load_scene(path, dict(parse_assignment(s) for s in sets)))
        return True
    except SceneError:
        return False


def _valid_sweep(path: Path) -> bool:
    try:
        load_sweep(path)
        return True
    except SceneError:
        return False


@SETTINGS
@given(data=st.binary(max_size=300), command=st.sampled_from(["run", "sweep", "figures"]))
def test_random_bytes(tmp_path_factory, data, command):
    folder = tmp_path_factory.mktemp("bytes")
    src = folder / ("in.nc" if command == "figures" else "in.yaml")
    src.write_bytes(data)
    if command == "run":
        assume(not _valid_scene(src))
    if command == "sweep":
        assume(not _valid_sweep(src))
    _check(folder, [command, src, "-o", folder / "out"], _digest(folder))


@SETTINGS
@given(doc=sections, command=st.sampled_from(["run", "sweep"]))
def test_random_yaml_documents(tmp_path_factory, doc, command):
    folder = tmp_path_factory.mktemp("yaml")
    src = folder / "in.yaml"
    src.write_text(yaml.safe_dump(doc, allow_unicode=True))
    assume(not (_valid_scene(src) if command == "run" else _valid_sweep(src)))
    _check(folder, [command, src, "-o", folder / "out"], _digest(folder))


@SETTINGS
@given(
    sets=st.lists(
        st.tuples(keys, values).map(lambda kv: f"{kv[0]}={yaml.safe_dump(kv[1], default_flow_style=True).strip()}")
        | st.text(max_size=12),
        min_size=1,
        max_size=4,
    )
)
def test_random_set_lists(tmp_path_factory, sets):
    folder = tmp_path_factory.mktemp("set")
    src = folder / "in.yaml"
    src.write_text(BASE)
    try:
        valid = _valid_scene(src, sets)
    except SceneError:
        valid = False
    assume(not valid)
    argv = ["run", src, "-o", folder / "out.nc"]
    for s in sets:
        argv += ["--set", s]
    _check(folder, argv, _digest(folder))
