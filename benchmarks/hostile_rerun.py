"""Issue #26 rerun: every hostile case of the issue, run again against the current code.

Issue #26 is done when "the hostile cases above, rerun, are all good". Each case below is one of
the issue's hostile inputs (the numbered cases 1-7, the questionable ones settled one way or the
other, Q, and the new user's, N), run in a fresh process (the command line, ``lmi-ptc``, or a
short Python script of the API) inside a temporary folder, under a per-case timeout, with an
explicit check of what "good" means for that case: a clear typed error on one line that names
the argument (the command line: exit status 2, one line on stderr, no traceback), no data lost
(files compared byte for byte), no hang (a timeout), no corrupted journal (read back), and the
case's own outcome. The memory cases run under an address-space limit (``RLIMIT_AS``, 4 GiB), so
that they cannot take the machine down. Nothing is written into the repository but the results.

Usage: python benchmarks/hostile_rerun.py [--only 1,2a,Q5,...]
Prints the table, saves benchmarks/results/hostile_rerun.{json,md} (not with --only).
"""

import argparse
import json
import os
import re
import resource
import shutil
import signal
import socket
import stat
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from lmi_ptc._results import format_table

from _results import run_meta, save

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = Path(__file__).name
NAME = "hostile_rerun"
PAPER_DESIGN = ROOT / "examples" / "paper_design.toml"
_ENTRY = shutil.which("lmi-ptc", path=str(Path(sys.executable).parent))
#: the command line as a user runs it (the venv's console script), else ``python -m lmi_ptc``
LMI = [_ENTRY] if _ENTRY else [sys.executable, "-m", "lmi_ptc"]
#: the address-space limit of the memory cases
MEMORY_LIMIT = 4 * 2 ** 30
CASES = []


# -- running things ------------------------------------------------------------------------------

@dataclass
class Run:
    rc: object          # exit status (negative: killed by that signal), None if never ended
    out: str
    err: str
    seconds: float
    timed_out: bool = False


def child_env(**extra):
    """The children's environment: the checkout's code, no debug tracebacks, a plain stdout
    buffer (as in a user's shell), matplotlib without a display."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("LMI_PTC_DEBUG", "PYTHONUNBUFFERED", "PYTHONIOENCODING", "LC_ALL")}
    env.update(PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    env.update(extra)
    return env


def preexec(memory=False, close=()):
    """What a child does before exec: SIGINT at its default (a background shell ignores it),
    the address-space limit, standard streams closed."""
    def setup():
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        if memory:
            resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))
        for fd in close:
            os.close(fd)
    return setup


def kill_group(proc):
    """Stop a child started here, and its own children (its process group, started here)."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def run(cmd, cwd, timeout, env=None, setup="default", stdout=subprocess.PIPE,
        stderr=subprocess.PIPE):
    """Run ``cmd`` in its own session; on timeout its process group is killed."""
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=cwd, env=env or child_env(), stdin=subprocess.DEVNULL,
                            stdout=stdout, stderr=stderr, text=True, start_new_session=True,
                            preexec_fn=preexec() if setup == "default" else setup)
    try:
        out, err = proc.communicate(timeout=timeout)
        timed_out = False
    except subprocess.TimeoutExpired:
        kill_group(proc)
        out, err = proc.communicate()
        timed_out = True
    return Run(proc.returncode, out or "", err or "", time.monotonic() - t0, timed_out)


def cli(args, cwd, timeout=120, **kw):
    return run(LMI + [str(a) for a in args], cwd, timeout, **kw)


API = """\
import json, time
{setup}
def call():
{body}
t0 = time.perf_counter()
try:
    value = call()
    out = {{"raised": None, "value": repr(value)[:300]}}
except Exception as exc:
    out = {{"raised": type(exc).__name__, "message": str(exc),
            "mro": [c.__name__ for c in type(exc).__mro__]}}
out["seconds"] = time.perf_counter() - t0
print("RESULT " + json.dumps(out))
"""


def api(cwd, setup, body, timeout=120):
    """Run ``body`` (the API call, after ``setup``'s imports) in a fresh Python; returns the
    process's Run and what the call returned or raised (None if the child died)."""
    code = API.format(setup=textwrap.dedent(setup),
                      body=textwrap.indent(textwrap.dedent(body), "    "))
    done = run([sys.executable, "-c", code], cwd, timeout)
    lines = [ln for ln in done.out.splitlines() if ln.startswith("RESULT ")]
    return done, (json.loads(lines[-1][len("RESULT "):]) if lines else None)


def err_lines(run_):
    return [ln for ln in run_.err.splitlines() if ln.strip()]


def first_err(run_):
    lines = err_lines(run_)
    return lines[0] if lines else ""


def one_line_error(run_, error, *fragments):
    """The problems with ``run_`` as a command-line refusal: exit status 2, one line on stderr,
    ``lmi-ptc: error: <error>:``, every fragment, no traceback. [] when good."""
    problems = []
    if run_.timed_out:
        return [f"no answer within {run_.seconds:.0f} s (killed)"]
    if run_.rc != 2:
        problems.append(f"exit status {run_.rc}, not 2")
    lines = err_lines(run_)
    if len(lines) != 1:
        problems.append(f"{len(lines)} lines on stderr, not 1")
    if not run_.err.startswith(f"lmi-ptc: error: {error}: "):
        problems.append(f"stderr does not begin 'lmi-ptc: error: {error}: '")
    if "Traceback" in run_.err or "internal error" in run_.err:
        problems.append("a traceback or an internal error on stderr")
    problems += [f"stderr lacks {f!r}" for f in fragments if f not in run_.err]
    return problems


def typed_raise(result, error, *fragments):
    """The problems with an API call's outcome as a refusal by ``error`` (an LmiPtcError)."""
    if result is None:
        return ["the child printed no result (it died)"]
    problems = []
    if result["raised"] != error:
        problems.append(f"raised {result['raised']}, not {error}")
    elif "LmiPtcError" not in result["mro"]:
        problems.append(f"{error} is not an LmiPtcError")
    message = result.get("message", "")
    problems += [f"message lacks {f!r}" for f in fragments if f not in message]
    if "\n" in message:
        problems.append("a message of more than one line")
    return problems


def raised_text(result):
    if result is None:
        return "no result"
    if result["raised"] is None:
        return f"returned {result['value'][:120]}"
    return f"raised {result['raised']}: {result['message'][:220]}"


def outcome(done, expected, run_, problems, extra="", note=""):
    """A case's row: what was done, expected, observed (exit, first stderr line, time), good."""
    first = first_err(run_)
    observed = (f"exit {run_.rc}{' (killed at the timeout)' if run_.timed_out else ''}, "
                f"{run_.seconds:.1f} s; stderr: {first[:240] if first else '(empty)'}")
    if extra:
        observed += f"; {extra}"
    if problems:
        observed += " | NOT GOOD: " + "; ".join(problems)
    return {"done": done, "expected": expected, "observed": observed,
            "exit_code": run_.rc, "stderr_first_line": first, "seconds": round(run_.seconds, 2),
            "timed_out": run_.timed_out, "problems": problems,
            "good": "yes" if not problems else "no", "note": note}


def skipped(done, expected, why):
    return {"done": done, "expected": expected, "observed": f"skipped: {why}", "exit_code": None,
            "stderr_first_line": "", "seconds": 0.0, "timed_out": False, "problems": [],
            "good": "skipped", "note": why}


def case(cid, title):
    def register(fn):
        CASES.append((cid, title, fn))
        return fn
    return register


# -- studies, journals, folders ------------------------------------------------------------------

def study(grid, measures='["c"]', executor="serial", extra=()):
    """A small study on the paper's example: ``grid`` maps an axis to its TOML value text."""
    lines = ["[problem]", 'example = "paper"', "[grid]"]
    lines += [f"{k} = {v}" for k, v in grid.items()]
    lines += ["[sweep]", f"measures = {measures}", f'executor = "{executor}"', *extra]
    return "\n".join(lines) + "\n"


def write(folder, name, text):
    path = Path(folder) / name
    path.write_text(text)
    return path


def sweep(tmp, config, out, *extra, timeout=120, quiet=True, **kw):
    return cli(["sweep", config, "--out", out] + (["--quiet"] if quiet else []) + list(extra),
               tmp, timeout, **kw)


def snapshot(folder):
    folder = Path(folder)
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def journal_entries(out):
    lines = (Path(out) / "journal.jsonl").read_text().splitlines()
    return json.loads(lines[0]), [json.loads(ln) for ln in lines[1:]]


def write_journal(out, header, rows, tail=""):
    (Path(out) / "journal.jsonl").write_text(
        "".join(json.dumps(x) + "\n" for x in [header] + rows) + tail)


def journal_state(out):
    """``(ok, what)``: the journal read back by lmi_ptc.studies.read_journal."""
    from lmi_ptc.studies.journal import read_journal
    try:
        held = read_journal(Path(out) / "journal.jsonl")
    except Exception as exc:  # noqa: BLE001 (any failure to read it back is the finding)
        return False, f"journal unreadable: {type(exc).__name__}: {exc}"
    return True, held


_FINISHED = {}


def finished_study(tmp, grid, measures='["c"]'):
    """``(config, out)``: a finished serial study of ``grid``, copied from one run (each case
    edits its own copy)."""
    key = (tuple(grid.items()), measures)
    if key not in _FINISHED:
        base = Path(tempfile.mkdtemp(prefix="hostile-base-", dir=TMP_ROOT))
        config = write(base, "study.toml", study(grid, measures))
        done = sweep(base, config, base / "out")
        if done.rc != 0:
            raise RuntimeError(f"the finished study failed: exit {done.rc}: {done.err[-300:]}")
        _FINISHED[key] = (config, base / "out")
    config, out = _FINISHED[key]
    copy = Path(tmp) / "out"
    shutil.copytree(out, copy)
    return config, copy


THREE = {"c1": "[0.5, 0.6, 0.7]"}
NINE = {"c1": "[0.5, 0.6, 0.7]", "margin": "[0.1, 0.2, 0.3]"}
TMP_ROOT = None      # the run's temporary folder (main)


def resumed_edit(tmp, grid, edit, error, *fragments, done, expected):
    """A finished study whose journal ``edit(header, rows) -> (header, rows, tail)`` changes,
    resumed: refused on one line, journal and outputs untouched."""
    config, out = finished_study(tmp, grid)
    header, rows = journal_entries(out)
    header, rows, tail = edit(header, rows)
    write_journal(out, header, rows, tail)
    before = snapshot(out)
    r = sweep(tmp, config, out, "--resume", timeout=60)
    problems = one_line_error(r, error, *fragments)
    if snapshot(out) != before:
        problems.append("the folder changed (journal or outputs rewritten)")
    return outcome(done, expected, r, problems, "journal and outputs byte-identical after"
                   if not problems else "")


# -- 1. two --resume at once -----------------------------------------------------------------------

@case("1", "two sweep --resume on one folder at once")
def two_resumes(tmp):
    grid = {"c1": "[0.5, 0.6, 0.7, 0.8, 0.9]", "margin": "[0.05, 0.1, 0.15, 0.2, 0.25]"}
    config, out = finished_study(tmp, grid)
    header, rows = journal_entries(out)
    n = header["n_rows"]
    write_journal(out, header, rows[:3])                    # an interrupted study: 3 of 25 rows
    cmd = LMI + ["sweep", str(config), "--out", str(out), "--quiet", "--resume"]
    t0 = time.monotonic()
    procs = [subprocess.Popen(cmd, cwd=tmp, env=child_env(), stdin=subprocess.DEVNULL,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              start_new_session=True, preexec_fn=preexec()) for _ in range(2)]
    runs = []
    for p in procs:
        try:
            o, e = p.communicate(timeout=120)
            runs.append(Run(p.returncode, o, e, time.monotonic() - t0))
        except subprocess.TimeoutExpired:
            kill_group(p)
            o, e = p.communicate()
            runs.append(Run(p.returncode, o, e, time.monotonic() - t0, True))
    problems = []
    for r in runs:
        if r.timed_out:
            problems.append("a --resume hung")
        elif r.rc == 2:
            problems += one_line_error(r, "JournalError", "being written by another sweep")
        elif r.rc != 0:
            problems.append(f"a --resume ended with {r.rc}: {first_err(r)}")
    if not any(r.rc == 0 for r in runs):
        problems.append("neither --resume finished the study")
    ok, held = journal_state(out)
    lines = (out / "journal.jsonl").read_text().splitlines()
    if not ok:
        problems.append(held)
    else:
        if sorted(held["rows"]) != list(range(n)) or held["lost"]:
            problems.append(f"journal holds rows {sorted(held['rows'])[:5]}..., not 0..{n - 1}")
        if len(lines) != n + 1:
            problems.append(f"journal has {len(lines)} lines, not {n + 1}")
    third = sweep(tmp, config, out, "--resume", timeout=60)
    if third.rc != 0 or f"({n} from the journal)" not in third.out:
        problems.append(f"a third --resume: exit {third.rc}, {first_err(third)}")
    rows_out = json.loads((out / "table.json").read_text())["rows"]
    if len(rows_out) != n or any(r["error"] for r in rows_out):
        problems.append(f"table.json has {len(rows_out)} rows / errors")
    refused = [r for r in runs if r.rc == 2]
    main_run = refused[0] if refused else runs[1]
    extra = (f"exits {sorted(r.rc for r in runs)}; journal {len(lines)} lines "
             f"({n} rows expected + header), read back: {'yes' if ok else 'no'}; a third "
             f"--resume: exit {third.rc}, '{third.out.splitlines()[0] if third.out else ''}'")
    return outcome("a 25-row study cut to 3 journaled rows; two `sweep --resume` started at "
                   "once on its folder, then a third", "one finishes it, the other is refused "
                   "on one line (JournalError: the journal's lock) or finds it finished; the "
                   "journal whole (26 lines, rows 0..24 once each); the third resumes every "
                   "row from the journal", main_run, problems, extra)


# -- 2. --overwrite ------------------------------------------------------------------------------

TWO_C1 = {"c1": "[0.6, 0.9]"}
TWO_MARGIN = {"margin": "[0.1, 0.5]"}


@case("2a", "--overwrite with an unreachable dask://127.0.0.1:1")
def overwrite_unreachable(tmp):
    _, out = finished_study(tmp, TWO_C1)
    (out / "cats_vs_dogs.png").write_bytes(b"a user's figure")
    second = write(tmp, "second.toml", study(TWO_MARGIN))
    before = snapshot(out)
    r = sweep(tmp, second, out, "--overwrite", "--executor", "dask://127.0.0.1:1", timeout=60)
    problems = one_line_error(r, "ExecutorError", "--executor", "cannot connect")
    if snapshot(out) != before:
        problems.append("the old study's folder changed")
    return outcome("a finished study (c1 axis) plus a user's cats_vs_dogs.png; another study "
                   "swept into it with --overwrite --executor dask://127.0.0.1:1",
                   "one-line ExecutorError; the folder byte-identical (nothing deleted)", r,
                   problems, "folder byte-identical" if not problems else "")


@case("2b", "--overwrite removes only what a sweep wrote")
def overwrite_keeps_users_files(tmp):
    _, out = finished_study(tmp, TWO_C1)
    (out / "cats_vs_dogs.png").write_bytes(b"a user's figure")
    second = write(tmp, "second.toml", study(TWO_MARGIN))
    r = sweep(tmp, second, out, "--overwrite")
    problems = [] if r.rc == 0 else [f"exit {r.rc}: {first_err(r)}"]
    names = sorted(p.name for p in out.iterdir())
    want = ["c_vs_margin.png", "cats_vs_dogs.png", "journal.jsonl", "manifest.json",
            "table.csv", "table.json"]
    if names != want:
        problems.append(f"folder holds {names}")
    if (out / "cats_vs_dogs.png").read_bytes() != b"a user's figure":
        problems.append("cats_vs_dogs.png changed")
    return outcome("the same, --overwrite with the serial executor",
                   "exit 0; the old study's c_vs_c1.png gone, cats_vs_dogs.png kept as it was",
                   r, problems, f"folder: {', '.join(names)}")


@case("2c", "a user's table.csv (no manifest) in --out")
def users_table_csv(tmp):
    config = write(tmp, "s.toml", study(TWO_C1))
    out = tmp / "out"
    out.mkdir()
    (out / "table.csv").write_text("my own table\n")
    runs = [sweep(tmp, config, out, *extra, timeout=60) for extra in ((), ("--overwrite",))]
    problems = []
    for r in runs:
        problems += one_line_error(r, "JournalError", "no sweep of lmi_ptc wrote")
    if (out / "table.csv").read_text() != "my own table\n":
        problems.append("the user's table.csv changed")
    return outcome("a folder holding only a user's table.csv; sweep into it, with and without "
                   "--overwrite", "both refused on one line; table.csv untouched", runs[1],
                   problems, f"without --overwrite: exit {runs[0].rc}")


# -- 3. rows that do not belong to the grid ------------------------------------------------------

@case("3a", "--resume of a row whose index and values disagree")
def index_values_disagree(tmp):
    def edit(h, rows):
        return h, [dict(rows[1], index=0)] + rows[1:], ""
    return resumed_edit(tmp, THREE, edit, "JournalError",
                        "row 0 has c1 = 0.6, but configuration 0 of this study has 0.5",
                        done="a finished 3-row study (c1 = 0.5, 0.6, 0.7) whose journal line "
                             "for row 0 is replaced by row 1's values with index 0; --resume",
                        expected="one-line JournalError naming row 0 and c1; journal and outputs "
                                 "untouched")


@case("3b", "--resume of a row with an edited axis value (c1 = 0.123)")
def edited_axis_value(tmp):
    def edit(h, rows):
        return h, [dict(rows[0], row=dict(rows[0]["row"], c1=0.123))] + rows[1:], ""
    return resumed_edit(tmp, THREE, edit, "JournalError", "row 0 has c1 = 0.123",
                        done="the same study, row 0's c1 edited to 0.123; --resume",
                        expected="one-line JournalError naming row 0 and c1 = 0.123")


# -- 4. memory ---------------------------------------------------------------------------------

def path40_config(tmp, method):
    edges = ", ".join(f"[{i}, {i + 1}, 1.0]" for i in range(39))
    pinning = ", ".join(["1.0"] + ["0.0"] * 39)
    lines = ["[problem]", "n = 2", "N = 40", f"edges = [{edges}]", f"pinning = [{pinning}]",
             "K = [8, 9]", "G = [2, 2]", "delta_theta = 0.1", "rho = [1.8, 0.19]", "T = 2.0",
             "[design]", "theorem = 3", 'model = "real"', "kappa_a = 0.001"]
    if method:
        lines.append(f'method = "{method}"')
    return write(tmp, f"path40_{method or 'auto'}.toml", "\n".join(lines) + "\n")


@case("4a", "real-loop design, path of 40, S-procedure (the 3.2 GB SDP)")
def path40_s_procedure(tmp):
    r = cli(["design", path40_config(tmp, "s-procedure")], tmp, 120,
            setup=preexec(memory=True))
    problems = one_line_error(r, "MemoryBudgetError", "beyond the", 'method="eigenbasis"')
    if r.seconds > 30:
        problems.append(f"refused only after {r.seconds:.0f} s")
    return outcome("lmi-ptc design of a real-loop Theorem 3 design, path of 40 followers, "
                   'method = "s-procedure", under RLIMIT_AS 4 GiB', "refused before building: "
                   "one-line MemoryBudgetError with the estimate and the method that fits; no "
                   "SIGABRT", r, problems)


@case("4b", "real-loop design, path of 40, default method")
def path40_auto(tmp):
    r = cli(["design", path40_config(tmp, None)], tmp, 300, setup=preexec(memory=True))
    problems = [] if r.rc == 0 else [f"exit {r.rc}: {first_err(r)}"]
    if "certified: yes" not in r.out:
        problems.append("not 'certified: yes'")
    return outcome("the same design with the default method (auto), under RLIMIT_AS 4 GiB",
                   "exit 0, certified (the eigenbasis form)", r, problems,
                   "'certified: yes' printed" if "certified: yes" in r.out else "")


def grid_config(tmp, n):
    def values(lo, hi):
        step = (hi - lo) / (n - 1)
        return "[" + ", ".join(f"{lo + i * step:.9f}" for i in range(n)) + "]"
    return write(tmp, f"grid_{n}.toml", study({"c1": values(0.05, 0.95),
                                               "margin": values(0.01, 1.0)},
                                              extra=("[plots]", 'x = "margin"', 'y = "c"')))


@case("4c", "a grid of 10^8 rows")
def grid_1e8(tmp):
    out = tmp / "out"
    r = sweep(tmp, grid_config(tmp, 10_000), out, timeout=120, setup=preexec(memory=True))
    problems = one_line_error(r, "ModelError", "100,000,000 configurations", "SWEEP_MAX_ROWS")
    if r.seconds > 30:
        problems.append(f"refused only after {r.seconds:.0f} s")
    left = ("an empty --out folder is left behind" if out.is_dir() and not any(out.iterdir())
            else "--out holds files" if out.exists() else "no --out folder created")
    return outcome("sweep of [grid] c1 x margin, 10^4 x 10^4 values, under RLIMIT_AS 4 GiB",
                   "refused before building: one-line ModelError naming the count and "
                   "SWEEP_MAX_ROWS; no MemoryError", r, problems, left)


@case("4d", "a grid of 10^6 rows")
def grid_1e6(tmp):
    out = tmp / "out"
    err_path = tmp / "stderr.txt"
    config = grid_config(tmp, 1000)
    t0 = time.monotonic()
    with open(err_path, "w") as err:
        proc = subprocess.Popen(LMI + ["sweep", str(config), "--out", str(out)], cwd=tmp,
                                env=child_env(), stdin=subprocess.DEVNULL,
                                stdout=subprocess.PIPE, stderr=err, text=True,
                                start_new_session=True, preexec_fn=preexec(memory=True))
        journal, first_row = out / "journal.jsonl", None
        while time.monotonic() - t0 < 120 and proc.poll() is None:
            if journal.exists() and journal.read_text().count("\n") >= 2:
                first_row = time.monotonic() - t0
                break
            time.sleep(0.2)
        if first_row is not None:
            time.sleep(5)                                  # let it run a little
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)              # Ctrl-C
        try:
            text, _ = proc.communicate(timeout=30)
            timed_out = False
        except subprocess.TimeoutExpired:
            kill_group(proc)
            text, _ = proc.communicate()
            timed_out = True
    err_text = err_path.read_text()
    last = err_text.replace("\r", "\n").strip().splitlines()
    r = Run(proc.returncode, text or "", last[-1] if last else "", time.monotonic() - t0,
            timed_out)
    problems = []
    if first_row is None:
        problems.append("no row journaled within 120 s")
    if r.rc != 130:
        problems.append(f"exit {r.rc} after Ctrl-C, not 130")
    if "--resume" not in err_text or "MemoryError" in err_text or "Traceback" in err_text:
        problems.append("no resume hint, or a MemoryError / traceback")
    bars = re.findall(r"(\d+)/1000000 \[[^\]]*<([0-9:?]+)", err_text)
    if not bars:
        problems.append("the progress shows no total of 1000000 with a time estimate")
    ok, held = journal_state(out)
    if not ok:
        problems.append(held)
    elif held["header"]["n_rows"] != 1_000_000:
        problems.append(f"journal header n_rows {held['header']['n_rows']}")
    kept = len(held["rows"]) if ok else 0
    eta = f"bar at {bars[-1][0]}/1000000, estimate {bars[-1][1]} left" if bars else "no bar"
    extra = (f"first row journaled {first_row:.1f} s after the start" if first_row else
             "no row") + f"; {eta}; {kept} rows kept in the journal"
    return outcome("sweep of 1000 x 1000 (c1 x margin, measure c, serial) under RLIMIT_AS 4 GiB; "
                   "Ctrl-C (SIGINT to its group) 5 s after its first row",
                   "accepted (SWEEP_MAX_ROWS = 10^6): starts within the limit, its progress "
                   "gives the total and an estimate of the time left; Ctrl-C: exit 130, rows "
                   "kept, resume hint", r, problems, extra,
                   note="no estimate is printed before the first row: tqdm's estimate follows "
                        "the first rows")


# -- 5. Dask -------------------------------------------------------------------------------------

def dask_missing():
    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        return True
    return False


def dask_case(tmp, executor, fragments, done, expected, limit):
    config = write(tmp, "s.toml", study({"c1": "[0.9]"}))
    r = sweep(tmp, config, tmp / "out", "--executor", executor, timeout=limit + 60, setup=None)
    problems = one_line_error(r, "ExecutorError", "--executor", *fragments)
    if r.seconds > limit:
        problems.append(f"{r.seconds:.0f} s, beyond {limit:.0f} s")
    return outcome(done, expected, r, problems)


def _dask_seconds():
    from lmi_ptc.tolerances import DASK_CONNECT_SECONDS
    return DASK_CONNECT_SECONDS


@case("5a", "a dask:// address that accepts TCP but does not speak Dask")
def dask_silent(tmp):
    done = ("sweep --executor dask://127.0.0.1:PORT, PORT a silent TCP server (accepts, "
            "never answers)")
    expected = "one-line ExecutorError within the connect timeout (10 s) plus start-up"
    if dask_missing():
        return skipped(done, expected, "dask not installed")
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    held = []

    def accept():
        try:
            for _ in range(8):
                held.append(srv.accept())
        except OSError:             # the server closed at the end of the case
            pass

    threading.Thread(target=accept, daemon=True).start()
    try:
        return dask_case(tmp, f"dask://127.0.0.1:{srv.getsockname()[1]}",
                         ["does not answer as a Dask scheduler"], done, expected,
                         _dask_seconds() + 20)
    finally:
        srv.close()
        for conn, _ in held:
            conn.close()


@case("5b", "a Dask scheduler without workers")
def dask_no_workers(tmp):
    done = "sweep --executor dask://<a LocalCluster(n_workers=0)>"
    expected = "one-line ExecutorError 'has no worker' within the timeouts, not a silent wait"
    if dask_missing():
        return skipped(done, expected, "dask not installed")
    from dask.distributed import LocalCluster
    with LocalCluster(n_workers=0, processes=False, protocol="tcp",
                      dashboard_address=None) as empty:
        address = empty.scheduler_address.replace("tcp://", "dask://")
        return dask_case(tmp, address, ["has no worker"], done, expected,
                         2 * _dask_seconds() + 20)


@case("5c", "an unreachable dask://127.0.0.1:1")
def dask_unreachable(tmp):
    done, expected = ("sweep --executor dask://127.0.0.1:1",
                      "one-line ExecutorError within the connect timeout (10 s) plus start-up")
    if dask_missing():
        return skipped(done, expected, "dask not installed")
    return dask_case(tmp, "dask://127.0.0.1:1", ["cannot connect"], done, expected,
                     _dask_seconds() + 20)


@case("5d", "dask://tls://127.0.0.1:1")
def dask_tls(tmp):
    done, expected = ("sweep --executor dask://tls://127.0.0.1:1",
                      "one-line ConfigError before any work: dask://HOST:PORT takes a host, not "
                      "an address with its own scheme (was an internal ValueError)")
    config = write(tmp, "s.toml", study({"c1": "[0.9]"}))
    r = sweep(tmp, config, tmp / "out", "--executor", "dask://tls://127.0.0.1:1", timeout=60,
              setup=None)
    problems = one_line_error(r, "ConfigError", "--executor", "HOST is a host name or address")
    return outcome(done, expected, r, problems)


# -- 6. journals whose header or lines are wrong ------------------------------------------------

@case("6a", "journal header n_rows 100 with a row at index 50 (3-row study)")
def header_100(tmp):
    def edit(h, rows):
        return (dict(h, n_rows=100), rows + [dict(rows[0], index=50)], "")
    return resumed_edit(tmp, THREE, edit, "JournalError", "says it has 100 rows; this study has 3",
                        done="a finished 3-row study, header n_rows edited to 100, a row line "
                             "at index 50 added; --resume",
                        expected="one-line JournalError (was an IndexError); folder untouched")


@case("6b", "journal header n_rows 3 on a 9-row study")
def header_3_of_9(tmp):
    def edit(h, rows):
        return dict(h, n_rows=3), [r for r in rows if r["index"] < 3], ""
    return resumed_edit(tmp, NINE, edit, "JournalError", "says it has 3 rows; this study has 9",
                        done="a finished 9-row study (c1 x margin), header n_rows edited to 3, "
                             "rows 0..2 kept; --resume",
                        expected="refused at once on one line (it resumed, then refused the "
                                 "journal it wrote); folder untouched")


def bad_line_case(tmp, line, fragment, done):
    def edit(h, rows):
        return h, rows, line + "\n"
    return resumed_edit(tmp, THREE, edit, "JournalError", fragment, done=done,
                        expected="one-line JournalError (was KeyError / AttributeError / "
                                 "RecursionError); folder untouched")


@case("6c", 'a journal line without "row"')
def line_without_row(tmp):
    return bad_line_case(tmp, '{"index": 1, "lost": false}', '"row" must be a JSON object',
                         'a finished 3-row study, a line {"index": 1, "lost": false} appended; '
                         "--resume")


@case("6d", 'a journal line with "row": "garbage"')
def line_row_garbage(tmp):
    return bad_line_case(tmp, '{"index": 1, "row": "garbage", "lost": false}',
                         '"row" must be a JSON object; got str',
                         'a line {"index": 1, "row": "garbage", "lost": false} appended; --resume')


@case("6e", "a journal line nested 10^5 deep")
def line_nested(tmp):
    return bad_line_case(tmp, "[" * 100_000 + "]" * 100_000, "nested too deeply",
                         "a line of 10^5 '[' then 10^5 ']' appended; --resume")


# -- 7. streams and numbers ----------------------------------------------------------------------

ASCII_C = {"LC_ALL": "C", "PYTHONUTF8": "0"}
ASCII_IO = {"PYTHONIOENCODING": "ascii"}


def ascii_case(tmp, command, env, done):
    args = ["design", PAPER_DESIGN] if command == "design" else ["paper", "--figure",
                                                                 tmp / "paper.png"]
    r = cli(args, tmp, 300, env=child_env(**env))
    problems = [] if r.rc == 0 else [f"exit {r.rc}"]
    if "\\xa7" not in r.out:
        problems.append("no '\\xa7' escape in stdout")
    if "Error" in r.err or "Traceback" in r.err:
        problems.append("an error on stderr")
    if command == "design" and "certified: yes" not in r.out:
        problems.append("no 'certified: yes'")
    if command == "paper" and not (tmp / "paper.png").exists():
        problems.append("no figure written")
    return outcome(done, "exit 0, '§' written as \\xa7, the whole output there", r, problems,
                   f"{r.out.count(chr(10))} lines on stdout, '\\xa7' escapes: "
                   f"{r.out.count(chr(92) + 'xa7')}")


@case("7a", "lmi-ptc design with LC_ALL=C PYTHONUTF8=0")
def ascii_design_c(tmp):
    return ascii_case(tmp, "design", ASCII_C, "LC_ALL=C PYTHONUTF8=0 lmi-ptc design "
                      "examples/paper_design.toml")


@case("7b", "lmi-ptc design with PYTHONIOENCODING=ascii")
def ascii_design_io(tmp):
    return ascii_case(tmp, "design", ASCII_IO, "PYTHONIOENCODING=ascii lmi-ptc design "
                      "examples/paper_design.toml")


@case("7c", "lmi-ptc paper with LC_ALL=C PYTHONUTF8=0")
def ascii_paper_c(tmp):
    return ascii_case(tmp, "paper", ASCII_C, "LC_ALL=C PYTHONUTF8=0 lmi-ptc paper --figure "
                      "TMP/paper.png")


@case("7d", "lmi-ptc paper with PYTHONIOENCODING=ascii")
def ascii_paper_io(tmp):
    return ascii_case(tmp, "paper", ASCII_IO, "PYTHONIOENCODING=ascii lmi-ptc paper --figure "
                      "TMP/paper.png")


@case("7e", "lmi-ptc sweep with stderr closed (2>&-)")
def sweep_stderr_closed(tmp):
    config = write(tmp, "s.toml", study({"c1": "[0.8, 0.9]"}))
    r = sweep(tmp, config, tmp / "out", timeout=120, quiet=False, stderr=subprocess.DEVNULL,
              setup=preexec(close=(2,)))
    problems = [] if r.rc == 0 else [f"exit {r.rc}"]
    if "2 configurations" not in r.out:
        problems.append("no summary on stdout")
    if not (tmp / "out" / "table.json").exists():
        problems.append("no table.json")
    return outcome("lmi-ptc sweep (2 rows, progress on) 2>&-",
                   "exit 0, results written and summarized; only the progress is lost", r,
                   problems, f"stdout: {r.out.splitlines()[0] if r.out else '(empty)'}")


@case("7f", "kappa_a = 99999999999999999999999999 in TOML")
def kappa_beyond_64_bits(tmp):
    config = write(tmp, "k.toml", '[problem]\nexample = "paper"\n[design]\n'
                   "kappa_a = 99999999999999999999999999\n")
    r = cli(["design", config], tmp, 120)
    problems = []
    if r.rc == 2:
        problems += one_line_error(r, "ModelError", "kappa_a")
    elif r.rc != 0:
        problems.append(f"exit {r.rc}")
    if "internal error" in r.err or "TypeError" in r.err or "Traceback" in r.err:
        problems.append("an internal error")
    b = re.search(r"^b\s+(\S+)", r.out, re.M)
    return outcome("lmi-ptc design of the paper example with kappa_a = 99999999999999999999999999",
                   "taken as the number 1e26 (exit 0), or a one-line typed refusal; never an "
                   "internal TypeError", r, problems,
                   f"{'certified: yes' if 'certified: yes' in r.out else 'not certified'}"
                   + (f", b = {b.group(1)}" if b else ""))


@case("7g", "lmi-ptc paper | head -1")
def paper_head(tmp):
    env = child_env(PYTHONUNBUFFERED="1")     # every print written at once: the reader goes
    t0 = time.monotonic()                     # away while the command still writes
    proc = subprocess.Popen(LMI + ["paper", "--figure", str(tmp / "p.png")], cwd=tmp, env=env,
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, start_new_session=True,
                            preexec_fn=preexec())
    head = subprocess.Popen(["head", "-1"], stdin=proc.stdout, stdout=subprocess.PIPE)
    proc.stdout.close()
    try:
        first, _ = head.communicate(timeout=300)
        _, err = proc.communicate(timeout=300)
        timed_out = False
    except subprocess.TimeoutExpired:
        kill_group(proc)
        head.kill()
        first, err = b"", b""
        timed_out = True
    r = Run(proc.returncode, "", err.decode(errors="replace"), time.monotonic() - t0, timed_out)
    problems = [] if r.rc == 141 else [f"exit {r.rc}, not 141"]
    if r.err.strip():
        problems.append("something on stderr")
    if not first.decode().startswith("Reproduction of the paper's example"):
        problems.append("head did not print the first line")
    return outcome("PYTHONUNBUFFERED=1 lmi-ptc paper | head -1", "head prints the first line; "
                   "lmi-ptc ends silently with 141 (no 'error: BrokenPipeError')", r, problems,
                   f"head printed: {first.decode(errors='replace').strip()[:70]!r}")


@case("7h", "a reader gone before anything is written")
def reader_gone(tmp):
    t0 = time.monotonic()
    proc = subprocess.Popen(LMI + ["design", str(PAPER_DESIGN)], cwd=tmp, env=child_env(),
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, start_new_session=True,
                            preexec_fn=preexec())
    proc.stdout.close()
    try:
        _, err = proc.communicate(timeout=120)
        timed_out = False
    except subprocess.TimeoutExpired:
        kill_group(proc)
        _, err = proc.communicate()
        timed_out = True
    r = Run(proc.returncode, "", err.decode(errors="replace"), time.monotonic() - t0, timed_out)
    problems = [] if r.rc == 141 else [f"exit {r.rc}, not 141"]
    if "Error" in r.err or "Traceback" in r.err:
        problems.append("an error on stderr")
    return outcome("lmi-ptc design examples/paper_design.toml, its stdout pipe closed by the "
                   "reader at once", "exit 141, silent", r, problems)


@case("7i", "lmi-ptc design with stdout closed (>&-)")
def stdout_closed(tmp):
    r = cli(["design", PAPER_DESIGN], tmp, 120, stdout=subprocess.DEVNULL,
            setup=preexec(close=(1,)))
    problems = [] if r.rc == 2 else [f"exit {r.rc}, not 2"]
    lines = err_lines(r)
    if len(lines) != 1 or "standard output is closed" not in r.err \
            or "nothing was done" not in r.err:
        problems.append("not the one line 'standard output is closed ... nothing was done'")
    return outcome("lmi-ptc design examples/paper_design.toml >&-",
                   "exit 2 before any work, one line: standard output is closed", r, problems)


# -- questionable, settled -----------------------------------------------------------------------

@case("Q1", "a null row in the journal")
def null_row(tmp):
    return bad_line_case(tmp, '{"index": 1, "row": null, "lost": false}',
                         '"row" must be a JSON object; got NoneType',
                         'a line {"index": 1, "row": null, "lost": false} appended; --resume '
                         '(it was recomputed but counted "from the journal")')


@case("Q2", "b = -1 edited into a journal")
def edited_measure(tmp):
    config, out = finished_study(tmp, TWO_C1, measures='["c", "b"]')
    header, rows = journal_entries(out)
    original = rows[0]["row"]["b"]
    rows[0] = dict(rows[0], row=dict(rows[0]["row"], b=-1))
    write_journal(out, header, rows)
    r = sweep(tmp, config, out, "--resume", timeout=60)
    table = json.loads((out / "table.json").read_text())["rows"] if r.rc == 0 else []
    b0 = table[0]["b"] if table else None
    doc = (ROOT / "lmi_ptc" / "studies" / "journal.py").read_text()
    settled = "A row's measure values are taken as journaled" in " ".join(doc.split())
    problems = [] if r.rc == 0 else [f"exit {r.rc}: {first_err(r)}"]
    if b0 != -1:
        problems.append(f"table.json row 0 has b = {b0}")
    if not settled:
        problems.append("journal.py no longer documents that measure values are taken as is")
    return outcome("a finished 2-row study with measures c, b; row 0's b edited to -1 in the "
                   "journal; --resume", "settled (lmi_ptc/studies/journal.py docstring): a "
                   "row's measure values are taken as journaled (only a recomputation could "
                   "check them; fingerprint and axes tie the row to its configuration)", r,
                   problems, f"'{r.out.splitlines()[0] if r.out else ''}'; table.json row 0: "
                   f"b = {b0} (was {original:.6g}); no warning", note="silent: the edited value "
                   "is accepted with no message; the outcome is documented, not reported")


@case("Q3a", "a FIFO as the journal (command line)")
def fifo_cli(tmp):
    config = write(tmp, "s.toml", study(TWO_C1))
    out = tmp / "out"
    out.mkdir()
    os.mkfifo(out / "journal.jsonl")
    runs = [sweep(tmp, config, out, *extra, timeout=60) for extra in ((), ("--resume",))]
    problems = []
    for r in runs:
        problems += one_line_error(r, "JournalError", "is a FIFO, not a regular file")
    if not stat.S_ISFIFO((out / "journal.jsonl").stat().st_mode):
        problems.append("the FIFO was replaced")
    return outcome("--out/journal.jsonl made a FIFO; sweep, then sweep --resume",
                   "both refused at once on one line (was a wait forever)", runs[1], problems,
                   f"without --resume: exit {runs[0].rc}, {runs[0].seconds:.1f} s")


SWEEP_SETUP = """\
from lmi_ptc.examples import paper_problem
from lmi_ptc.studies import sweep
"""


def journal_api(tmp, journal, fragment, done, expected):
    results = []
    for resume in (False, True):
        r, res = api(tmp, SWEEP_SETUP, f"""\
            return sweep(paper_problem(), {{"c1": [0.5]}}, ("c",), executor="serial",
                         progress=False, journal={str(journal)!r}, resume={resume})
            """, timeout=60)
        results.append((r, res))
    problems = []
    for r, res in results:
        problems += ["hung"] if r.timed_out else typed_raise(res, "JournalError", fragment)
    r, res = results[1]
    return outcome(done, expected, r, problems, raised_text(res))


@case("Q3b", "a FIFO as the journal (API)")
def fifo_api(tmp):
    os.mkfifo(tmp / "j.fifo")
    return journal_api(tmp, tmp / "j.fifo", "is a FIFO", "sweep(..., journal=FIFO, resume="
                       "False / True)", "JournalError 'is a FIFO' at once, both")


@case("Q3c", "/dev/zero as the journal (API)")
def dev_zero_api(tmp):
    return journal_api(tmp, "/dev/zero", "is a device or special file", "sweep(..., journal="
                       "'/dev/zero', resume=False / True)", "JournalError 'is a device' at "
                       "once, both (was a read without end)")


@case("Q4", "sweep(journal=typo, resume=True)")
def journal_typo(tmp):
    typo = tmp / "j.jsonI"
    first, _ = api(tmp, SWEEP_SETUP, f"""\
        return sweep(paper_problem(), {{"c1": [0.5]}}, ("c",), executor="serial",
                     progress=False, journal={str(tmp / 'j.jsonl')!r})
        """)
    r, res = api(tmp, SWEEP_SETUP, f"""\
        return sweep(paper_problem(), {{"c1": [0.5]}}, ("c",), executor="serial",
                     progress=False, journal={str(typo)!r}, resume=True)
        """)
    problems = typed_raise(res, "JournalError", "does not exist")
    if typo.exists():
        problems.append("the mistyped journal was created")
    if first.rc != 0:
        problems.append("the first sweep failed")
    return outcome("a study journaled to j.jsonl, then resumed as journal='j.jsonI', resume="
                   "True", "JournalError 'resume=True, but journal ... does not exist'; "
                   "nothing created (was a silent fresh start)", r, problems, raised_text(res))


def _proc_children(pid):
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(k) for k in path.read_text().split()] if path.exists() else []


def _alive(pid):
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except (FileNotFoundError, IndexError):
        return False


@case("Q5", "SIGTERM to a sweep on the local process pool")
def sigterm(tmp):
    grid = {"c1": "[0.5, 0.6, 0.7, 0.8, 0.9]",
            "margin": "[" + ", ".join(f"{0.05 * k:.2f}" for k in range(1, 25)) + "]"}
    config = write(tmp, "s.toml", study(grid, executor="process", extra=("max_workers = 2",)))
    out, tmpdir = tmp / "out", tmp / "tmpdir"
    tmpdir.mkdir()
    env = child_env(TMPDIR=str(tmpdir))
    t0 = time.monotonic()
    proc = subprocess.Popen(LMI + ["sweep", str(config), "--out", str(out), "--quiet"], cwd=tmp,
                            env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=preexec())
    journal = out / "journal.jsonl"
    while time.monotonic() - t0 < 60 and proc.poll() is None:
        if journal.exists() and journal.read_text().count("\n") >= 4:
            break
        time.sleep(0.02)
    workers = _proc_children(proc.pid)
    had_folder = bool(list(tmpdir.glob("lmi_ptc-sweep-*")))
    still_running = proc.poll() is None
    if still_running:
        os.kill(proc.pid, signal.SIGTERM)          # the parent only, as a scheduler does
    try:
        text, err = proc.communicate(timeout=30)
        timed_out = False
    except subprocess.TimeoutExpired:
        kill_group(proc)
        text, err = proc.communicate()
        timed_out = True
    r = Run(proc.returncode, text, err, time.monotonic() - t0, timed_out)
    deadline = time.monotonic() + 5
    while any(_alive(p) for p in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    left = [p for p in workers if _alive(p)]
    for pid in left:                                # do not leave them computing
        os.kill(pid, signal.SIGKILL)
    kept = journal.read_text().count("\n") - 1 if journal.exists() else 0
    problems = [] if still_running else ["the sweep ended before the SIGTERM"]
    if r.rc != 130:
        problems.append(f"exit {r.rc}, not 130")
    if f"--out {out} --resume" not in r.err or "leaked" in r.err or "Traceback" in r.err \
            or len(err_lines(r)) != 1:
        problems.append("not one line with the resume hint (or a 'leaked' warning)")
    if left:
        problems.append(f"{len(left)} workers still alive after 5 s")
    if list(tmpdir.glob("lmi_ptc-sweep-*")):
        problems.append("a lmi_ptc-sweep-* folder is left in TMPDIR")
    resumed = sweep(tmp, config, out, "--resume", timeout=120, env=env)
    if resumed.rc != 0 or f"({kept} from the journal)" not in resumed.out:
        problems.append(f"--resume: exit {resumed.rc}, {first_err(resumed)}")
    return outcome("a 120-row sweep on 2 local workers (TMPDIR a fresh folder), SIGTERM to the "
                   "parent after its 3rd row, then --resume", "exit 130, one line with the "
                   "--resume command; no 'leaked semaphore'; workers and the temporary folder "
                   "gone; --resume finishes from the journal", r, problems,
                   f"{len(workers)} workers seen, pool folder seen: {had_folder}; {kept} rows "
                   f"kept; --resume: exit {resumed.rc}, "
                   f"'{resumed.out.splitlines()[0] if resumed.out else ''}'")


@case("Q6a", "a full disk while writing the outputs")
def disk_full_outputs(tmp):
    config, out = finished_study(tmp, TWO_C1)
    (out / "table.csv").unlink()
    (out / "table.csv").symlink_to("/dev/full")      # every write: ENOSPC
    r = sweep(tmp, config, out, "--resume", timeout=60)
    problems = one_line_error(r, "OSError", "No space left on device",
                              f"while writing {out / 'table.csv'}", "--resume")
    (out / "table.csv").unlink()
    again = sweep(tmp, config, out, "--resume", timeout=60)
    if again.rc != 0 or "(2 from the journal)" not in again.out:
        problems.append(f"the --resume after: exit {again.rc}, {first_err(again)}")
    return outcome("a finished study; its table.csv made a link to /dev/full (writes fail with "
                   "ENOSPC); --resume; then the link removed and --resume again",
                   "one line naming table.csv, the journal and --resume; then the outputs "
                   "written from the journal", r, problems, f"after: exit {again.rc}")


@case("Q6b", "a full disk while writing the journal (simulated)")
def disk_full_journal(tmp):
    journal = tmp / "j.jsonl"
    setup = SWEEP_SETUP + textwrap.dedent("""\
        import errno, os
        import lmi_ptc.studies.journal as journal_module
        real_fsync, calls = os.fsync, []
        def full_after_two(fd):
            calls.append(fd)
            if len(calls) > 2:
                raise OSError(errno.ENOSPC, "No space left on device")
            real_fsync(fd)
        journal_module.os.fsync = full_after_two
        """)
    r, res = api(tmp, setup, f"""\
        return sweep(paper_problem(), {{"c1": [0.5, 0.6, 0.7]}}, ("c",), executor="serial",
                     progress=False, journal={str(journal)!r})
        """)
    problems = typed_raise(res, "JournalError", f"could not write the journal {journal}",
                           "No space left on device", "the rows it holds are kept")
    again, res2 = api(tmp, SWEEP_SETUP, f"""\
        return len(sweep(paper_problem(), {{"c1": [0.5, 0.6, 0.7]}}, ("c",),
                         executor="serial", progress=False, journal={str(journal)!r},
                         resume=True))
        """)
    if res2 is None or res2["raised"] is not None or res2["value"] != "3":
        problems.append(f"the resume after: {raised_text(res2)}")
    return outcome("sweep(journal=...) with os.fsync failing with ENOSPC after the header and "
                   "one row, then resume=True", "JournalError naming the journal, saying its "
                   "rows are kept and how to resume; the resume finishes", r, problems,
                   raised_text(res) + f"; resume after: {raised_text(res2)}")


PRACTICAL_SETUP = """\
import numpy as np
import cvxpy  # noqa: F401 (imported here: the timing is the call's)
import lmi_ptc
from lmi_ptc.examples import paper_problem
PB = paper_problem()
"""


def _refused_before_sdps(tmp, call, fragment, done, expected):
    """A practical design refused with a ModelError containing ``fragment`` within 0.5 s (before
    any SDP)."""
    r, res = api(tmp, PRACTICAL_SETUP, f"""\
        return lmi_ptc.design_practical(PB, c1=0.9, kappa_a=0.001, t_f=1.98, delta=0.02,
                                        {call})
        """)
    problems = typed_raise(res, "ModelError", fragment)
    if res and res["seconds"] > 0.5:
        problems.append(f"refused after {res['seconds']:.2f} s (SDPs first?)")
    return outcome(done, expected, r, problems,
                   raised_text(res) + (f" in {res['seconds']:.3f} s" if res else ""))


@case("Q7a", "V0 < 0 for a practical design")
def v0_before_sdps(tmp):
    return _refused_before_sdps(tmp, "V0=-1.0", "V0", "design_practical(paper, ..., V0=-1.0)",
                                "ModelError naming V0 before any SDP (was after 3.5 s of them)")


@case("Q7b", "x0 of the wrong shape for a practical design")
def x0_before_sdps(tmp):
    return _refused_before_sdps(tmp, "x0=np.zeros((4, 2))", "x0 must have shape (5, 2)",
                                "design_practical(paper, ..., x0=np.zeros((4, 2)))",
                                "ModelError naming x0 and its shape before any SDP")


@case("Q8", "T = 1e300")
def t_1e300(tmp):
    config = write(tmp, "t.toml", '[problem]\nexample = "paper"\nT = 1e300\n')
    r = cli(["design", config], tmp, 120)
    return outcome("lmi-ptc design with [problem] T = 1e300", "one-line ModelError naming T "
                   "(was 'certified' with b = 1e300)", r,
                   one_line_error(r, "ModelError", "T (prescribed time) must lie in"))


def config_refusal(tmp, text, error, fragments, done, expected, command="sweep"):
    config = write(tmp, "c.toml", text)
    args = (["sweep", config, "--out", tmp / "out", "--quiet"] if command == "sweep"
            else ["design", config])
    r = cli(args, tmp, 120)
    return outcome(done, expected, r, one_line_error(r, error, *fragments))


@case("Q9", "[grid] K = [8, 9]")
def grid_k(tmp):
    return config_refusal(tmp, study({"K": "[8, 9]"}), "ConfigError",
                          ["[grid] K takes a list of its values, each a list", "K = [[8, 9]]"],
                          "lmi-ptc sweep with [grid] K = [8, 9]", "one-line ConfigError saying "
                          "an axis of lists takes a list of lists (was 'got int 8')")


@case("Q10a", "measures = []")
def measures_empty(tmp):
    return config_refusal(tmp, study(TWO_C1, measures="[]"), "ConfigError",
                          ["[sweep] measures is empty"], "lmi-ptc sweep with [sweep] measures "
                          "= []", "one-line refusal (was accepted, computing nothing)")


@case("Q10b", 'measures = ["c", "c"]')
def measures_twice(tmp):
    return config_refusal(tmp, study(TWO_C1, measures='["c", "c"]'), "ConfigError",
                          ["[sweep] measures lists ['c'] more than once"], "lmi-ptc sweep with "
                          '[sweep] measures = ["c", "c"]', "one-line refusal (was computed "
                          "twice)")


@case("Q11", '--out ""')
def out_empty(tmp):
    config = write(tmp, "s.toml", study(TWO_C1))
    cwd = tmp / "cwd"
    cwd.mkdir()
    r = cli(["sweep", config, "--out", "", "--quiet"], cwd, 120)
    problems = one_line_error(r, "ConfigError", "--out '': is empty")
    if any(cwd.iterdir()):
        problems.append(f"the current folder now holds {[p.name for p in cwd.iterdir()]}")
    return outcome('lmi-ptc sweep s.toml --out "" from an empty folder', "one-line refusal; "
                   "nothing written into the current folder", r, problems)


@case("Q12", "a dangling --out symlink")
def out_dangling(tmp):
    config = write(tmp, "s.toml", study(TWO_C1))
    link = tmp / "gone"
    link.symlink_to(tmp / "nowhere")
    r = sweep(tmp, config, link, timeout=120)
    problems = one_line_error(r, "ConfigError", "symbolic link to", "which does not exist")
    if (tmp / "nowhere").exists():
        problems.append("the link's target was created")
    return outcome("lmi-ptc sweep --out gone, gone a symlink to a missing path", "one-line "
                   "refusal naming the link (was called 'a file')", r, problems)


@case("Q13", "--matrices without --json")
def matrices_without_json(tmp):
    r = cli(["design", PAPER_DESIGN, "--matrices"], tmp, 120)
    problems = [] if r.rc == 2 else [f"exit {r.rc}, not 2"]
    if len(err_lines(r)) != 1 or "--matrices needs --json" not in r.err or r.out:
        problems.append("not the one line '--matrices needs --json', or output on stdout")
    return outcome("lmi-ptc design examples/paper_design.toml --matrices", "exit 2, one line: "
                   "--matrices needs --json (was ignored silently)", r, problems)


# -- the new user's study ------------------------------------------------------------------------

SIMULATE_SETUP = """\
import lmi_ptc
from lmi_ptc.examples import paper_initial_state
from lmi_ptc.simulation import robot_manipulators, simulate
"""


def simulate_saved(tmp, extra):
    saved = tmp / "design.json"
    made = cli(["design", PAPER_DESIGN, "--json", *extra], tmp, 120)
    saved.write_text(made.out)
    r, res = api(tmp, SIMULATE_SETUP, f"""\
        design = lmi_ptc.load({str(saved)!r})
        again = lmi_ptc.from_json(open({str(saved)!r}).read())
        assert type(again) is type(design)
        result = simulate(design, robot_manipulators(), x0=paper_initial_state(), t_end=0.2,
                          n_points=21)
        return (type(design).__name__, result.success, result.stop_reason)
        """)
    return made, r, res


@case("N1a", "simulate(load(design --json --matrices))")
def simulate_loaded_with_matrices(tmp):
    made, r, res = simulate_saved(tmp, ["--matrices"])
    problems = [] if made.rc == 0 else [f"design --json: exit {made.rc}"]
    if res is None or res["raised"] is not None or "OutputFeedbackDesign" not in res["value"] \
            or "True" not in res["value"]:
        problems.append(f"load / simulate: {raised_text(res)}")
    return outcome("lmi-ptc design examples/paper_design.toml --json --matrices > design.json; "
                   "simulate(lmi_ptc.load('design.json'), robot_manipulators(), ...) (and "
                   "from_json)", "the saved design loads as an OutputFeedbackDesign and "
                   "simulates (was 'got dict')", r, problems, raised_text(res))


@case("N1b", "simulate(load(design --json)) without --matrices")
def simulate_loaded_without_matrices(tmp):
    made, r, res = simulate_saved(tmp, [])
    problems = [] if made.rc == 0 else [f"design --json: exit {made.rc}"]
    if res is None:
        problems.append("the child died")
    elif res["raised"] is not None and "LmiPtcError" not in res.get("mro", []):
        problems.append(f"an untyped {res['raised']} from inside the simulation")
    elif res["raised"] is None and "True" not in res["value"]:
        problems.append(f"the run failed: {res['value']}")
    return outcome("lmi-ptc design examples/paper_design.toml --json > design.json (the "
                   "default: no matrices); simulate(lmi_ptc.load('design.json'), ...)",
                   "the design simulates, or a typed error saying its matrices were not saved "
                   "(--matrices)", r, problems, raised_text(res))


def _head_commit():
    done = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                          text=True, timeout=30, check=False)
    return done.stdout.strip() if done.returncode == 0 else None


@case("N2", "provenance() of an installed (built) package")
def provenance_installed(tmp):
    done = ("the checkout copied to a temporary folder (with .git); pip wheel --no-deps "
            "--no-build-isolation --no-index there, pip install --no-deps --target TMP2 the "
            "wheel; python -c 'import lmi_ptc; print(lmi_ptc.provenance())' with PYTHONPATH="
            "TMP2 from a folder outside the repository")
    expected = "git_commit the checkout's HEAD, git_source 'build' (was git_commit null)"
    head = _head_commit()
    try:
        import setuptools  # noqa: F401
    except ImportError:
        return skipped(done, expected, "setuptools is not importable")
    if head is None:
        return skipped(done, expected, "not a git checkout")
    src, wheels, target = tmp / "src", tmp / "wheels", tmp / "installed"
    shutil.copytree(ROOT, src, symlinks=True, ignore=shutil.ignore_patterns(
        "build", "dist", "*.egg-info", "__pycache__", ".hypothesis", ".pytest_cache",
        ".ruff_cache", "results"))
    env = {k: v for k, v in child_env().items() if k != "PYTHONPATH"}
    pip = [sys.executable, "-m", "pip"]
    built = run(pip + ["wheel", "--no-deps", "--no-build-isolation", "--no-index", "-w",
                       str(wheels), "."], src, 300, env=env)
    wheel = sorted(wheels.glob("lmi_ptc-*.whl")) if wheels.exists() else []
    how = "wheel"
    if wheel:
        installed = run(pip + ["install", "--no-deps", "--no-index", "--target", str(target),
                               str(wheel[0])], tmp, 300, env=env)
        if installed.rc != 0:
            return skipped(done, expected, f"pip install --target failed: {first_err(installed)}")
    elif "bdist_wheel" in built.out + built.err:
        # no `wheel` package offline: the build step that records the commit (setup.py's
        # build_py, which pip install . runs) into TMP2, the package as an install lays it out
        how = "build_py (no `wheel` package offline: pip wheel fails with invalid command " \
              "'bdist_wheel')"
        built = run([sys.executable, "setup.py", "-q", "build_py", "--build-lib", str(target)],
                    src, 300, env=env)
        if built.rc != 0:
            return skipped(done, expected, f"setup.py build_py failed: {first_err(built)}")
    else:
        return skipped(done, expected, f"pip wheel failed offline: {first_err(built)}")
    outside = tmp / "elsewhere"
    outside.mkdir()
    code = ("import json, lmi_ptc; p = lmi_ptc.provenance(); print(json.dumps([lmi_ptc.__file__, "
            "p['git_commit'], p['git_dirty'], p.get('git_source')]))")
    r = run([sys.executable, "-c", code], outside, 120, env=dict(env, PYTHONPATH=str(target)))
    try:
        where, commit, dirty, source = json.loads(r.out.strip().splitlines()[-1])
    except (ValueError, IndexError):
        where = commit = dirty = source = None
    problems = []
    if not (where or "").startswith(str(target)):
        problems.append(f"imported lmi_ptc from {where}, not from the install")
    if commit != head:
        problems.append(f"git_commit {commit}, not HEAD {head}")
    if source != "build":
        problems.append(f"git_source {source}")
    row = outcome(done, expected, r, problems, f"via {how}: git_commit {commit}, git_dirty "
                  f"{dirty}, git_source {source}, lmi_ptc from TMP2: "
                  f"{(where or '').startswith(str(target))}")
    if how != "wheel":
        row["note"] = ("the wheel could not be built offline (the `wheel` package is not "
                       "installed); the install's build step was run instead")
    return row


# -- the run ---------------------------------------------------------------------------------------

def run_case(cid, title, fn):
    tmp = Path(tempfile.mkdtemp(prefix=f"hostile-{cid}-", dir=TMP_ROOT))
    t0 = time.monotonic()
    try:
        row = fn(tmp)
    except Exception as exc:  # noqa: BLE001 (the check itself failed: the case is not good)
        row = {"done": title, "expected": "", "observed": f"the check failed: "
               f"{type(exc).__name__}: {exc}", "exit_code": None, "stderr_first_line": "",
               "seconds": round(time.monotonic() - t0, 2), "timed_out": False,
               "problems": [f"{type(exc).__name__}: {exc}"], "good": "no", "note": ""}
    return {"case": cid, "title": title, **row, "case_seconds": round(time.monotonic() - t0, 1)}


def table(rows):
    body = [[r["case"], r["title"], r["done"], r["expected"], r["observed"]
             + (f" (note: {r['note']})" if r.get("note") else ""), r["good"]] for r in rows]
    return format_table(["case", "hostile case", "what was done", "expected", "observed",
                         "good"], body, markdown=True)


def main(argv=None):
    global TMP_ROOT
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", help="the cases to run, comma-separated (e.g. 1,4a,Q5)")
    args = parser.parse_args(argv)
    wanted = set(args.only.split(",")) if args.only else None
    unknown = sorted((wanted or set()) - {cid for cid, _, _ in CASES})
    if unknown:
        parser.error(f"unknown cases {unknown}")
    t0 = time.monotonic()
    rows = []
    with tempfile.TemporaryDirectory(prefix="lmi_ptc-hostile-") as root:
        TMP_ROOT = root
        for cid, title, fn in CASES:
            if wanted and cid not in wanted:
                continue
            row = run_case(cid, title, fn)
            rows.append(row)
            print(f"  {cid:5} {row['good']:7} {row['case_seconds']:6.1f} s  "
                  f"{row['observed'][:150]}", flush=True)
    total = time.monotonic() - t0
    meta = run_meta(script=SCRIPT, seconds=round(total, 1), cases=len(rows),
                    good=sum(r["good"] == "yes" for r in rows),
                    not_good=[r["case"] for r in rows if r["good"] == "no"],
                    skipped=[r["case"] for r in rows if r["good"] == "skipped"],
                    command=LMI)
    bad = meta["not_good"]
    text = "\n".join([
        f"# Issue #26, the hostile cases rerun ({meta['date']}, {meta['machine']})", "",
        f"`python benchmarks/{SCRIPT}`: each hostile case of issue #26 rerun against the "
        "current code in a fresh process and a temporary folder, with a timeout, and checked "
        "(exit status 2 and one line on stderr for a refusal, files compared byte for byte, "
        "journals read back; the memory cases under RLIMIT_AS = 4 GiB). "
        f"{len(rows)} cases in {total:.0f} s: {meta['good']} good, {len(bad)} not good"
        + (f" ({', '.join(bad)})" if bad else "")
        + (f", {len(meta['skipped'])} skipped ({', '.join(meta['skipped'])})"
           if meta["skipped"] else "") + ".", "", table(rows)])
    print(text)
    if wanted is None:   # a subset (--only) is printed, not saved over the full rerun
        save(NAME, text, meta, rows)
    return 0 if not bad else 1


if __name__ == "__main__":
    raise SystemExit(main())
