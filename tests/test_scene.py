"""Scenes: built-ins, overrides, validation messages, and the command line on bad input."""

import subprocess
import sys

import pytest
import xarray as xr

from membrane_nb.params import SceneError
from membrane_nb.scene import builtin_names, load_scene

FIGURES = ["fig2-ldm", "fig2-pm", "fig3-homogeneous", "fig3-heterogeneous", "fig4-eps015", "fig4-eps045", "fig5-swirls"]


def test_builtin_scenes_load_with_paper_parameters():
    assert set(FIGURES) | {"demo"} <= set(builtin_names())
    for name in FIGURES:
        sc = load_scene(name)
        m = sc.model
        assert (m.N, m.c0, m.F0, m.sigma, m.a0) == (128, 10.0, 1.0, 0.2, 1.0)
    assert load_scene("fig2-pm").model.xi == 5.0 and load_scene("fig2-pm").model.drive == "pm"
    assert load_scene("fig4-eps045").model.kappa == (1.0, 1.0) and load_scene("fig4-eps045").model.epsilon == 0.45
    assert load_scene("fig5-swirls").model.delta == 0.45
    assert load_scene("fig3-heterogeneous").observe.traction.layers == (18, 19)


def test_overrides_dotted_and_bare():
    sc = load_scene("demo", {"model.c0": 7, "run.dt": 0.05, "N": 16})
    assert sc.model.c0 == 7.0 and sc.run.dt == 0.05 and sc.model.N == 16
    assert "c0: 7" in sc.text


def test_yaml_1_1_exponent_strings_are_numbers(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("model: {N: 8, F0: 1e-3}\nrun: {t_end: 1, dt: 1e-1}\n")
    sc = load_scene(p)
    assert sc.model.F0 == 1e-3 and sc.run.dt == 0.1


@pytest.mark.parametrize(
    "overrides,fragment",
    [
        ({"model.kapa": 1.0}, "model.kapa: unknown key; did you mean 'kappa'?"),
        ({"model.drive": "leader"}, "model.drive: must be one of ldm, pm"),
        ({"model.N": 1}, "model.N: must be an integer in [2, 2**31 - 1]"),
        ({"model.kappa": [0.8, 0.2]}, "model.kappa"),
        ({"model.epsilon": 0.5}, "model.epsilon"),
        ({"run.dt": 5.0}, "run.dt: 5 exceeds the stability bound c0/(4 kappa_max) = 3.33333"),
        ({"run.integrator": "rk4"}, "run.integrator: must be one of euler, heun"),
        ({"observe.traction.layers": [200], "observe.traction.times": [1.0]}, "observe.traction.layers"),
        ({"observe.row_velocity.times": [5000]}, "observe.row_velocity.times: time 5000 is outside"),
        ({"observe.row_velocity.times": [0.123]}, "not a whole number of steps"),
        ({"run.seed": -3}, "run.seed"),
        ({"model.sigma": "lots"}, "model.sigma: expected a number"),
        # found by the property tests: these used to raise OverflowError / exhaust memory
        ({"run.t_end": 1e308}, "run.t_end: expected a number of magnitude at most 1e+100"),
        ({"run.t_end": 1e50}, "run.t_end: must be fewer than 2**53 steps of dt = 0.1"),
        ({"observe.order_parameter.every": 1e-300}, "observe.order_parameter.every: must be at least run.dt = 0.1"),
    ],
)
def test_bad_input_names_the_key(overrides, fragment):
    with pytest.raises(SceneError) as exc:
        load_scene("demo", overrides)
    assert fragment in str(exc.value)
    assert "\n" not in str(exc.value)


def test_dt_above_bound_accepted_with_override():
    sc = load_scene("demo", {"run.dt": 5.0, "run.allow_unstable_dt": True})
    assert sc.run.dt == 5.0


def _cli(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "membrane_nb", *args], capture_output=True, text=True, cwd=cwd, timeout=600
    )


@pytest.mark.parametrize(
    "args,key",
    [
        (["run", "demo", "--set", "model.kapa=1"], "model.kapa"),
        (["run", "demo", "--set", "run.dt=5"], "run.dt"),
        (["run", "nosuchscene"], "built-in"),
        (["run", "demo", "--set", "oops"], "--set"),
    ],
)
def test_cli_bad_input_one_line_exit_2_nothing_written(tmp_path, args, key):
    p = _cli(*args, "-o", str(tmp_path / "out.nc"), cwd=tmp_path)
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and key in p.stderr
    assert list(tmp_path.iterdir()) == []


def test_cli_refuses_to_overwrite_without_force(tmp_path):
    out = tmp_path / "x.nc"
    out.write_text("keep")
    p = _cli("run", "demo", "--set", "N=4", "-o", str(out), cwd=tmp_path)
    assert p.returncode == 2 and "--force" in p.stderr and out.read_text() == "keep"


def test_cli_runs_a_scene_file_and_writes_netcdf(tmp_path):
    scene = tmp_path / "mine.yaml"
    scene.write_text(
        "model: {N: 8, drive: pm}\nrun: {t_end: 2, dt: 0.1, realizations: 2}\n"
        "observe: {order_parameter: {every: 1}, network: true}\n"
    )
    p = _cli("run", str(scene), "--set", "model.c0=7", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "Phi(t)" in p.stdout
    ds = xr.open_dataset(tmp_path / "mine.nc")
    assert ds.sizes["realization"] == 2 and "c0: 7" in ds.attrs["scene_yaml"]
    ds.close()


def test_cli_lists_scenes(tmp_path):
    p = _cli("scenes", cwd=tmp_path)
    assert p.returncode == 0
    for name in FIGURES:
        assert name in p.stdout


def test_a_scene_object_with_overrides_keeps_its_name():
    sc = load_scene("demo")
    assert load_scene(sc) is sc
    again = load_scene(sc, {"N": 16})
    assert again.name == "demo" and again.model.N == 16
    with pytest.raises(SceneError) as exc:
        load_scene(sc, {"N": 1})
    assert exc.value.where == "demo"


def test_scene_key_tables_in_the_docs_are_generated_from_the_dataclasses():
    from pathlib import Path

    from membrane_nb import scene

    doc = Path(__file__).resolve().parents[1] / "docs" / "scenes.md"
    text = doc.read_text()
    assert scene._replace_keys(text) == text, "regenerate: python -m membrane_nb.scene docs/scenes.md"
    # every key of the schema is in the tables, and the schema is the dataclasses' fields
    block = scene.keys_markdown()
    for section, keys in scene.SCHEMA.items():
        for key, kind in keys.items():
            assert f"| `{key}` |" in block, (section, key)
            if isinstance(kind, dict):
                for sub in kind:
                    assert f"| `{key}` | `{sub}` |" in block, (section, key, sub)


def test_a_scene_is_frozen_and_hashable():
    import dataclasses

    import pytest

    from membrane_nb import scene

    a, b = scene.load_scene("fig3-heterogeneous"), scene.load_scene("fig3-heterogeneous")
    assert a == b and hash(a) == hash(b) and len({a, b}) == 1
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.observe.velocity = "piv"


def test_piv_interval_shorter_than_a_step_is_refused_and_typos_are_attribute_errors():
    import pytest

    from membrane_nb import observables, scene
    from membrane_nb.params import SceneError, Times

    base = {"model": {"N": 4}, "run": {"t_end": 1.0, "dt": 0.1}, "observe": {"row_velocity": {"times": [1.0]}}}
    with pytest.raises(SceneError, match="observe.piv_interval: must be at least one step"):
        scene.load_scene({**base, "observe": {**base["observe"], "velocity": "piv", "piv_interval": 1e-9}})
    sc = scene.load_scene(base)
    assert sc.observe.traction is None and sc.observe.network is False
    with pytest.raises(AttributeError, match="row_velocty"):
        sc.observe.row_velocty  # noqa: B018
    toy = observables.Observable("velocity", (), frozenset(), lambda s, spec: {}, Times, "", "")
    with pytest.raises(ValueError, match="taken by ObserveParams.velocity"):
        observables.register(toy)
