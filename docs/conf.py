"""Sphinx configuration of the smartbrake docs (MyST Markdown pages, numpydoc docstrings).

Build: ``.venv/bin/sphinx-build -W --keep-going -b html docs build/docs`` (``make docs``).
The scenario and CLI references are generated at build time from the pydantic schema and
the argparse parsers (``_ext/smartbrake_reference.py``).
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent / "_ext"))

project = "smartbrake"
author = "the smartbrake authors"
copyright = "the smartbrake authors, MIT licence"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "numpydoc",
    "smartbrake_reference",
]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build"]
myst_heading_anchors = 3
myst_enable_extensions = ["colon_fence"]
autodoc_default_options = {"members": True, "undoc-members": False}
autodoc_typehints = "none"
numpydoc_show_class_members = False
numpydoc_validation_checks: set[str] = set()
highlight_language = "text"
html_theme = "alabaster"
html_title = "smartbrake"
html_theme_options = {"page_width": "1240px", "sidebar_width": "230px"}
html_static_path: list[str] = []
nitpicky = False
