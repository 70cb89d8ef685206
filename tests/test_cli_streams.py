"""The command line's standard streams (lmi_ptc.cli docstring): an ASCII locale, a reader that
goes away, a closed standard output or standard error. Each runs the real command in a fresh
process, the only place where these streams can be closed or narrowed."""

import os
import subprocess
import sys
from pathlib import Path

CONFIG = str(Path(__file__).resolve().parents[1] / "examples" / "paper_design.toml")
COMMAND = [sys.executable, "-m", "lmi_ptc", "design", CONFIG]


def _run(env):
    return subprocess.run(COMMAND, env=dict(os.environ, **env), capture_output=True, text=True,
                          timeout=300)


def test_an_ascii_stdout_gets_escapes_not_a_crash_after_the_work():
    r = _run({"PYTHONIOENCODING": "ascii", "LC_ALL": "C", "PYTHONUTF8": "0"})
    assert r.returncode == 0, r.stderr
    assert "\\xa7" in r.stdout and "certified: yes" in r.stdout      # "§" escaped
    assert "Error" not in r.stderr


def test_a_reader_gone_ends_silently_with_status_141():
    proc = subprocess.Popen(COMMAND, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()       # before anything is written: the final flush meets EPIPE
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 141
    assert b"Error" not in err and b"Traceback" not in err


def test_a_closed_stdout_is_refused_before_any_work():
    r = subprocess.run(COMMAND, preexec_fn=lambda: os.close(1), stderr=subprocess.PIPE,
                       text=True, timeout=300)
    assert r.returncode == 2
    assert "standard output is closed" in r.stderr and "nothing was done" in r.stderr


#: a study of two rows, serial: its progress (on by default) writes to stderr
STUDY = """[problem]
example = "paper"
[grid]
c1 = [0.8, 0.9]
[sweep]
measures = ["c"]
executor = "serial"
[plots]
x = "c1"
y = "c"
"""


def test_a_closed_stderr_loses_the_progress_not_the_results(tmp_path):
    (tmp_path / "study.toml").write_text(STUDY)
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "lmi_ptc", "sweep", str(tmp_path / "study.toml"),
                        "--out", str(out), "--json"], preexec_fn=lambda: os.close(2),
                       stdout=subprocess.PIPE, text=True, timeout=300,
                       env=dict(os.environ, MPLBACKEND="Agg"))
    assert r.returncode == 0
    assert '"rows"' in r.stdout and (out / "table.json").exists()
