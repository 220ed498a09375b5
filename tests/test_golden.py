"""Every golden case reproduces its stored dataset bit for bit (see tests/golden.py)."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from membrane_nb.observables import OBSERVABLES
from membrane_nb.scene import load_scene

from . import golden


@pytest.mark.parametrize("name", golden.names())
def test_golden_dataset_is_reproduced_bit_for_bit(name, tmp_path):
    stored = golden.DATA / f"{name}.nc"
    assert stored.exists(), f"{stored} missing: python -m tests.golden --write {name}"
    new = golden.compute(name, tmp_path)
    with xr.open_dataset(stored) as old:
        diff = golden.differences(new, old.load())
    assert not diff, "\n".join([f"{name} differs from {stored} (rerun: python -m tests.golden):", *diff])


def test_golden_cases_cover_every_scene_kind_and_observable():
    scenes = [load_scene(scene, over) for scene, over in golden.cases().values()]
    assert {name for s in scenes for name in s.observe.names} == set(OBSERVABLES)
    seen = {
        "drive": {s.model.drive for s in scenes},
        "integrator": {s.run.integrator for s in scenes},
        "precision": {s.run.precision for s in scenes},
        "velocity": {s.observe.velocity for s in scenes},
        "far_edge": {s.model.far_edge for s in scenes},
    }
    assert seen == {
        "drive": {"ldm", "pm"},
        "integrator": {"euler", "heun"},
        "precision": {"float32", "float64"},
        "velocity": {"drift", "piv"},
        "far_edge": {"free", "fixed"},
    }
    assert any(s.model.epsilon > 0 for s in scenes) and any(s.model.epsilon == 0 for s in scenes)
    assert any(s.model.kappa_min < s.model.kappa_max for s in scenes)
    assert any(s.model.kappa_min == s.model.kappa_max for s in scenes)
    assert any(s.observe.order_parameter and s.observe.order_parameter.zero_below is not None for s in scenes)
    # the sweep varies all four grid parameters
    assert set(golden.SWEEP["grid"]) == {"xi", "sigma", "kappa", "epsilon"}


def test_one_changed_bit_is_reported(tmp_path):
    name = "demo-small"
    with xr.open_dataset(golden.DATA / f"{name}.nc") as old:
        old = old.load()
    new = old.copy(deep=True)
    v = new["row_velocity"].values
    v.flat[3] = np.nextafter(v.flat[3], np.inf)
    diff = golden.differences(new, old)
    assert len(diff) == 1 and diff[0].startswith("row_velocity: values differ, 1 of")
    assert golden.differences(old, old) == []
