"""Package layout: one-way imports and nothing compiled at import time."""

import ast
import subprocess
import sys
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "membrane_nb"

# module -> the project modules it may import (directly, at any depth in the file)
ALLOWED = {
    "kernels": {"kernels"},
    "rng": set(),
    "params": {"drives", "integrators"},  # model.drive, run.integrator checked against their registries
    # the integrator registry: order, cost, buffers; kernels named as strings, imported when first run
    "integrators": set(),
    "drives": set(),
    "files": set(),
    "memory": {"integrators", "observables", "params"},  # records: each observable's bytes from the registry
    "lattice": set(),
    "model": {"drives", "kernels", "lattice", "params", "rng"},
    "observables": {"lattice", "params"},
    "threads": {"files", "kernels"},
    "state": {"lattice", "memory", "model", "params", "rng"},
    "dynamics": {"integrators", "kernels", "state", "threads"},
    "observer": {"dynamics", "observables", "params", "state"},
    "checkpoint": {"dynamics", "files", "observables", "observer", "params", "scene", "state"},
    "progress": set(),
    "engine": {"checkpoint", "cuda", "dynamics", "model", "observer", "params", "progress", "result", "state"},
    # the optional GPU layer: device kernels from the CPU's sources, a state's arrays on the device
    "cuda": {"cuda", "integrators", "kernels", "params", "threads"},
    "result": {"params"},  # RunResult: what a run gives, before io makes it a dataset
    "io": {"files", "observables", "params", "result", "threads"},
    "yamlfile": {"params"},  # strict YAML and the files it is read from; knows nothing of scenes
    "scene": {"params", "autodt", "observables", "yamlfile"},
    "autodt": {"dynamics", "integrators", "params", "state"},
    "stats": {"drives", "scene", "units"},
    "units": {"observables", "params"},  # UnitsError is a SceneError; to_model restores the units note
    "theory": {"drives"},  # continuum_velocity: the drive's Drive.theory
    "figures": {"drives", "figures", "files", "io", "params", "progress", "scene", "stats", "sweep", "theory", "units"},
    "restart": {"checkpoint", "dynamics", "engine", "files", "io", "observables", "params", "result", "scene", "units"},
    "api": {"io", "scene", "params", "progress", "restart"},
    "sweep": {
        "engine",
        "files",
        "io",
        "memory",
        "observables",
        "params",
        "restart",
        "scene",
        "stats",
        "sweep",
        "units",
    },
    # membrane-nb convert: a file of the package in physical or model units
    "convert": {"files", "io", "params", "sweep", "units"},
    "bench": {"cuda", "dynamics", "files", "kernels", "lattice", "model", "scene", "state", "threads"},
    "cli": {
        "api",
        "bench",
        "checkpoint",
        "convert",
        "engine",
        "figures",
        "files",
        "io",
        "params",
        "progress",
        "restart",
        "scene",
        "stats",
        "sweep",
    },
}


def _project_imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level == 0 and node.module and node.module.startswith("membrane_nb"):
                parts = node.module.split(".")[1:]
            elif node.level == 1 and path.parent.name in ("kernels", "sweep", "cuda", "figures"):
                parts = [path.parent.name]
            elif node.level >= 1:
                parts = (node.module or "").split(".") if node.module else [a.name for a in node.names]
            else:
                continue
            if parts and parts[0]:
                out.add(parts[0])
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("membrane_nb."):
                    out.add(a.name.split(".")[1])
    return out


def test_imports_point_down_only():
    for py in PKG.rglob("*.py"):
        if py.name in ("__init__.py", "__main__.py") and py.parent == PKG:
            continue
        name = py.parent.name if py.parent.name in ("kernels", "sweep", "cuda", "figures") else py.stem
        if py.parent.name == "scenes":
            continue
        used = _project_imports(py) - {"__version__"}
        if name not in ("kernels", "sweep", "cuda", "figures"):
            used -= {name}
        assert used <= ALLOWED[name], f"{py.relative_to(PKG)} imports {sorted(used - ALLOWED[name])}"


def test_kernels_import_only_numpy_numba_and_themselves():
    for py in (PKG / "kernels").glob("*.py"):
        tree = ast.parse(py.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for a in node.names:
                    assert a.name.split(".")[0] in {"numpy", "numba", "math", "contextlib"}, (py.name, a.name)
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                assert node.module.split(".")[0] in {"numpy", "numba", "math", "__future__", "contextlib"}, py.name


def test_import_compiles_nothing():
    code = (
        "import sys, membrane_nb; ds = membrane_nb.__version__; "
        "print(sorted(m for m in sys.modules if m.startswith('membrane_nb')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "kernels" not in out and "numba" not in out


def test_every_compiled_kernel_carries_the_project_flags():
    """stumpy-style: no kernel was compiled with other flags than kernels/_jit.FLAGS."""
    import importlib
    import pkgutil

    import numba

    import membrane_nb.kernels as kernels
    from membrane_nb.kernels._jit import FLAGS

    seen = 0
    for info in pkgutil.iter_modules(kernels.__path__):
        mod = importlib.import_module(f"membrane_nb.kernels.{info.name}")
        for name, obj in vars(mod).items():
            if not isinstance(obj, numba.core.dispatcher.Dispatcher) or obj.__module__ != mod.__name__:
                continue
            seen += 1
            opts = obj.targetoptions
            where = f"{mod.__name__}.{name}"
            assert opts.get("error_model") == FLAGS["error_model"] == "numpy", where
            assert opts.get("fastmath") is FLAGS["fastmath"] is False, where
            assert opts.get("nogil") is FLAGS["nogil"] is True, where
            assert FLAGS["cache"] and type(obj._cache).__name__ == "FunctionCache", where
    assert seen >= 20  # every helper and driver of bonds, counter_rng and step
