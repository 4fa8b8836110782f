"""Sphinx configuration of the ilc-gym documentation (Sphinx + furo + MyST, as Gymnasium).

Build (warnings are errors, internal references checked):

    sphinx-build -W --keep-going -n -b html docs docs/_build/html

Two pieces are generated at build time (``docs/_ext/ilc_docs.py``): one page per
registered ilc-gym env id from its env class's docstring (``environments/``), and the
API reference's entries from ``ilc_gym.__all__`` and ``agents.__all__``.
"""

from __future__ import annotations

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_ext"))
sys.path.insert(0, str(DOCS.parent))  # build from a checkout without installing

import ilc_gym  # noqa: E402

project = "ilc-gym"
author = "ilc-gym developers"
copyright = "ilc-gym developers (MIT licence)"
release = ilc_gym.__version__
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "ilc_docs",
]
source_suffix = {".md": "markdown"}
exclude_patterns = ["_build", "README.md"]
root_doc = "index"

# MyST: heading anchors for in-page links; ```{eval-rst}``` for autodoc in Markdown pages
myst_enable_extensions = ["colon_fence", "deflist"]
myst_heading_anchors = 3

# autodoc: the public names only, signatures without defaults' repr noise
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_preserve_defaults = True
autoclass_content = "class"
napoleon_google_docstring = True
napoleon_numpy_docstring = False

# Nitpicky mode checks the references between our own pages and names. The names of
# other projects (numpy, gymnasium, ...) would need intersphinx inventories from the
# network, which a reproducible offline build does not fetch: those are not checked.
nitpicky = True
nitpick_ignore_regex = [
    (r"py:.*", r"(numpy|np|npt|gymnasium|gym|optuna|stable_baselines3|torch|scipy|numba)(\..*)?"),
    (r"py:.*", r"(pathlib|typing|collections\.abc|collections|dataclasses|os)\..*"),
    (r"py:class", r"(Path|Any|Callable|Sequence|Iterable|Iterator|Mapping|ArrayLike|NDArray)"),
    (r"py:class", r"(optional|array-like|array_like|ndarray|callable)"),
    (r"py:class", r"(ObsType|ActType|AutoresetMode)"),  # gymnasium's type variables
]
# Known docstring quirks, each reported to be fixed in the code (then drop its line):
nitpick_ignore = [
    # public methods (ILCSimulator.trial, .run_batch) return types not in ilc_gym.__all__
    # "Other keywords: see ..." inside an Args: section reads as a parameter typed "Other"
    ("py:class", "Other"),
]

html_theme = "furo"
html_title = f"ilc-gym {release}"
html_static_path: list[str] = []
html_copy_source = False
