"""Sphinx configuration of the membrane_nb documentation site (``make docs``)."""

from __future__ import annotations

from pathlib import Path

import membrane_nb

project = "membrane_nb"
author = "membrane_nb developers"
copyright = "2026, membrane_nb developers"
release = version = membrane_nb.__version__

extensions = [
    "myst_parser",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "examples"]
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


def setup(app):
    app.connect("builder-inited", _command_line_page)
