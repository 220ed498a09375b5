import os

# tests/test_cuda.py runs the CUDA backend under numba-cuda's simulator unless told otherwise
# (NUMBA_ENABLE_CUDASIM=0 runs it on a real device); numba reads this when it is first imported
os.environ.setdefault("NUMBA_ENABLE_CUDASIM", "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

from membrane_nb.scene import load_scene  # noqa: E402

# property tests draw the same examples on every run, so CI cannot flake on a rare draw; set
# HYPOTHESIS_PROFILE=explore to search with fresh random examples instead
settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


def tiny_scene(**overrides):
    """A small, fast scene with no observables unless asked for."""
    base = {
        "model": {"N": 8, "c0": 10.0, "F0": 1.0, "sigma": 0.2, "drive": "ldm", "kappa": [0.25, 0.75], "delta": 0.025},
        "run": {"t_end": 1.0, "dt": 0.1, "realizations": 2, "seed": 7},
        "observe": {},
    }
    return load_scene(base, overrides)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


# The fast tier (`make check`, `pytest -m fast`): the modules that check the physics (forces, the
# exact chain, the streams, the golden datasets), the inputs and the file conventions, in about a
# minute on 2 cores, for the edit loop. `make test` (CI) runs everything; docs/testing.md says which
# guarantee each module checks.
FAST_MODULES = (
    "test_forces",
    "test_lattice",
    "test_dynamics",
    "test_disorder",
    "test_rng",
    "test_known_answers",
    "test_observables",
    "test_scene",
    "test_inputs",
    "test_stats",
    "test_units",
    "test_layout",
    "test_golden",
    "test_precision",
    "test_threads",
    "test_extremes",
    "test_properties",
    "test_hostile_input",
    "test_autodt",
    "test_reproducibility",
    "test_failures",
    "test_bench",
    "test_fuzz_cli",
    "test_cf",
    "test_integrators",
)


def pytest_collection_modifyitems(config, items):
    here = os.path.dirname(__file__)
    missing = [m for m in FAST_MODULES if not os.path.exists(os.path.join(here, f"{m}.py"))]
    if missing:
        raise pytest.UsageError(f"tests/conftest.py FAST_MODULES names no test file: {', '.join(missing)}")
    for item in items:
        if item.path.stem in FAST_MODULES:
            item.add_marker(pytest.mark.fast)
