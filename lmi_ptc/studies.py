"""Conservatism studies: sweeps over design choices, tables and plots.

A sweep evaluates *measures* (constants, allowable-sensitivity bounds,
direct-LMI and empirical limits, simulation errors, solver time) on every
configuration of a grid. Each row keeps its configuration, so a row can be
rerun alone with :func:`run_configuration`; a configuration that fails
becomes a row with an ``error`` entry holding the message, never a lost row.

Parallelism goes through any :class:`concurrent.futures.Executor`: a local
process pool by default (one BLAS thread per worker), or Dask
(``dask.distributed.Client`` is accepted as the executor; Dask is an
optional extra).
"""

from dataclasses import dataclass
import concurrent.futures as cf
import csv
import io
import itertools
import json
import math
import multiprocessing as mp
import os
import time
import warnings

import numpy as np

from .exceptions import ModelError
from .model import ConsensusProblem, Network

__all__ = [
    "MEASURES",
    "AXES",
    "SweepTable",
    "sweep",
    "run_configuration",
    "build_problem",
    "plot_sweep",
    "plot_allowable_vs_n",
    "EmpiricalLimit",
    "empirical_delta_theta_limit",
]

#: Axes that rebuild the network: ``N`` (followers), ``topology`` (path, ring,
#: star, complete or random), ``seed`` (random graphs), ``pinned`` (follower
#: indices). Problem fields: ``K``, ``G``, ``rho``, ``T``, ``delta_theta``,
#: ``delta_theta_scale`` (scales the base profile). Design options: ``c1``,
#: ``kappa_a``, ``margin``, ``objective``, ``method``.
NETWORK_AXES = ("N", "topology", "seed", "pinned", "edge_probability")
PROBLEM_AXES = ("K", "G", "rho", "T", "delta_theta", "delta_theta_scale")
DESIGN_AXES = ("c1", "kappa_a", "margin", "objective", "method")
AXES = NETWORK_AXES + PROBLEM_AXES + DESIGN_AXES

DEFAULT_DESIGN = {"c1": 0.9, "kappa_a": 0.001, "margin": 0.1, "objective": "allowable",
                  "method": "decomposed"}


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
        N = int(config.get("N", base.N))
        topology = config.get("topology", "path")
        pinned = tuple(config.get("pinned", (0,)))
        if topology == "random":
            adj = _random_connected(N, int(config.get("seed", 0)), float(config.get("edge_probability", 0.2)))
            p = np.zeros(N)
            p[list(pinned)] = 1.0
            net = Network(adj, p)
        elif topology in ("path", "ring", "star", "complete"):
            net = getattr(Network, topology)(N, pinned=pinned)
        else:
            raise ModelError(f"topology must be path, ring, star, complete or random; got {topology!r}")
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
        changes["delta_theta"] = profile * float(config["delta_theta_scale"])
    return base.replace(**changes) if changes else base


# -- measures -----------------------------------------------------------------

def _design(ctx):
    if "design" not in ctx:
        from .design import design_output_feedback
        opts = ctx["options"]
        t0 = time.perf_counter()
        ctx["design"] = design_output_feedback(ctx["problem"], c1=opts["c1"], kappa_a=opts["kappa_a"],
                                               margin=opts["margin"], objective=opts["objective"],
                                               method=opts["method"], strict=False)
        ctx["design_time"] = time.perf_counter() - t0
    return ctx["design"]


def _m_attr(name):
    def measure(ctx):
        return getattr(_design(ctx), name)
    measure.__name__ = name
    return measure


def _m_allowable_exact(ctx):
    d = _design(ctx)
    return float(d.delta_theta_scale_exact * d.problem.delta_theta.max())


def _m_solver_time(ctx):
    d = _design(ctx)
    return d.synthesis.solve_time if d.synthesis is not None else 0.0


def _m_design_time(ctx):
    _design(ctx)
    return ctx["design_time"]


#: Per-process cache of the measures that depend on the problem only (not on
#: the design options): a grid over c1 or the margin computes them once.
_PROBLEM_CACHE = {}


def _problem_key(problem):
    return json.dumps(problem.to_dict(), sort_keys=True)


def _cached(name, problem, compute):
    key = (name, _problem_key(problem))
    if key not in _PROBLEM_CACHE:
        _PROBLEM_CACHE[key] = compute()
    return _PROBLEM_CACHE[key]


def _m_direct_lmi(ctx):
    from .lmi import certified_delta_theta
    pb = ctx["problem"]
    return _cached("direct_lmi", pb, lambda: float(certified_delta_theta(pb).max_delta_theta))


def _m_constant_theta(ctx):
    from .lmi import constant_theta_limit
    pb = ctx["problem"]
    return _cached("constant_theta_limit", pb, lambda: float(constant_theta_limit(pb).max_delta_theta))


def _m_empirical(ctx):
    return float(empirical_delta_theta_limit(_design(ctx)).upper)


def _m_error_tf(ctx):
    """Tracking error at the end of the Theorem 3 run (paper sensitivity model, linear plant)."""
    from .simulation import IntegratorChain, SinusoidalSensitivity, simulate
    d = _design(ctx)
    pb = d.problem
    amplitudes = np.concatenate([[0.0], pb.delta_theta * np.where(np.arange(pb.N) % 2 == 0, 1.0, -1.0)])
    r = simulate(d, IntegratorChain(pb.n, pb.N), x0=_default_x0(pb), theta=SinusoidalSensitivity(amplitudes),
                 t_end=pb.T, lyapunov=False, n_points=101)
    return float(r.metrics["tracking_error_final"])


#: name -> function(context) -> value. The context holds the problem, the
#: design options and (computed once, on demand) the Theorem 3 design.
MEASURES = {
    "c": _m_attr("c"),
    "b": _m_attr("b"),
    "kappa_b": _m_attr("kappa_b"),
    "delta_Ac": _m_attr("delta_Ac"),
    "delta_A0": _m_attr("delta_A0"),
    "certified": _m_attr("certified"),
    "allowable_frobenius": _m_attr("delta_theta_bound"),
    "allowable_spectral": _m_attr("delta_theta_bound_spectral"),
    "allowable_exact": _m_allowable_exact,
    "direct_lmi": _m_direct_lmi,
    "constant_theta_limit": _m_constant_theta,
    "empirical_limit": _m_empirical,
    "error_tf": _m_error_tf,
    "solver_time": _m_solver_time,
    "design_time": _m_design_time,
}


def _plain(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    if isinstance(v, tuple):
        return list(v)
    return v


def run_configuration(base, config, measures):
    """Evaluate ``measures`` on one configuration; never raises for a failing configuration.

    Returns
    -------
    dict
        The configuration's axes, then one entry per measure, ``time`` (seconds)
        and ``error`` (None, or ``"ErrorType: message"``).
    """
    row = {k: _plain(v) for k, v in config.items()}
    t0 = time.perf_counter()
    # A re-solve of a cached parametrized SDP can differ from a fresh one at the solver's
    # accuracy (1e-9): start every row fresh so that it does not depend on what ran before
    # it in this process, and rows are identical on any executor.
    from .synthesis import clear_cache
    clear_cache()
    try:
        problem = build_problem(base, config)
        options = dict(DEFAULT_DESIGN)
        options.update({k: config[k] for k in DESIGN_AXES if k in config})
        ctx = {"problem": problem, "options": options}
        for name in measures:
            row[name] = _plain(MEASURES[name](ctx))
        row["error"] = None
    except Exception as exc:  # a failed configuration is a row, not a crash
        for name in measures:
            row.setdefault(name, None)
        row["error"] = f"{type(exc).__name__}: {exc}"
    row["time"] = time.perf_counter() - t0
    return row


def _run_chunk(base, configs, measures):
    return [run_configuration(base, cfg, measures) for cfg in configs]


# -- empirical limit -------------------------------------------------------------

def _default_x0(problem):
    """``x_k(0) = (k, ..., k)``, leader at the origin (the paper's choice)."""
    return np.repeat(np.arange(problem.N + 1, dtype=float)[:, None], problem.n, axis=1)


@dataclass(frozen=True)
class EmpiricalLimit:
    """Empirical sensitivity limit of a design under the adversarial sensitivity.

    Attributes
    ----------
    lower : float
        Largest ``max_k delta_theta_k`` tried at which the closed loop still converged.
    upper : float
        Smallest at which it did not (inf when none failed up to ``upper_start``):
        the true robustness limit of the design's protocol is at most this.
    criterion : str
    profile : (N,) ndarray
        Direction of the sensitivity box (``delta_theta = s * profile``, ``max profile = 1``).
    log : tuple of dict
        Every run: scale, converged, stop reason, final/initial tracking error.
    """

    lower: float
    upper: float
    criterion: str
    profile: np.ndarray
    log: tuple

    def to_dict(self):
        return {"lower": self.lower, "upper": self.upper, "criterion": self.criterion,
                "profile": self.profile.tolist(), "log": [dict(e) for e in self.log]}


def empirical_delta_theta_limit(design, *, plant=None, x0=None, profile=None, contraction=1e-3,
                                upper_start=0.95, rtol=0.02, max_runs=14):
    """Bisection on the sensitivity scale with the adversarial theta in closed-loop simulation.

    At each trial scale s the Theorem 3 protocol of ``design`` is simulated up to the
    prescribed time with :class:`lmi_ptc.simulation.AdversarialSensitivity` of half-widths
    ``s * profile`` (picking, at every instant, the theta that makes dV/dtau largest).
    A run *converges* when it reaches the prescribed time without diverging and its
    final tracking error is at most ``contraction`` times the initial one. A failing
    run is a counterexample, so ``upper`` brackets the design's true limit from above;
    ``lower`` is only empirical (one adversary, one initial state).

    Parameters
    ----------
    design : OutputFeedbackDesign
    plant : IntegratorChain, optional
        Default: the linear chains of integrators (no F).
    x0 : (N + 1, n) array_like, optional
        Default ``x_k(0) = (k, ..., k)``.
    profile : (N,) array_like, optional
        Direction of the box; default the design's delta_theta profile (ones if zero).
    contraction, upper_start, rtol, max_runs
        Convergence criterion, the first upper trial (< 1), the relative bracket
        width at which to stop, and the largest number of runs.

    Returns
    -------
    EmpiricalLimit
    """
    from .design import OutputFeedbackDesign
    from .simulation import AdversarialSensitivity, IntegratorChain, SimulationWarning, simulate
    if not isinstance(design, OutputFeedbackDesign):
        raise ModelError(f"design must be an OutputFeedbackDesign (Theorem 3 or 4); got {type(design).__name__}")
    pb = design.problem
    plant = plant if plant is not None else IntegratorChain(pb.n, pb.N)
    x0 = _default_x0(pb) if x0 is None else np.asarray(x0, dtype=float)
    prof = np.asarray(pb.delta_theta if profile is None else profile, dtype=float)
    if prof.shape != (pb.N,) or np.any(prof < 0) or not np.all(np.isfinite(prof)):
        raise ModelError(f"profile must have shape ({pb.N},) with entries >= 0; got {prof.tolist()}")
    prof = np.ones(pb.N) if prof.max() == 0 else prof / prof.max()
    if not (0 < upper_start < 1):
        raise ModelError(f"upper_start must lie in (0, 1); got {upper_start!r}")
    log = []

    def converges(s):
        with warnings.catch_warnings():
            # the trial boxes exceed the design's delta_theta on purpose
            warnings.simplefilter("ignore", SimulationWarning)
            res = simulate(design, plant, x0=x0, theta=AdversarialSensitivity(delta_theta=s * prof),
                           t_end=pb.T, enforce_bounds=False, lyapunov=False, n_points=201)
        e0, e1 = res.metrics["tracking_error_initial"], res.metrics["tracking_error_final"]
        ok = res.stop_reason in ("prescribed_time", "t_end") and np.isfinite(e1) and e1 <= contraction * e0
        log.append({"max_delta_theta": float(s), "converged": bool(ok), "stop_reason": res.stop_reason,
                    "error_ratio": float(e1 / e0) if e0 > 0 else float("nan")})
        return ok

    lo, hi = 0.0, upper_start
    if converges(hi):
        lo, hi = hi, float("inf")
    else:
        while hi - lo > rtol * hi and len(log) < max_runs:
            mid = 0.5 * (lo + hi)
            if converges(mid):
                lo = mid
            else:
                hi = mid
    criterion = (f"adversarial theta, Theorem 3 protocol to the prescribed time; converged when the final "
                 f"tracking error is at most {contraction:g} times the initial one")
    return EmpiricalLimit(lower=float(lo), upper=float(hi), criterion=criterion, profile=prof, log=tuple(log))


# -- the table ----------------------------------------------------------------

@dataclass(frozen=True)
class SweepTable:
    """Rows of a sweep: iterate it for the rows (dicts)."""

    rows: tuple
    axes: tuple
    measures: tuple

    def __iter__(self):
        return iter(self.rows)

    def __len__(self):
        return len(self.rows)

    @property
    def columns(self):
        return list(self.axes) + list(self.measures) + ["time", "error"]

    def column(self, name):
        return [r.get(name) for r in self.rows]

    def to_dict(self):
        return {"axes": list(self.axes), "measures": list(self.measures), "rows": [dict(r) for r in self.rows]}

    def to_json(self, path=None):
        text = json.dumps(self.to_dict(), indent=2, default=str)
        if path is not None:
            with open(path, "w") as fh:
                fh.write(text)
        return text

    def to_csv(self, path=None):
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=self.columns, extrasaction="ignore")
        writer.writeheader()
        for r in self.rows:
            writer.writerow({k: json.dumps(v) if isinstance(v, (list, dict)) else v for k, v in r.items()})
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
        values = [list(v) if isinstance(v, (list, tuple, np.ndarray)) else [v] for v in grid.values()]
        return keys, [dict(zip(keys, combo)) for combo in itertools.product(*values)]
    configs = [dict(c) for c in grid]
    keys = list(dict.fromkeys(k for c in configs for k in c))
    return keys, configs


def _single_thread_env():
    return {k: "1" for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                             "RAYON_NUM_THREADS")}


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
        Names from :data:`MEASURES`.
    executor : concurrent.futures.Executor, dask.distributed.Client, "serial" or None
        None: a local process pool (spawned workers, one BLAS thread each).
        "serial": in this process.
    progress : bool
        A tqdm progress bar when tqdm is installed.

    Returns
    -------
    SweepTable
        Rows in the order of the configurations.
    """
    if not isinstance(base_problem, ConsensusProblem):
        raise ModelError(f"base_problem must be a ConsensusProblem; got {type(base_problem).__name__}")
    measures = tuple(measures)
    unknown = [m for m in measures if m not in MEASURES]
    if unknown:
        raise ModelError(f"unknown measures {unknown}; known measures are {list(MEASURES)}")
    keys, configs = _configurations(grid)
    bad = set(keys) - set(AXES)
    if bad:
        raise ModelError(f"unknown sweep axes {sorted(bad)}; known axes are {list(AXES)}")
    bar = _progress(len(configs)) if progress else None
    rows = [None] * len(configs)
    if executor == "serial":
        for i, cfg in enumerate(configs):
            rows[i] = run_configuration(base_problem, cfg, measures)
            if bar:
                bar.update(1)
    else:
        own = executor is None
        if own:
            saved = {k: os.environ.get(k) for k in _single_thread_env()}
            os.environ.update(_single_thread_env())
            executor = cf.ProcessPoolExecutor(max_workers=max_workers or os.cpu_count(),
                                              mp_context=mp.get_context("spawn"))
        elif hasattr(executor, "get_executor"):  # dask.distributed.Client
            executor = executor.get_executor()
        try:
            workers = max_workers or os.cpu_count() or 1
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
        finally:
            if own:
                executor.shutdown()
                for k, v in saved.items():
                    if v is None:
                        os.environ.pop(k, None)
                    else:
                        os.environ[k] = v
    if bar:
        bar.close()
    return SweepTable(rows=tuple(rows), axes=tuple(keys), measures=measures)


def _progress(total):
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm(total=total, desc="sweep", leave=False)


# -- plots ----------------------------------------------------------------------

def plot_sweep(table, x, y, hue=None, ax=None):
    """Line plot of measure ``y`` against axis ``x``, one line per value of ``hue``.

    Rows with an error or a non-finite value are left out. Returns the Figure.
    """
    from matplotlib.figure import Figure
    if ax is None:
        fig = Figure(figsize=(6, 4))
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    groups = {}
    for r in table:
        if r.get("error") or r.get(y) is None or not np.isfinite(float(r[y])):
            continue
        groups.setdefault(r.get(hue) if hue else None, []).append((r[x], float(r[y])))
    for key, pts in groups.items():
        pts.sort(key=lambda p: p[0])
        ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o",
                label=f"{hue} = {key}" if hue else None)
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    if hue:
        ax.legend()
    ax.grid(True, alpha=0.3)
    return fig


def plot_allowable_vs_n(table, bounds=("allowable_frobenius", "allowable_spectral", "allowable_exact",
                                       "direct_lmi", "constant_theta_limit")):
    """The allowable sensitivity bound against N, one line per bound (log scale).

    The paper remarks that ``1/|Pc Ag|`` shrinks as N grows; this shows by
    how much for each bound. Returns the Figure.
    """
    from matplotlib.figure import Figure
    fig = Figure(figsize=(6.5, 4.5))
    ax = fig.add_subplot()
    for name in bounds:
        pts = sorted((r["N"], float(r[name])) for r in table
                     if not r.get("error") and r.get(name) is not None and np.isfinite(float(r[name])))
        if pts:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", label=name)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("N (followers)")
    ax.set_ylabel("max delta_theta allowed")
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    return fig
