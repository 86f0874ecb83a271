"""Sphinx configuration of the servodae documentation.

Build: ``sphinx-build -W -b html docs docs/_build/html`` (warnings are
errors) and ``sphinx-build -W -b doctest docs docs/_build/doctest`` (every
code example in the pages and in the API docstrings runs).
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))

import servodae

project = "servodae"
author = "servodae authors"
copyright = "servodae authors"
release = version = servodae.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx.ext.doctest",
    "sphinx.ext.viewcode",
    "servodae_docs",
]

exclude_patterns = ["_build", "_generated", "Thumbs.db", ".DS_Store"]
templates_path: list[str] = []
root_doc = "index"

# numpydoc docstrings through napoleon
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False
napoleon_use_ivar = True
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "show-inheritance": False}

# the doctest builder runs the examples of the pages and of the docstrings,
# with the names a docstring's module has at hand
doctest_global_setup = """
import numpy as np
import sympy as sp
import servodae
"""

html_theme = "alabaster"
html_static_path: list[str] = []
html_theme_options = {"description": "inverse dynamics through servo constraints", "fixed_sidebar": True}
html_title = f"servodae {release}"

suppress_warnings = [
    # the same objects are re-exported at several levels (servodae.solve, servodae.solving.solve):
    # a short cross-reference may find more than one target
    "ref.python",
]
