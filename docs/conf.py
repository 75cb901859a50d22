"""Sphinx configuration of synth's documentation (``make docs``: warnings are errors)."""

from __future__ import annotations

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))
sys.path.insert(0, str(DOCS.parent))          # synth itself, also from a clone without `pip install`

from synth.version import __version__  # noqa: E402

project = "synth"
author = "the synth developers"
copyright = "the synth developers, MIT licence"
version = release = __version__

extensions = ["myst_parser", "sphinx.ext.autodoc", "numpydoc", "synth_reference"]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "_generated", "Thumbs.db", ".DS_Store"]
myst_enable_extensions = ["dollarmath", "amsmath"]
myst_heading_anchors = 3
# Literal blocks are shell, YAML, C and output alike: no guessing of a lexer (a failed guess warns).
highlight_language = "none"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
autodoc_typehints = "none"
html_theme = "alabaster"
html_static_path: list[str] = []
html_title = f"synth {version}"
