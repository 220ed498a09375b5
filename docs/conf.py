"""Sphinx configuration of the membrane_nb documentation site (``make docs``)."""

from __future__ import annotations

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
nitpicky = False
