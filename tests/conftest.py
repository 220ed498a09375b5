import numpy as np
import pytest

from membrane_nb.scene import load_scene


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
