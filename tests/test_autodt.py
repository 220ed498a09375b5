"""run.dt: auto meets its tolerance against an independent small-dt reference."""

import numpy as np
import pytest

from membrane_nb.engine import Ensemble
from membrane_nb.params import SceneError
from membrane_nb.scene import load_scene

# a case unlike the pilot's defaults: PM drive, bond-length disorder, fixed far edge, no noise
CASE = {
    "model": {
        "N": 20,
        "drive": "pm",
        "xi": 3.0,
        "kappa": [0.3, 0.9],
        "epsilon": 0.2,
        "delta": 0.1,
        "sigma": 0.0,
        "far_edge": "fixed",
    },
    "run": {"t_end": 200.0, "dt": "auto", "realizations": 2, "seed": 5},
    "observe": {"row_velocity": {"times": [100.0, 200.0]}, "traction": {"layers": [2, 5], "times": [200.0]}},
}


def _observables(raw):
    res = Ensemble(load_scene(raw)).run()
    return res.data["row_velocity"], res.data["traction"]


@pytest.mark.parametrize("tol", [1e-2, 1e-3])
def test_auto_dt_meets_the_tolerance_against_a_reference(tol):
    raw = {**CASE, "run": {**CASE["run"], "tolerance": tol}}
    sc = load_scene(raw)
    assert sc.dt_auto.startswith("run.dt auto: chose")
    v, t = _observables({**CASE, "run": {**CASE["run"], "dt": sc.run.dt, "integrator": sc.run.integrator}})
    ref_v, ref_t = _observables({**CASE, "run": {**CASE["run"], "dt": 0.025, "integrator": "heun"}})
    err_v = np.linalg.norm(v - ref_v) / np.linalg.norm(ref_v)
    err_t = np.linalg.norm(t - ref_t) / np.linalg.norm(ref_t)
    assert err_v <= tol and err_t <= tol, (sc.run.dt, sc.run.integrator, err_v, err_t)


def test_tighter_tolerance_never_chooses_a_cheaper_step():
    costs = []
    for tol in (1e-1, 1e-2, 1e-3, 1e-4):
        sc = load_scene({**CASE, "run": {**CASE["run"], "tolerance": tol}})
        costs.append((2.5 if sc.run.integrator == "heun" else 1.0) / sc.run.dt)
    assert costs == sorted(costs)


def test_the_choice_is_recorded_and_tolerance_needs_auto():
    import membrane_nb

    ds = membrane_nb.run(
        {
            **CASE,
            "run": {**CASE["run"], "t_end": 10.0, "tolerance": 1e-2},
            "observe": {"row_velocity": {"times": [10.0]}},
        }
    )
    assert "chose" in ds.attrs["dt_auto"] and "tolerance 0.01" in ds.attrs["dt_auto"]
    with pytest.raises(SceneError, match="run.tolerance: only used with run.dt: auto"):
        load_scene({**CASE, "run": {**CASE["run"], "dt": 0.1, "tolerance": 1e-2}})


def test_membrane_nb_run_chooses_dt_once(tmp_path, monkeypatch):
    """The command line loads the scene once: one pilot per run (it ran twice, once in cli and once in api)."""
    import yaml

    from membrane_nb import autodt
    from membrane_nb.cli import main

    calls = []
    real = autodt.choose

    def counted(scene):
        calls.append(scene.name)
        return real(scene)

    monkeypatch.setattr(autodt, "choose", counted)
    small = {**CASE, "run": {**CASE["run"], "t_end": 20.0}, "observe": {"row_velocity": {"times": [20.0]}}}
    (tmp_path / "auto.yaml").write_text(yaml.safe_dump(small))
    assert main(["run", str(tmp_path / "auto.yaml"), "-o", str(tmp_path / "auto.nc")]) == 0
    assert calls == ["auto"]
