"""The empirical sensitivity limit of a design: bisection with the adversarial theta in
closed-loop simulation."""

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
import warnings

import numpy as np

from .._results import Result
from .._progress import reporter
from .._validation import (fraction, one_of, positive_int, progress_option, real_array,
                           relative_tolerance)
from ..exceptions import ModelError
from ..tolerances import EMPIRICAL_CONTRACTION

__all__ = ["EmpiricalLimit", "empirical_delta_theta_limit", "default_x0"]


def default_x0(problem):
    """``x_k(0) = (k, ..., k)``, leader at the origin (the paper's choice)."""
    return np.repeat(np.arange(problem.N + 1, dtype=float)[:, None], problem.n, axis=1)


@dataclass(frozen=True, repr=False)
class EmpiricalLimit(Result):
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
    model : str
        The model of the design's certificates, hence of the V the adversary plays against
        (``"paper"``: (35); ``"real"``: the real-loop V). The runs are always the real loop.
    """

    lower: float
    upper: float
    criterion: str
    profile: np.ndarray
    log: tuple
    model: str = "paper"

    _repr_fields = ("lower", "upper", "model")


def _bisect(trial, upper_start, rtol, max_runs, record, pool=None):
    """``(lo, hi)``: converged at lo, not at hi (inf when upper_start converges).

    ``trial(s)`` runs one scale and returns its log entry (``"converged"`` says the verdict);
    ``record(entry)`` is called with each run of the bisection, in order. With a thread
    ``pool``, each step also starts the run that the next step needs if this one converges
    (the first step: if upper_start does not); a run that is not needed is dropped, unrecorded,
    so the steps, their log and the result are those of the bisection without a pool.
    """
    started = {}

    def start(s):
        if s not in started:
            started[s] = pool.submit(trial, s)

    def converges(s):
        future = started.pop(s, None)
        entry = future.result() if future is not None else trial(s)
        record(entry)
        return entry["converged"]

    lo, hi = 0.0, upper_start
    if pool is not None and max_runs > 1:
        start(hi)
        start(0.5 * hi)
    if converges(hi):
        return hi, float("inf")
    runs = 1
    while hi - lo > rtol * hi and runs < max_runs:
        mid = 0.5 * (lo + hi)
        if pool is not None and hi - mid > rtol * hi and runs + 1 < max_runs:
            start(mid)
            start(0.5 * (mid + hi))
        if converges(mid):
            lo = mid
        else:
            hi = mid
        runs += 1
    for future in started.values():     # runs not needed: dropped if not begun
        future.cancel()
    return lo, hi


def _runs_method(design, plant, x0, method):
    """The runs' integrator: for ``method="auto"``, "dopri" where it covers the loop (probed by
    a run to T * 1e-6: dopri refuses a loop it does not cover before integrating), else
    simulate's "auto"; any other method as it is."""
    from ..simulation import AdversarialSensitivity, SimulationWarning, simulate
    from ..simulation.dopri import DopriUnsupported
    if method != "auto":
        return method
    try:
        with warnings.catch_warnings():     # of a run that is not one of the limit's
            warnings.simplefilter("ignore", SimulationWarning)
            simulate(design, plant, x0=x0, theta=AdversarialSensitivity(delta_theta=0.0),
                     t_end=design.problem.T * 1e-6, lyapunov=False, n_points=2, method="dopri")
    except DopriUnsupported:
        return "auto"
    return "dopri"


def empirical_delta_theta_limit(design, *, plant=None, x0=None, profile=None,
                                contraction=EMPIRICAL_CONTRACTION, upper_start=0.95, rtol=0.02,
                                max_runs=14, method="auto", workers=1, progress=None):
    """Bisection on the sensitivity scale with the adversarial theta in closed-loop simulation.

    At each trial scale s the Theorem 3 protocol of ``design`` is simulated up to the
    prescribed time with :class:`lmi_ptc.simulation.AdversarialSensitivity` of half-widths
    ``s * profile`` (picking, at every instant, the theta that makes the design's own
    dV/dtau largest: (35) for a design of the paper's model, the real-loop ``V = xi' P xi`` for
    a design of :func:`lmi_ptc.design_real_loop`).
    A run *converges* when it reaches the prescribed time without diverging and its
    final tracking error is at most ``contraction`` times the initial one. A failing
    run is a counterexample, so ``upper`` brackets the design's true limit from above;
    ``lower`` is only empirical (one adversary, one initial state).

    Parameters
    ----------
    design : OutputFeedbackDesign or lmi_ptc.robust.RobustDesign
    plant : IntegratorChain, optional
        Default: the linear chains of integrators (no F).
    x0 : (N + 1, n) array_like, optional
        Default ``x_k(0) = (k, ..., k)``.
    profile : (N,) array_like, optional
        Direction of the box; default the design's delta_theta profile (ones if zero).
    contraction, upper_start, rtol, max_runs
        Convergence criterion, the first upper trial (< 1), the relative bracket
        width at which to stop, and the largest number of runs.
    method : str
        The runs' integrator (``simulate(method=...)``). "auto" (default): ``"dopri"``, the
        explicit Dormand-Prince pair compiled with the right-hand side by numba
        (:mod:`lmi_ptc.simulation.dopri`), where it covers the loop (numba installed, no plant
        F, at most COMPILED_RHS_MAX states), else simulate's "auto" (LSODA). On the 20 reference
        rows of benchmarks/bench_empirical.py the two give the same verdict at every step; each
        step of ``log`` names the integrator it ran with.
    workers : int
        Runs at a time (threads), 1 (default) or more. With 2, each step of the bisection also
        starts, beside the run it needs, the run that the next step needs if this one
        converges; a run not needed is dropped, so the runs, ``log`` and the result are those
        of one worker, only sooner (the N = 8 rows of benchmarks/bench_empirical.py: 1.2 to
        1.3 times). Only dopri's runs, compiled without the GIL, run side by side: with any
        other integrator the runs go one at a time. A study, which already runs its rows in
        parallel, keeps 1.
    progress : None, bool or callable
        Progress of the runs (the library never prints): None or False (default) silent; True
        a tqdm bar when tqdm is installed (silent without it); a callable
        ``progress(done, total, message)`` is called after each simulation (``total =
        max_runs``, the message the trial max delta_theta and whether the loop converged) and
        once more with ``done == total`` at the end.

    Returns
    -------
    EmpiricalLimit
    """
    from ..design import OutputFeedbackDesign
    from ..robust import RobustDesign
    from ..simulation import AdversarialSensitivity, IntegratorChain, SimulationWarning, simulate
    from ..simulation.integrators import METHODS
    if not isinstance(design, (OutputFeedbackDesign, RobustDesign)):
        raise ModelError("design must be an OutputFeedbackDesign (Theorem 3 or 4) or a real-loop "
                         f"design of lmi_ptc.robust; got {type(design).__name__}")
    pb = design.problem
    plant = plant if plant is not None else IntegratorChain(pb.n, pb.N)
    x0 = default_x0(pb) if x0 is None else x0  # checked by simulate
    prof = real_array(pb.delta_theta if profile is None else profile, "profile")
    if prof.shape != (pb.N,) or np.any(prof < 0) or not np.all(np.isfinite(prof)):
        raise ModelError(f"profile must have shape ({pb.N},) with entries >= 0; "
                         f"got {prof.tolist()}")
    prof = np.ones(pb.N) if prof.max() == 0 else prof / prof.max()
    upper_start = fraction(upper_start, "upper_start")
    contraction = fraction(contraction, "contraction")
    rtol = relative_tolerance(rtol, "rtol")
    max_runs = positive_int(max_runs, "max_runs")
    workers = positive_int(workers, "workers")
    method = one_of(method, "method", METHODS)
    progress = progress_option(progress)
    log = []

    runs_method = _runs_method(design, plant, x0, method)

    def trial(s):
        res = simulate(design, plant, x0=x0, theta=AdversarialSensitivity(delta_theta=s * prof),
                       t_end=pb.T, enforce_bounds=False, lyapunov=False, n_points=201,
                       method=runs_method)
        e0, e1 = res.metrics["tracking_error_initial"], res.metrics["tracking_error_final"]
        ok = (res.stop_reason in ("prescribed_time", "t_end") and np.isfinite(e1)
              and e1 <= contraction * e0)
        return {"max_delta_theta": float(s), "converged": bool(ok),
                "stop_reason": res.stop_reason,
                "error_ratio": float(e1 / e0) if e0 > 0 else float("nan"),
                "method": res.info["method"]}

    def record(entry):
        log.append(entry)
        report.step(f"max delta_theta {entry['max_delta_theta']:.6g}: "
                    + ("converged" if entry["converged"] else "did not converge"))

    # the trial boxes exceed the design's delta_theta on purpose (the filter is set here, in
    # this thread, since warnings.catch_warnings is not thread-safe, and the pool, closed
    # first, waits for a guess still running before the filter goes); dopri's compiled runs
    # leave the GIL, the others run one at a time
    with reporter(progress, max_runs, "empirical limit") as report, \
            warnings.catch_warnings(), ThreadPoolExecutor(workers) as pool:
        warnings.simplefilter("ignore", SimulationWarning)
        side_by_side = workers > 1 and runs_method == "dopri"
        lo, hi = _bisect(trial, upper_start, rtol, max_runs, record,
                         pool if side_by_side else None)
        report.finish(f"converged up to max delta_theta {lo:.6g}")
    criterion = (f"adversarial theta against the design's V ({design.model} model), the design's "
                 "protocol to the prescribed time; converged when the final tracking error is at "
                 f"most {contraction:g} times the initial one")
    return EmpiricalLimit(lower=float(lo), upper=float(hi), criterion=criterion, profile=prof,
                          log=tuple(log), model=design.model)


