"""docs/theory_map.md stays complete: every label cited in docstrings is mapped, and every mapped
function cites its label."""

import ast
import importlib
import inspect
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MAP = (ROOT / "docs" / "theory_map.md").read_text()
PAPER = ROOT.parent / "shared" / "paper" / "prescribed-time-consensus.tex"
ROWS = re.findall(r"^\| \(([^)]+)\) \| [^|]* \| (.*) \|$", MAP, re.M)


def _resolve(dotted):
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(dotted)


def _docstrings(paths=None):
    texts = []
    for path in paths or (ROOT / "lmi_ptc").rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, (ast.Module, ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef)):
                doc = ast.get_docstring(node)
                if doc:
                    texts.append(doc)
    return "\n".join(texts)


def test_map_has_rows():
    assert len(ROWS) >= 40


@pytest.mark.parametrize("label,targets", ROWS)
def test_mapped_functions_cite_their_label(label, targets):
    for dotted in re.findall(r"`([\w.]+)`", targets):
        obj = _resolve(dotted)
        if inspect.ismodule(obj):  # a module: any of its docstrings
            doc = _docstrings([Path(obj.__file__)])
        else:
            doc = (obj.__doc__ or "") + (importlib.import_module(obj.__module__).__doc__ or "")
        assert f"({label})" in doc, f"{dotted} does not cite ({label})"


def test_every_cited_label_is_mapped():
    if not PAPER.exists():
        pytest.skip("the paper's source (../shared/paper) is not beside this checkout")
    labels = set(re.findall(r"\\label\{([^}]+)\}", PAPER.read_text()))
    mapped = {label for label, _ in ROWS}
    assert mapped <= labels, f"map rows that are not paper labels: {sorted(mapped - labels)}"
    docs = _docstrings()
    # labels that are also ordinary words or letters in prose are checked only when mapped
    cited = {label for label in labels if f"({label})" in docs and len(label) > 1 and not label.isdigit()}
    cited |= {label for label in labels if label.isdigit() and f"({label})" in docs}
    missing = sorted(cited - mapped)
    assert not missing, f"labels cited in docstrings but missing from docs/theory_map.md: {missing}"
