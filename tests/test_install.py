"""A normal (non-editable) install has every command: build the wheel, install it into a fresh venv, run the CLI.

The editable install of the development environment puts the whole source tree on the path, so a package that
``pyproject.toml`` leaves out of the wheel goes unnoticed there. This test builds the wheel from a copy of the
repository, installs it with ``--no-deps`` into a new virtual environment and runs ``membrane-nb run``, ``sweep`` and
``figures`` from that environment's own script, from a folder outside the repository. The dependencies (numba,
xarray, matplotlib, ...) are not downloaded: a ``.pth`` file appends the test environment's site-packages to the new
environment's path. A plain ``.pth`` line only appends a directory; the ``.pth`` files inside it (among them the
editable-install finder of this repository) are not processed, which the test checks by asking where
``membrane_nb`` is imported from.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest
import xarray as xr
import yaml

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "membrane_nb"
# Not part of a source tree: environments, build outputs, caches and run outputs.
_NOT_SOURCE = shutil.ignore_patterns(
    ".git", ".venv", "build", "dist", "*.egg-info", "__pycache__", "*.pyc", "*.nbi", "*.nbc", ".*_cache", "out"
)

TINY_SCENE = {
    "model": {
        "N": 6,
        "c0": 10.0,
        "F0": 1.0,
        "sigma": 0.2,
        "drive": "ldm",
        "kappa": [0.25, 0.75],
        "delta": 0.025,
    },
    "run": {"t_end": 2.0, "dt": 0.1, "realizations": 1, "seed": 7},
    "observe": {"order_parameter": {"every": 1.0}},
}
TINY_SWEEP = {"scene": "base.yaml", "set": {"model.drive": "pm", "run.realizations": 1}, "grid": {"xi": [2.0, 5.0]}}


def _setuptools_can_build(cwd: Path, env: dict[str, str]) -> bool:
    """Whether pip's interpreter has a setuptools that reads pyproject.toml (its license string needs >= 77)."""
    code = "import setuptools; print(setuptools.__version__.split('.')[0])"
    proc = subprocess.run([sys.executable, "-c", code], cwd=cwd, env=env, capture_output=True, text=True, timeout=60)
    return proc.returncode == 0 and proc.stdout.strip().isdigit() and int(proc.stdout) >= 77


def _site_dirs() -> list[str]:
    """This interpreter's site-packages folders (where the dependencies are), in path order; never the repository."""
    dirs = [sysconfig.get_paths()[k] for k in ("purelib", "platlib")]
    dirs += [p for p in sys.path if Path(p).name in ("site-packages", "dist-packages")]
    return [d for d in dict.fromkeys(dirs) if Path(d).is_dir()]


def _env(tmp_path: Path, venv: Path) -> dict[str, str]:
    """No PYTHONPATH (nor any PYTHON* setting) of the caller; pip's configuration (index, certificates) is kept."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON") and k != "VIRTUAL_ENV"}
    env.update(
        PATH=f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}",
        VIRTUAL_ENV=str(venv),
        PYTHONNOUSERSITE="1",
        PIP_DISABLE_PIP_VERSION_CHECK="1",
        PIP_NO_INPUT="1",
        NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"),
        MPLBACKEND="Agg",
        MPLCONFIGDIR=str(tmp_path / "mplconfig"),
    )
    return env


def _sh(cmd: list, cwd: Path, env: dict[str, str], timeout: float = 300) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    command = " ".join(str(c) for c in cmd)
    assert proc.returncode == 0, (
        f"{command} exited {proc.returncode}\n--- stdout\n{proc.stdout}\n--- stderr\n{proc.stderr}"
    )
    return proc


def _build_wheel(src: Path, dist: Path, cwd: Path, env: dict[str, str]) -> Path:
    cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "-w", dist, src]
    if _setuptools_can_build(cwd, env):  # offline: the test environment has a setuptools that reads pyproject.toml
        cmd.insert(5, "--no-build-isolation")
    proc = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    if proc.returncode != 0 and "--no-build-isolation" not in cmd:
        out = proc.stdout + proc.stderr
        if "setuptools" in out and any(
            s in out for s in ("No matching distribution", "Could not find a version", "NewConnectionError")
        ):
            pytest.skip(
                "cannot build the wheel: this environment's setuptools is older than 77 (pip install 'setuptools>=77',"
                " part of the [test] extra) and pip could not fetch one for an isolated build (no network)"
            )
    assert proc.returncode == 0, f"building the wheel failed\n--- stdout\n{proc.stdout}\n--- stderr\n{proc.stderr}"
    (wheel,) = dist.glob("membrane_nb-*.whl")
    return wheel


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel, built once from a clean copy of the source tree (a stale build/ in the checkout would leak in)."""
    tmp = tmp_path_factory.mktemp("wheel")
    work = tmp / "work"  # outside the repository
    work.mkdir()
    src = tmp / "src"
    shutil.copytree(REPO, src, ignore=_NOT_SOURCE)
    return _build_wheel(src, tmp / "dist", work, _env(tmp, tmp / "venv"))


def test_wheel_ships_py_typed(wheel):
    """The package is typed (PEP 561): the wheel carries the marker that lets mypy read its annotations."""
    assert (PACKAGE / "py.typed").is_file()
    with zipfile.ZipFile(wheel) as whl:
        names = whl.namelist()
    assert "membrane_nb/py.typed" in names, "membrane_nb/py.typed is missing from the wheel (package-data)"


def test_wheel_installs_every_command(tmp_path, wheel):
    try:
        import venv  # noqa: F401
    except ImportError:
        pytest.skip("the standard library's venv module is missing (e.g. Debian without python3-venv)")
    work = tmp_path / "work"  # the cwd of every command: outside the repository
    work.mkdir()
    venv_dir = tmp_path / "venv"
    env = _env(tmp_path, venv_dir)

    # 1. The wheel (the fixture), built from a clean copy of the source tree: only the package and its metadata.
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names}
    extra = top - {"membrane_nb"}
    assert "membrane_nb" in top and len(extra) == 1 and extra.pop().endswith(".dist-info"), (
        f"the wheel holds more than the package and its metadata: {sorted(top)}"
    )
    packages = sorted(p.parent.relative_to(REPO).as_posix() for p in PACKAGE.rglob("__init__.py"))
    missing = [p for p in packages if f"{p}/__init__.py" not in names]
    assert not missing, f"subpackages missing from the wheel: {missing}"
    scenes = sorted(f"membrane_nb/scenes/{p.name}" for p in (PACKAGE / "scenes").glob("*.yaml"))
    assert scenes and set(scenes) <= set(names), f"built-in scenes missing from the wheel: {set(scenes) - set(names)}"

    # 2. A fresh environment with only the wheel installed; the dependencies come from this environment.
    _sh([sys.executable, "-m", "venv", venv_dir], work, env)
    py = venv_dir / "bin" / "python"
    _sh([py, "-m", "pip", "install", "--no-deps", "--no-index", wheel], work, env)
    site = Path(_sh([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], work, env).stdout.strip())
    (site / "_test_install_deps.pth").write_text("".join(f"{p}\n" for p in _site_dirs()))

    where = _sh(
        [
            py,
            "-c",
            "import importlib.metadata as m, membrane_nb; d = m.distribution('membrane_nb');"
            " print(membrane_nb.__file__); print(d.locate_file('membrane_nb/__init__.py'));"
            " print(*[e.name for e in d.entry_points if e.group == 'console_scripts'])",
        ],
        work,
        env,
    ).stdout.split("\n")
    module, dist_file, scripts = Path(where[0]).resolve(), Path(where[1]).resolve(), where[2].split()
    assert module == (site / "membrane_nb" / "__init__.py").resolve(), f"membrane_nb imported from {module}"
    assert not module.is_relative_to(REPO.resolve())
    assert dist_file == module, f"the installed distribution is not the wheel's: {dist_file}"
    assert "membrane-nb" in scripts, f"console scripts of the installed wheel: {scripts}"
    cli = venv_dir / "bin" / "membrane-nb"
    assert cli.is_file()

    # 3. Every command, from the new environment's own script.
    (work / "base.yaml").write_text(yaml.safe_dump(TINY_SCENE, sort_keys=False))
    (work / "tiny-sweep.yaml").write_text(yaml.safe_dump(TINY_SWEEP, sort_keys=False))

    _sh([cli, "run", "base.yaml", "-o", "run.nc"], work, env)
    with xr.open_dataset(work / "run.nc") as ds:
        assert ds.sizes["realization"] == 1 and "row_order_parameter" in ds

    _sh([cli, "sweep", "tiny-sweep.yaml", "-o", "sweep-out", "--no-progress"], work, env)
    with xr.open_dataset(work / "sweep-out" / "sweep.nc") as ds:
        assert ds.sizes["xi"] == 2 and list(ds["xi"].values) == [2.0, 5.0]

    _sh([cli, "figures", "run.nc", "-o", "figs"], work, env)
    pngs = sorted(p.name for p in (work / "figs").glob("*.png"))
    assert pngs, "membrane-nb figures wrote no PNG"
    _sh([cli, "figures", "sweep-out/sweep.nc", "-o", "sweep-figs"], work, env)  # the wheel's figures/sweeps.py
    assert [p.name for p in (work / "sweep-figs").glob("*.png")] == ["tiny-sweep_Phi_fit.png"]
