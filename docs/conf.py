"""Sphinx configuration of the ahvctl documentation site.

Build (from the repository root, after ``pip install -e '.[docs]'``)::

    python -m sphinx -W --keep-going -b html docs docs/_build/html

What the build runs, and what it does not (``docs/_ext/ahvdocs.py``):

* the four coursework notebooks (``examples/notebooks/*.py``, jupytext
  percent format) are executed by myst-nb, each in a fresh kernel (3-8 s each
  here), when the notebook or the ``ahvctl`` package changed;
* the example scripts that take a few seconds (``FAST_EXAMPLES`` in the
  extension) are run as subprocesses and their printed output and figure
  shown; the long ones (a minute to several minutes) are not run: their
  pages show the figures and tables committed in ``docs/figures`` by the
  commands given there;
* MathJax 3 is served from the site itself (the ``sphinx-mathjax-offline``
  package ships it), so equations render without a network connection.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))          # the checkout's ahvctl, not another
sys.path.insert(0, str(DOCS / "_ext"))
os.environ.setdefault("MPLBACKEND", "Agg")
# Kernels and example subprocesses must import the same ahvctl as autodoc.
os.environ["PYTHONPATH"] = os.pathsep.join(
    [str(ROOT)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep)
                   if p])

import ahvctl  # noqa: E402

project = "ahvctl"
author = "the ahvctl developers"
copyright = "ahvctl developers"
release = version = ahvctl.__version__


def _installed(name: str) -> str:
    """The version of an installed package (as the build imports it)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version
    try:
        return dist_version(name)
    except PackageNotFoundError:
        return "not installed"


# The versions that build the site: on the About page (MyST substitutions)
# and in the footer of every page (html_context, _templates/versions.html).
import platform  # noqa: E402

import control  # noqa: E402

VERSIONS = {
    "ahvctl_version": ahvctl.__version__,
    "control_version": control.__version__,
    "numpy_version": _installed("numpy"),
    "scipy_version": _installed("scipy"),
    "matplotlib_version": _installed("matplotlib"),
    "python_version": platform.python_version(),
}

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.intersphinx",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_nb",
    "sphinx_design",
    "sphinx_copybutton",
    "sphinx-mathjax-offline",   # MathJax 3 copied into _static/mathjax
    "ahvdocs",                  # API pages, example gallery (docs/_ext)
]

# The Markdown pages are also read on GitHub: keep them plain MyST.
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb"}
# api/examples: reST examples included by the API pages (and run as
# doctests by tests/test_doctests.py), not pages of their own
# gallery/_cards_*.md: included by gallery/index.md (as pages of their own
# they had no title and showed in the search as "<no title>");
# gallery/ipynb: the lessons as .ipynb files, for download only
# screenshots.py: a script (*.py files are read as notebooks here)
exclude_patterns = ["_build", "_ext", "_intersphinx", "_templates", "figures",
                    "conf.py", "screenshots.py", "api/examples",
                    "gallery/_cards_*.md", "gallery/ipynb",
                    "**/.ipynb_checkpoints"]
templates_path = ["_templates"]
root_doc = "index"

# --- MyST / myst-nb -------------------------------------------------------
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist",
                          "substitution"]
myst_substitutions = VERSIONS
myst_heading_anchors = 3
# The notebooks are jupytext percent-format .py files (copied into
# docs/gallery/notebooks by the ahvdocs extension).
nb_custom_formats = {".py": ["jupytext.reads", {"fmt": "py:percent"}]}
# "auto": a notebook is executed whenever Sphinx reads it: when it changed,
# or when ahvctl did (the ahvdocs extension marks it outdated then).
nb_execution_mode = "auto"
nb_execution_timeout = 300
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_merge_streams = True

# --- autodoc / numpydoc ---------------------------------------------------
autodoc_default_options = {"member-order": "bysource"}
autodoc_typehints = "none"          # numpydoc's Parameters give the types
autodoc_preserve_defaults = True    # Gains(), DEFAULT_COMMAND, not reprs
autosummary_generate = False        # the API pages are written by ahvdocs
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
add_module_names = False
python_display_short_literal_types = True

# --- intersphinx ----------------------------------------------------------
# Links to the documentation of the packages ahvctl builds on.  The build
# machines have no network, so the inventories (objects.inv) are read from
# docs/_intersphinx/<name>.inv, shipped in the repository; a project whose
# file is not there is left out of the mapping (its names then show as
# code without a link, and the build stays free of warnings).  Shipped:
# Python 3.11 and SciPy 1.10.1 (from Debian's python3.11-doc and
# python-scipy-doc packages; the links point to those versions' pages).
# ``python docs/_intersphinx/update.py``, run where the network is
# reachable, downloads every inventory below, python-control, NumPy and
# Matplotlib included.
INTERSPHINX = {
    "python": "https://docs.python.org/3.11/",
    "numpy": "https://numpy.org/doc/stable/",
    "scipy": "https://docs.scipy.org/doc/scipy-1.10.1/",
    "matplotlib": "https://matplotlib.org/stable/",
    "control": "https://python-control.readthedocs.io/en/0.10.2/",
}
intersphinx_mapping = {
    name: (url, str(DOCS / "_intersphinx" / f"{name}.inv"))
    for name, url in INTERSPHINX.items()
    if (DOCS / "_intersphinx" / f"{name}.inv").is_file()}
intersphinx_timeout = 5
intersphinx_disabled_reftypes = ["std:doc"]

# --- copy buttons ---------------------------------------------------------
# The copy button of a console or doctest block copies the commands alone,
# without their prompts and output.
copybutton_prompt_text = r"\$ |>>> |\.\.\. "
copybutton_prompt_is_regexp = True
copybutton_only_copy_prompt_lines = True

# --- math -----------------------------------------------------------------
mathjax_path = "mathjax/tex-chtml.js"   # served from the site, no CDN

# --- HTML -----------------------------------------------------------------
html_theme = "pydata_sphinx_theme"
html_title = f"ahvctl {release}"
html_static_path = ["_static"]
html_css_files = ["ahvctl.css"]
html_show_sourcelink = False
html_theme_options = {
    "navbar_align": "left",
    "header_links_before_dropdown": 9,
    "show_toc_level": 2,
    "navigation_with_keys": False,
    # the example and lesson pages show wide printed output and source: no
    # right sidebar there (their few sections need no table of contents)
    "secondary_sidebar_items": {
        "*": ["page-toc"], "api/**": ["page-toc"],
        "gallery/index": ["page-toc"], "gallery/notebooks/*": [],
        "gallery/examples/*": []},
    "footer_start": ["copyright", "versions"],
    "footer_end": ["sphinx-version"],
}
html_context = dict(VERSIONS)
# The narrative pages have no sub-pages: no left sidebar there (more room
# for their tables); the gallery and the API keep their section navigation.
html_sidebars = {"*": []}
pygments_style = "sphinx"
# Literal blocks (``::`` in docstrings, fences without a language in the
# Markdown pages) hold ASCII diagrams, block banners and equations: shown
# as plain text.  Code is marked as such (```python, .. code-block::
# python, doctests).
highlight_language = "none"
