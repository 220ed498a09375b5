"""The documented examples run, scaled down: the tutorial's snippets, and docs/examples as scripts and as notebooks.

The tutorial's YAML files are scaled down (N = 16, 2 realizations) but its shell commands and Python
snippets are read from the Markdown and run as written, in a temporary directory. Every example of
docs/examples runs as a script and, converted by jupytext, as a notebook in a Jupyter kernel of this
interpreter (nbclient), on small inputs: the tutorial's sweep, a finite-size sweep of N = 8, 12, 16
and the figure scenes at N = 16 (docs/examples/_inputs.py). The full-size guides, every docstring
example and the Sphinx site (which shows the examples executed) are tested by tests/test_site.py.
"""

import importlib.util
import io
import json
import os
import re
import runpy
import shlex
import sys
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


EXAMPLES = ROOT / "docs" / "examples"
FINITE_SIZE = EXAMPLES / "finite_size.py"
REPRODUCTION = EXAMPLES / "reproduction_numbers.py"


@pytest.fixture(scope="module")
def finite_size_sweep(tmp_path_factory) -> Path:
    """sweeps/finite-size.yaml, scaled down: 3 small N, 2 realizations, t = 60."""
    root = tmp_path_factory.mktemp("finite-size")
    cfg = yaml.safe_load((ROOT / "sweeps" / "finite-size.yaml").read_text())
    cfg["set"].update({"run.t_end": 60, "run.realizations": 2, "observe.row_velocity.times": [60]})
    cfg["grid"] = {"N": [8, 12, 16]}
    sweep = root / "fs.yaml"
    sweep.write_text(yaml.safe_dump(cfg))
    with redirect_stdout(io.StringIO()):
        assert cli_main(["sweep", str(sweep), "-o", str(root / "fs"), "--no-progress"]) == 0
    return root / "fs" / "sweep.nc"


@pytest.fixture(scope="module")
def figure_runs(tmp_path_factory) -> Path:
    """The figure scenes that reproduction_numbers.py reads, at N = 16 (docs/examples/_inputs.py)."""
    spec = importlib.util.spec_from_file_location("example_inputs", EXAMPLES / "_inputs.py")
    inputs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(inputs)
    return inputs.runs(tmp_path_factory.mktemp("runs"))


def test_finite_size_example_fits_the_slope_at_every_n(finite_size_sweep, tmp_path, monkeypatch):
    text = run_example(FINITE_SIZE, tmp_path, monkeypatch, str(finite_size_sweep))
    rows = [line.split() for line in text.splitlines() if re.match(r"^\s+(8|12|16)\s", line)]
    assert [int(r[0]) for r in rows] == [8, 12, 16], text
    # the slopes the script prints are those of the root's Phi(t), fitted here independently
    with xr.open_datatree(finite_size_sweep) as tree:
        import numpy as np

        Phi = tree.to_dataset()["order_parameter"].mean("realization")
        t = Phi["t_order_parameter"].values
        for r in rows:
            y = Phi.sel(N=int(r[0])).values
            ok = (t > 0) & (y > 0)
            s = np.sqrt(t[ok])
            assert float(r[1]) == pytest.approx((s * y[ok]).sum() / (s * s).sum(), abs=1e-5)
    assert (tmp_path / "finite_size.png").stat().st_size > 1000


def test_reproduction_numbers_reads_the_folder_it_is_given(figure_runs, tmp_path, monkeypatch):
    monkeypatch.setenv("MEMBRANE_NB_RUNS", str(tmp_path / "not-this-one"))  # the argument comes first
    text = run_example(REPRODUCTION, tmp_path, monkeypatch, str(figure_runs))
    for start in (
        "fig2-ldm: Phi = s t^1/2",
        "fig2-pm: Phi = s t^1/2",
        "fig3-homogeneous layer 4",
        "fig4-eps045 layer 5",
    ):
        assert start in text, text
    assert "Phi(100) = " in text and text.count("fig5 t = ") == 2, text


def _kernel_spec(folder: Path) -> str:
    """The name of a Jupyter kernel spec for this interpreter, written into ``folder/kernels``.

    The examples' ``python3`` could resolve to another interpreter's kernel spec (a user's, a system's);
    this one runs ``sys.executable``, so the notebooks import the package and the libraries under test.
    Put ``folder`` on ``JUPYTER_PATH`` to use it.
    """
    spec = folder / "kernels" / "membrane-nb-tests"
    spec.mkdir(parents=True)
    argv = [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"]
    (spec / "kernel.json").write_text(json.dumps({"argv": argv, "display_name": "tests", "language": "python"}))
    return spec.name


@pytest.mark.parametrize("name", sorted(p.name for p in EXAMPLES.glob("*.py") if not p.name.startswith("_")))
def test_every_example_runs_as_a_notebook(name, tutorial_dir, finite_size_sweep, figure_runs, tmp_path, monkeypatch):
    """Converted by jupytext and run top to bottom in a kernel: no error, and its figures inline as PNG images."""
    jupytext = pytest.importorskip("jupytext")  # jupytext, nbclient, nbformat, ipykernel: the "docs" extra
    nbclient = pytest.importorskip("nbclient")
    nbformat = pytest.importorskip("nbformat")
    pytest.importorskip("ipykernel")
    source = (EXAMPLES / name).read_text()
    nb = jupytext.reads(source, fmt="py:percent")
    assert nb.metadata["kernelspec"]["name"] == "python3"  # what Jupyter and the site run it with
    nb.cells.insert(0, nbformat.v4.new_code_cell("import sys\nprint(sys.executable, sys.prefix)"))
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.setenv("MEMBRANE_NB_SWEEP", str(tutorial_dir / "sw" / "sweep.nc"))
    monkeypatch.setenv("MEMBRANE_NB_FINITE_SIZE", str(finite_size_sweep))
    monkeypatch.setenv("MEMBRANE_NB_RUNS", str(figure_runs))
    monkeypatch.delenv("MEMBRANE_NB_FIGURES", raising=False)
    monkeypatch.delenv("MPLBACKEND", raising=False)  # the kernel's own: matplotlib-inline
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path))
    kernel = _kernel_spec(tmp_path)
    client = nbclient.NotebookClient(nb, kernel_name=kernel, timeout=300, resources={"metadata": {"path": str(work)}})
    client.execute()  # raises CellExecutionError, with the cell and its traceback, if a cell fails
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    assert outputs[0].text == f"{sys.executable} {sys.prefix}\n"  # the kernel ran this interpreter
    stderr = [o.text for o in outputs if o.get("name") == "stderr"]
    assert not stderr, f"{name} wrote to standard error (a warning?): {stderr}"
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    draws = "matplotlib" in source
    assert (len(images) > 0) == draws, f"{name}: {len(images)} inline images"
    text = "".join(o.get("text", "") for o in outputs)
    assert "skipping" not in text and "Traceback" not in text, text
    assert not list(work.iterdir()), "a notebook without MEMBRANE_NB_FIGURES writes no files"
