"""Sphinx configuration of the documentation site: ``python -m sphinx -W -b html docs
docs/_build/html`` (tests/project/test_docs.py builds it with warnings as errors)."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # benchmarks/ and codegen/ of the checkout, for the CLI reference

from ftsm_fast.core.version import __version__  # noqa: E402

project = "ftsm-fast"
author = "The ftsm-fast developers"
copyright = "2026, the ftsm-fast developers"  # noqa: A001 (Sphinx's name)
release = version = __version__

extensions = ["myst_parser", "numpydoc", "sphinx.ext.autodoc", "sphinxarg.ext"]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}  # numpydoc loads autosummary
# command outputs that pages include, the build output, and the campaign folders' own files
exclude_patterns = ["_build", "benchmarks.md", "campaigns/**", "identification/**", "deploy/**",
                    "tuning/**", "realaigym/**"]
myst_enable_extensions = ["dollarmath"]
myst_heading_anchors = 3
numpydoc_show_class_members = False
numpydoc_validation_checks: set[str] = set()
autodoc_member_order = "bysource"
autodoc_typehints = "none"  # numpydoc gives the types and shapes
html_theme = "pydata_sphinx_theme"
html_title = f"ftsm-fast {release}"
html_theme_options = {"navigation_with_keys": False, "show_toc_level": 2}
