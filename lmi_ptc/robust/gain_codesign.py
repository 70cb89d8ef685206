"""Gain co-design: K and G chosen for the real loop's largest certified box or least certified b
(docs/conventions.md §10).

The certified real-loop box and least b of the eigenbasis method (docs/conventions.md §9) are
functions of the gains K and G that are neither convex nor smooth (a bisection over SDPs per
value), but cheap: a few small SDPs per eigenvalue of Lbar. The co-design therefore searches the
2n gain entries directly, every evaluated point certified:

1. **global start**: the problem's own gains and a Latin hypercube of ``n_samples`` points in
   log coordinates, each entry in ``[bound 10^-CODESIGN_DECADES, bound]`` (every entry must be
   positive for ``A - mu B K`` and ``A - G' C`` to be Hurwitz with the chain of integrators and
   its first state measured); pairs that are not Hurwitz are discarded before any SDP;
2. **local polish**: Nelder-Mead in the same log coordinates, from the best points first, until
   the evaluation budget or the time limit is spent.

Each evaluation is :func:`lmi_ptc.robust.certified_delta_theta` (``"max_delta_theta"``, b free:
quadratic stability) or :func:`lmi_ptc.robust.min_b_gevp` (``"min_b"``, at the problem's box and
kappa_a) of the real loop with ``method="eigenbasis"``, at the relative width ``CODESIGN_RTOL``;
the result's gains are certified again at the searches' defaults, and the design
:func:`lmi_ptc.robust.design_real_loop` is built on them.

References
----------
Paper (33), (dV-final); docs/conventions.md §9, §10; J. A. Nelder, R. Mead, "A simplex method
for function minimization", *The Computer Journal* 7 (1965) 308-313.
"""

from dataclasses import dataclass
import time

import numpy as np

from .._progress import reporter
from .._results import Result, format_value
from .._validation import (check_problem, integer, one_of, optional_time_limit, positive_int,
                           positive_real, real_array)
from ..exceptions import ModelError, NotHurwitzError
from ..tolerances import (B_MAX, B_RTOL, CODESIGN_DECADES, CODESIGN_MAX_EVALUATIONS,
                          CODESIGN_RTOL, CODESIGN_SAMPLES, CODESIGN_XATOL, SCALE_RTOL)
from .common import DEFAULT_KAPPA_A, check_spectrum

__all__ = ["OBJECTIVES", "CodesignResult", "codesign"]

#: What the co-design optimizes: the real loop's largest certified uniform box with b free
#: (b -> infinity), or its least certified b at the problem's box and kappa_a.
OBJECTIVES = ("max_delta_theta", "min_b")


@dataclass(frozen=True, repr=False)
class CodesignResult(Result):
    """Gains K and G co-designed for the real loop, with their certificate and design.

    Attributes
    ----------
    problem : ConsensusProblem
        The problem as given (its gains are the search's starting point).
    codesigned : ConsensusProblem
        The same problem with the co-designed gains: every other function of the toolbox runs
        on it.
    objective : str
        ``"max_delta_theta"`` or ``"min_b"``.
    model : str
        The error system certified: ``"real"``, the closed loop that runs.
    K, G : (1, n) ndarray
        The co-designed gains (as ``codesigned.K`` and ``codesigned.G``).
    value, start_value : float
        The objective certified at the searches' default widths for the co-designed gains and
        for the problem's own: the certified uniform box, or the least certified b (NaN when
        none is certified).
    residual, start_residual : float
        The residual of the matrix inequality behind each value, rechecked by eigenvalues on
        the returned certificate (< 0: it holds strictly).
    certificate, start_certificate : CertifiedSensitivity or RobustDesign
        The certified results behind ``value`` and ``start_value``.
    design : RobustPracticalDesign or None
        :func:`lmi_ptc.robust.design_real_loop` on ``codesigned`` at the problem's box; None
        when that box is not certified for the co-designed gains (``design_note`` says why).
    design_note : str
    gain_bound : (2n,) ndarray
        The bound on each entry's magnitude, K's entries first.
    b_max : float
    evaluated_gains : (k, 2n) ndarray
        Every point evaluated, in order (K's entries, then G's).
    evaluated_values : (k,) ndarray
        The objective certified at each (at ``CODESIGN_RTOL``); NaN where none is certified and
        where the gains are not Hurwitz.
    phases : tuple of str
        ``"start"``, ``"sample"`` or ``"polish"``, per evaluation.
    n_sdps : int
        The SDPs of every evaluation, the final certifications and the design.
    wall_time : float
    success : bool
        A certified value for the co-designed gains.
    message : str
    """

    problem: object
    codesigned: object
    objective: str
    model: str
    K: np.ndarray
    G: np.ndarray
    value: float
    start_value: float
    residual: float
    start_residual: float
    certificate: object
    start_certificate: object
    design: object
    design_note: str
    gain_bound: np.ndarray
    b_max: float
    evaluated_gains: np.ndarray
    evaluated_values: np.ndarray
    phases: tuple
    n_sdps: int
    wall_time: float
    success: bool
    message: str

    _repr_fields = ("objective", "value", "start_value", "n_evaluations", "model")

    @property
    def n_evaluations(self):
        return int(self.evaluated_values.size)

    def summary(self):
        what = _WHAT[self.objective]
        lines = [
            f"Gain co-design of the real loop ({what}; eigenbasis method): "
            f"{'certified' if self.success else 'NOT certified'}",
            f"  start   K = {_gains(self.problem.K)}, G = {_gains(self.problem.G)}: "
            f"{format_value(self.start_value)} (residual {format_value(self.start_residual)})",
            f"  result  K = {_gains(self.K)}, G = {_gains(self.G)}: "
            f"{format_value(self.value)} (residual {format_value(self.residual)})",
            f"  entries bounded by {_gains(self.gain_bound)}; {self.n_evaluations} certified "
            f"evaluations, {self.n_sdps} SDPs, {self.wall_time:.1f} s",
        ]
        if self.design is not None:
            lines.append(f"  design at the problem's box: b = {format_value(self.design.b)}, "
                         f"kappa_b = {format_value(self.design.kappa_b)}, "
                         f"{'certified' if self.design.certified else 'NOT certified'}")
        elif self.design_note:
            lines.append(f"  no design: {self.design_note}")
        lines.append(f"  {self.message}")
        return "\n".join(lines)

    def plot(self, ax=None):
        """The certified objective of every evaluation against its index (by phase), and the
        best so far.

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib.pyplot as plt
        if ax is None:
            fig, ax = plt.subplots(figsize=(6.4, 3.6))
        else:
            fig = ax.figure
        k = np.arange(1, self.n_evaluations + 1)
        phases = np.array(self.phases)
        for phase, marker in (("start", "s"), ("sample", "o"), ("polish", ".")):
            on = phases == phase
            if on.any():
                ax.plot(k[on], self.evaluated_values[on], marker, ls="none", label=phase)
        best = _best_so_far(self.evaluated_values, self.objective)
        ax.plot(k, best, "-", color="k", lw=1, label="best so far")
        ax.set_xlabel("certified evaluation")
        ax.set_ylabel(_WHAT[self.objective])
        if self.objective == "min_b":
            ax.set_yscale("log")
        ax.set_title("gain co-design of the real loop (every point certified)",
                     fontsize="medium")
        ax.legend(loc="best", fontsize="small")
        return fig


_WHAT = {"max_delta_theta": "certified uniform box delta_theta, b free",
         "min_b": "least certified b at the problem's box"}


def _gains(values):
    return "(" + ", ".join(format_value(float(v)) for v in np.ravel(values)) + ")"


def _best_so_far(values, objective):
    sign = -1.0 if objective == "max_delta_theta" else 1.0
    loss = np.where(np.isfinite(values), sign * values, np.inf)
    best = np.minimum.accumulate(loss)
    return np.where(np.isfinite(best), sign * best, np.nan)


# -- one certified evaluation ------------------------------------------------------------------

class _Evaluator:
    """The certified objective of gains given in log10 coordinates, cached, with the history of
    the search; ``loss`` is what Nelder-Mead minimizes (``-delta`` or ``b``; +inf where nothing
    is certified or the gains are not Hurwitz)."""

    def __init__(self, problem, objective, kappa_a, b_max, spectrum, budget, deadline, report):
        self.problem, self.objective, self.kappa_a = problem, objective, kappa_a
        self.b_max, self.spectrum, self.report = b_max, spectrum, report
        self.budget, self.deadline = budget, deadline
        self.cache, self.gains, self.values, self.phases = {}, [], [], []
        self.phase, self.n_sdps = "start", 0

    def exhausted(self):
        return (len(self.values) >= self.budget
                or (self.deadline is not None and time.perf_counter() > self.deadline))

    def loss(self, x):
        key = tuple(np.round(np.asarray(x, dtype=float), 9))
        if key not in self.cache:
            if self.exhausted():
                raise _Spent
            gains = 10.0 ** np.asarray(key)
            value = self.certify(gains, CODESIGN_RTOL)[0]
            self.gains.append(gains)
            self.values.append(value)
            self.phases.append(self.phase)
            self.report.step(f"{self.phase} {len(self.values)}: {format_value(value)}")
            self.cache[key] = _loss(value, self.objective)
        return self.cache[key]

    def loss_of(self, x):
        """The cached loss of a point already evaluated (+inf for one the budget cut off)."""
        return self.cache.get(tuple(np.round(np.asarray(x, dtype=float), 9)), np.inf)

    def certify(self, gains, rtol):
        """``(value, residual, certificate, problem)`` of the gains (NaN value, None certificate
        and problem when they are not Hurwitz)."""
        candidate = with_gains(self.problem, gains)
        if candidate is None:
            return float("nan"), float("nan"), None, None
        value, residual, cert, n = certified_objective(
            candidate, self.objective, self.kappa_a, self.b_max, self.spectrum, rtol)
        self.n_sdps += n
        return value, residual, cert, candidate


class _Spent(Exception):
    """The evaluation budget or the time limit is spent."""


def _loss(value, objective):
    if not np.isfinite(value) or (objective == "max_delta_theta" and value <= 0):
        return np.inf
    return -value if objective == "max_delta_theta" else value


def with_gains(problem, gains):
    """The problem with gains ``(K entries, G entries)``, or None when they are not Hurwitz."""
    n = problem.n
    try:
        return problem.replace(K=np.asarray(gains[:n], dtype=float),
                               G=np.asarray(gains[n:], dtype=float))
    except NotHurwitzError:
        return None


def certified_objective(problem, objective, kappa_a, b_max, spectrum, rtol):
    """``(value, residual, certificate, SDPs)`` of the real loop of ``problem`` by the eigenbasis
    method: the certified uniform box (b free) or the least certified b at the problem's box
    (NaN when none)."""
    from .gevp import min_b_gevp
    from .sensitivity import certified_delta_theta
    from .spectral import stability_residual
    if objective == "max_delta_theta":
        r = certified_delta_theta(problem, method="eigenbasis", profile="uniform", model="real",
                                  design=False, rtol=rtol, spectrum=spectrum)
        if r.Pc_stability is None:
            return 0.0, float("nan"), r, len(r.statuses)
        residual = stability_residual(problem, "real", r.scale, r.Pc_stability)
        return float(r.max_delta_theta), float(residual), r, len(r.statuses)
    d = min_b_gevp(problem, kappa_a=kappa_a, method="eigenbasis", model="real", b_rtol=rtol,
                   b_max=b_max, strict=False, spectrum=spectrum)
    residual = float(d.certificates.get("robust_decay", float("nan")))
    return (float(d.b) if d.certified else float("nan")), residual, d, len(d.solves)


# -- the search ----------------------------------------------------------------------------------

def _log_box(bound):
    hi = np.log10(bound)
    return hi - CODESIGN_DECADES, hi


def _starts(problem, bound, n_samples, seed):
    """The problem's gains (when within the bound) and a Latin hypercube in log coordinates,
    the pairs that are not Hurwitz left out: ``(start or None, samples)``."""
    from scipy.stats import qmc
    lo, hi = _log_box(bound)
    own = np.concatenate([problem.K.ravel(), problem.G.ravel()])
    start = np.log10(own) if np.all(own > 0) and np.all(own <= bound) else None
    unit = qmc.LatinHypercube(d=bound.size, seed=seed).random(n_samples) if n_samples else \
        np.empty((0, bound.size))
    samples = [x for x in lo + unit * (hi - lo) if with_gains(problem, 10.0 ** x) is not None]
    return start, samples


def _initial_simplex(x0, lo, hi):
    """Steps of a factor 2 along each coordinate, turned inward at the bounds."""
    step = np.log10(2.0)
    simplex = [x0]
    for i in range(x0.size):
        x = x0.copy()
        x[i] = x[i] + step if x[i] + step <= hi[i] else x[i] - step
        simplex.append(np.clip(x, lo, hi))
    return np.array(simplex)


def _polish(evaluator, x0, lo, hi):
    from scipy.optimize import minimize
    evaluator.phase = "polish"
    try:
        minimize(evaluator.loss, x0, method="Nelder-Mead", bounds=list(zip(lo, hi)),
                 options={"initial_simplex": _initial_simplex(x0, lo, hi),
                          "xatol": CODESIGN_XATOL, "fatol": 0.0,
                          "maxfev": evaluator.budget})
    except _Spent:
        pass


def _search(evaluator, start, samples, bound):
    """Global start, then Nelder-Mead from the best points first while the budget lasts."""
    lo, hi = _log_box(bound)
    points = []
    try:
        if start is not None:
            evaluator.loss(start)
            points.append(start)
        evaluator.phase = "sample"
        for x in samples:
            evaluator.loss(x)
            points.append(x)
    except _Spent:
        pass
    order = sorted(range(len(points)), key=lambda i: evaluator.loss_of(points[i]))
    for i in order:
        if evaluator.exhausted():
            break
        if np.isfinite(evaluator.loss_of(points[i])):
            _polish(evaluator, points[i], lo * np.ones_like(bound), hi * np.ones_like(bound))


def _best(evaluator):
    losses = np.array([_loss(v, evaluator.objective) for v in evaluator.values])
    return None if losses.size == 0 or not np.isfinite(losses.min()) else \
        evaluator.gains[int(np.argmin(losses))]


# -- the driver ----------------------------------------------------------------------------------

def _check_bound(gain_bound, n):
    bound = real_array(gain_bound, "gain_bound").ravel()
    if bound.size == 1:
        bound = np.full(2 * n, bound[0])
    if bound.size != 2 * n:
        raise ModelError(f"gain_bound must be one number or 2n = {2 * n} numbers (K's entries, "
                         f"then G's); got {bound.size}")
    if not np.all(np.isfinite(bound)) or np.any(bound <= 0):
        raise ModelError(f"gain_bound must be finite and positive; got {bound.tolist()}")
    return bound


def _design(codesigned, objective, value, kappa_a, b_max, spectrum):
    """The real-loop design of the co-designed gains at the problem's box, or None and why."""
    from .real_loop import design_real_loop
    box = float(codesigned.delta_theta.max())
    if objective == "max_delta_theta" and not box < value:
        return None, (f"the problem's box {box:g} is not below the certified box "
                      f"{format_value(value)}")
    design = design_real_loop(codesigned, kappa_a=kappa_a, method="eigenbasis", b_max=b_max,
                              strict=False, spectrum=spectrum)
    return design, ""


def codesign(problem, *, objective="max_delta_theta", gain_bound=50.0, kappa_a=DEFAULT_KAPPA_A,
             b_max=B_MAX, max_evaluations=CODESIGN_MAX_EVALUATIONS, n_samples=CODESIGN_SAMPLES,
             seed=0, time_limit=None, spectrum="auto", progress=None):
    """Co-design the gains K and G for the real loop's largest certified box or least certified
    b (docs/conventions.md §10).

    Every evaluated point is certified by the eigenbasis method for the closed loop that runs
    (``model="real"``): :func:`lmi_ptc.robust.certified_delta_theta` (uniform profile, b free)
    or :func:`lmi_ptc.robust.min_b_gevp` (the problem's box, uniform box of its largest entry).
    The search is a global start (the problem's gains and a Latin hypercube) and a Nelder-Mead
    polish, in log coordinates of the 2n entries; ``A - mu B K`` and ``A - G' C`` stay Hurwitz
    (pairs that are not count as not certified).

    Parameters
    ----------
    problem : ConsensusProblem
        Its network, rho, T and box; its gains are the search's starting point.
    objective : {"max_delta_theta", "min_b"}
        The largest certified uniform box with b free (b -> infinity), or the least certified b
        at the problem's box and ``kappa_a``.
    gain_bound : float or (2n,) array_like
        The largest magnitude of each gain entry (one number for all, or K's entries then G's);
        each entry is searched on ``[bound 10^-CODESIGN_DECADES, bound]``.
    kappa_a : float
        The decay rate of ``"min_b"`` and of the design.
    b_max : float
        The largest b the least-b searches try.
    max_evaluations : int
        Certified evaluations the search may spend.
    n_samples : int
        Points of the global start besides the problem's gains (0: polish from them only).
    seed : int
        The Latin hypercube's seed.
    time_limit : float, optional
        Seconds the search may take (the final certification and the design come after).
    spectrum : {"auto", "eigenvalues", "interval"}
        How the eigenbasis method covers the spectrum of Lbar.
    progress : None, bool or callable
        A report per evaluation (as the other long calls).

    Returns
    -------
    CodesignResult

    Raises
    ------
    ModelError
        An unknown objective, a gain bound that is not finite and positive or of the wrong
        size, or a bound under which neither the problem's gains nor any sampled pair is
        Hurwitz (before any SDP).

    Examples
    --------
    >>> from lmi_ptc.examples import paper_problem
    >>> result = codesign(paper_problem(), max_evaluations=40)
    >>> bool(result.value > result.start_value)
    True
    """
    t0 = time.perf_counter()
    check_problem(problem)
    objective = one_of(objective, "objective", OBJECTIVES)
    bound = _check_bound(gain_bound, problem.n)
    kappa_a = positive_real(kappa_a, "kappa_a")
    b_max = positive_real(b_max, "b_max")
    max_evaluations = positive_int(max_evaluations, "max_evaluations")
    n_samples = integer(n_samples, "n_samples", minimum=0)
    seed = integer(seed, "seed", minimum=0)
    time_limit = optional_time_limit(time_limit)
    spectrum = check_spectrum(spectrum)
    start, samples = _starts(problem, bound, n_samples, seed)
    if start is None and not samples:
        raise ModelError(f"gain_bound {bound.tolist()}: neither the problem's gains nor any of "
                         f"the {n_samples} sampled pairs within it make A - mu B K and A - G' C "
                         f"Hurwitz")
    deadline = None if time_limit is None else t0 + time_limit
    with reporter(progress, max_evaluations, "codesign") as report:
        evaluator = _Evaluator(problem, objective, kappa_a, b_max, spectrum, max_evaluations,
                               deadline, report)
        _search(evaluator, start, samples, bound)
        report.finish(f"{len(evaluator.values)} certified evaluations")
    return _result(problem, evaluator, bound, b_max, kappa_a, spectrum, t0)


def _result(problem, evaluator, bound, b_max, kappa_a, spectrum, t0):
    """The final certifications (the searches' default widths), the design and the result."""
    objective = evaluator.objective
    final_rtol = SCALE_RTOL if objective == "max_delta_theta" else B_RTOL
    own = np.concatenate([problem.K.ravel(), problem.G.ravel()])
    start_value, start_residual, start_cert, _ = evaluator.certify(own, final_rtol)
    best = _best(evaluator)
    gains = own if best is None else best
    value, residual, cert, codesigned = evaluator.certify(gains, final_rtol)
    if codesigned is None:
        codesigned = problem
    success = _loss(value, objective) < np.inf
    design, note = (None, "no certified gains") if not success else _design(
        codesigned, objective, value, kappa_a, b_max, spectrum)
    if design is not None:
        evaluator.n_sdps += len(design.solves)
    n = problem.n
    message = _message(objective, success, start_value, value, len(evaluator.values),
                       evaluator.exhausted())
    return CodesignResult(
        problem=problem, codesigned=codesigned, objective=objective, model="real",
        K=codesigned.K, G=codesigned.G, value=value, start_value=start_value,
        residual=residual, start_residual=start_residual, certificate=cert,
        start_certificate=start_cert, design=design, design_note=note, gain_bound=bound,
        b_max=b_max, evaluated_gains=np.array(evaluator.gains).reshape(-1, 2 * n),
        evaluated_values=np.array(evaluator.values, dtype=float),
        phases=tuple(evaluator.phases), n_sdps=evaluator.n_sdps,
        wall_time=time.perf_counter() - t0, success=bool(success), message=message)


def _message(objective, success, start_value, value, k, spent):
    if not success:
        return f"no gains certified in {k} evaluations"
    how = "budget or time limit spent" if spent else "the polish converged"
    if _loss(start_value, objective) == np.inf:
        return f"the problem's own gains are not certified; {how}"
    gain = (value / start_value - 1.0) if objective == "max_delta_theta" else \
        (1.0 - value / start_value)
    better = "larger" if objective == "max_delta_theta" else "smaller"
    return f"{100 * gain:.1f} % {better} than with the problem's own gains; {how}"
