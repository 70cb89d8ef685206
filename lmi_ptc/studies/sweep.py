"""Sweeps: measures evaluated over a grid of configurations, on any executor.

Each row keeps its configuration, so a row can be rerun alone with
:func:`run_configuration`; a configuration that fails becomes a row with an
``error`` entry holding the message, never a lost row. Parallelism goes through
any :class:`concurrent.futures.Executor`: a local process pool by default (one
BLAS thread per worker), or Dask (``dask.distributed.Client`` is accepted as the
executor; Dask is an optional extra).
"""

from dataclasses import dataclass
import concurrent.futures as cf
import contextlib
import csv
import io
import itertools
import json
import math
import multiprocessing as mp
import os
import time

import numpy as np

from .._results import Result, format_table, format_value, to_json, to_plain
from .._validation import (check_problem, dense_memory, follower_indices, nonnegative_real,
                           positive_int, real_number)
from ..exceptions import ModelError
from ..model import Network
from .measures import DEFAULT_DESIGN, MEASURES

__all__ = ["AXES", "NETWORK_AXES", "PROBLEM_AXES", "DESIGN_AXES", "SweepTable", "sweep",
           "run_configuration", "build_problem"]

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


def _run_chunk(base, configs, measures):
    return [run_configuration(base, cfg, measures) for cfg in configs]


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
        return list(self.axes) + list(self.measures) + ["time", "error"]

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


def _run_on_executor(executor, base_problem, configs, measures, workers, bar):
    """Rows of ``configs`` computed in chunks on ``executor``; a chunk whose worker died still
    leaves its rows, with the error."""
    rows = [None] * len(configs)
    size = max(1, len(configs) // (4 * workers))
    chunks = [list(range(i, min(i + size, len(configs)))) for i in range(0, len(configs), size)]
    futures = {executor.submit(_run_chunk, base_problem, [configs[i] for i in idx], measures): idx
               for idx in chunks}
    for fut in cf.as_completed(futures):
        idx = futures[fut]
        try:
            results = fut.result()
        except Exception as exc:  # a worker that died still leaves its rows
            results = [dict(configs[i], **{m: None for m in measures},
                            error=f"{type(exc).__name__}: {exc}", time=math.nan) for i in idx]
        for i, row in zip(idx, results):
            rows[i] = row
        if bar:
            bar.update(len(idx))
    return rows


def sweep(base_problem, grid, measures=("c", "b", "allowable_frobenius", "allowable_spectral",
                                        "allowable_exact"), *, executor=None, progress=True,
          max_workers=None):
    """Evaluate measures over a grid of configurations.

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
        None: a local process pool (spawned workers, one BLAS thread each).
        "serial": in this process.
    progress : bool
        A tqdm progress bar when tqdm is installed.
    max_workers : int, optional
        Workers of the local pool (default: the number of CPUs).

    Returns
    -------
    SweepTable
        Rows in the order of the configurations.
    """
    measures, keys, configs = _check_sweep(base_problem, grid, measures)
    bar = _progress(len(configs)) if progress else None
    workers = max_workers or os.cpu_count() or 1
    try:
        if executor == "serial":
            rows = []
            for cfg in configs:
                rows.append(run_configuration(base_problem, cfg, measures))
                if bar:
                    bar.update(1)
        elif executor is None:
            with _single_thread_blas(), cf.ProcessPoolExecutor(
                    max_workers=max_workers or os.cpu_count(),
                    mp_context=mp.get_context("spawn")) as pool:
                rows = _run_on_executor(pool, base_problem, configs, measures, workers, bar)
        else:
            if hasattr(executor, "get_executor"):  # dask.distributed.Client
                executor = executor.get_executor()
            rows = _run_on_executor(executor, base_problem, configs, measures, workers, bar)
    finally:
        if bar:
            bar.close()
    return SweepTable(rows=tuple(rows), axes=tuple(keys), measures=measures)


def _progress(total):
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm(total=total, desc="sweep", leave=False)
