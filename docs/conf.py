"""Sphinx configuration of the torchrl_lapal docs (built with ``-W``: warnings are errors).

Build: ``python -m sphinx -W -b html docs docs/_build/html`` (``.ci/run`` does).
The tutorials under ``docs/tutorials_src/`` are executed by sphinx-gallery on
every build; any exception fails the build.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(DOCS))

import make_inventories  # noqa: E402

import torchrl_lapal  # noqa: E402

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("RL_WARNINGS", "False")

project = "torchrl_lapal"
author = "torchrl_lapal contributors"
copyright = "2026, torchrl_lapal contributors"
release = torchrl_lapal.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.intersphinx",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "sphinx_gallery.gen_gallery",
    "myst_parser",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "tutorials_src/README.rst", "**/*.ipynb", "**/*.py.md5"]
templates_path = ["_templates"]

# ---- API reference -------------------------------------------------------------------
autosummary_generate = True
autosummary_imported_members = True
autodoc_default_options = {"members": True, "show-inheritance": True, "inherited-members": False}
autodoc_member_order = "bysource"
add_module_names = False
autodoc_typehints = "description"
autodoc_typehints_format = "short"
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_rtype = False
napoleon_attr_annotations = True

# ---- links to torch, tensordict and torchrl -------------------------------------------
# No network at build time: the inventories are written from the installed packages
# (docs/make_inventories.py) and the links point at each project's site.
_inventories = DOCS / "_inventories"
make_inventories.main(str(_inventories))
intersphinx_mapping = {
    name: (url, str(_inventories / f"{name}.inv")) for name, url in make_inventories.SITES.items()
}

# ---- tutorials (sphinx-gallery: executed at every build) ---------------------------------
sphinx_gallery_conf = {
    "examples_dirs": ["tutorials_src"],
    "gallery_dirs": ["tutorials"],
    "filename_pattern": r"/tutorial_",
    "abort_on_example_error": True,
    "only_warn_on_example_error": False,
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "capture_repr": ("_repr_html_", "__repr__"),
    "matplotlib_animations": False,
    "reset_modules": ("matplotlib",),
    "show_memory": False,
}

# ---- HTML ---------------------------------------------------------------------------------
html_theme = "furo"
html_static_path = ["_static"]
# MathJax 3.2.2 (Apache-2.0, from the npm registry) is shipped with the site, so the
# maths renders offline too; its SVG build needs no font files.
mathjax_path = "mathjax/tex-svg.js"
html_title = f"torchrl_lapal {release}"
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3
suppress_warnings = ["myst.header"]
