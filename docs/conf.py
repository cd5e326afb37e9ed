"""Sphinx configuration of the ilctool documentation.

Built by ``python -m sphinx -W -b html docs docs/_build`` (``tests/test_docs.py`` builds it with
warnings as errors). Pages are Markdown (MyST); the API reference is generated from the
numpydoc docstrings (napoleon).
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

project = "ilctool"
author = "the ilctool developers"
copyright = "2026, the ilctool developers"  # noqa: A001 - Sphinx's name

extensions = ["myst_parser", "sphinx.ext.autodoc", "sphinx.ext.napoleon", "sphinx.ext.mathjax"]
source_suffix = {".md": "markdown"}
exclude_patterns = ["_build"]
myst_enable_extensions = ["dollarmath"]
myst_heading_anchors = 3
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False
napoleon_use_ivar = True
autodoc_member_order = "bysource"
autodoc_typehints = "none"
autodoc_default_options: dict[str, bool] = {}
# Cross-references from docstrings to names the reference does not list stay plain text.
nitpicky = False
html_theme = "alabaster"
html_title = "ilctool"
