import os

import numpy as np
import pytest
from hypothesis import settings

from membrane_nb.scene import load_scene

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
