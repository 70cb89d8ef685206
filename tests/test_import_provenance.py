"""Lazy imports (import lmi_ptc and lmi-ptc --help load no numerical package), provenance on
every saved result, the CLI's --version, help, sweep --json and --executor, CITATION.cff."""

import json
import os
from pathlib import Path
import re
import subprocess
import sys
import tomllib

import pytest

import lmi_ptc
from lmi_ptc import provenance
from lmi_ptc.cli import main

ROOT = Path(__file__).resolve().parent.parent
HEAVY = ("numpy", "scipy", "cvxpy", "matplotlib")


def _python(code, **env):
    """stdout of ``python -c code`` with this checkout first on the path."""
    environ = {**os.environ, "PYTHONPATH": str(ROOT), **env}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=environ, timeout=120, check=True)
    return done.stdout.strip()


def test_import_lmi_ptc_loads_no_numerical_package():
    loaded = _python("import lmi_ptc, sys; print([m for m in %r if m in sys.modules])" % (HEAVY,))
    assert loaded == "[]"


def test_cli_help_and_version_load_no_numerical_package():
    code = ("import sys, contextlib, io\nfrom lmi_ptc.cli import main\nfor a in ('--help', "
            "'--version'):\n    with contextlib.redirect_stdout(io.StringIO()):\n        try:\n"
            "            main([a])\n        except SystemExit:\n            pass\n"
            "print([m for m in %r if m in sys.modules])" % (HEAVY,))
    assert _python(code) == "[]"


def test_result_classes_and_network_load_no_cvxpy():
    code = ("import sys\nfrom lmi_ptc import Network, SimulationResult, OutputFeedbackDesign\n"
            "print('cvxpy' in sys.modules)")
    assert _python(code) == "False"


@pytest.mark.parametrize("package", ["lmi_ptc", "lmi_ptc.simulation", "lmi_ptc.robust",
                                     "lmi_ptc.design", "lmi_ptc.studies"])
def test_every_public_name_imports_and_is_listed(package):
    import importlib
    module = importlib.import_module(package)
    assert set(module.__all__) <= set(dir(module))
    for name in module.__all__:
        namespace = {}
        exec(f"from {package} import {name}", namespace)
        assert namespace[name] is getattr(module, name)
    with pytest.raises(AttributeError, match="no_such_name"):
        module.no_such_name


def test_provenance_names_versions_commit_machine_date():
    record = provenance()
    assert record["lmi_ptc"] == lmi_ptc.__version__
    for name in ("python", "numpy", "scipy", "cvxpy", "clarabel", "machine", "date"):
        assert isinstance(record[name], str) and record[name], name
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                          text=True, check=False)
    if head.returncode == 0:
        assert record["git_commit"] == head.stdout.strip()
        assert isinstance(record["git_dirty"], bool) and record["git_source"] == "checkout"
    json.loads(lmi_ptc.to_json(record))


@pytest.mark.parametrize("env", [{"PATH": ""}, {"GIT_DIR": "/nonexistent/lmi_ptc-no-repo"}],
                         ids=["no git", "git fails"])
def test_provenance_without_git_is_none_not_an_error(env):
    code = ("import json, lmi_ptc\np = lmi_ptc.provenance()\n"
            "print(json.dumps([p['git_commit'], p['git_dirty'], p['lmi_ptc']]))")
    environ = {**os.environ, "PYTHONPATH": str(ROOT), **env}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=environ, timeout=120, check=True)
    assert json.loads(done.stdout) == [None, None, lmi_ptc.__version__]
    assert done.stderr == ""


def test_the_build_records_the_commit_for_an_installed_package(tmp_path):
    """``pip install .`` runs setup.py's build_py, which writes the checkout's commit into the
    built package (where provenance cannot ask git)."""
    pytest.importorskip("setuptools")
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                          text=True, check=False)
    if head.returncode != 0:
        pytest.skip("not a git checkout")
    subprocess.run([sys.executable, "setup.py", "-q", "build_py", "--build-lib", str(tmp_path)],
                   cwd=ROOT, capture_output=True, text=True, timeout=120, check=True)
    record = json.loads((tmp_path / "lmi_ptc" / "_build_commit.json").read_text())
    assert record["git_commit"] == head.stdout.strip() and isinstance(record["git_dirty"], bool)


@pytest.mark.parametrize("text, expected", [
    ('{"git_commit": "abc123", "git_dirty": false}', ("abc123", False, "build")),
    ("not json", (None, None, None)),
    (None, (None, None, None)),
], ids=["recorded", "malformed", "absent"])
def test_provenance_outside_a_checkout_reads_the_build_record(text, expected, tmp_path,
                                                              monkeypatch):
    from lmi_ptc import _provenance
    record = tmp_path / "_build_commit.json"
    if text is not None:
        record.write_text(text)
    monkeypatch.setattr(_provenance, "BUILD_COMMIT_FILE", record)
    monkeypatch.setattr(_provenance, "_git", lambda *args: None)   # as outside a checkout
    _provenance._git_state.cache_clear()
    try:
        got = provenance()
    finally:
        _provenance._git_state.cache_clear()
    assert (got["git_commit"], got["git_dirty"], got["git_source"]) == expected


def test_version_is_one_number_everywhere(capsys):
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    citation = re.search(r'^version: "([^"]+)"$', (ROOT / "CITATION.cff").read_text(), re.M)
    assert lmi_ptc.__version__ == pyproject == citation.group(1)
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0 and capsys.readouterr().out == f"lmi_ptc {pyproject}\n"


def test_citation_cites_the_toolbox_and_the_paper():
    text = (ROOT / "CITATION.cff").read_text()
    assert 'name: "lmi_ptc developers"' in text and "type: software" in text
    assert ("Distributed matrix pencil formulations for prescribed-time leader-following "
            "consensus of multi-agent systems with unknown sensor sensitivity") in text
    yaml = pytest.importorskip("yaml")
    data = yaml.safe_load(text)
    assert data["cff-version"] == "1.2.0" and data["references"][0]["type"] == "article"


def test_top_level_help_has_examples(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "--version" in out and "examples:" in out
    for command in ("lmi-ptc paper", "lmi-ptc design", "lmi-ptc simulate", "lmi-ptc sweep",
                    "--executor dask://", "--resume"):
        assert command in out, command


def test_design_json_carries_provenance(capsys, strict_json):
    assert main(["design", str(ROOT / "examples" / "paper_design.toml"), "--json"]) == 0
    data = strict_json(capsys.readouterr().out)
    assert data["certified"] is True
    assert data["provenance"]["lmi_ptc"] == lmi_ptc.__version__ and "cvxpy" in data["provenance"]


STUDY = """
[problem]
example = "paper"
[grid]
c1 = [0.9]
[sweep]
executor = "process"
measures = ["c"]
"""


@pytest.fixture
def study(tmp_path):
    path = tmp_path / "study.toml"
    path.write_text(STUDY)
    return path


def test_sweep_json_executor_flag_and_provenance(study, tmp_path, capsys, strict_json):
    out = tmp_path / "out"
    assert main(["sweep", str(study), "--out", str(out), "--quiet", "--json",
                 "--executor", "serial"]) == 0
    printed = strict_json(capsys.readouterr().out)
    saved = strict_json((out / "table.json").read_text())
    for data in (printed, saved):
        assert data["axes"] == ["c1"] and data["measures"] == ["c"]
        assert len(data["rows"]) == 1 and data["rows"][0]["error"] is None
        assert data["provenance"]["lmi_ptc"] == lmi_ptc.__version__
    assert printed["rows"] == saved["rows"]
    header = json.loads((out / "journal.jsonl").read_text().splitlines()[0])
    assert header["provenance"]["lmi_ptc"] == lmi_ptc.__version__


@pytest.mark.parametrize(("executor", "fragment"), [
    ("threads", "--executor must be one of process, serial, dask://HOST:PORT; got 'threads'"),
    ("dask://localhost", "a Dask scheduler is dask://HOST:PORT"),
    ("dask://:8786", "a Dask scheduler is dask://HOST:PORT"),
    ("dask://tls://127.0.0.1:1", "HOST is a host name or address, not an address with its own"),
])
def test_sweep_bad_executor_is_one_line_before_work(executor, fragment, study, tmp_path,
                                                   capsys):
    out = tmp_path / "out"
    assert main(["sweep", str(study), "--out", str(out), "--executor", executor]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and fragment in err, err
    assert not out.exists()


def test_sweep_toml_executor_is_checked_too(tmp_path, capsys):
    path = tmp_path / "study.toml"
    path.write_text(STUDY.replace('"process"', '"threads"'))
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert '[sweep] executor must be "process", "serial" or "dask://HOST:PORT"' in err


def test_sweep_dask_without_dask_is_one_line(study, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "dask.distributed", None)   # as if not installed
    assert main(["sweep", str(study), "--out", str(tmp_path / "out"), "--quiet",
                 "--executor", "dask://127.0.0.1:8786"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "needs dask.distributed" in err, err


def test_sweep_dask_unreachable_scheduler_is_one_line(study, tmp_path, capsys, monkeypatch):
    pytest.importorskip("dask.distributed")
    monkeypatch.setattr("lmi_ptc.tolerances.DASK_CONNECT_SECONDS", 0.5)
    assert main(["sweep", str(study), "--out", str(tmp_path / "out"), "--quiet",
                 "--executor", "dask://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot connect to the Dask scheduler" in err, err


def test_sweep_on_a_dask_scheduler(study, tmp_path, capsys, strict_json):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  protocol="tcp", dashboard_address=None) as cluster:
        address = cluster.scheduler_address.replace("tcp://", "dask://")
        assert main(["sweep", str(study), "--out", str(tmp_path / "out"), "--quiet", "--json",
                     "--executor", address]) == 0
    data = strict_json(capsys.readouterr().out)
    assert len(data["rows"]) == 1 and data["rows"][0]["error"] is None
