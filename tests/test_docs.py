"""The tutorial's code blocks and commands run as written."""

import contextlib
import io
import os
import re
import shlex
from pathlib import Path

import pytest

from lmi_ptc.cli import main

ROOT = Path(__file__).resolve().parent.parent
TUTORIAL = (ROOT / "docs" / "tutorial.md").read_text()


@pytest.mark.slow
def test_tutorial_python_blocks_run():
    blocks = re.findall(r"```python\n(.*?)```", TUTORIAL, re.S)
    assert len(blocks) >= 6
    namespace = {}
    with contextlib.redirect_stdout(io.StringIO()) as out:
        for block in blocks:
            exec(compile(block, "docs/tutorial.md", "exec"), namespace)
    text = out.getvalue()
    assert "4.4458" in f"{namespace['d'].b_pencil:.4f}"
    assert namespace["design"].certified and "True" in text


@pytest.mark.slow
def test_tutorial_commands_run(tmp_path):
    commands = re.findall(r"^\$ lmi-ptc (.*)$", TUTORIAL, re.M)
    assert len(commands) >= 4
    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        for cmd in commands:
            args = shlex.split(cmd)
            if args[0] == "paper":
                args += ["--figure", str(tmp_path / "paper.png")]
            if "--out" in args:
                args[args.index("--out") + 1] = str(tmp_path / "study")
            with contextlib.redirect_stdout(io.StringIO()):
                assert main(args) == 0, cmd
    finally:
        os.chdir(cwd)


def test_api_reference_has_a_page_per_public_module(public_modules):
    """docs/api/ holds one page per public module, listed in its index; a constant a package
    re-exports (autodoc skips it) is named by an ``autodata`` directive of the page.
    tests/test_docs_build.py builds the pages and checks every public name in the HTML."""
    import importlib
    import inspect
    api = ROOT / "docs" / "api"
    assert {p.stem for p in api.glob("*.rst")} - {"index"} == set(public_modules)
    index = (api / "index.rst").read_text()
    for name in public_modules:
        assert re.search(rf"^   {name}$", index, re.M), f"docs/api/index.rst misses {name}"
        page = (api / f"{name}.rst").read_text()
        assert f".. automodule:: lmi_ptc.{name}\n" in page
        module = importlib.import_module(f"lmi_ptc.{name}")
        source = inspect.getsource(module)
        for public in module.__all__:
            value = getattr(module, public)
            if (inspect.isclass(value) or inspect.isroutine(value) or inspect.ismodule(value)
                    or re.search(rf"^{public}\b.*=", source, re.M)):
                continue
            assert f".. autodata:: lmi_ptc.{name}.{public}\n" in page, (name, public)


def test_reproduction_doc_is_current():
    from lmi_ptc.examples import reproduce_paper
    text = (ROOT / "docs" / "reproduction.md").read_text()
    for r in reproduce_paper():
        quantity = re.escape(r.quantity.replace("|", "\\|"))
        row = re.search(rf"^\| {quantity} \| {r.published:g} \| ([^|]+) \| (yes|no) \| "
                        r"(yes|no) \| \(33\) \|$", text, re.M)
        assert row, f"docs/reproduction.md misses {r.quantity}; run docs/make_reproduction.py"
        assert float(row.group(1)) == pytest.approx(r.recomputed, rel=1e-4)
        assert (row.group(2) == "yes") == r.reproduced
        assert (row.group(3) == "yes") == r.certified


@pytest.mark.slow
def test_docstring_examples_run():
    """The Examples sections of the public docstrings are doctests."""
    import doctest
    import importlib
    for name in ("lmi_ptc.design.theorem3", "lmi_ptc.inequalities", "lmi_ptc.robust.hurwitz",
                 "lmi_ptc.error_systems", "lmi_ptc.robust.real_loop", "lmi_ptc._results"):
        result = doctest.testmod(importlib.import_module(name))
        assert result.failed == 0, name


def test_saved_benchmark_results_are_strict_json(strict_json):
    from pathlib import Path
    results = Path(__file__).resolve().parent.parent / "benchmarks" / "results"
    files = sorted(results.glob("*.json"))
    assert files
    for path in files:
        strict_json(path.read_text())


def test_config_reference_is_current_and_complete():
    """docs/config.md is docs/make_config.py's rendering of lmi_ptc.config.SCHEMA (run the script
    after changing a key); the schema's [grid] holds exactly the sweep axes."""
    import importlib.util
    from lmi_ptc.config import SCHEMA
    from lmi_ptc.studies import AXES
    spec = importlib.util.spec_from_file_location("make_config", ROOT / "docs" / "make_config.py")
    make_config = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make_config)
    text = (ROOT / "docs" / "config.md").read_text()
    assert text == make_config.render(), "docs/config.md is stale; run docs/make_config.py"
    assert set(SCHEMA["grid"]) == set(AXES)
    for section, keys in SCHEMA.items():
        for key in keys:
            assert f"| `{key}` |" in text, (section, key)
