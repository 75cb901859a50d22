"""Sphinx configuration of synth's documentation (``make docs``: warnings are errors)."""

from __future__ import annotations

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
# Appended, never put first: a file planted beside conf.py or in the clone (a casadi.py, a
# numpy.py) must not shadow the installed libraries while Sphinx imports them. The clone is
# appended only when synth is not installed, so the installed one is what the docs describe.
sys.path.append(str(DOCS / "_ext"))
try:
    import synth  # noqa: F401
except ImportError:
    sys.path.append(str(DOCS.parent))       # synth itself, from a clone without `pip install`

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
