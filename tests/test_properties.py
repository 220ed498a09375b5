"""Property tests: random invalid input never escapes as a traceback; random valid physics holds."""

import copy
import re

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from membrane_nb import cli
from membrane_nb.engine import Ensemble
from membrane_nb.model import drive_profile
from membrane_nb.params import SceneError
from membrane_nb.scene import SCHEMA, load_scene

BASE = {
    "model": {"N": 6, "drive": "pm", "kappa": [0.25, 0.75], "sigma": 0.2, "delta": 0.1},
    "run": {"t_end": 1.0, "dt": 0.1, "realizations": 1, "seed": 1},
    "observe": {"order_parameter": {"every": 0.5}, "traction": {"layers": [1], "times": [1.0]}},
}

junk = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.lists(st.integers(-5, 500), max_size=3),
    st.dictionaries(st.text(max_size=4), st.integers(), max_size=2),
)
paths = st.sampled_from(
    [("model", k) for k in SCHEMA["model"]]
    + [("run", k) for k in SCHEMA["run"]]
    + [
        ("observe", "order_parameter", "every"),
        ("observe", "traction", "layers"),
        ("observe", "traction", "times"),
        ("observe", "velocity"),
        ("observe", "piv_interval"),
        ("observe", "network"),
    ]
)
typo = st.tuples(
    st.sampled_from(["model", "run", "observe"]), st.text("abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=10)
)


def _mutate(path, value):
    raw = copy.deepcopy(BASE)
    node = raw
    for p in path[:-1]:
        node = node.setdefault(p, {})
    node[path[-1]] = value
    return raw


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(path=paths, value=junk)
def test_random_bad_values_give_scene_errors_only(path, value):
    raw = _mutate(path, value)
    try:
        load_scene(raw)
    except SceneError as exc:
        msg = str(exc)
        # one line that starts with the dotted key at fault (not always the mutated one: t_end = 0
        # makes an observation time invalid)
        assert "\n" not in msg and re.match(r"^(model|run|observe)(\.\w+)+: ", msg), msg


@settings(max_examples=60, deadline=None)
@given(section_key=typo)
def test_unknown_keys_are_errors(section_key):
    section, key = section_key
    if key in SCHEMA[section]:
        return
    raw = copy.deepcopy(BASE)
    raw[section][key] = 1
    try:
        load_scene(raw)
    except SceneError as exc:
        assert f"{section}.{key}: unknown key" in str(exc)
    else:
        raise AssertionError("an unknown key was accepted")


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(path=paths, value=junk)
def test_cli_never_tracebacks_and_never_writes_on_bad_input(tmp_path_factory, path, value):
    import yaml

    folder = tmp_path_factory.mktemp("cli")
    scene = folder / "s.yaml"
    scene.write_text(yaml.safe_dump(_mutate(path, value)))
    out = folder / "out.nc"
    try:
        load_scene(scene)
        return  # a valid scene (the value happened to be acceptable): nothing to check here
    except SceneError:
        pass
    code = cli.main(["run", str(scene), "-o", str(out)])
    assert code == 2
    assert sorted(p.name for p in folder.iterdir()) == ["s.yaml"]


@settings(max_examples=25, deadline=None)
@given(
    N=st.integers(2, 9),
    drive=st.sampled_from(["ldm", "pm"]),
    xi=st.floats(0.1, 50),
    kmin=st.floats(0.0, 1.0),
    kspan=st.floats(0.0, 1.0),
    epsilon=st.floats(0.0, 0.49),
    delta=st.floats(0.0, 0.45),
    sigma=st.floats(0.0, 1.0),
    F0=st.floats(0.0, 2.0),
    seed=st.integers(0, 2**40),
    integrator=st.sampled_from(["euler", "heun"]),
    fixed=st.booleans(),
)
def test_random_valid_scenes_balance_forces_stay_finite_and_repeat(
    N, drive, xi, kmin, kspan, epsilon, delta, sigma, F0, seed, integrator, fixed
):
    kmax = kmin + kspan
    dt = min(0.1, 10.0 / (4 * kmax)) if kmax > 0 else 0.1
    raw = {
        "model": {
            "N": N,
            "drive": drive,
            "xi": xi,
            "kappa": [kmin, kmax],
            "epsilon": epsilon,
            "delta": delta,
            "sigma": sigma,
            "F0": F0,
            "far_edge": "fixed" if fixed else "free",
        },
        "run": {"t_end": 20 * dt, "dt": dt, "realizations": 2, "seed": seed, "integrator": integrator},
    }
    sc = load_scene(raw)
    a, b = Ensemble(sc), Ensemble(sc)
    f = a.spring_forces()
    assert np.abs(f.sum(axis=(2, 3))).max() < 1e-9 * max(1.0, np.abs(f).max())
    a.advance(20)
    b.advance(20)
    assert np.isfinite(a.u).all()
    np.testing.assert_array_equal(a.u, b.u)
    if not fixed and sigma == 0:
        com = (a.u - Ensemble(sc).u)[:, 0].mean(axis=(1, 2))
        expected = drive_profile(sc.model).sum() / (sc.model.c0 * N) * 20 * dt
        np.testing.assert_allclose(com, expected, rtol=1e-8, atol=1e-12)
