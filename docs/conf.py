"""Sphinx configuration: the user guide (the Markdown files beside this one, through myst-parser)
and the API reference (docs/api/, one page per public module, from the numpydoc docstrings).

Build: pip install ".[docs]" && python -m sphinx -W -b html docs docs/_build/html
"""

import sys
from pathlib import Path

from sphinx.errors import PycodeError
from sphinx.pycode import ModuleAnalyzer
from sphinx.util import logging

# the checkout these docs belong to, before any installed copy
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import lmi_ptc  # noqa: E402

project = "lmi_ptc"
author = "the lmi_ptc authors"
version = release = lmi_ptc.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_parser",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
# benchmarks_notes.md is the hand-written part of benchmarks.md, which benchmarks/scale_report.py
# copies into it: as a page of its own it would say the same twice
exclude_patterns = ["_build", "benchmarks_notes.md"]

# the API pages document each module's __all__ (autodoc honours it), in its order
autodoc_default_options = {"members": True, "member-order": "bysource"}
autodoc_typehints = "none"            # the numpydoc Parameters sections say the types
# autodoc documents the methods and attributes of a class itself; numpydoc's summary tables of
# the same members would describe them a second time
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False

html_theme = "alabaster"
html_title = f"lmi_ptc {release}"


def _doc_comment(module_name, name):
    """The ``#:`` comment of ``name`` in the source of ``module_name``, or None."""
    try:
        return ModuleAnalyzer.for_module(module_name).find_attr_docs().get(("", name))
    except PycodeError:     # no source to read
        return None


def _reexported_constant_doc(app, what, name, obj, options, lines):
    """A constant a package re-exports (``lmi_ptc.robust.METHODS``, listed in its page with
    ``autodata``) is described by a ``#:`` comment where it is defined, which autodoc does not
    read: it would show the docstring of the value's type (tuple, float). Take the defining
    module's comment; a constant without one anywhere is an error, not a type's docstring."""
    if what != "data":
        return
    module_name, attr = name.rsplit(".", 1)
    if _doc_comment(module_name, attr) is not None:
        return
    for defining in sorted(m for m in sys.modules if m.startswith("lmi_ptc.")):
        namespace = vars(sys.modules[defining])
        if attr in namespace and namespace[attr] is obj:
            comment = _doc_comment(defining, attr)
            if comment is not None:
                lines[:] = list(comment)
                return
    logging.getLogger(__name__).warning("%s has no #: comment where it is defined", name)


def setup(app):
    # before numpydoc (the default priority, 500), which then reads the comment as a docstring
    app.connect("autodoc-process-docstring", _reexported_constant_doc, priority=400)
