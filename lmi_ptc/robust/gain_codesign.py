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
quadratic stability), :func:`box_at_b` (``"max_delta_theta"`` with ``b_bound``) or
:func:`lmi_ptc.robust.min_b_gevp` (``"min_b"``, at the problem's box and kappa_a) of the real
loop with ``method="eigenbasis"``, at the relative width ``CODESIGN_RTOL``;
the result's gains are certified again at the searches' defaults, and the design
:func:`lmi_ptc.robust.design_real_loop` is built on them.

References
----------
Paper (33), (dV-final); docs/conventions.md §9, §10; J. A. Nelder, R. Mead, "A simplex method
for function minimization", *The Computer Journal* 7 (1965) 308-313.
"""

from dataclasses import dataclass
import time
from typing import NamedTuple

import numpy as np

from .._plotting import set_log_axis
from .._progress import reporter
from .._results import Result, format_value
from .._validation import (check_problem, integer, one_of, optional_time_limit, positive_int,
                           positive_real, real_array)
from ..exceptions import ModelError, NotHurwitzError
from ..tolerances import (B_MAX, B_RTOL, CODESIGN_DECADES, CODESIGN_KEY_DECIMALS,
                          CODESIGN_MAX_EVALUATIONS, CODESIGN_RTOL, CODESIGN_SAMPLES,
                          CODESIGN_XATOL, SCALE_RTOL)
from .common import DEFAULT_KAPPA_A, check_spectrum

__all__ = ["OBJECTIVES", "CodesignResult", "codesign", "CodesignFront", "codesign_front"]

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
    b_bound : float or None
        The bound on b of ``"max_delta_theta"`` (None: b free).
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
    b_bound: object
    evaluated_gains: np.ndarray
    evaluated_values: np.ndarray
    phases: tuple
    n_sdps: int
    wall_time: float
    success: bool
    message: str

    _repr_fields = ("objective", "value", "start_value", "n_evaluations", "model")

    def _what(self):
        if self.b_bound is not None:
            return f"certified uniform box delta_theta at b <= {self.b_bound:g}"
        return _WHAT[self.objective]

    @property
    def n_evaluations(self):
        return int(self.evaluated_values.size)

    def summary(self):
        what = self._what()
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
        ax.set_ylabel(self._what())
        if self.objective == "min_b":
            set_log_axis(ax, "y", narrow_ratio=100.0)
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

    def __init__(self, problem, options, deadline, report):
        self.problem, self.objective, self.kappa_a = problem, options.objective, options.kappa_a
        self.b_max, self.spectrum, self.report = options.b_max, options.spectrum, report
        self.b_bound, self.budget, self.deadline = (options.b_bound, options.max_evaluations,
                                                    deadline)
        self.cache, self.gains, self.values, self.phases = {}, [], [], []
        self.phase, self.n_sdps = "start", 0

    def floor_reached(self):
        """``"min_b"`` has certified b = T, the least b the design admits (``b >= T``)."""
        return self.objective == "min_b" and any(v <= self.problem.T for v in self.values)

    def exhausted(self):
        return (len(self.values) >= self.budget or self.floor_reached()
                or (self.deadline is not None and time.perf_counter() > self.deadline))

    def loss(self, x):
        key = _key(x)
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
        return self.cache.get(_key(x), np.inf)

    def certify(self, gains, rtol):
        """``(value, residual, certificate, problem)`` of the gains (NaN value, None certificate
        and problem when they are not Hurwitz)."""
        candidate = with_gains(self.problem, gains)
        if candidate is None:
            return float("nan"), float("nan"), None, None
        value, residual, cert, n = certified_objective(
            candidate, self.objective, self.kappa_a, self.b_max, self.spectrum, rtol,
            self.b_bound)
        self.n_sdps += n
        return value, residual, cert, candidate


def _key(x):
    """The cache key of a point of the search (log10 coordinates of the gains)."""
    return tuple(np.round(np.asarray(x, dtype=float), CODESIGN_KEY_DECIMALS))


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


def box_at_b(problem, b, kappa_a, spectrum, rtol):
    """``(box, residual, SDPs)``: the largest uniform box at which the real loop's robust decay
    LMI (9.2) holds at this b, by the eigenbasis method (a bisection on the box to the relative
    width ``rtol``; the LMI at fixed b only gets harder as the box grows); NaN when it fails at
    the box 0."""
    from .spectral import SpectralForm, SpectralGevpLmi, spectral_set
    sset = spectral_set(problem.network, spectrum)
    n_sdps = 0

    def holds(box):
        nonlocal n_sdps
        step, infos, _, _ = SpectralGevpLmi(SpectralForm(problem, box, kappa_a, "real",
                                                         sset)).step(b)
        n_sdps += len(infos)
        return step.certified, step.residual
    ok, residual = holds(0.0)
    if not ok:
        return float("nan"), float("nan"), n_sdps
    lo, hi = 0.0, 1.0
    while hi - lo > rtol * max(lo, rtol):
        mid = np.sqrt(lo * hi) if lo > 0 and hi > 4 * lo else 0.5 * (lo + hi)
        ok, r = holds(mid)
        if ok:
            lo, residual = mid, r
        else:
            hi = mid
    return lo, residual, n_sdps


def certified_objective(problem, objective, kappa_a, b_max, spectrum, rtol, b_bound=None):
    """``(value, residual, certificate, SDPs)`` of the real loop of ``problem`` by the eigenbasis
    method: the certified uniform box (b free, or at ``b <= b_bound``) or the least certified b
    at the problem's box (NaN when none). The certificate of a box at ``b <= b_bound`` is the
    least-b design there (:func:`lmi_ptc.robust.min_b_gevp`) when ``rtol`` is the final one,
    else None."""
    from .gevp import min_b_gevp
    from .sensitivity import certified_delta_theta
    from .spectral import stability_residual
    if objective == "max_delta_theta" and b_bound is not None:
        box, residual, n = box_at_b(problem, b_bound, kappa_a, spectrum, rtol)
        if not box > 0 or rtol > SCALE_RTOL:
            return box, residual, None, n
        d = min_b_gevp(problem, delta_theta=box, kappa_a=kappa_a, method="eigenbasis",
                       model="real", b_max=b_bound, strict=False, spectrum=spectrum)
        if not (d.certified and d.b <= b_bound):
            return float("nan"), float("nan"), d, n + len(d.solves)
        return box, float(d.certificates["robust_decay"]), d, n + len(d.solves)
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
    start = _log_gains(_entries(problem), bound)
    unit = qmc.LatinHypercube(d=bound.size, seed=seed).random(n_samples) if n_samples else \
        np.empty((0, bound.size))
    samples = [x for x in lo + unit * (hi - lo) if with_gains(problem, 10.0 ** x) is not None]
    return start, samples


def _entries(problem):
    """K's entries, then G's."""
    return np.concatenate([problem.K.ravel(), problem.G.ravel()])


def _log_gains(gains, bound):
    """``log10(gains)``, or None when an entry is not in ``(0, bound]``."""
    gains = np.asarray(gains, dtype=float)
    return np.log10(gains) if np.all(gains > 0) and np.all(gains <= bound) else None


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

def gain_bound_values(value, name="gain_bound"):
    """The entries of a gain bound, each finite and positive (the size is checked against n by
    :func:`codesign`; the configuration files check their values with this too)."""
    bound = real_array(value, name).ravel()
    if bound.size == 0 or not np.all(np.isfinite(bound)) or np.any(bound <= 0):
        raise ModelError(f"{name} must be one or more finite, positive numbers; got "
                         f"{bound.tolist()}")
    return bound


def check_boxes(value, name="boxes"):
    """The boxes of a trade-off front, increasing, each in (0, 1) (also the configuration files'
    check of [codesign] front)."""
    boxes = np.sort(real_array(value, name).ravel())
    if boxes.size == 0 or not np.all((boxes > 0) & (boxes < 1)):
        raise ModelError(f"{name} must be one or more numbers in (0, 1); got {boxes.tolist()}")
    return boxes


def _check_bound(gain_bound, n):
    bound = gain_bound_values(gain_bound)
    if bound.size == 1:
        bound = np.full(2 * n, bound[0])
    if bound.size != 2 * n:
        raise ModelError(f"gain_bound must be one number or 2n = {2 * n} numbers (K's entries, "
                         f"then G's); got {bound.size}")
    return bound


class _Options(NamedTuple):
    """The checked arguments of a co-design."""
    objective: str
    bound: np.ndarray
    kappa_a: float
    b_max: float
    max_evaluations: int
    n_samples: int
    seed: int
    time_limit: object
    spectrum: str
    b_bound: object


def _checked(problem, objective, gain_bound, kappa_a, b_max, max_evaluations, n_samples, seed,
             time_limit, spectrum, b_bound=None):
    """The arguments of :func:`codesign`, checked (before any SDP)."""
    check_problem(problem)
    objective = one_of(objective, "objective", OBJECTIVES)
    if b_bound is not None:
        b_bound = positive_real(b_bound, "b_bound")
        if objective != "max_delta_theta":
            raise ModelError(f"b_bound bounds the b of objective 'max_delta_theta'; 'min_b' "
                             f"takes b_max. Got b_bound = {b_bound:g} with {objective!r}")
        if b_bound < problem.T:
            raise ModelError(f"b_bound = {b_bound:g} must be at least T = {problem.T:g} "
                             f"(every design has b >= T)")
    return _Options(
        objective=objective,
        bound=_check_bound(gain_bound, problem.n), kappa_a=positive_real(kappa_a, "kappa_a"),
        b_max=positive_real(b_max, "b_max"),
        max_evaluations=positive_int(max_evaluations, "max_evaluations"),
        n_samples=integer(n_samples, "n_samples", minimum=0),
        seed=integer(seed, "seed", minimum=0), time_limit=optional_time_limit(time_limit),
        spectrum=check_spectrum(spectrum), b_bound=b_bound)


def _hurwitz_starts(problem, bound, n_samples, seed):
    """:func:`_starts`, refused when no start is Hurwitz."""
    start, samples = _starts(problem, bound, n_samples, seed)
    if start is None and not samples:
        raise ModelError(f"gain_bound {bound.tolist()}: neither the problem's gains nor any of "
                         f"the {n_samples} sampled pairs within it make A - mu B K and A - G' C "
                         f"Hurwitz")
    return start, samples


def _design(codesigned, value, options):
    """The real-loop design of the co-designed gains at the problem's box, or None and why."""
    from .real_loop import design_real_loop
    box = float(codesigned.delta_theta.max())
    if options.objective == "max_delta_theta" and not box < value:
        return None, (f"the problem's box {box:g} is not below the certified box "
                      f"{format_value(value)}")
    design = design_real_loop(codesigned, kappa_a=options.kappa_a, method="eigenbasis",
                              b_max=options.b_max, strict=False, spectrum=options.spectrum)
    return design, ""


def codesign(problem, *, objective="max_delta_theta", gain_bound=50.0, kappa_a=DEFAULT_KAPPA_A,
             b_max=B_MAX, max_evaluations=CODESIGN_MAX_EVALUATIONS, n_samples=CODESIGN_SAMPLES,
             seed=0, time_limit=None, spectrum="auto", b_bound=None, progress=None):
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
    b_bound : float, optional
        ``"max_delta_theta"`` only: the largest certified box at ``b <= b_bound`` (the robust
        decay LMI at ``kappa_a``) instead of b free; its certificate is the least-b design at
        that box.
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
    >>> result = codesign(paper_problem(), max_evaluations=20)
    >>> bool(result.value > result.start_value)
    True
    """
    t0 = time.perf_counter()
    checked = _checked(problem, objective, gain_bound, kappa_a, b_max, max_evaluations,
                       n_samples, seed, time_limit, spectrum, b_bound)
    return _codesign(problem, checked, progress, t0)


def _codesign(problem, options, progress, t0, also=()):
    """The search from the problem's gains, the samples and the gains ``also`` (each a vector
    of K's then G's entries, taken when within the bounds and Hurwitz)."""
    bound, n_samples, seed = options.bound, options.n_samples, options.seed
    start, samples = _hurwitz_starts(problem, bound, n_samples, seed)
    samples = [x for x in (_log_gains(g, bound) for g in also)
               if x is not None and with_gains(problem, 10.0 ** x) is not None] + samples
    deadline = None if options.time_limit is None else t0 + options.time_limit
    with reporter(progress, options.max_evaluations, "codesign") as report:
        evaluator = _Evaluator(problem, options, deadline, report)
        _search(evaluator, start, samples, bound)
        report.finish(f"{len(evaluator.values)} certified evaluations")
    return _result(problem, evaluator, options, t0)


def _result(problem, evaluator, options, t0):
    """The final certifications (the searches' default widths), the design and the result."""
    objective = evaluator.objective
    final_rtol = SCALE_RTOL if objective == "max_delta_theta" else B_RTOL
    own = _entries(problem)
    start_value, start_residual, start_cert, _ = evaluator.certify(own, final_rtol)
    best = _best(evaluator)
    # the start's log coordinates round-trip only to CODESIGN_KEY_DECIMALS: keep the problem's
    # own gains exact (10^(10^-d) - 1 < 10^(1 - d) relative)
    same = best is not None and np.allclose(best, own, rtol=10.0 ** (1 - CODESIGN_KEY_DECIMALS),
                                            atol=0)
    gains = own if best is None or same else best
    value, residual, cert, codesigned = evaluator.certify(gains, final_rtol)
    if codesigned is None or _loss(value, objective) > _loss(start_value, objective):
        # certified at the final width, the search's best is no better than the start: keep it
        gains, codesigned = own, problem
        value, residual, cert = start_value, start_residual, start_cert
    success = _loss(value, objective) < np.inf
    design, note = (None, "no certified gains") if not success else _design(
        codesigned, value, options)
    if design is not None:
        evaluator.n_sdps += len(design.solves)
    n = problem.n
    message = _message(objective, success, start_value, value, len(evaluator.values),
                       _stop_reason(evaluator))
    return CodesignResult(
        problem=problem, codesigned=codesigned, objective=objective, model="real",
        K=codesigned.K, G=codesigned.G, value=value, start_value=start_value,
        residual=residual, start_residual=start_residual, certificate=cert,
        start_certificate=start_cert, design=design, design_note=note,
        gain_bound=options.bound, b_max=options.b_max, b_bound=options.b_bound,
        evaluated_gains=np.array(evaluator.gains).reshape(-1, 2 * n),
        evaluated_values=np.array(evaluator.values, dtype=float),
        phases=tuple(evaluator.phases), n_sdps=evaluator.n_sdps,
        wall_time=time.perf_counter() - t0, success=bool(success), message=message)


def _stop_reason(evaluator):
    if evaluator.floor_reached():
        return f"b = T = {evaluator.problem.T:g} reached, the least b a design admits"
    return "budget or time limit spent" if evaluator.exhausted() else "the polish converged"


def _message(objective, success, start_value, value, k, how):
    if not success:
        return f"no gains certified in {k} evaluations"
    if _loss(start_value, objective) == np.inf:
        return f"the problem's own gains are not certified; {how}"
    gain = (value / start_value - 1.0) if objective == "max_delta_theta" else \
        (1.0 - value / start_value)
    better = "larger" if objective == "max_delta_theta" else "smaller"
    return f"{100 * gain:.1f} % {better} than with the problem's own gains; {how}"


# -- the trade-off front -------------------------------------------------------------------------

@dataclass(frozen=True, repr=False)
class CodesignFront(Result):
    """The certified trade-off between the real loop's box and its gain b: gains co-designed for
    the least b at each of several boxes, beside the problem's own gains.

    Attributes
    ----------
    problem : ConsensusProblem
    model : str
        ``"real"``.
    boxes : (m,) ndarray
        The uniform boxes, increasing.
    b, start_b : (m,) ndarray
        The least certified b at each box for the co-designed gains and for the problem's own
        (NaN where none is certified).
    points : tuple of CodesignResult
        The co-design at each box (``"min_b"``), each with its gains, certificate and design.
    delta_limit : CodesignResult or None
        The b-free end of the front (``"max_delta_theta"``), when asked for.
    peak_input, start_peak_input : (m,) ndarray
        The largest ``|u_k(t)|`` of a simulation of each design under the box's adversary (NaN
        where there is no certified design or no simulation was asked for).
    simulations_ok : (m,) ndarray of bool
        The co-designed designs' runs converged and passed ``check_lyapunov_decrease()``.
    n_sdps : int
    wall_time : float
    success : bool
        Every box certified for its co-designed gains.
    message : str
    """

    problem: object
    model: str
    boxes: np.ndarray
    b: np.ndarray
    start_b: np.ndarray
    points: tuple
    delta_limit: object
    peak_input: np.ndarray
    start_peak_input: np.ndarray
    simulations_ok: np.ndarray
    n_sdps: int
    wall_time: float
    success: bool
    message: str

    _repr_fields = ("model", "success", "wall_time")

    def summary(self):
        simulated = bool(np.isfinite(self.peak_input).any()
                         or np.isfinite(self.start_peak_input).any())
        lines = [f"Certified trade-off of the real loop, box against b (eigenbasis method): "
                 f"{'certified' if self.success else 'NOT all certified'}",
                 "  box        b (co-designed)  b (problem's gains)" +
                 ("  peak |u| under the adversary (co-designed / problem's)" if simulated
                  else "")]
        for i, box in enumerate(self.boxes):
            peaks = (f"  {format_value(self.peak_input[i])} / "
                     f"{format_value(self.start_peak_input[i])}" if simulated else "")
            lines.append(f"  {box:<9.4g}  {format_value(self.b[i]):<15}  "
                         f"{format_value(self.start_b[i]):<19}{peaks}")
        if self.delta_limit is not None:
            lines.append(f"  b -> infinity: box {format_value(self.delta_limit.value)} "
                         f"(problem's gains {format_value(self.delta_limit.start_value)})")
        lines.append(f"  {self.n_sdps} SDPs, {self.wall_time:.1f} s; {self.message}")
        return "\n".join(lines)

    def plot(self):
        """The certified box against the least b (left) and against the peak control input of
        the adversary's run (right), for the co-designed gains and the problem's own.

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib.pyplot as plt
        fig, (left, right) = plt.subplots(1, 2, figsize=(9.6, 3.8))
        for b, peak, label, marker in ((self.b, self.peak_input, "co-designed gains", "o"),
                                       (self.start_b, self.start_peak_input, "problem's gains",
                                        "s")):
            left.plot(b, self.boxes, marker + "-", label=label)
            right.plot(peak, self.boxes, marker, ls="none", label=label)   # one run per point
        set_log_axis(left, "x", narrow_ratio=100.0)     # b spans about a decade: label 2, 5
        left.set_xlabel("least certified b")
        if np.isfinite(np.concatenate([self.peak_input, self.start_peak_input])).any():
            set_log_axis(right, "x", narrow_ratio=100.0)
        right.set_xlabel("peak |u| under the box's adversary")
        title = None if self.delta_limit is None else \
            f"b -> infinity: {format_value(self.delta_limit.value)} (co-designed)"
        for ax in (left, right):
            ax.set_ylabel("certified uniform box delta_theta")
            ax.legend(loc="best", fontsize="small", title=title if ax is left else None,
                      title_fontsize="small")
        fig.suptitle("real loop (the closed loop that runs): certified trade-off",
                     fontsize="medium")
        fig.tight_layout()
        return fig


def codesign_front(problem, boxes, *, gain_bound=50.0, kappa_a=DEFAULT_KAPPA_A, b_max=B_MAX,
                   max_evaluations=40, n_samples=CODESIGN_SAMPLES, seed=0, time_limit=None,
                   delta_limit=True, plant=None, x0=None, spectrum="auto", progress=None):
    """The certified trade-off front of the real loop: the least b at each box, with gains
    co-designed for it (:func:`codesign`, ``"min_b"``), against the problem's own gains.

    The boxes are taken from the widest down, each co-design starting from the gains of the one
    before (a continuation) besides its own global start: gains certified at a box are certified
    at every smaller one with no larger b, so the front's b does not grow as the box shrinks
    (up to the bisections' width); the problem's own gains are one of every box's starts. The
    b-free end starts from the problem's gains. With ``x0`` each box's two designs (co-designed
    and the problem's gains) are simulated under the box's adversary
    (:class:`lmi_ptc.simulation.AdversarialSensitivity`) on ``plant`` to read their peak control
    input.

    Parameters
    ----------
    problem : ConsensusProblem
    boxes : array_like
        Uniform boxes, each in (0, 1).
    gain_bound, kappa_a, b_max, n_samples, seed, spectrum
        As :func:`codesign`.
    max_evaluations : int
        Certified evaluations of each box's co-design.
    time_limit : float, optional
        Seconds each box's search may take.
    delta_limit : bool
        Also co-design the front's b-free end (``"max_delta_theta"``).
    plant : Plant, optional
        The plant of the simulations (default the chains of integrators,
        :class:`lmi_ptc.simulation.IntegratorChain`).
    x0 : (N + 1, n) array_like, optional
        The initial state of the simulations; none without it.
    progress : None, bool or callable

    Returns
    -------
    CodesignFront
    """
    t0 = time.perf_counter()
    check_problem(problem)
    boxes = check_boxes(boxes)
    options = _checked(problem, "min_b", gain_bound, kappa_a, b_max, max_evaluations,
                       n_samples, seed, time_limit, spectrum)
    _hurwitz_starts(problem, options.bound, options.n_samples, options.seed)   # before any SDP
    if x0 is not None:
        x0 = real_array(x0, "x0")
        if x0.shape != (problem.N + 1, problem.n):
            raise ModelError(f"x0 must be (N + 1) x n = {problem.N + 1} x {problem.n} (the "
                             f"leader first); got shape {x0.shape}")
    points, own, current = [], [], problem
    with reporter(progress, boxes.size + bool(delta_limit), "front") as report:
        for box in boxes[::-1]:
            at_box = current.replace(delta_theta=float(box))
            points.insert(0, _codesign(at_box, options, None, time.perf_counter(),
                                       also=[_entries(problem)]))
            own.insert(0, _own_design(problem.replace(delta_theta=float(box)), options))
            current = points[0].codesigned
            report.step(f"box {box:g}: b {format_value(points[0].value)}")
        limit = _codesign(problem, options._replace(objective="max_delta_theta"), None,
                          time.perf_counter()) if delta_limit else None
        report.finish("front done")
    start_b = [d.b if d.certified else float("nan") for d in own]
    peaks = _peaks(points, own, plant, x0)
    b = np.array([p.value for p in points])
    success = bool(np.all(np.isfinite(b)))
    return CodesignFront(
        problem=problem, model="real", boxes=boxes, b=b, start_b=np.array(start_b),
        points=tuple(points), delta_limit=limit, peak_input=peaks[0], start_peak_input=peaks[1],
        simulations_ok=peaks[2],
        n_sdps=(sum(p.n_sdps for p in points) + sum(len(d.solves) for d in own)
                + (limit.n_sdps if limit is not None else 0)),
        wall_time=time.perf_counter() - t0, success=success,
        message="every box certified" if success else "some boxes not certified")


def _own_design(problem, options):
    """The real-loop design of the problem's own gains at its box: its least certified b is
    the front's reference, and the design is simulated beside the co-designed one."""
    from .real_loop import design_real_loop
    return design_real_loop(problem, kappa_a=options.kappa_a, method="eigenbasis",
                            b_max=options.b_max, strict=False, spectrum=options.spectrum)


def _peaks(points, own, plant, x0):
    """``(peak |u| co-designed, peak |u| problem's gains, runs ok)`` of the adversary's runs."""
    m = len(points)
    peak, start_peak, ok = np.full(m, np.nan), np.full(m, np.nan), np.zeros(m, dtype=bool)
    if x0 is None:
        return peak, start_peak, ok
    for i, (point, design) in enumerate(zip(points, own)):
        if point.design is not None and point.design.certified:
            peak[i], ok[i] = _adversary_run(point.design, plant, x0)
        if design.certified:
            start_peak[i] = _adversary_run(design, plant, x0)[0]
    return peak, start_peak, ok


def _adversary_run(design, plant, x0):
    from ..simulation import AdversarialSensitivity, IntegratorChain, simulate
    problem = design.problem
    plant = IntegratorChain(problem.n, problem.N) if plant is None else plant
    run = simulate(design, plant, x0=x0, theta=AdversarialSensitivity(), t_end=problem.T,
                   n_points=201)
    ok = bool(run.success and run.consensus and run.check_lyapunov_decrease().ok)
    return float(run.metrics["peak_abs_u"]), ok
