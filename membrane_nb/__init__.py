"""membrane_nb: a heterogeneous elastic membrane model of collective cell migration.

The model is that of Bameta et al. (tilted square lattice of cells joined by
random harmonic springs, overdamped against a substrate, driven at the wound
edge or throughout), integrated by Numba kernels for many realizations at
once. Importing the package compiles nothing; kernels compile on first use.
"""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["run", "load_scene", "Ensemble", "SceneError", "open_run", "__version__"]


def __getattr__(name):  # lazy: keep `import membrane_nb` cheap
    if name == "run":
        from .api import run

        return run
    if name == "load_scene":
        from .scene import load_scene

        return load_scene
    if name == "Ensemble":
        from .engine import Ensemble

        return Ensemble
    if name == "SceneError":
        from .params import SceneError

        return SceneError
    if name == "open_run":
        from .io import open_run

        return open_run
    raise AttributeError(f"module 'membrane_nb' has no attribute {name!r}")


def __dir__() -> list[str]:  # the lazy names too: tab completion in a notebook lists run, open_run, ...
    return sorted(set(globals()) | set(__all__))
