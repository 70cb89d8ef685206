"""The HTML documentation (docs/conf.py) builds with warnings as errors, and its API reference
documents every public name of every public module.

Needs the ``docs`` extra (sphinx, numpydoc, myst-parser); skipped without it."""

import importlib
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("sphinx")
pytest.importorskip("numpydoc")
pytest.importorskip("myst_parser")

pytestmark = pytest.mark.slow     # one Sphinx build (about 11 s) for the module's tests

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"


@pytest.fixture(scope="module")
def html(tmp_path_factory):
    """The built HTML directory (one build for the module's tests)."""
    out = tmp_path_factory.mktemp("html")
    run = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
                          str(DOCS), str(out)], capture_output=True, text=True, cwd=ROOT)
    assert run.returncode == 0, f"sphinx failed:\n{run.stdout}\n{run.stderr}"
    return out


def test_api_reference_documents_every_public_name(html, public_modules):
    for name in public_modules:
        page = (html / "api" / f"{name}.html").read_text()
        documented = set(re.findall(r'<dt class="sig sig-object py" id="([^"]+)"', page))
        module = importlib.import_module(f"lmi_ptc.{name}")
        missing = [p for p in module.__all__ if f"lmi_ptc.{name}.{p}" not in documented]
        assert not missing, f"docs/api/{name}.rst documents none of lmi_ptc.{name}.{missing}"


def test_reexported_constants_carry_their_own_description(html):
    """A constant re-exported by a package is described by its defining module's ``#:`` comment
    (docs/conf.py), not by the docstring of its value's type."""
    page = (html / "api" / "robust.html").read_text()
    entry = page[page.index('id="lmi_ptc.robust.METHODS"'):]
    assert "Forms of the robust LMI" in entry[:2000]
    for name in ("robust", "simulation", "studies", "design", "examples"):
        text = (html / "api" / f"{name}.html").read_text()
        for type_doc in ("Built-in immutable sequence", "Convert a string or number",
                         "new empty dictionary", "Create a new string object"):
            assert type_doc not in text, (name, type_doc)


def test_guide_pages_and_study_figures_are_built(html):
    assert "Set-up" in (html / "index.html").read_text()          # the README's introduction
    assert "The problem" in (html / "tutorial.html").read_text()
    page = (html / "conservatism.html").read_text()
    figures = re.findall(r"\]\(figures/([^)]+\.png)\)", (DOCS / "conservatism.md").read_text())
    assert len(figures) >= 4
    for figure in figures:
        assert (html / "_images" / figure).is_file(), figure
        assert f'src="_images/{figure}"' in page, figure
