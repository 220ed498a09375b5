"""Sphinx configuration of the membrane_nb documentation site (``make docs``)."""

from __future__ import annotations

from pathlib import Path

import membrane_nb

project = "membrane_nb"
author = "membrane_nb developers"
copyright = "2026, membrane_nb developers"
release = version = membrane_nb.__version__

extensions = [
    "myst_nb",  # myst-parser's Markdown, and notebooks executed at the build
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
]
# .md pages through myst-nb (myst-parser's Markdown), and docs/examples/*.py: jupytext notebooks that
# the build executes (in a temporary folder, on the small inputs of docs/examples/_inputs.py) and shows
# with their outputs and figures; a cell that fails is an error
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb"}
nb_custom_formats = {".py": ["jupytext.reads", {"fmt": "py:percent"}]}
nb_execution_mode = "force"
nb_execution_in_temp = True
nb_execution_timeout = 300
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_output_stderr = "warn"  # a cell's standard error (a warning it raised) shows, and -W makes it an error
exclude_patterns = ["_build", "conf.py", "examples/_*"]
myst_heading_anchors = 3
myst_enable_extensions = ["dollarmath"]
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
autodoc_typehints = "none"
html_theme = "furo"
html_title = f"membrane_nb {version}"
nitpicky = True  # a cross-reference that resolves nowhere is a warning, and -W makes it an error


def _command_line_page(app) -> None:
    """docs/_generated/cli.md: every ``membrane-nb`` command's ``--help``, written at each build."""
    import os

    from membrane_nb.cli import _parser

    os.environ["COLUMNS"] = "88"  # argparse wraps to the terminal's width: the same page on every machine
    parser = _parser()
    sub = next(a for a in parser._actions if a.choices and isinstance(a.choices, dict))
    parts = [
        "# Command line",
        "",
        "`membrane-nb COMMAND --help` prints these; exit statuses are in the",
        "[scene reference](../scenes.md). This page is written from the argument parser at each build.",
        "",
        "```text",
        parser.format_help().rstrip(),
        "```",
    ]
    for name, p in sub.choices.items():
        parts += ["", f"## membrane-nb {name}", "", "```text", p.format_help().rstrip(), "```"]
    out = Path(app.srcdir) / "_generated" / "cli.md"
    out.parent.mkdir(exist_ok=True)
    text = "\n".join(parts) + "\n"
    if not out.exists() or out.read_text() != text:  # unchanged: Sphinx need not read it again
        out.write_text(text)


EXAMPLE_INPUTS = ("MEMBRANE_NB_SWEEP", "MEMBRANE_NB_FINITE_SIZE", "MEMBRANE_NB_RUNS")


def _example_inputs(app, env, docnames) -> None:
    """Before the examples are read (and executed): their small inputs and kernel, in a temporary folder.

    docs/examples/_inputs.py writes the inputs (about 3 s, 20 s with Numba's cache cold); the variables
    the examples read point at them, and the notebooks' kernels inherit them. The examples' kernel,
    ``python3``, is this interpreter (a kernel spec first on ``JUPYTER_PATH``), not whatever a user's or
    the system's Jupyter calls ``python3``. Nothing is written when no example is read (a rebuild with
    the examples unchanged).
    """
    import importlib.util
    import json
    import logging
    import os
    import sys
    import tempfile

    if not any(d.startswith("examples/") for d in docnames):
        return
    spec = importlib.util.spec_from_file_location("example_inputs", Path(app.srcdir) / "examples" / "_inputs.py")
    inputs = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(inputs)
    app._example_inputs = tempfile.TemporaryDirectory(prefix="membrane-nb-examples-")
    folder = Path(app._example_inputs.name)
    app._example_environ = {k: os.environ.get(k) for k in (*EXAMPLE_INPUTS, "MEMBRANE_NB_FIGURES", "JUPYTER_PATH")}
    os.environ.pop("MEMBRANE_NB_FIGURES", None)  # the figures show on the pages, no files are written
    os.environ.update(inputs.make_all(folder / "inputs"))
    kernel = folder / "jupyter" / "kernels" / "python3"
    kernel.mkdir(parents=True)
    # log level: not the kernel's notice that it listens on localhost over TCP, once per notebook
    argv = [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}", "--IPKernelApp.log_level=ERROR"]
    (kernel / "kernel.json").write_text(json.dumps({"argv": argv, "display_name": "Python 3", "language": "python"}))
    os.environ["JUPYTER_PATH"] = os.pathsep.join(
        filter(None, [str(folder / "jupyter"), os.environ.get("JUPYTER_PATH")])
    )
    logging.getLogger("traitlets").setLevel(logging.WARNING)  # nbclient's "Executing notebook with kernel"


def _remove_example_inputs(app, env) -> None:
    """Once every page is read: the inputs removed, the variables as they were."""
    import os

    folder = getattr(app, "_example_inputs", None)
    if folder is None:
        return
    for key, value in app._example_environ.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value
    folder.cleanup()
    app._example_inputs = None


def setup(app):
    app.connect("builder-inited", _command_line_page)
    app.connect("env-before-read-docs", _example_inputs)
    app.connect("env-updated", _remove_example_inputs)
