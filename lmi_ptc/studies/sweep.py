"""Sweeps: measures evaluated over a grid of configurations, on any executor; nothing is lost.

Each row keeps its configuration, so a row can be rerun alone with
:func:`run_configuration`; a configuration that fails becomes a row with an
``error`` entry holding the message, never a lost row. Parallelism goes through
any :class:`concurrent.futures.Executor`: a local process pool by default (one
BLAS thread per worker), or Dask (``dask.distributed.Client`` is accepted as the
executor; Dask is an optional extra).

What a sweep guarantees (``lmi-ptc sweep`` builds on it, docs/tutorial.md §9):

* With ``journal=PATH`` every row is appended to a JSON-lines journal, fsynced, as it finishes;
  ``resume=True`` computes only the rows the journal lacks. The journal's header holds the
  study's :func:`study_fingerprint`; a journal of another study is refused (JournalError).
* SIGINT (Ctrl-C) cancels the queued rows and stops the workers at once (no waiting for running
  rows); :class:`~lmi_ptc.exceptions.SweepInterrupted` carries the finished rows.
* A local-pool worker that dies breaks the pool: the pool is rebuilt and the unfinished rows
  rerun; a row that was running counts a retry (row entry ``retries``), and beyond
  ``SWEEP_WORKER_RETRIES`` it is recorded as failed, its ``error`` saying so. Dask reruns the tasks
  of a worker it lost by itself.
* Local-pool workers exit when the process that started them is gone (SIGKILL included).
* A script that calls :func:`sweep` with the local pool at module level, without the
  ``if __name__ == "__main__":`` guard, gets an ExecutorError saying so (spawned workers re-run
  the script).
"""

from dataclasses import dataclass
from pathlib import Path
import ast
import concurrent.futures as cf
import contextlib
import csv
import hashlib
import inspect
import io
import itertools
import json
import math
import multiprocessing as mp
import os
import signal
import sys
import tempfile
import threading
import time

import numpy as np

from .._results import Result, format_table, format_value, from_plain_json, to_json, to_plain
from .._validation import (check_problem, dense_memory, follower_indices, nonnegative_real,
                           positive_int, real_number)
from ..exceptions import ExecutorError, JournalError, ModelError, SweepInterrupted
from ..model import Network
from ..tolerances import ORPHAN_POLL_SECONDS, SWEEP_WORKER_RETRIES
from .measures import DEFAULT_DESIGN, MEASURES

__all__ = ["AXES", "NETWORK_AXES", "PROBLEM_AXES", "DESIGN_AXES", "SweepTable", "sweep",
           "run_configuration", "build_problem", "study_fingerprint", "read_journal",
           "JOURNAL_FORMAT"]

#: Version of the journal format (the header's ``lmi_ptc_sweep_journal`` entry).
JOURNAL_FORMAT = 1

#: Axes that rebuild the network: ``N`` (followers), ``topology`` (path, ring,
#: star, complete or random), ``seed`` (random graphs), ``pinned`` (follower
#: indices). Problem fields: ``K``, ``G``, ``rho``, ``T``, ``delta_theta``,
#: ``delta_theta_scale`` (scales the base profile). Design options: ``c1``,
#: ``kappa_a``, ``margin``, ``objective``, ``method``.
NETWORK_AXES = ("N", "topology", "seed", "pinned", "edge_probability")
PROBLEM_AXES = ("K", "G", "rho", "T", "delta_theta", "delta_theta_scale")
DESIGN_AXES = ("c1", "kappa_a", "margin", "objective", "method")
AXES = NETWORK_AXES + PROBLEM_AXES + DESIGN_AXES


def _random_connected(N, seed, p):
    rng = np.random.default_rng(seed)
    # a random spanning tree keeps it connected; extra edges with probability p
    adj = np.zeros((N, N))
    order = rng.permutation(N)
    for k in range(1, N):
        j = order[rng.integers(0, k)]
        adj[order[k], j] = adj[j, order[k]] = 1.0
    extra = np.triu(rng.random((N, N)) < p, 1)
    adj = np.maximum(adj, extra + extra.T)
    np.fill_diagonal(adj, 0.0)
    return adj


def build_problem(base, config):
    """The ConsensusProblem of one configuration: ``base`` with the config's axes applied."""
    unknown = set(config) - set(AXES)
    if unknown:
        raise ModelError(f"unknown sweep axes {sorted(unknown)}; known axes are {list(AXES)}")
    changes = {}
    if any(k in config for k in NETWORK_AXES):
        N = positive_int(config.get("N", base.N), "N")
        topology = config.get("topology", "path")
        pinned = follower_indices(config.get("pinned", (0,)), "pinned", N)
        if topology == "random":
            probability = real_number(config.get("edge_probability", 0.2), "edge_probability")
            if not 0 <= probability <= 1:
                raise ModelError(f"edge_probability must lie in [0, 1]; got {probability!r}")
            dense_memory(1, N, f"N = {N} followers", "the random graph's adjacency")
            adj = _random_connected(N, positive_int(config.get("seed", 0), "seed", minimum=0),
                                    probability)
            p = np.zeros(N)
            p[pinned] = 1.0
            net = Network(adj, p)
        elif topology in ("path", "ring", "star", "complete"):
            net = getattr(Network, topology)(N, pinned=pinned)
        else:
            raise ModelError("topology must be path, ring, star, complete or random; "
                             f"got {topology!r}")
        changes["network"] = net
        if base.delta_theta.size != N and "delta_theta" not in config:
            changes["delta_theta"] = float(base.delta_theta.max())
        if base.rho.shape[0] != N and "rho" not in config:
            changes["rho"] = base.rho[0]
    for key in ("K", "G", "rho", "T", "delta_theta"):
        if key in config:
            changes[key] = config[key]
    if "delta_theta_scale" in config:
        profile = np.asarray(changes.get("delta_theta", base.delta_theta), dtype=float)
        changes["delta_theta"] = profile * nonnegative_real(config["delta_theta_scale"],
                                                            "delta_theta_scale")
    return base.replace(**changes) if changes else base


def run_configuration(base, config, measures):
    """Evaluate ``measures`` on one configuration; never raises for a failing configuration.

    Returns
    -------
    dict
        The configuration's axes, then one entry per measure, ``time`` (seconds)
        and ``error`` (None, or ``"ErrorType: message"``).
    """
    row = {k: to_plain(v) for k, v in config.items()}
    t0 = time.perf_counter()
    # A re-solve of a cached parametrized SDP can differ from a fresh one at the solver's
    # accuracy (1e-9): start every row fresh so that it does not depend on what ran before
    # it in this process, and rows are identical on any executor.
    from ..synthesis import clear_cache
    clear_cache()
    try:
        problem = build_problem(base, config)
        options = dict(DEFAULT_DESIGN)
        options.update({k: config[k] for k in DESIGN_AXES if k in config})
        ctx = {"problem": problem, "options": options}
        for name in measures:
            row[name] = to_plain(MEASURES[name](ctx))
        row["error"] = None
    except Exception as exc:  # a failed configuration is a row, not a crash
        for name in measures:
            row.setdefault(name, None)
        row["error"] = f"{type(exc).__name__}: {exc}"
    row["time"] = time.perf_counter() - t0
    return row


def _run_row(base, config, measures, started=None):
    # One row per task (the local pool and _run_on_executor): each row reaches the journal as it
    # finishes, and an interrupt or a dead worker costs the running rows only.
    if started is not None:  # tells the local pool which rows ran on which worker if it breaks
        with open(started, "w") as fh:
            fh.write(str(os.getpid()))
    return run_configuration(base, config, measures)


@dataclass(frozen=True, repr=False)
class SweepTable(Result):
    """Rows of a sweep: iterate it for the rows (dicts)."""

    rows: tuple
    axes: tuple
    measures: tuple

    def __repr__(self):
        errors = sum(1 for r in self.rows if r.get("error"))
        return (f"SweepTable(rows={len(self.rows)}, errors={errors}, axes={list(self.axes)}, "
                f"measures={list(self.measures)})")

    def summary(self):
        """The rows as a plain-text table (axes, measures, error)."""
        header = list(self.axes) + list(self.measures) + ["error"]
        return format_table(header, [[format_value(r.get(k)) for k in header] for r in self.rows])

    def __iter__(self):
        return iter(self.rows)

    def __len__(self):
        return len(self.rows)

    @property
    def columns(self):
        return list(self.axes) + list(self.measures) + ["time", "error", "retries"]

    def column(self, name):
        return [r.get(name) for r in self.rows]

    def to_dict(self, matrices=True):
        return {"axes": list(self.axes), "measures": list(self.measures),
                "rows": [dict(r) for r in self.rows]}

    def to_json(self, path=None):
        """The table as strict JSON (a non-finite value is null with a ``<name>_reason`` key:
        :func:`lmi_ptc._results.to_json`), written to ``path`` when given; returns the text."""
        text = to_json(self.to_dict())
        if path is not None:
            with open(path, "w") as fh:
                fh.write(text)
        return text

    def to_csv(self, path=None):
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=self.columns, extrasaction="ignore")
        writer.writeheader()
        for r in self.rows:
            writer.writerow({k: json.dumps(v) if isinstance(v, (list, dict)) else v
                             for k, v in r.items()})
        text = buf.getvalue()
        if path is not None:
            with open(path, "w", newline="") as fh:
                fh.write(text)
        return text

    def to_pandas(self):
        """A pandas DataFrame (pandas is optional)."""
        try:
            import pandas as pd
        except ImportError as exc:
            raise ImportError("to_pandas needs pandas: pip install pandas") from exc
        return pd.DataFrame(list(self.rows), columns=self.columns)


def _configurations(grid):
    if isinstance(grid, dict):
        keys = list(grid)
        values = [list(v) if isinstance(v, (list, tuple, np.ndarray)) else [v]
                  for v in grid.values()]
        return keys, [dict(zip(keys, combo)) for combo in itertools.product(*values)]
    configs = [dict(c) for c in grid]
    keys = list(dict.fromkeys(k for c in configs for k in c))
    return keys, configs


@contextlib.contextmanager
def _single_thread_blas():
    """One BLAS (and Rayon) thread per worker while a local pool starts its workers."""
    names = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "RAYON_NUM_THREADS")
    saved = {k: os.environ.get(k) for k in names}
    os.environ.update({k: "1" for k in names})
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _check_sweep(base_problem, grid, measures):
    check_problem(base_problem, "base_problem")
    measures = tuple(measures)
    unknown = [m for m in measures if m not in MEASURES]
    if unknown:
        raise ModelError(f"unknown measures {unknown}; known measures are {list(MEASURES)}")
    keys, configs = _configurations(grid)
    bad = set(keys) - set(AXES)
    if bad:
        raise ModelError(f"unknown sweep axes {sorted(bad)}; known axes are {list(AXES)}")
    return measures, keys, configs


# -- the journal: finished rows on disk as they finish ------------------------------------------

def study_fingerprint(base_problem, grid, measures):
    """A hash of what a sweep computes: its base problem, its configurations and its measures,
    and the toolbox version that computes them.

    Two sweeps with the same fingerprint compute the same rows, so a journal may be resumed only
    by a sweep of its own fingerprint. How the rows are computed (executor, workers, progress)
    and how they are shown (plots) are not part of it.

    Returns
    -------
    str
        A SHA-256 hex digest.
    """
    measures, _, configs = _check_sweep(base_problem, grid, measures)
    return _fingerprint(base_problem, configs, measures)


def _fingerprint(base_problem, configs, measures):
    from .. import __version__   # rows of another toolbox version are not this study's rows
    study = {"format": JOURNAL_FORMAT, "lmi_ptc": __version__, "problem": to_plain(base_problem),
             "configurations": to_plain(configs), "measures": list(measures)}
    text = json.dumps(study, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def read_journal(path):
    """The contents of a sweep journal (``journal=`` of :func:`sweep`).

    A journal is a JSON-lines file: a header line ``{"lmi_ptc_sweep_journal": 1, "fingerprint":
    ..., "n_rows": ..., "axes": [...], "measures": [...]}``, then one line per finished row,
    ``{"index": i, "row": {...}, "lost": false}``, appended and fsynced as rows finish. A row is
    *lost* when the executor could not run it (its worker died beyond the retry budget); resuming
    reruns lost rows. A later line for an index replaces an earlier one. A last line cut short (the
    writer killed mid-line) is ignored.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    dict
        ``header`` (the header line), ``rows`` (index -> row of every finished row, lost rows
        included), ``lost`` (set of the lost indices) and ``valid_bytes`` (the length of the
        complete lines).

    Raises
    ------
    JournalError
        The file is not a sweep journal, or a line other than the last is not valid.
    """
    data = Path(path).read_bytes()
    lines = data.split(b"\n")
    complete = lines[:-1]  # what follows the last newline is a line cut short, or nothing
    header = _journal_line(complete[0], path, 1) if complete else None
    if not (isinstance(header, dict) and header.get("lmi_ptc_sweep_journal") == JOURNAL_FORMAT
            and isinstance(header.get("fingerprint"), str)
            and isinstance(header.get("n_rows"), int)):
        raise JournalError(f"{path} is not a sweep journal (format {JOURNAL_FORMAT})")
    rows, lost = {}, set()
    for number, line in enumerate(complete[1:], start=2):
        entry = _journal_line(line, path, number)
        index = entry.get("index") if isinstance(entry, dict) else None
        if not isinstance(index, int) or not 0 <= index < header["n_rows"]:
            raise JournalError(f"{path}, line {number}: not a row of this journal")
        rows[index] = entry["row"]
        if entry.get("lost"):
            lost.add(index)
        else:
            lost.discard(index)
    return {"header": header, "rows": rows, "lost": lost,
            "valid_bytes": len(data) - len(lines[-1])}


def _journal_line(line, path, number):
    try:
        return from_plain_json(json.loads(line))
    except ValueError as exc:
        raise JournalError(f"{path}, line {number}: not valid JSON ({exc})") from None


class _Journal:
    """Appends finished rows to a journal file, each batch flushed and fsynced."""

    def __init__(self, path, header, keep_bytes=None):
        self.path = path
        if keep_bytes is None:
            self._fh = open(path, "w")
            self._write([header])
        else:
            self._fh = open(path, "r+")
            self._fh.truncate(keep_bytes)  # drop a line cut short before appending
            self._fh.seek(keep_bytes)

    def append(self, items, lost):
        self._write([{"index": i, "row": row, "lost": lost} for i, row in items])

    def _write(self, entries):
        # strict JSON (a non-finite number is null with a reason), read back by read_journal
        self._fh.write("".join(to_json(e, indent=None) + "\n" for e in entries))
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self):
        self._fh.close()


def _open_journal(path, resume, fingerprint, keys, measures, n_rows):
    """The journal of a sweep and the rows it already holds (index -> row, lost rows left out)."""
    if path is None:
        if resume:
            raise JournalError("resume=True needs journal=PATH, the journal to resume")
        return None, {}
    path = Path(path)
    header = {"lmi_ptc_sweep_journal": JOURNAL_FORMAT, "fingerprint": fingerprint,
              "n_rows": n_rows, "axes": list(keys), "measures": list(measures)}
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        return _Journal(path, header), {}
    if not resume:
        raise JournalError(f"journal {path} exists; pass resume=True to finish it, or another "
                           "journal path")
    old = read_journal(path)
    if old["header"].get("fingerprint") != fingerprint:
        raise JournalError(f"journal {path} belongs to another study (fingerprint "
                           f"{str(old['header'].get('fingerprint'))[:12]}, this study "
                           f"{fingerprint[:12]}); use another journal path")
    done = {i: row for i, row in old["rows"].items() if i not in old["lost"]}
    return _Journal(path, header, keep_bytes=old["valid_bytes"]), done


class _Collector:
    """The rows of a sweep as they finish: in grid order, in the journal, on the progress bar."""

    def __init__(self, n_rows, done, journal, bar):
        self.rows = [None] * n_rows
        for i, row in done.items():
            self.rows[i] = row
        self.journal = journal
        self.bar = bar
        if bar:
            bar.update(len(done))

    def add(self, items, lost=False):
        for i, row in items:
            self.rows[i] = row
        if self.journal is not None:
            self.journal.append(items, lost)
        if self.bar:
            self.bar.update(len(items))

    def missing(self, indices):
        return [i for i in indices if self.rows[i] is None]

    def finished(self):
        return tuple(r for r in self.rows if r is not None)


def _failed_row(config, measures, error, retries=0):
    """The row of a configuration the executor could not run."""
    return dict({k: to_plain(v) for k, v in config.items()}, **{m: None for m in measures},
                error=error, time=math.nan, retries=retries)


# -- executors ------------------------------------------------------------------------------------

def _run_serial(base_problem, configs, measures, todo, collect):
    for i in todo:
        collect.add([(i, dict(run_configuration(base_problem, configs[i], measures), retries=0))])


def _run_on_executor(executor, base_problem, configs, measures, todo, collect):
    """Rows of ``configs[todo]`` on any executor (Dask reruns the tasks of a worker it lost); a
    row whose future fails is recorded, lost, with the error."""
    futures = {executor.submit(_run_row, base_problem, configs[i], measures): i for i in todo}
    try:
        for fut in cf.as_completed(futures):
            i = futures[fut]
            try:
                row = fut.result()
            except Exception as exc:  # the executor lost the row: the row says so
                error = f"{type(exc).__name__}: {exc}"
                collect.add([(i, _failed_row(configs[i], measures, error))], lost=True)
            else:
                collect.add([(i, dict(row, retries=0))])
    finally:
        for fut in futures:
            fut.cancel()


def _run_local_pool(base_problem, configs, measures, todo, workers, collect):
    """Rows of ``configs[todo]`` on local process pools: a pool that breaks (a worker died) is
    replaced and its unfinished rows rerun, within the budget ``SWEEP_WORKER_RETRIES``."""
    _check_main_guard()
    retries = dict.fromkeys(todo, 0)
    stalled, started_ever = 0, False
    while todo:
        remaining, started = _pool_round(base_problem, configs, measures, todo, workers,
                                          collect, retries)
        started_ever = started_ever or bool(started)
        stalled = stalled + 1 if len(remaining) == len(todo) else 0
        todo = remaining
        if todo and stalled > SWEEP_WORKER_RETRIES:
            _give_up(todo, configs, measures, collect, retries, stalled, started_ever)
            return


def _give_up(todo, configs, measures, collect, retries, stalled, started_ever):
    """The pool broke ``stalled`` rounds in a row without finishing a row: with no row ever
    started, the workers cannot start (ExecutorError); otherwise the rows are recorded as lost."""
    if not started_ever:
        raise ExecutorError(
            f"the local process pool's workers died {stalled} times before starting any row. If "
            "a script calls sweep(), put the call under 'if __name__ == \"__main__\":' (spawned "
            "workers re-run the script), or pass executor='serial'")
    error = (f"BrokenProcessPool: the pool broke {stalled} times in a row before this row started "
             f"(budget SWEEP_WORKER_RETRIES = {SWEEP_WORKER_RETRIES})")
    collect.add([(i, _failed_row(configs[i], measures, error, retries[i])) for i in todo],
                lost=True)


def _pool_round(base_problem, configs, measures, todo, workers, collect, retries):
    """One local pool over the rows ``todo``. Returns the rows still to run (none unless the pool
    broke) and the rows that started. A row left unfinished by a worker that died counts a retry;
    one left by a worker the pool stopped (SIGTERM) because another died does not."""
    with tempfile.TemporaryDirectory(prefix="lmi_ptc-sweep-") as started_dir:
        pool = cf.ProcessPoolExecutor(max_workers=min(workers, len(todo)),
                                      mp_context=mp.get_context("spawn"),
                                      initializer=_worker_init, initargs=(os.getpid(),))
        broken = None  # unknown until every row is back (an interrupt leaves it so)
        try:
            # workers start at submit: one BLAS thread each, SIGINT ignored (inherited)
            with _single_thread_blas(), _sigint_ignored():
                futures = {pool.submit(_run_row, base_problem, configs[i], measures,
                                       os.path.join(started_dir, str(i))): i for i in todo}
            broken = _collect_pool(futures, configs, measures, collect, retries)
        finally:
            exit_codes = _stop_pool(pool, broken)
        started = {int(name): int(Path(started_dir, name).read_text() or 0)
                   for name in os.listdir(started_dir)}
    remaining = []
    for i in collect.missing(todo):
        if i in started and exit_codes.get(started[i], None) != -signal.SIGTERM:
            retries[i] += 1
        if retries[i] > SWEEP_WORKER_RETRIES:
            error = (f"BrokenProcessPool: a worker process died while this row was running, "
                     f"{retries[i]} times (budget SWEEP_WORKER_RETRIES = {SWEEP_WORKER_RETRIES} "
                     "reruns)")
            collect.add([(i, _failed_row(configs[i], measures, error, retries[i] - 1))],
                        lost=True)
        else:
            remaining.append(i)
    return remaining, started


def _collect_pool(futures, configs, measures, collect, retries):
    """Record the rows of a local pool as they finish; True when the pool broke."""
    broken = False
    for fut in cf.as_completed(futures):
        i = futures[fut]
        try:
            row = fut.result()
        except cf.process.BrokenProcessPool:
            broken = True  # the row is rerun on a new pool
        except Exception as exc:  # e.g. a row that cannot be pickled: the row says so
            error = f"{type(exc).__name__}: {exc}"
            collect.add([(i, _failed_row(configs[i], measures, error, retries[i]))], lost=True)
        else:
            collect.add([(i, dict(row, retries=retries[i]))])
    return broken


def _stop_pool(pool, broken):
    """Shut a local pool down. Unless every row came back (``broken`` False), cancel the queued
    rows and stop the workers now: an interrupt must not wait for rows still running. Returns the
    workers' exit codes (pid -> code) when the pool broke, else (or if unknown) an empty dict."""
    if broken is False:
        pool.shutdown(wait=True)
        return {}
    # CPython keeps the worker processes there (Python 3.14 has terminate_workers())
    workers = list((getattr(pool, "_processes", None) or {}).values())
    for process in workers:
        process.terminate()
    # a broken pool's own thread reaps its workers at once: wait for it, for the exit codes
    pool.shutdown(wait=bool(broken), cancel_futures=True)
    return {process.pid: process.exitcode for process in workers} if broken else {}


@contextlib.contextmanager
def _sigint_ignored():
    """SIGINT ignored while workers are spawned: they inherit it, so a Ctrl-C (sent to the whole
    process group) reaches this process only, which stops them (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _worker_init(parent_pid):
    """Initializer of a local-pool worker: SIGINT is the parent's to handle, and the worker exits
    when its parent is gone (killed, say), instead of computing on as an orphan."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_exit_with_parent, args=(parent_pid,), daemon=True,
                     name="lmi_ptc-sweep-parent-watch").start()


def _exit_with_parent(parent_pid):
    while os.getppid() == parent_pid:
        time.sleep(ORPHAN_POLL_SECONDS)
    os._exit(1)


def _check_main_guard():
    """Refuse a local pool started by a script's unguarded module-level code.

    Spawned workers import the main script again; if the code that called :func:`sweep` is at
    its module level, not under an ``if`` (``if __name__ == "__main__":``), every worker would
    call it again and die, and every row would come back as BrokenProcessPool.
    """
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    name = getattr(getattr(main, "__spec__", None), "name", None) or ""
    if name == "__main__" or name.endswith(".__main__"):
        return  # multiprocessing does not re-run a package's __main__ (python -m package)
    frame = inspect.currentframe()
    while frame is not None and not (frame.f_code.co_name == "<module>"
                                     and frame.f_globals is getattr(main, "__dict__", None)):
        frame = frame.f_back
    if path is None or frame is None:
        return  # interactive, python -c, or not called from the main script's module level
    line = frame.f_lineno
    try:
        tree = ast.parse(Path(path).read_text(), filename=path)
    except (OSError, SyntaxError, UnicodeDecodeError, ValueError):
        return
    for stmt in tree.body:
        if stmt.lineno <= line <= stmt.end_lineno:
            if not any(isinstance(node, ast.If) for node in ast.walk(stmt)):
                raise ExecutorError(
                    f"sweep() with the local process pool was called at module level of {path} "
                    f"(line {line}): its spawned workers re-run the script. Put the call under "
                    "'if __name__ == \"__main__\":', or pass executor='serial'")
            return


# -- the sweep -------------------------------------------------------------------------------------

def sweep(base_problem, grid, measures=("c", "b", "allowable_frobenius", "allowable_spectral",
                                        "allowable_exact"), *, executor=None, progress=True,
          max_workers=None, journal=None, resume=False):
    """Evaluate measures over a grid of configurations; no finished row is lost.

    Parameters
    ----------
    base_problem : ConsensusProblem
    grid : dict or list of dict
        ``{axis: values}`` for the Cartesian product (e.g.
        ``{"c1": [0.5, 0.9], "N": [4, 8]}``), or an explicit list of
        configurations. Axes: see :data:`AXES`.
    measures : sequence of str
        Names from :data:`lmi_ptc.studies.MEASURES`.
    executor : concurrent.futures.Executor, dask.distributed.Client, "serial" or None
        None: a local process pool (spawned workers, one BLAS thread each). A worker that dies
        (killed, out of memory) breaks the pool: it is rebuilt and the unfinished rows rerun;
        a row that was running counts a retry, and after ``SWEEP_WORKER_RETRIES``
        (:mod:`lmi_ptc.tolerances`) reruns it is recorded as failed (``error`` says so). Workers
        exit when this process is gone. Called from a script, the call must be under
        ``if __name__ == "__main__":`` (ExecutorError otherwise). "serial": in this process.
        Other executors (Dask reruns the tasks of a worker it lost) run as they are.
    progress : bool
        A tqdm progress bar when tqdm is installed.
    max_workers : int, optional
        Workers of the local pool (default: the number of CPUs).
    journal : str or path-like, optional
        A JSON-lines file (see :func:`read_journal`) to which every row is appended, fsynced, as
        it finishes. It must not exist, unless ``resume``.
    resume : bool
        Finish the sweep of ``journal``: only its missing (or lost) rows are computed. The journal
        must be of this study (:func:`study_fingerprint`).

    Returns
    -------
    SweepTable
        Rows in the order of the configurations. Besides the axes and the measures, each row has
        ``time`` (seconds), ``error`` (None or ``"ErrorType: message"``) and ``retries`` (how
        often the row was rerun because its worker died).

    Raises
    ------
    SweepInterrupted
        On SIGINT (Ctrl-C): queued rows are cancelled and workers stopped without waiting for
        running rows; the exception carries the finished rows (and the journal holds them).
    JournalError
        ``journal`` exists and ``resume`` is false, or it belongs to another study.
    ExecutorError
        The local pool's workers die before starting any row (e.g. a missing ``__main__`` guard).
    """
    measures, keys, configs = _check_sweep(base_problem, grid, measures)
    store, done = _open_journal(journal, resume, _fingerprint(base_problem, configs, measures),
                                keys, measures, len(configs))
    bar = _progress(len(configs)) if progress else None
    collect = _Collector(len(configs), done, store, bar)
    todo = collect.missing(range(len(configs)))
    workers = max_workers or os.cpu_count() or 1
    try:
        if not todo:
            pass
        elif executor == "serial":
            _run_serial(base_problem, configs, measures, todo, collect)
        elif executor is None:
            _run_local_pool(base_problem, configs, measures, todo, workers, collect)
        else:
            if hasattr(executor, "get_executor"):  # dask.distributed.Client
                executor = executor.get_executor()
            _run_on_executor(executor, base_problem, configs, measures, todo, collect)
    except KeyboardInterrupt:
        finished = collect.finished()
        raise SweepInterrupted(
            f"sweep interrupted: {len(finished)} of {len(configs)} rows finished",
            table=SweepTable(rows=finished, axes=tuple(keys), measures=measures),
            total=len(configs), journal=None if store is None else str(store.path)) from None
    finally:
        if bar:
            bar.close()
        if store is not None:
            store.close()
    return SweepTable(rows=tuple(collect.rows), axes=tuple(keys), measures=measures)


def _progress(total):
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm(total=total, desc="sweep", leave=False)
