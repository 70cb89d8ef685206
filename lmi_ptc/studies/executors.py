"""How a sweep's rows are run (internal): in this process, on any executor, or on local process
pools that survive a dead worker; the rows collected, in grid order, as they finish.

* A local-pool worker that dies breaks the pool: the pool is rebuilt and the unfinished rows
  rerun; a row that was running counts a retry (row entry ``retries``), and beyond
  ``SWEEP_WORKER_RETRIES`` it is recorded as failed, its ``error`` saying so. Dask reruns the
  tasks of a worker it lost by itself.
* Local-pool workers ignore SIGINT (the parent stops them) and exit when the process that
  started them is gone (SIGKILL included).
* A script that starts a local pool at module level, without the ``if __name__ == "__main__":``
  guard, gets an ExecutorError saying so (spawned workers re-run the script).
"""

from pathlib import Path
import ast
import concurrent.futures as cf
import contextlib
import inspect
import math
import multiprocessing as mp
import os
import shutil
import signal
import sys
import tempfile
import threading
import time

from .._results import to_plain
from ..exceptions import ExecutorError
from ..tolerances import ORPHAN_POLL_SECONDS, SWEEP_WORKER_RETRIES
from .rows import run_configuration, run_row

__all__ = ["Collector", "run_serial", "run_on_executor", "run_local_pool", "signal_handled"]


class Collector:
    """The rows of a sweep as they finish: in grid order, in the journal, to the progress
    reporter (:class:`lmi_ptc._progress.Reporter`: rows done so far, the last row's outcome, the
    row by its index as in :meth:`SweepTable.summary` and the journal)."""

    def __init__(self, n_rows, done, journal, report):
        self.rows = [None] * n_rows
        for i, row in done.items():
            self.rows[i] = row
        self.journal = journal
        self.report = report
        self.count = len(done)
        if done:
            report.advance(self.count, f"{self.count} rows from the journal")

    def add(self, items, lost=False):
        for i, row in items:
            self.rows[i] = row
        if self.journal is not None:
            self.journal.append(items, lost)
        self.count += len(items)
        i, row = items[-1]
        self.report.advance(self.count, f"row {i}: " + ("error" if row.get("error")
                                                            else "done"))

    def missing(self, indices):
        return [i for i in indices if self.rows[i] is None]

    def finished(self):
        return tuple(r for r in self.rows if r is not None)


def _failed_row(config, measures, error, retries=0):
    """The row of a configuration the executor could not run."""
    return dict({k: to_plain(v) for k, v in config.items()}, **{m: None for m in measures},
                failed=None, delta_theta_used=None, error=error, time=math.nan,
                retries=retries)


def run_serial(base_problem, configs, measures, todo, collect):
    for i in todo:
        collect.add([(i, dict(run_configuration(base_problem, configs[i], measures), retries=0))])


def run_on_executor(executor, base_problem, configs, measures, todo, collect):
    """Rows of ``configs[todo]`` on any executor (Dask reruns the tasks of a worker it lost); a
    row whose future fails is recorded, lost, with the error."""
    futures = {executor.submit(run_row, base_problem, configs[i], measures): i for i in todo}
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


def run_local_pool(base_problem, configs, measures, todo, workers, collect):
    """Rows of ``configs[todo]`` on local process pools: a pool that breaks (a worker died) is
    replaced and its unfinished rows rerun, within the budget ``SWEEP_WORKER_RETRIES``."""
    _check_main_guard()
    retries = dict.fromkeys(todo, 0)
    stalled, started_ever = 0, False
    while todo:
        remaining, started = _pool_round(base_problem, configs, measures, todo, workers,
                                          collect, retries)
        # a row that finished was started too (its marker is removed when it finishes)
        started_ever = started_ever or bool(started) or len(remaining) < len(todo)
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
    broke) and the rows that were running when it broke (a row's marker is removed when it
    finishes). A row left unfinished by a worker that died counts a retry;
    one left by a worker the pool stopped (SIGTERM) because another died does not."""
    with tempfile.TemporaryDirectory(prefix="lmi_ptc-sweep-") as started_dir:
        pool = cf.ProcessPoolExecutor(max_workers=min(workers, len(todo)),
                                      mp_context=mp.get_context("spawn"),
                                      initializer=_worker_init,
                                      initargs=(os.getpid(), started_dir))
        broken = None  # unknown until every row is back (an interrupt leaves it so)
        try:
            # workers start at submit: one BLAS thread each, SIGINT ignored (inherited)
            with _single_thread_blas(), _sigint_ignored():
                futures = {pool.submit(run_row, base_problem, configs[i], measures,
                                       os.path.join(started_dir, str(i))): i for i in todo}
            broken = _collect_pool(futures, configs, measures, collect, retries)
        finally:
            exit_codes = _stop_pool(pool, broken)
        started = {int(name): int(Path(started_dir, name).read_text())
                   for name in os.listdir(started_dir) if name.isdigit()}   # not a .part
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


@contextlib.contextmanager
def signal_handled(signum, handler):
    """``handler`` for ``signum`` within the block, the previous one after it (main thread only,
    where Python handles signals; elsewhere nothing changes)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signum, handler)
    try:
        yield
    finally:
        signal.signal(signum, previous)


def _sigint_ignored():
    """SIGINT ignored while workers are spawned: they inherit it, so a Ctrl-C (sent to the whole
    process group) reaches this process only, which stops them."""
    return signal_handled(signal.SIGINT, signal.SIG_IGN)


def _worker_init(parent_pid, started_dir):
    """Initializer of a local-pool worker: SIGINT is the parent's to handle, and the worker exits
    when its parent is gone (killed, say), instead of computing on as an orphan."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_exit_with_parent, args=(parent_pid, started_dir), daemon=True,
                     name="lmi_ptc-sweep-parent-watch").start()


def _exit_with_parent(parent_pid, started_dir):
    """Exit once the parent is gone, removing the pool's temporary folder, which a parent
    killed by SIGKILL could not (every orphaned worker tries; the first one removes it)."""
    while os.getppid() == parent_pid:
        time.sleep(ORPHAN_POLL_SECONDS)
    shutil.rmtree(started_dir, ignore_errors=True)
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
