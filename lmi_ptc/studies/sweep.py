"""Sweeps: measures evaluated over a grid of configurations, on any executor; nothing is lost.

Each row keeps its configuration, so a row can be rerun alone with
:func:`run_configuration`; a configuration that fails becomes a row with an
``error`` entry holding the message, never a lost row. Parallelism goes through
any :class:`concurrent.futures.Executor`: a local process pool by default (one
BLAS thread per worker), or Dask (``dask.distributed.Client`` is accepted as the
executor; Dask is an optional extra). This module is the driver; the rows are built in
:mod:`~lmi_ptc.studies.rows`, journaled by :mod:`~lmi_ptc.studies.journal` and run by
:mod:`~lmi_ptc.studies.executors`.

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
import csv
import io
import itertools
import json
import math
import os
import signal

import numpy as np

from .._progress import reporter
from .._results import Result, format_table, format_value, to_json
from .._validation import check_problem, one_of, progress_option
from ..exceptions import ModelError, SweepInterrupted
from ..tolerances import SWEEP_MAX_ROWS
from .executors import Collector, run_local_pool, run_on_executor, run_serial, signal_handled
from .journal import JOURNAL_FORMAT, fingerprint, open_journal, read_journal
from .measures import CAPPED, MEASURES, ROBUST_METHODS, capped_column
from .networks import network_axis, network_value
from .rows import (AXES, DESIGN_AXES, MEASURE_AXES, NETWORK_AXES, PROBLEM_AXES, build_problem,
                   check_network_axes, run_configuration)

__all__ = ["AXES", "NETWORK_AXES", "PROBLEM_AXES", "DESIGN_AXES", "MEASURE_AXES", "SweepTable",
           "sweep",
           "run_configuration", "build_problem", "study_fingerprint", "read_journal",
           "JOURNAL_FORMAT"]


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
        """What a reader needs first: how many rows, which failed and why, which are not
        certified (the Theorem 3 design's failed certificates, column ``failed``); each row by its
        index and configuration. :meth:`to_text` gives the whole table."""
        errors = [(i, r) for i, r in enumerate(self.rows) if r.get("error")]
        uncertified = [(i, r) for i, r in enumerate(self.rows)
                       if not r.get("error") and r.get("failed")]
        lines = [f"SweepTable: {len(self.rows)} rows; axes {', '.join(self.axes)}; "
                 f"measures {', '.join(self.measures)}"]
        if errors:
            lines.append(f"{len(errors)} rows with errors:")
            lines += [f"  row {i} ({self._configuration(r)}): {r['error']}" for i, r in errors]
        if uncertified:
            lines.append(f"{len(uncertified)} rows whose design is not certified:")
            lines += [f"  row {i} ({self._configuration(r)}): failed {r['failed']}"
                      for i, r in uncertified]
        if not errors and not uncertified:
            lines.append("every row computed without error; no design failed a certificate")
        return "\n".join(lines)

    def _configuration(self, row):
        return ", ".join(f"{k}={format_value(row.get(k))}" for k in self.axes if k in row)

    def _measure_columns(self):
        """The measures, each followed by its ``<name>_capped`` column where it has one
        (:data:`lmi_ptc.studies.measures.CAPPED`)."""
        return [c for m in self.measures
                for c in ([m, capped_column(m)] if m in CAPPED else [m])]

    def to_text(self):
        """The rows as a plain-text table (axes, measures and their capped columns, failed,
        error)."""
        header = list(self.axes) + self._measure_columns() + ["failed", "error"]
        return format_table(header, [[format_value(r.get(k)) for k in header] for r in self.rows])

    def __iter__(self):
        return iter(self.rows)

    def __len__(self):
        return len(self.rows)

    @property
    def columns(self):
        return list(self.axes) + self._measure_columns() + ["failed", "delta_theta_used", "time",
                                                            "error", "retries"]

    def column(self, name):
        return [r.get(name) for r in self.rows]

    def to_dict(self, matrices=True):
        return {"axes": list(self.axes), "measures": list(self.measures),
                "rows": [dict(r) for r in self.rows]}

    def to_json(self, path=None):
        """The table as :func:`lmi_ptc.to_json` saves it (strict JSON, with its provenance;
        :func:`lmi_ptc.from_json` returns the table), written to ``path`` when given; returns the
        text."""
        text = to_json(self)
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
        _check_grid_size(math.prod(len(v) for v in values),
                         " x ".join(str(len(v)) for v in values))
        return keys, [dict(zip(keys, combo)) for combo in itertools.product(*values)]
    if hasattr(grid, "__len__"):
        _check_grid_size(len(grid), "a list")
    configs = [dict(c) for c in grid]
    keys = list(dict.fromkeys(k for c in configs for k in c))
    return keys, configs


def _named_networks(grid):
    """The grid with its ``network`` axis as plain, named values (:mod:`.networks`)."""
    if isinstance(grid, dict):
        return dict(grid, network=network_axis(grid["network"])) if "network" in grid else grid
    return [dict(c, network=network_value(c["network"])) if "network" in c else c
            for c in grid]


def _check_grid_size(count, shape):
    """Refuse a grid of more than ``SWEEP_MAX_ROWS`` configurations before building them."""
    if count > SWEEP_MAX_ROWS:
        raise ModelError(f"grid has {count:,} configurations ({shape}); a sweep holds at most "
                         f"SWEEP_MAX_ROWS = {SWEEP_MAX_ROWS:,}: split it into smaller sweeps")


def _check_measures(measures):
    """The measures as a tuple: at least one, each known, none twice."""
    measures = tuple(measures)
    if not measures:
        raise ModelError("measures is empty: name at least one of "
                         f"{list(MEASURES)}")
    unknown = [m for m in measures if m not in MEASURES]
    if unknown:
        raise ModelError(f"unknown measures {unknown}; known measures are {list(MEASURES)}")
    twice = sorted({m for m in measures if measures.count(m) > 1})
    if twice:
        raise ModelError(f"measures lists {twice} more than once; each is computed once a row")
    return measures


def _check_sweep(base_problem, grid, measures, robust_method=None):
    check_problem(base_problem, "base_problem")
    measures = _check_measures(measures)
    keys, configs = _configurations(_named_networks(grid))
    bad = set(keys) - set(AXES)
    if bad:
        raise ModelError(f"unknown sweep axes {sorted(bad)}; known axes are {list(AXES)}")
    check_network_axes(keys)   # before any row, not one error row per configuration
    if robust_method is not None:
        one_of(robust_method, "robust_method", ROBUST_METHODS)
        configs = [dict(c, robust_method=c.get("robust_method", robust_method)) for c in configs]
        keys = keys if "robust_method" in keys else keys + ["robust_method"]
    for config in configs:  # refused before any work, not one error row per configuration
        if "robust_method" in config:
            one_of(config["robust_method"], "robust_method", ROBUST_METHODS)
    return measures, keys, configs


def study_fingerprint(base_problem, grid, measures, *, robust_method=None):
    """A hash of what a sweep computes: its base problem, its configurations and its measures,
    and the toolbox version that computes them.

    Two sweeps with the same fingerprint compute the same rows, so a journal may be resumed only
    by a sweep of its own fingerprint. How the rows are computed (executor, workers, progress)
    and how they are shown (plots) are not part of it. ``robust_method`` as in :func:`sweep`.

    Returns
    -------
    str
        A SHA-256 hex digest.
    """
    measures, _, configs = _check_sweep(base_problem, grid, measures, robust_method)
    return fingerprint(base_problem, configs, measures)


# -- the sweep -------------------------------------------------------------------------------------

def sweep(base_problem, grid, measures=("c", "b", "allowable_frobenius", "allowable_spectral",
                                        "allowable_exact"), *, executor=None, progress=True,
          max_workers=None, journal=None, resume=False, robust_method=None):
    """Evaluate measures over a grid of configurations; no finished row is lost.

    Each configuration's problem is :func:`build_problem` of it. A configuration that rebuilds
    the network (an ``N``, ``topology``, ``seed``, ``pinned`` or ``edge_probability`` axis) and
    gives no ``delta_theta`` takes a *uniform* profile at the base's largest ``delta_theta_k``,
    whatever its N (the base's N included: a curve over N has one profile, not the base's own at
    one point), and the base's elementwise largest ``rho``; the ``delta_theta_used`` column holds
    the profile of each row.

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
    progress : bool or callable
        True (default): a tqdm progress bar when tqdm is installed (silent without it); False
        silent; a callable ``progress(done, total, message)`` is called as rows finish (``done``
        the rows finished so far, journaled rows of a resumed study included; ``total`` the
        rows of the study; the message the last row's index, as :meth:`SweepTable.summary`
        and the journal number rows, and ``done`` or ``error``) and once more at the end
        (``done == total`` unless interrupted).
    max_workers : int, optional
        Workers of the local pool (default: the number of CPUs).
    journal : str or path-like, optional
        A JSON-lines file (see :func:`read_journal`) to which every row is appended, fsynced, as
        it finishes. It must not exist, unless ``resume``.
    resume : bool
        Finish the sweep of ``journal``: only its missing (or lost) rows are computed. The journal
        must exist and be of this study (:func:`study_fingerprint`), its rows those of this
        study's configurations; ``resume=Path(journal).exists()`` starts or finishes it.
    robust_method : {"auto", "vertices", "s-procedure"}, optional
        The form of the direct robust LMI (measures ``direct_lmi``, ``direct_lmi_real``) for the
        configurations that do not set the ``robust_method`` axis; it then becomes an axis of
        every row. Default (None): the axis where set, ``"auto"`` elsewhere. ``"auto"`` is the
        S-procedure, the faster certified form (``lmi_ptc.studies.measures.robust_method_for``);
        ``"vertices"`` is exact for quadratic stability, but its 2^m LMIs (m uncertain
        followers, at most ``VERTEX_N_LIMIT``) take minutes from m = 8.

    Returns
    -------
    SweepTable
        Rows in the order of the configurations. Besides the axes and the measures, each row has
        ``failed`` (the Theorem 3 design's failed certificates, ``"; "``-joined: ``""`` when it
        is certified, None when no measure built it), ``delta_theta_used`` (the row's profile),
        ``time`` (seconds), ``error`` (None or ``"ErrorType: message"``) and ``retries`` (how
        often the row was rerun because its worker died). :meth:`SweepTable.summary` names the
        rows with errors and the rows not certified.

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
    progress = progress_option(progress)  # checked before the journal is created
    measures, keys, configs = _check_sweep(base_problem, grid, measures, robust_method)
    store, done = open_journal(journal, resume, fingerprint(base_problem, configs, measures),
                                keys, measures, configs)
    report = reporter(progress, len(configs), "sweep")
    collect = Collector(len(configs), done, store, report)
    todo = collect.missing(range(len(configs)))
    workers = max_workers or os.cpu_count() or 1
    try:
        with _sigterm_interrupts():
            _run_rows(base_problem, configs, measures, todo, collect, executor, workers)
        errors = sum(1 for row in collect.rows if row is not None and row.get("error"))
        report.finish(f"{len(configs)} rows, {errors} with errors")
    except KeyboardInterrupt:
        finished = collect.finished()
        raise SweepInterrupted(
            f"sweep interrupted: {len(finished)} of {len(configs)} rows finished",
            table=SweepTable(rows=finished, axes=tuple(keys), measures=measures),
            total=len(configs), journal=None if store is None else str(store.path)) from None
    finally:
        report.close()
        if store is not None:
            store.close()
    return SweepTable(rows=tuple(collect.rows), axes=tuple(keys), measures=measures)


def _run_rows(base_problem, configs, measures, todo, collect, executor, workers):
    """The rows ``todo`` on the executor of :func:`sweep`."""
    if not todo:
        return
    if executor == "serial":
        run_serial(base_problem, configs, measures, todo, collect)
    elif executor is None:
        run_local_pool(base_problem, configs, measures, todo, workers, collect)
    else:
        if hasattr(executor, "get_executor"):  # dask.distributed.Client
            executor = executor.get_executor()
        run_on_executor(executor, base_problem, configs, measures, todo, collect)


def _sigterm_interrupts():
    """SIGTERM (a scheduler's or `kill`'s stop) stops a sweep as Ctrl-C does: the journal is
    closed, the local pool's workers and temporary folder go, and the caller hears how to resume.
    Its default action ended the process at once, leaving a /tmp/lmi_ptc-sweep-* folder and a
    leaked semaphore."""
    def interrupt(signum, frame):
        raise KeyboardInterrupt("SIGTERM")
    return signal_handled(signal.SIGTERM, interrupt)
