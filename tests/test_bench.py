"""The benchmark report: which paths it measures and how it marks a missed target (no timing)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from membrane_nb import bench

ROOT = Path(__file__).resolve().parents[1]


def _result(ratios64, ratios32, f32=2.0):
    rows = []
    for p, r64, r32 in zip(bench.PATHS, ratios64, ratios32, strict=True):
        target = dict(zip(("float64", "float32"), p.target, strict=True))
        ratio = {"float64": r64, "float32": r32}
        rows.append(
            {
                "path": p.name,
                "label": p.label,
                "rate": {"float64": r64 * 1e8, "float32": r32 * 2e8},
                "ratio": ratio,
                "target": target,
                "upper": p.upper,
                "met": {k: bench._met(ratio[k], target[k], p.upper) for k in ratio},
            }
        )
    return {
        "conditions": "test",
        "rows": rows,
        "reference": {"float64": 1e8, "float32": 2e8},
        "reference_drift": {"float64": 0.01, "float32": 0.02},
        "float32_over_float64": f32,
        "numpy_baseline": {"float64": 1e7, "float32": 1e7},
        "ieee_ns_per_bond": {"float64": 2.5, "float32": 1.25},
        "ieee_bound": {"float64": 4e8, "float32": 8e8},
    }


def test_the_paths_are_the_issues_rows_with_their_targets():
    got = {p.name: (p.case, p.target, p.upper) for p in bench.PATHS}
    assert got == {
        "epsilon": ({"epsilon": 0.3}, (0.90, 0.90), False),
        "pm": ({"drive": "pm"}, (0.70, 0.55), False),
        "heun": ({"integrator": "heun"}, (0.50, 0.50), False),
        "n32": ({"N": 32}, (0.85, 0.85), False),
        "n512": ({"N": 512}, pytest.approx((1 / 0.85, 1 / 0.85)), True),
    }
    assert bench.FLOAT32_TARGET == 3.5


def test_a_ratio_below_a_lower_target_or_above_an_upper_one_is_marked_missed():
    # epsilon 0.89 < 0.90 missed, PM float32 0.56 >= 0.55 met, N = 512 1.20 > 1/0.85 missed
    res = _result([0.89, 0.71, 0.50, 0.85, 1.20], [0.91, 0.56, 0.49, 0.84, 1.17], f32=3.6)
    lines = {line.split(" | ")[0].lstrip("| "): line for line in bench.paths_table(res).splitlines()}
    assert "0.89 (missed) | 0.91 |" in lines["bond-length disorder, epsilon = 0.3"]
    assert "0.71 | 0.56 |" in lines["PM (noise on every cell)"]
    assert "0.50 | 0.49 (missed) |" in lines["Heun, per step"]
    assert "0.85 | 0.84 (missed) |" in lines["N = 32 (per bond)"]
    assert "1.20 (missed) | 1.17 | <= 1.18 |" in lines["N = 512 (per bond)"]
    assert "3.60 |" in lines["float32 / float64 LDM"] and "missed" not in lines["float32 / float64 LDM"]
    assert "1e+07" in lines["NumPy baseline (one realization)"]
    bound = lines["IEEE sqrt + divide bound (one core)"]
    assert "| 25% of it | 25% of it |" in bound and "4e+08 | 8e+08 |" in bound
    assert "ratio of 2.00 for the divider alone" in bench.paths_table(res)


def test_the_asv_suite_times_the_same_paths_as_membrane_nb_bench():
    spec = importlib.util.spec_from_file_location("asv_kernels", ROOT / "benchmarks" / "asv_bench" / "kernels.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.PATHS == {"ldm": {}, **{p.name: p.case for p in bench.PATHS}}
    assert mod.R == bench.PATH_R
