"""The documented examples run, scaled down: the tutorial's snippets, the sweep notebook, the finite-size fit.

The tutorial's YAML files are scaled down (N = 16, 2 realizations) but its shell commands and Python
snippets are read from the Markdown and run as written, in a temporary directory. The full-size
guides, every docstring example and the Sphinx site are tested by tests/test_site.py.
"""

import io
import os
import re
import runpy
import shlex
from contextlib import redirect_stdout
from pathlib import Path

import pytest
import xarray as xr
import yaml

from membrane_nb.cli import main as cli_main

matplotlib = pytest.importorskip("matplotlib")  # the "plot" extra
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TUTORIAL = ROOT / "docs" / "tutorial.md"
SWEEP_NOTEBOOK = ROOT / "docs" / "examples" / "sweep_analysis.py"
SMALL = {"model": {"N": 16}, "run": {"realizations": 2}}


def sections(path: Path) -> dict[str, str]:
    """The text of each ``## n. Title`` section of a Markdown file, by its number."""
    parts = re.split(r"^## (\d+)\. .*$", path.read_text(), flags=re.M)
    return dict(zip(parts[1::2], parts[2::2], strict=True))


def code_blocks(text: str, lang: str) -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```", text, flags=re.M | re.S)


def membrane_nb_commands(text: str) -> list[list[str]]:
    """The arguments of every ``membrane-nb`` command in the sh blocks of ``text``."""
    out = []
    for block in code_blocks(text, "sh"):
        for line in block.splitlines():
            words = shlex.split(line, comments=True)
            if words and words[0].endswith("membrane-nb"):
                out.append(words[1:])
    return out


def scaled(yaml_text: str, overrides: dict) -> str:
    """The YAML with the nested ``overrides`` merged in."""
    raw = yaml.safe_load(yaml_text)
    for section, values in overrides.items():
        raw.setdefault(section, {}).update(values)
    return yaml.safe_dump(raw, sort_keys=False)


@pytest.fixture(scope="module")
def tutorial_dir(tmp_path_factory):
    """The tutorial's files, scaled down, after running the ``membrane-nb`` commands of sections 1 and 3."""
    root = tmp_path_factory.mktemp("tutorial")
    sec = sections(TUTORIAL)
    (ldm,) = code_blocks(sec["1"], "yaml")
    (root / "ldm.yaml").write_text(scaled(ldm, SMALL))
    (sweep,) = code_blocks(sec["3"], "yaml")
    (root / "sweep.yaml").write_text(scaled(sweep, {"set": {"run.realizations": 2}}))
    commands = membrane_nb_commands(sec["1"] + sec["3"])
    assert [c[0] for c in commands].count("sweep") == 1
    cwd = Path.cwd()
    os.chdir(root)
    try:
        for args in commands:
            if args[0] == "sweep":
                args = [*args, "--no-progress"]
            with redirect_stdout(io.StringIO()):
                assert cli_main(args) == 0, f"membrane-nb {shlex.join(args)} failed"
    finally:
        os.chdir(cwd)
    assert (root / "ldm.nc").exists() and list((root / "figures").glob("*.png"))
    with xr.open_dataset(root / "sw" / "sweep.nc") as sw:
        assert sw.attrs["grid_dims"] == "kappa epsilon"
    return root


def test_tutorial_notebook_snippets_run(tutorial_dir, monkeypatch):
    monkeypatch.chdir(tutorial_dir)
    sec = sections(TUTORIAL)
    namespace: dict = {}
    try:
        for number in ("2", "3"):
            blocks = code_blocks(sec[number], "python")
            assert blocks, f"no python block in section {number} of {TUTORIAL}"
            for i, block in enumerate(blocks):
                exec(compile(block, f"{TUTORIAL.name} section {number}, python block {i + 1}", "exec"), namespace)
    finally:
        plt.close("all")
        for name in ("ds", "sw"):
            if hasattr(namespace.get(name), "close"):
                namespace[name].close()


def run_example(script: Path, figures: Path, monkeypatch, *args: str) -> str:
    """Run a docs/examples script as ``python SCRIPT ARGS`` with its figures in ``figures``; its stdout."""
    monkeypatch.setenv("MEMBRANE_NB_FIGURES", str(figures))
    monkeypatch.setattr("sys.argv", [script.name, *args])
    out = io.StringIO()
    try:
        with redirect_stdout(out):
            runpy.run_path(str(script), run_name="__main__")
    finally:
        plt.close("all")
    return out.getvalue()


def test_sweep_notebook_runs_on_the_tutorial_grid(tutorial_dir, tmp_path, monkeypatch):
    path = tutorial_dir / "sw" / "sweep.nc"
    monkeypatch.setenv("MEMBRANE_NB_SWEEP", str(path))
    text = run_example(SWEEP_NOTEBOOK, tmp_path, monkeypatch)
    assert "skipping" not in text, text
    assert (tmp_path / "sweep_Phi.png").stat().st_size > 1000
    assert (tmp_path / "sweep_traction_kurtosis.png").stat().st_size > 1000


FINITE_SIZE = ROOT / "docs" / "examples" / "finite_size.py"


def test_finite_size_example_fits_the_slope_at_every_n(tmp_path, monkeypatch):
    # sweeps/finite-size.yaml, scaled down: 3 small N, 2 realizations, t = 60
    cfg = yaml.safe_load((ROOT / "sweeps" / "finite-size.yaml").read_text())
    cfg["set"].update({"run.t_end": 60, "run.realizations": 2, "observe.row_velocity.times": [60]})
    cfg["grid"] = {"N": [8, 12, 16]}
    sweep = tmp_path / "fs.yaml"
    sweep.write_text(yaml.safe_dump(cfg))
    assert cli_main(["sweep", str(sweep), "-o", str(tmp_path / "fs"), "--no-progress"]) == 0
    text = run_example(FINITE_SIZE, tmp_path, monkeypatch, str(tmp_path / "fs" / "sweep.nc"))
    rows = [line.split() for line in text.splitlines() if re.match(r"^\s+(8|12|16)\s", line)]
    assert [int(r[0]) for r in rows] == [8, 12, 16], text
    # the slopes the script prints are those of the root's Phi(t), fitted here independently
    with xr.open_datatree(tmp_path / "fs" / "sweep.nc") as tree:
        import numpy as np

        Phi = tree.to_dataset()["order_parameter"].mean("realization")
        t = Phi["t_order_parameter"].values
        for r in rows:
            y = Phi.sel(N=int(r[0])).values
            ok = (t > 0) & (y > 0)
            s = np.sqrt(t[ok])
            assert float(r[1]) == pytest.approx((s * y[ok]).sum() / (s * s).sum(), abs=1e-5)
    assert (tmp_path / "finite_size.png").stat().st_size > 1000
