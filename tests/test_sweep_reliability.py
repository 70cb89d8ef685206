"""Sweeps lose nothing: interrupts, dead workers, orphaned workers, two studies in one folder, a
script without the ``__main__`` guard. Real processes are started and stopped (``python -m
lmi_ptc.cli sweep``, small scripts); rows are tiny (one Theorem 3 design, ~30 ms)."""

import json
import multiprocessing as mp
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from lmi_ptc.cli import main
from lmi_ptc.exceptions import JournalError, SweepInterrupted
from lmi_ptc.studies import MEASURES, sweep
from lmi_ptc.studies.sweep import read_journal, study_fingerprint
from lmi_ptc.tolerances import SWEEP_WORKER_RETRIES

ROOT = Path(__file__).resolve().parent.parent
linux_only = pytest.mark.skipif(not Path("/proc/self/task").exists(),
                                reason="finds worker processes through /proc")

#: 5 x 24 = 120 rows of the paper's example, one design each, on 2 local-pool workers: a sweep
#: of a few seconds, still running when the test's Ctrl-C follows its third row
STUDY = """[problem]
example = "paper"
[grid]
c1 = [0.5, 0.6, 0.7, 0.8, 0.9]
margin = [0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95, 1, 1.05, 1.1, 1.15, 1.2]
[sweep]
measures = ["c"]
executor = "process"
max_workers = 2
[plots]
x = "margin"
y = "c"
"""
N_ROWS = 120


def _env():
    return dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")


def _default_sigint():
    # a shell without job control starts background jobs with SIGINT ignored, and an ignored
    # signal stays ignored across exec: a suite run as `... &` would pass that on to the sweep,
    # which then runs to its end under the test's Ctrl-C (exit status 0, every row journaled)
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start_sweep(study, out, *extra):
    return subprocess.Popen([sys.executable, "-m", "lmi_ptc.cli", "sweep", str(study), "--out",
                             str(out), "--quiet", *extra], env=_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=_default_sigint)


def _journal_lines(out):
    path = Path(out) / "journal.jsonl"
    return path.read_text().splitlines() if path.exists() else []


def _wait_for_rows(proc, out, n, timeout=30):
    """Wait until the journal of a running sweep holds ``n`` rows."""
    t0 = time.monotonic()
    while len(_journal_lines(out)) < n + 1:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t0 < timeout, "the sweep journaled no rows"
        time.sleep(0.02)


def _workers(pid):
    """The local-pool workers (spawned children) of process ``pid``."""
    kids = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    return [int(k) for k in kids if b"spawn_main" in Path(f"/proc/{k}/cmdline").read_bytes()]


def _alive(pid):
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except FileNotFoundError:
        return False


def _wait_gone(pids, timeout):
    t0 = time.monotonic()
    while any(_alive(p) for p in pids) and time.monotonic() - t0 < timeout:
        time.sleep(0.02)
    return [p for p in pids if _alive(p)]


@pytest.fixture
def study(tmp_path):
    path = tmp_path / "study.toml"
    path.write_text(STUDY)
    return path


@pytest.mark.slow
@linux_only
def test_sigint_stops_at_once_keeps_rows_and_resume_runs_only_the_missing(study, tmp_path):
    out = tmp_path / "out"
    proc = _start_sweep(study, out)
    _wait_for_rows(proc, out, 3)
    workers = _workers(proc.pid)
    t0 = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C: the whole process group
    _, err = proc.communicate(timeout=30)
    stopped = time.monotonic() - t0
    kept = _journal_lines(out)
    # (the journal's length and stderr say, on a failure, whether the sweep had finished)
    assert proc.returncode == 130 and stopped < 5, (len(kept), err)
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert f"--out {out} --resume" in err and "rows kept in" in err
    assert workers and not _wait_gone(workers, 3)
    assert 3 <= len(kept) - 1 < N_ROWS
    resumed = _start_sweep(study, out, "--resume")
    text, err = resumed.communicate(timeout=60)
    assert resumed.returncode == 0, err
    assert f"({len(kept) - 1} from the journal)" in text
    lines = _journal_lines(out)
    assert lines[:len(kept)] == kept  # the finished rows are kept as they were ...
    indices = [json.loads(line)["index"] for line in lines[1:]]
    assert sorted(indices) == list(range(N_ROWS))  # ... and only the missing rows were run
    rows = json.loads((out / "table.json").read_text())["rows"]
    assert len(rows) == N_ROWS and not any(r["error"] for r in rows)


@pytest.mark.slow
@linux_only
def test_a_killed_worker_loses_no_row(study, tmp_path):
    out = tmp_path / "out"
    proc = _start_sweep(study, out)
    _wait_for_rows(proc, out, 3)
    os.kill(_workers(proc.pid)[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    rows = json.loads((out / "table.json").read_text())["rows"]
    assert len(rows) == N_ROWS and not any(r["error"] for r in rows)
    # only the row on the killed worker (if it was running one) counts a retry
    assert sum(r["retries"] for r in rows) <= 1


@pytest.mark.slow
@linux_only
def test_workers_exit_when_the_parent_is_killed(study, tmp_path, monkeypatch):
    out, tmp = tmp_path / "out", tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setenv("TMPDIR", str(tmp))     # the sweep's temporary folders go here
    proc = _start_sweep(study, out)
    _wait_for_rows(proc, out, 2)
    workers = _workers(proc.pid)
    assert list(tmp.glob("lmi_ptc-sweep-*"))   # the local pool's folder exists
    proc.kill()  # SIGKILL: no chance to stop its workers
    proc.communicate()
    left = _wait_gone(workers, 3)
    for pid in left:  # do not leave them computing if the test fails
        os.kill(pid, signal.SIGKILL)
    assert workers and not left
    assert not list(tmp.glob("lmi_ptc-sweep-*"))   # the orphaned workers removed it


@pytest.mark.slow
def test_two_studies_into_one_out(tmp_path, capsys):
    first, second = tmp_path / "first.toml", tmp_path / "second.toml"
    first.write_text('[grid]\nc1 = [0.6, 0.9]\n[sweep]\nmeasures = ["c"]\nexecutor = "serial"\n')
    second.write_text('[grid]\nmargin = [0.1, 0.5]\n[sweep]\nmeasures = ["c"]\n'
                      'executor = "serial"\n')
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-m", "lmi_ptc.cli", "sweep", str(first), "--out",
                           str(out), "--quiet"], env=_env(), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    table = (out / "table.csv").read_bytes()
    refused = subprocess.run([sys.executable, "-m", "lmi_ptc.cli", "sweep", str(second), "--out",
                              str(out), "--quiet"], env=_env(), capture_output=True, text=True)
    assert refused.returncode == 2 and len(refused.stderr.strip().splitlines()) == 1
    assert "another study's results" in refused.stderr and "--overwrite" in refused.stderr
    assert (out / "table.csv").read_bytes() == table
    assert main(["sweep", str(second), "--out", str(out), "--quiet", "--resume"]) == 2
    # asked to overwrite: the first study's results are gone, its figure included
    assert main(["sweep", str(second), "--out", str(out), "--quiet", "--overwrite"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["c_vs_margin.png", "journal.jsonl",
                                                      "manifest.json", "table.csv",
                                                      "table.json"]
    capsys.readouterr()
    assert main(["sweep", str(second), "--out", str(out), "--quiet"]) == 2  # this study's journal
    assert "--resume" in capsys.readouterr().err
    assert main(["sweep", str(second), "--out", str(out), "--quiet", "--resume"]) == 0
    assert "(2 from the journal)" in capsys.readouterr().out
    (out / "journal.jsonl").unlink()  # results without a journal: not resumable, not replaced
    assert main(["sweep", str(second), "--out", str(out), "--quiet", "--resume"]) == 2
    assert "no journal" in capsys.readouterr().err


def _sweep_cli(config, out, *extra):
    return subprocess.run([sys.executable, "-m", "lmi_ptc.cli", "sweep", str(config), "--out",
                           str(out), "--quiet", *extra], env=_env(), capture_output=True,
                          text=True)


@pytest.mark.slow
def test_overwrite_checks_everything_first_and_removes_only_what_a_sweep_wrote(tmp_path):
    """--overwrite with an unreachable Dask scheduler leaves the old study whole; once it runs
    it removes the old study's files (its manifest's) and keeps a user's cats_vs_dogs.png."""
    first, second = tmp_path / "first.toml", tmp_path / "second.toml"
    first.write_text('[grid]\nc1 = [0.6, 0.9]\n[sweep]\nmeasures = ["c"]\nexecutor = "serial"\n')
    second.write_text('[grid]\nmargin = [0.1, 0.5]\n[sweep]\nmeasures = ["c"]\n'
                      'executor = "serial"\n')
    out = tmp_path / "out"
    assert _sweep_cli(first, out).returncode == 0
    (out / "cats_vs_dogs.png").write_bytes(b"a user's figure")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    refused = _sweep_cli(second, out, "--overwrite", "--executor", "dask://127.0.0.1:1")
    assert refused.returncode == 2 and "Traceback" not in refused.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert _sweep_cli(second, out, "--overwrite").returncode == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "c_vs_margin.png", "cats_vs_dogs.png", "journal.jsonl", "manifest.json", "table.csv",
        "table.json"]
    assert (out / "cats_vs_dogs.png").read_bytes() == b"a user's figure"


@pytest.mark.slow
def test_a_file_no_sweep_wrote_is_never_written_over(tmp_path):
    """A user's table.csv in --out (no manifest lists it, no journal): refused with or without
    --overwrite, the file untouched."""
    study = tmp_path / "s.toml"
    study.write_text('[grid]\nc1 = [0.6, 0.9]\n[sweep]\nmeasures = ["c"]\nexecutor = "serial"\n')
    out = tmp_path / "out"
    out.mkdir()
    (out / "table.csv").write_text("my own table\n")
    for extra in ((), ("--overwrite",)):
        r = _sweep_cli(study, out, *extra)
        assert r.returncode == 2 and "no sweep of lmi_ptc wrote" in r.stderr
        assert (out / "table.csv").read_text() == "my own table\n"


def test_script_without_main_guard_gets_one_clear_error(tmp_path):
    script = tmp_path / "study_script.py"
    script.write_text("from lmi_ptc.examples import paper_problem\n"
                      "from lmi_ptc.studies import sweep\n"
                      "table = sweep(paper_problem(), {'c1': [0.6, 0.9]}, ('c',), max_workers=2,\n"
                      "              progress=False)\n"
                      "print([row['error'] for row in table])\n")
    done = subprocess.run([sys.executable, str(script)], env=_env(), capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 1 and done.stdout == ""
    assert done.stderr.count("Traceback") == 1  # the script's own; no worker started
    assert "ExecutorError" in done.stderr and "if __name__ == \"__main__\":" in done.stderr


@pytest.mark.slow
def test_python_m_lmi_ptc_runs_the_local_pool(tmp_path):
    """``python -m lmi_ptc``: multiprocessing does not re-run a package's __main__.py, whose
    module-level call is therefore not refused."""
    study = tmp_path / "study.toml"
    study.write_text('[grid]\nc1 = [0.6, 0.9]\n[sweep]\nmeasures = ["c"]\nmax_workers = 2\n')
    done = subprocess.run([sys.executable, "-m", "lmi_ptc", "sweep", str(study), "--out",
                           str(tmp_path / "out"), "--quiet"], env=_env(), capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0 and "2 configurations, 0 with errors" in done.stdout, done.stderr


class _KillsItsWorker(float):
    """A delta_theta_scale of 1.0 that kills the worker process reading it (a real number, so
    it passes the sweep's argument checks in the parent)."""

    def __float__(self):
        if mp.parent_process() is not None:
            os._exit(1)
        return 1.0


@pytest.mark.slow
def test_a_row_that_kills_its_worker_fails_alone_within_the_budget(paper):
    grid = [{"delta_theta_scale": 1.0}, {"delta_theta_scale": _KillsItsWorker(1.0)},
            {"delta_theta_scale": 0.5}]
    rows = sweep(paper, grid, ("c",), max_workers=2, progress=False).rows
    assert rows[1]["retries"] == SWEEP_WORKER_RETRIES
    assert "worker process died" in rows[1]["error"] and "SWEEP_WORKER_RETRIES" in rows[1]["error"]
    # the rows on the healthy worker, stopped by the broken pool, were rerun without counting
    assert [r["error"] for r in (rows[0], rows[2])] == [None, None]
    assert rows[0]["retries"] == rows[2]["retries"] == 0


@pytest.mark.slow
def test_local_pool_from_a_thread(paper):
    result = {}
    thread = threading.Thread(target=lambda: result.update(
        rows=sweep(paper, {"c1": [0.6, 0.9]}, ("c",), max_workers=2, progress=False).rows))
    thread.start()
    thread.join(60)
    assert [r["error"] for r in result["rows"]] == [None, None]


@pytest.mark.slow
def test_dask_survives_a_killed_worker(paper, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    grid = {"c1": [0.5, 0.6, 0.7, 0.8, 0.9], "margin": [0.05, 0.1, 0.2, 0.5]}
    journal, result = tmp_path / "journal.jsonl", {}
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        pids = list(client.run(os.getpid).values())
        thread = threading.Thread(target=lambda: result.update(table=sweep(
            paper, grid, ("c",), executor=client, progress=False, journal=journal)))
        thread.start()
        t0 = time.monotonic()
        while len(journal.read_text().splitlines() if journal.exists() else []) < 3:
            assert time.monotonic() - t0 < 30 and thread.is_alive()
            time.sleep(0.02)
        os.kill(pids[0], signal.SIGKILL)
        thread.join(60)
    rows = result["table"].rows
    assert len(rows) == 20 and not any(r["error"] for r in rows)


# -- the journal of the Python API (serial: in this process) --------------------------------------

def test_interrupt_keeps_the_journal_and_resume_finishes_it(paper, tmp_path, monkeypatch):
    calls = []

    def flaky(ctx):  # the third row is interrupted (Ctrl-C)
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return ctx["options"]["c1"]

    monkeypatch.setitem(MEASURES, "flaky", flaky)
    grid, journal = {"c1": [0.5, 0.6, 0.7, 0.8]}, tmp_path / "j.jsonl"
    with pytest.raises(SweepInterrupted) as info:
        sweep(paper, grid, ("flaky",), executor="serial", progress=False, journal=journal)
    assert len(info.value.table) == 2 and info.value.total == 4
    assert info.value.journal == str(journal)
    with pytest.raises(JournalError, match="resume=True"):
        sweep(paper, grid, ("flaky",), executor="serial", progress=False, journal=journal)
    with pytest.raises(JournalError, match="another study"):
        sweep(paper, {"c1": [0.5]}, ("flaky",), executor="serial", journal=journal, resume=True)
    with journal.open("a") as fh:
        fh.write('{"index": 2, "ro')  # a line cut short by a killed writer: ignored, replaced
    table = sweep(paper, grid, ("flaky",), executor="serial", progress=False, journal=journal,
                  resume=True)
    assert [r["flaky"] for r in table] == [0.5, 0.6, 0.7, 0.8] and len(calls) == 5
    held = read_journal(journal)
    assert sorted(held["rows"]) == [0, 1, 2, 3] and not held["lost"]
    assert held["header"]["fingerprint"] == study_fingerprint(paper, grid, ("flaky",))


def test_journal_that_is_not_one_is_refused(tmp_path):
    path = tmp_path / "j.jsonl"
    path.write_text('{"something": "else"}\n')
    with pytest.raises(JournalError, match="not a sweep journal"):
        read_journal(path)


def test_journal_is_strict_json_and_keeps_non_finite_values(paper, tmp_path, monkeypatch,
                                                            strict_json):
    # A row's inf / NaN is journaled as null with a reason (strict JSON) and comes back as the
    # same float on resume: a resumed study's table equals an uninterrupted one.
    values = {0.5: float("inf"), 0.6: float("nan"), 0.7: -float("inf")}
    monkeypatch.setitem(MEASURES, "odd", lambda ctx: values[ctx["options"]["c1"]])
    grid, journal = {"c1": [0.5, 0.6, 0.7]}, tmp_path / "j.jsonl"
    sweep(paper, grid, ("odd",), executor="serial", progress=False, journal=journal)
    for line in journal.read_text().splitlines():
        strict_json(line)
    rows = read_journal(journal)["rows"]
    got = [rows[i]["odd"] for i in range(3)]
    assert got[0] == float("inf") and got[1] != got[1] and got[2] == -float("inf")


# -- a journal resumed only as this study's, by one writer at a time -----------------------------

def _journaled(paper, tmp_path, monkeypatch, n=3):
    """A finished serial sweep of n rows over c1 with a cheap measure, and its journal."""
    monkeypatch.setitem(MEASURES, "c1_back", lambda ctx: ctx["options"]["c1"])
    grid, journal = {"c1": [0.5, 0.6, 0.7, 0.8][:n]}, tmp_path / "j.jsonl"
    sweep(paper, grid, ("c1_back",), executor="serial", progress=False, journal=journal)
    return grid, journal


def _resume(paper, grid, journal):
    return sweep(paper, grid, ("c1_back",), executor="serial", progress=False, journal=journal,
                 resume=True)


def test_a_second_writer_of_a_journal_is_refused_until_the_first_closes(paper, tmp_path,
                                                                       monkeypatch):
    from lmi_ptc.studies.journal import open_journal
    grid, journal = _journaled(paper, tmp_path, monkeypatch)
    configs = [{"c1": c1} for c1 in grid["c1"]]
    fp = study_fingerprint(paper, grid, ("c1_back",))
    first, done = open_journal(journal, True, fp, ("c1",), ("c1_back",), configs)
    assert sorted(done) == [0, 1, 2]
    try:
        with pytest.raises(JournalError, match="being written by another sweep"):
            _resume(paper, grid, journal)
    finally:
        first.close()
    assert [r["c1_back"] for r in _resume(paper, grid, journal)] == [0.5, 0.6, 0.7]


def test_resume_of_a_journal_that_does_not_exist_is_refused(paper, tmp_path, monkeypatch):
    """A mistyped journal path with resume=True started the study afresh, silently."""
    grid, journal = _journaled(paper, tmp_path, monkeypatch)
    typo = journal.with_name("j.jsonI")
    with pytest.raises(JournalError, match="resume=True, but journal .* does not exist"):
        _resume(paper, grid, typo)
    assert not typo.exists()


def test_a_resumed_journal_is_appended_to(paper, tmp_path, monkeypatch):
    grid, journal = _journaled(paper, tmp_path, monkeypatch, n=2)
    before = journal.read_bytes()
    lines = before.decode().splitlines()
    journal.write_text("\n".join(lines[:2]) + "\n")           # the header and row 0 only
    kept = journal.read_bytes()
    _resume(paper, grid, journal)
    after = journal.read_bytes()
    assert after.startswith(kept) and len(after.decode().splitlines()) == 3


@pytest.mark.parametrize("edit,match", [
    (lambda h, rows: (dict(h, n_rows=100), rows), "says it has 100 rows; this study has 3"),
    (lambda h, rows: (h, [dict(rows[0], row=dict(rows[0]["row"], c1=0.123))] + rows[1:]),
     r"row 0 has c1 = 0.123, but configuration 0 of this study has 0.5"),
    (lambda h, rows: (h, [dict(rows[1], index=0)] + rows[1:]),
     r"row 0 has c1 = 0.6, but configuration 0 of this study has 0.5"),
], ids=["header n_rows edited", "an axis value edited", "index and values disagree"])
def test_a_journal_edited_against_its_grid_is_refused(paper, tmp_path, monkeypatch, edit, match):
    import json
    grid, journal = _journaled(paper, tmp_path, monkeypatch)
    header, *rows = [json.loads(line) for line in journal.read_text().splitlines()]
    header, rows = edit(header, rows)
    journal.write_text("".join(json.dumps(x) + "\n" for x in [header] + rows))
    with pytest.raises(JournalError, match=match):
        _resume(paper, grid, journal)


def test_a_journal_error_names_the_line_it_is_on(paper, tmp_path, monkeypatch):
    grid, journal = _journaled(paper, tmp_path, monkeypatch)
    lines = journal.read_text().splitlines()           # the header, then rows 0, 1, 2
    journal.write_text("\n".join(lines[:2] + ["{not json"] + lines[2:]) + "\n")
    with pytest.raises(JournalError, match=r", line 3: not valid JSON"):
        read_journal(journal)
    journal.write_text("{not json\n" + "\n".join(lines[1:]) + "\n")
    with pytest.raises(JournalError, match=r", line 1: not valid JSON"):
        read_journal(journal)


def test_a_row_line_without_lost_counts_as_done(paper, tmp_path, monkeypatch):
    grid, journal = _journaled(paper, tmp_path, monkeypatch)
    lines = journal.read_text().splitlines()
    entry = json.loads(lines[2])
    del entry["lost"]
    journal.write_text("\n".join(lines[:2] + [json.dumps(entry)] + lines[3:]) + "\n")
    held = read_journal(journal)
    assert held["lost"] == set() and sorted(held["rows"]) == [0, 1, 2]


def test_a_journal_in_folders_that_do_not_exist_yet_creates_them(paper, tmp_path, monkeypatch):
    monkeypatch.setitem(MEASURES, "c1_back", lambda ctx: ctx["options"]["c1"])
    journal = tmp_path / "new" / "deeper" / "j.jsonl"
    sweep(paper, {"c1": [0.5]}, ("c1_back",), executor="serial", progress=False, journal=journal)
    assert read_journal(journal)["rows"][0]["c1_back"] == 0.5


def test_the_fingerprint_does_not_depend_on_the_order_of_a_configuration_s_keys(paper):
    from lmi_ptc.studies.journal import fingerprint
    one = fingerprint(paper, [{"c1": 0.9, "margin": 0.1}], ("c",))
    assert one == fingerprint(paper, [{"margin": 0.1, "c1": 0.9}], ("c",))
    assert one != fingerprint(paper, [{"c1": 0.9, "margin": 0.2}], ("c",))


@pytest.mark.parametrize("line,match", [
    ('{"index": 1, "lost": false}', '"row" must be a JSON object; got NoneType'),
    ('{"index": 1, "row": "garbage", "lost": false}', '"row" must be a JSON object; got str'),
    ('{"index": 1, "row": {}, "lost": "yes"}', '"lost" must be true or false'),
    ('{"index": true, "row": {}}', "not a row of this journal"),
    ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
], ids=["no row", "row not an object", "lost not a bool", "index a bool", "nested 1e5 deep"])
def test_a_journal_line_of_the_wrong_shape_is_a_journal_error(paper, tmp_path, monkeypatch, line,
                                                             match):
    grid, journal = _journaled(paper, tmp_path, monkeypatch)
    with journal.open("a") as fh:
        fh.write(line + "\n")
    with pytest.raises(JournalError, match=match):
        read_journal(journal)


@pytest.mark.parametrize("kind", ["fifo", "device", "folder"])
def test_a_journal_that_is_no_regular_file_is_refused_at_once(paper, tmp_path, monkeypatch, kind):
    """A FIFO as the journal waited for a writer forever; /dev/zero read without end."""
    monkeypatch.setitem(MEASURES, "c1_back", lambda ctx: ctx["options"]["c1"])
    if kind == "fifo":
        path = tmp_path / "j.fifo"
        os.mkfifo(path)
    elif kind == "device":
        path = Path("/dev/zero")
    else:
        path = tmp_path / "a_folder"
        path.mkdir()
    what = {"fifo": "a FIFO", "device": "a device", "folder": "a folder"}[kind]
    for resume in (False, True):     # (old code: False refused as "exists", True hung)
        with pytest.raises(JournalError, match=f"is {what}"):
            sweep(paper, {"c1": [0.5]}, ("c1_back",), executor="serial", progress=False,
                  journal=path, resume=resume)
    with pytest.raises(JournalError, match=f"is {what}"):
        read_journal(path)


def test_a_full_disk_names_the_journal_and_the_study_resumes(paper, tmp_path, monkeypatch):
    """A write that fails (no space left) said only '[Errno 28] No space left on device'."""
    import errno
    import lmi_ptc.studies.journal as journal_module
    monkeypatch.setitem(MEASURES, "c1_back", lambda ctx: ctx["options"]["c1"])
    real_fsync, calls = os.fsync, []

    def full_after_two(fd):
        calls.append(fd)
        if len(calls) > 2:     # the header and the first row fit
            raise OSError(errno.ENOSPC, "No space left on device")
        real_fsync(fd)

    grid, journal = {"c1": [0.5, 0.6, 0.7]}, tmp_path / "j.jsonl"
    monkeypatch.setattr(journal_module.os, "fsync", full_after_two)
    with pytest.raises(JournalError, match=r"could not write the journal .*j\.jsonl: No space "
                                           r"left on device; the rows it holds are kept"):
        sweep(paper, grid, ("c1_back",), executor="serial", progress=False, journal=journal)
    monkeypatch.setattr(journal_module.os, "fsync", real_fsync)
    assert 0 in read_journal(journal)["rows"]
    table = sweep(paper, grid, ("c1_back",), executor="serial", progress=False, journal=journal,
                  resume=True)
    assert [r["c1_back"] for r in table] == [0.5, 0.6, 0.7]


@pytest.mark.slow
@linux_only
def test_sigterm_stops_like_ctrl_c_and_leaves_no_temporary_folder(study, tmp_path, monkeypatch):
    """SIGTERM ended the process at once: a /tmp/lmi_ptc-sweep-* folder and a 'leaked
    semaphore' warning were left behind, and no resume hint was given."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setenv("TMPDIR", str(tmp))     # the sweep's temporary folders go here
    out = tmp_path / "out"
    proc = _start_sweep(study, out)
    _wait_for_rows(proc, out, 3)
    workers = _workers(proc.pid)
    assert list(tmp.glob("lmi_ptc-sweep-*"))          # the local pool's folder exists
    os.kill(proc.pid, signal.SIGTERM)                   # the parent only, as a scheduler does
    _, err = proc.communicate(timeout=30)
    kept = _journal_lines(out)
    assert proc.returncode == 130 and f"--out {out} --resume" in err, (len(kept), err)
    assert "Traceback" not in err and "leaked" not in err
    assert workers and not _wait_gone(workers, 5)
    assert not list(tmp.glob("lmi_ptc-sweep-*"))
    resumed = _start_sweep(study, out, "--resume")
    text, err = resumed.communicate(timeout=60)
    assert resumed.returncode == 0 and f"({len(kept) - 1} from the journal)" in text, err


def test_a_lost_row_is_rerun_on_resume_and_its_later_line_clears_it(paper, tmp_path,
                                                                    monkeypatch):
    """A row the executor gave up on is journaled as lost, not done; resuming reruns exactly it,
    and its new line clears "lost" (a later good line for an index replaces the lost one)."""
    from lmi_ptc.studies.executors import Collector
    calls = []

    def c1_back(ctx):
        calls.append(ctx["options"]["c1"])
        return ctx["options"]["c1"]

    monkeypatch.setitem(MEASURES, "c1_back", c1_back)
    real_add = Collector.add

    def give_up_on_row_1(self, items, lost=False):   # as the local pool does after its retries
        if items[0][0] == 1:
            row = dict(items[0][1], error="BrokenProcessPool: given up", c1_back=None)
            return real_add(self, [(1, row)], lost=True)
        return real_add(self, items, lost)

    grid, journal = {"c1": [0.5, 0.6, 0.7]}, tmp_path / "j.jsonl"
    monkeypatch.setattr(Collector, "add", give_up_on_row_1)
    first = sweep(paper, grid, ("c1_back",), executor="serial", progress=False, journal=journal)
    assert list(first)[1]["error"].startswith("BrokenProcessPool")
    held = read_journal(journal)
    assert held["lost"] == {1} and sorted(held["rows"]) == [0, 1, 2]
    monkeypatch.setattr(Collector, "add", real_add)
    calls.clear()
    again = sweep(paper, grid, ("c1_back",), executor="serial", progress=False, journal=journal,
                  resume=True)
    assert calls == [0.6]                                   # only the lost row ran again
    assert [r["c1_back"] for r in again] == [0.5, 0.6, 0.7] and not any(r["error"] for r in again)
    assert read_journal(journal)["lost"] == set()
