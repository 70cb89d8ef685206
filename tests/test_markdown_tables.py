"""Markdown that renders: every table row of the docs has as many cells as its header."""

from pathlib import Path
import re

import pytest

from lmi_ptc._results import format_table, markdown_cell

ROOT = Path(__file__).resolve().parent.parent
MARKDOWN = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"] + sorted(
    (ROOT / "benchmarks" / "results").glob("*.md"))
SEPARATOR = re.compile(r"(?<!\\)\|")   # a "|" not escaped as "\|"


def _tables(text):
    """``[(line number, [rows])]`` of the Markdown tables outside code fences."""
    tables, current, fenced = [], None, False
    for number, line in enumerate(text.splitlines(), start=1):
        if line.lstrip().startswith("```"):
            fenced = not fenced
        if not fenced and line.lstrip().startswith("|"):
            if current is None:
                current = (number, [])
                tables.append(current)
            current[1].append(line)
        else:
            current = None
    return tables


@pytest.mark.parametrize("path", MARKDOWN, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_table_row_has_the_header_s_cells(path):
    for start, rows in _tables(path.read_text()):
        cells = len(SEPARATOR.findall(rows[0]))
        for offset, row in enumerate(rows):
            assert len(SEPARATOR.findall(row)) == cells, (
                f"{path.name}:{start + offset}: {row[:80]!r} has another number of unescaped "
                f"'|' than its header (escape a '|' inside a cell as '\\|')")


def test_markdown_table_escapes_cells():
    text = format_table(["quantity", "peak |u|"], [["1/|Pc Ag|_F", "two\nlines"]],
                        markdown=True)
    assert text.splitlines() == ["| quantity | peak \\|u\\| |", "|---|---|",
                                 "| 1/\\|Pc Ag\\|_F | two lines |"]
    assert [len(SEPARATOR.findall(line)) for line in text.splitlines()] == [3, 3, 3]
    assert markdown_cell(0.5) == "0.5"


def test_the_check_finds_a_broken_row():
    broken = "| quantity | value |\n|---|---|\n| 1/|Pc Ag| | 0.1 |\n"
    (start, rows), = _tables(broken)
    assert [len(SEPARATOR.findall(r)) for r in rows] == [3, 3, 5]
