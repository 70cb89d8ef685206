"""The direct robust-LMI design at one sensitivity, and the least b of it (a GEVP).

``min b >= T`` such that some ``P = blockdiag(Pc, P0t) > 0`` satisfies the robust decay LMI
of the paper's error system (33) over the box (docs/conventions.md §5.2). For fixed b the
condition is an LMI in P; with the GEVP's positivity condition the set of certified b is an
interval ``[b_min, inf)``, so bisection on b with one LMI feasibility problem per step finds
b_min (LMI Lab calls this ``gevp``). The Phi term is handled as in (52)-(58-1) with the direct
P: kappa_b_tilde and kappa_b from (kappa-1) with ``c P0`` replaced by ``P0t``.

References
----------
Paper (33), (35), (dV-final), (52), (Matrix-K), (kappa-1), (58-1); Boyd et al. 1994, §2.3
(GEVP) and §5.1.
"""

from dataclasses import dataclass, replace
from functools import cached_property
import time

import numpy as np

from .._progress import reporter
from .._results import format_table, format_value
from .._validation import (check_problem, flag, optional_time_limit, positive_real,
                           relative_tolerance)
from .. import inequalities as ineq
from ..design.certificates import DesignResult, Ledger, finish, solve_threshold
from ..exceptions import ModelError
from ..lyapunov import QuadraticLyapunov
from ..tolerances import (B_GROWTH, B_MAX, B_RTOL, MAX_B_STEPS, PHI_WEIGHT_DECADES,
                          PHI_WEIGHT_STEPS, VERTEX_N_LIMIT)
from .bisection import Bracket, back_off
from .common import (DEFAULT_KAPPA_A, check_model, check_vertex_count, is_strict,
                     resolve_method, resolve_sensitivity)
from .forms import GevpLmi, RobustDecayForm

__all__ = ["RobustDesign", "min_b_gevp", "robust_design"]


@dataclass(frozen=True, repr=False)
class RobustDesign(DesignResult):
    """Direct robust-LMI design at one sensitivity: P, P0t, b and kappa_b.

    ``b He(P M(Theta)) + He(P D2) + kappa_a P <= 0`` holds at every vertex of
    the box ``|theta_k - 1| <= delta_theta_k`` (``method="vertices"``), or the
    S-procedure LMI that implies it for every theta in the box holds
    (``method="s-procedure"``), with ``P = blockdiag(Pc, P0t)`` and ``M`` the
    matrix of the error system ``model``. Then
    ``V = etahat' Pc etahat + eps' P0t eps`` satisfies
    ``dV/dtau <= -(kappa_a - kappa_b / alpha) V``, (dV-final), for any
    time-varying theta in the box, with kappa_b from (52)-(58-1) applied to the
    direct P (c = 1, P0 -> P0t).

    Attributes
    ----------
    problem : ConsensusProblem
    method : str
    construction : str
        ``"gevp"``: :func:`min_b_gevp`, the least b (within ``b_rtol``) over
        all P. ``"schur"``: Pc fixed from the etahat-block certificate,
        ``P0t = gamma P0`` with ``He(P0 A0) = -I`` and gamma chosen to
        minimize b, b the exact pencil threshold for that P
        (:func:`lmi_ptc.robust.certified_delta_theta`).
    delta_theta : (N,) ndarray
        The sensitivity-error bounds of the box.
    kappa_a : float
    P : (2nN, 2nN) ndarray or None
        The Lyapunov matrix of ``V = xi' P xi``, ``xi = [etahat; eps]``: block diagonal
        ``blockdiag(Pc, P0t)`` for the paper's model (as (35)), full for the real loop; None
        when no b was certified.
    Pc, P0t : (nN, nN) ndarray or None
        The diagonal blocks of P for the paper's model (None for the real loop).
    b : float
        ``>= T``; NaN when no b was certified.
    b_lower : float
        ``"gevp"``: largest b tried and not certified (NaN when ``b = T``).
        A step counts as not certified when Clarabel finds the LMI infeasible,
        when it fails (e.g. ``AlmostSolved``, ``MaxIterations``) and when its
        solution fails the recheck, so ``b_lower`` is not a proof of
        infeasibility. ``"schur"``: NaN.
    gamma : float
        ``"schur"``: the factor of P0t = gamma P0 (NaN for ``"gevp"``).
    multipliers : (m,) ndarray or None
        S-procedure multipliers ``Lam`` of the LMI not divided by b; None for vertices.
    kappa_b_tilde, kappa_b : float
        The paper's model: (kappa-1) with ``c P0`` replaced by ``P0t``. The real loop:
        kappa_b from Young's inequality with the best weight
        (:func:`lmi_ptc.inequalities.phi_young`; kappa_b_tilde is NaN).
    certificates : dict
        Residuals: ``"robust_decay"`` (the LMI of ``method`` at b),
        ``"robust_decay_vertices"`` (S-procedure designs with at most
        ``VERTEX_N_LIMIT`` uncertain followers: the vertex form rechecked by
        eigenvalues), ``"kappa_b_tilde"``, ``"kappa_b"``. Each holds when at
        most ``CERTIFICATE_RTOL``.
    failed : tuple of str
    notes : dict
    certified : bool
    n_vertices : int
        Vertex LMIs (0 for the S-procedure).
    lmi_size : int
        Size of each LMI block.
    solves : tuple of SolveInfo
    log : tuple of BisectionStep
    wall_time : float
    model : str
        The error system certified: ``"paper"``, (33), or ``"real"``, the closed loop that runs
        (with the leader at rest at the origin, docs/conventions.md §8).
    phi_weight : float
        The real loop: the weight of Young's inequality that gives kappa_b (NaN for the paper's
        model).
    """

    problem: object
    method: str
    construction: str
    delta_theta: np.ndarray
    kappa_a: float
    P: np.ndarray
    Pc: np.ndarray
    P0t: np.ndarray
    b: float
    b_lower: float
    gamma: float
    multipliers: np.ndarray
    kappa_b_tilde: float
    kappa_b: float
    n_vertices: int = 0
    lmi_size: int = 0
    solves: tuple = ()
    log: tuple = ()
    wall_time: float = 0.0
    model: str = "paper"
    phi_weight: float = float("nan")

    _repr_fields = ("method", "construction", "max_delta_theta", "b", "kappa_b", "certified",
                    "model")

    @property
    def max_delta_theta(self):
        return float(self.delta_theta.max()) if self.delta_theta.size else 0.0

    #: The gain r = b / (T - t) of Theorem 3 (the practical counterpart saturates it).
    is_practical = False

    def summary(self):
        """The certificates, the constants and the assumption, as text."""
        rows = [[name, format_value(value), "holds" if name not in self.failed else "FAILS"]
                for name, value in self.certificates.items()]
        head = (f"{type(self).__name__} of the {self.model} error system: method {self.method}, "
                f"construction {self.construction}, max delta_theta {self.max_delta_theta:.6g}, "
                f"b = {format_value(self.b)}, kappa_b = {format_value(self.kappa_b)}, "
                f"kappa_a = {format_value(self.kappa_a)}")
        return "\n".join([head, format_table(["certificate", "residual", ""], rows),
                          f"assumes: {self.assumption}", self.certified_line()])

    def residual_at(self, b):
        """The robust decay LMI's residual on this design's P at another gain ``b`` (the
        S-procedure's multipliers scaled with b, as the GEVP's are): whether P certifies b too,
        decided by :func:`lmi_ptc.design.certificates.holds` as the design's
        ``"robust_decay"``. NaN without a certified P.

        The LMI contains neither T nor rho, so the residual is that of any problem differing
        from ``self.problem`` in those only.
        """
        b = positive_real(b, "b")
        if self.P is None:
            return float("nan")
        form = RobustDecayForm(self.problem, self.delta_theta, self.kappa_a, model=self.model)
        lam = None if self.multipliers is None else self.multipliers * (b / self.b)
        return float(form.residual(self.method, b, self.P, lam))

    @cached_property
    def lyapunov(self):
        """``V = xi' P xi`` as a :class:`~lmi_ptc.lyapunov.QuadraticLyapunov` (block diagonal for
        the paper's model, full for the real loop); None without a certified P."""
        if self.P is None:
            return None
        if self.model == "paper":
            return QuadraticLyapunov(blocks=(self.Pc, self.P0t))
        return QuadraticLyapunov(P=self.P)


def _direct_kappa(problem, Pc, P0t, ledger):
    """kappa_b_tilde and kappa_b of (kappa-1) for the direct P (c = 1, P0 = P0t), recorded."""
    kbt, _ = solve_threshold(ledger, ineq.kappa_tilde(problem, Pc, P0t, 1.0))
    if not np.isfinite(kbt):
        ledger.fail("kappa_b", "kappa_b_tilde is not defined")
        return kbt, float("nan")
    kb, _ = solve_threshold(ledger, ineq.matrix_k(Pc, P0t, 1.0, kbt))
    return float(kbt), float(kb)


def _young_kappa(problem, system, P, ledger):
    """kappa_b of the real loop for P: Young's inequality (:func:`lmi_ptc.inequalities.phi_young`)
    with the weight that minimizes it (golden-section search in log w, kappa_b(w) convex),
    recorded; ``(kappa_b, weight)``."""
    rho_norm = float(np.linalg.norm(problem.A_rho, 2))
    if rho_norm == 0:   # rho = 0: Phi vanishes (Assumption 1), kappa_b = 0 with nothing to bound
        return 0.0, float("nan")

    def value(logw):
        t = ineq.phi_young(P, system, rho_norm, float(np.exp(logw))).blocks[0].threshold()
        return t.value if t.certified else np.inf

    span = PHI_WEIGHT_DECADES * np.log(10.0)
    lo, hi = np.log(rho_norm) - span, np.log(rho_norm) + span
    golden = (np.sqrt(5.0) - 1.0) / 2.0
    a, b_ = hi - golden * (hi - lo), lo + golden * (hi - lo)
    fa, fb = value(a), value(b_)
    for _ in range(PHI_WEIGHT_STEPS):
        if fa <= fb:
            hi, b_, fb = b_, a, fa
            a = hi - golden * (hi - lo)
            fa = value(a)
        else:
            lo, a, fa = a, b_, fb
            b_ = lo + golden * (hi - lo)
            fb = value(b_)
    logw = a if fa <= fb else b_
    young = ineq.phi_young(P, system, rho_norm, float(np.exp(logw)))
    return solve_threshold(ledger, young)[0], float(np.exp(logw))


def robust_design(form, method, construction, b, P, lam_hat, *, b_lower=float("nan"),
                  gamma=float("nan"), n_vertices=0, lmi_size=0, solves=(), log=(), t0,
                  failure_note=""):
    """Certificates, kappa's and the :class:`RobustDesign` for a candidate (b, P), or for none
    (``P is None``: not certified, ``failure_note`` says why)."""
    problem = form.problem
    ledger = Ledger()
    Pc = P0t = None
    kbt = kb = weight = float("nan")
    if P is None:
        b, lam_hat = float("nan"), None
        ledger.fail("robust_decay", failure_note)
    else:
        nN = problem.nN
        ledger.record("robust_decay", form.residual(method, b, P, lam_hat),
                      f"method {method}, model {form.model}")
        if method == "s-procedure" and form.m <= VERTEX_N_LIMIT:
            ledger.record("robust_decay_vertices", form.residual("vertices", b, P, None))
        if form.model == "paper":
            Pc, P0t = P[:nN, :nN], P[nN:, nN:]
            kbt, kb = _direct_kappa(problem, Pc, P0t, ledger)
        else:
            kb, weight = _young_kappa(problem, form.system, P, ledger)
    return RobustDesign(
        problem=problem, method=method, construction=construction, delta_theta=form.delta_theta,
        kappa_a=form.kappa_a, P=P, Pc=Pc, P0t=P0t, b=float(b), b_lower=float(b_lower),
        gamma=float(gamma), multipliers=lam_hat, kappa_b_tilde=float(kbt), kappa_b=float(kb),
        **ledger.fields(), n_vertices=n_vertices, lmi_size=lmi_size, solves=tuple(solves),
        log=tuple(log), wall_time=time.perf_counter() - t0, model=form.model, phi_weight=weight)


class _LeastB:
    """The bisection on b of :func:`min_b_gevp`: certified above its limit (direction -1)."""

    def __init__(self, form, lmi, method, T, time_limit, report=None):
        self.form, self.lmi, self.method, self.T = form, lmi, method, T
        self.time_limit, self.report = time_limit, report
        self.bracket = Bracket(-1)
        self.log, self.infos = [], []

    def tighten(self, b, P, lam_hat):
        """The least b for this P (S-procedure: multipliers b lam): its pencil threshold, backed
        off and rechecked; ``(b, b lam, the threshold)``."""
        lam = None if lam_hat is None else lam_hat / b
        b_P = self.form.threshold_b(self.method, P, lam)
        if np.isfinite(b_P) and b_P < b:
            def rechecks(cand):
                lam_c = None if lam is None else cand * lam
                return is_strict(self.form.residual(self.method, cand, P, lam_c))
            cand = back_off(b_P, b, -1, rechecks, clip=lambda x: max(x, self.T))
            if cand is not None:
                return cand, (None if lam is None else cand * lam), b_P
        return b, lam_hat, b_P

    def attempt(self, b):
        step, info, P, lam_hat = self.lmi.step(b, self.time_limit)
        self.infos.append(info)
        if step.certified:
            b_new, lam_new, b_P = self.tighten(b, P, lam_hat)
            step = replace(step, extended_to=b_P)
            self.bracket.certify(b_new, (P, lam_new))
        else:
            self.bracket.fail(b)
        self.log.append(step)
        if self.report is not None:
            self.report.step(f"b {b:.6g}: " + ("certified" if step.certified
                                                 else "not certified"))
        return step.certified

    @staticmethod
    def step_budget(T, b_max):
        """Most SDPs of :meth:`run`: the growth from T to b_max, then the bisection."""
        growth = 1 + max(0, int(np.ceil(np.log(b_max / T) / np.log(B_GROWTH) - 1e-12)))
        return growth + MAX_B_STEPS

    def run(self, b_max, b_rtol):
        b = self.T
        while not self.attempt(b) and b < b_max:
            b = min(b * B_GROWTH, b_max)
        for _ in range(MAX_B_STEPS):
            if self.bracket.certified is None or self.bracket.converged(b_rtol) or \
                    not np.isfinite(self.bracket.outer):
                break
            self.attempt(self.bracket.midpoint(2.0))


def min_b_gevp(problem, *, delta_theta=None, kappa_a=DEFAULT_KAPPA_A, method="auto",
               b_rtol=B_RTOL, b_max=B_MAX, strict=True, time_limit=None, model="paper",
               progress=None):
    """Least b of the direct robust LMI at a given sensitivity: a GEVP by bisection on b.

    ``min b >= T`` such that some ``P = blockdiag(Pc, P0t) > 0`` satisfies
    ``b He(P M(Theta_v)) + He(P D2) + kappa_a P < 0`` at every vertex v of the
    box (``method="vertices"``), or the S-procedure LMI with diagonal
    multipliers that implies it (``method="s-procedure"``, one LMI of size
    2nN + m). Each step is the feasibility problem ``LMI / b <= -I``,
    ``He(P M_v) <= 0``, ``P >= I`` (homogeneous in P, so the normalization loses
    nothing) and counts as certified only when the eigenvalue recheck of
    Clarabel's P holds strictly.

    b starts at T and grows by ``B_GROWTH`` until certified (up to ``b_max``),
    then the bracket is bisected (geometrically while wide) to relative width
    ``b_rtol``. Each certified P is tightened to its own least b, the exact
    pencil threshold of the LMI for that P (for the S-procedure with the
    multipliers scaled with b), backed off by ``EXTEND_BACKOFFS`` and
    rechecked; a certified b below a failed trial refutes the failure. A step
    that Clarabel finds infeasible, at which it fails (``AlmostSolved``,
    ``MaxIterations``, ``MaxTime``, ``NumericalError``, ...) or whose solution
    fails the recheck counts as *not certified at this b*: the bisection
    continues above it, so a failure can only make b larger (conservative),
    never uncertified. As the sensitivity approaches the certified limit of
    :func:`lmi_ptc.robust.certified_delta_theta`, b_min grows without bound and
    these SDPs become too ill-conditioned to solve; there use its ``"schur"`` design.

    Parameters
    ----------
    problem : ConsensusProblem
    delta_theta : float or (N,) array_like, optional
        The box ``|theta_k - 1| <= delta_theta_k``; default ``problem.delta_theta``
        (zero entries are exact sensors: theta_k = 1; when all are zero both
        forms are the single LMI at theta = 1 and the design reports
        ``method="vertices"``).
    kappa_a : float
        The decay rate of (dV-final), > 0 (default the paper's 0.001).
    method : {"auto", "vertices", "s-procedure"}
        As for :func:`lmi_ptc.robust.certified_delta_theta`: ``"auto"`` (default) is the
        S-procedure.
    b_rtol : float
        Relative width of the final b bracket.
    b_max : float
        Largest b tried.
    strict : bool
        Raise :class:`~lmi_ptc.exceptions.NotCertifiedError` (with the design
        attached) when no b is certified or a certificate fails.
    time_limit : float, optional
        Clarabel's time limit per solve, seconds.
    model : {"paper", "real"}
        The error system certified: the paper's (33) with ``P = blockdiag(Pc, P0t)``, or the
        real closed loop (docs/conventions.md §8) with a full P and kappa_b from Young's
        inequality.
    progress : None, bool or callable
        Progress of the bisection on b (the library never prints): None or False (default)
        silent; True a tqdm bar when tqdm is installed (silent without it); a callable
        ``progress(done, total, message)`` is called after each SDP step (``total`` the most
        steps: the growth from T to ``b_max`` and ``MAX_B_STEPS``; the message the trial b and
        whether it is certified) and once more with ``done == total`` at the end.

    Returns
    -------
    RobustDesign
        With ``construction = "gevp"``.

    Raises
    ------
    ModelError
        Bad arguments; ``method="vertices"`` with more than ``VERTEX_N_LIMIT``
        uncertain followers.
    MemoryBudgetError
        The LMI would not fit in the memory budget (:func:`lmi_ptc.solver.sdp_memory`; the
        real loop's S-procedure LMI is 2nN + m-sized, a path of 40 followers is refused at
        16 GiB); raised before it is built, naming the estimate and the form that fits.
    NotCertifiedError
        With ``strict=True`` only.

    References
    ----------
    Paper (33), (35), (dV-final), (52), (Matrix-K), (kappa-1), (58-1);
    docs/conventions.md §5.2; Boyd et al. 1994, §2.3 (GEVP) and §5.1.
    """
    t0 = time.perf_counter()
    check_problem(problem)
    model = check_model(model)
    kappa_a = positive_real(kappa_a, "kappa_a")
    b_rtol = relative_tolerance(b_rtol, "b_rtol")
    b_max = positive_real(b_max, "b_max")
    strict, time_limit = flag(strict, "strict"), optional_time_limit(time_limit)
    dtheta = resolve_sensitivity(problem, delta_theta)
    m = int((dtheta > 0).sum())
    method = resolve_method(method)
    check_vertex_count(m, method)
    if m == 0:
        method = "vertices"  # exact sensors: both forms are the single LMI at theta = 1
    if b_max < problem.T:
        raise ModelError(f"b_max = {b_max:g} must be at least T = {problem.T:g}")
    form = RobustDecayForm(problem, dtheta, kappa_a, model=model)
    lmi = GevpLmi(form, method)
    with reporter(progress, _LeastB.step_budget(problem.T, b_max), "least b") as report:
        search = _LeastB(form, lmi, method, problem.T, time_limit, report)
        search.run(b_max, b_rtol)
        report.finish(f"least b {search.bracket.certified:.6g}"
                      if search.bracket.certified is not None else "no b certified")
    bracket = search.bracket
    b_val, (P, lam_hat) = ((bracket.certified, bracket.certificate) if bracket.certified is not None
                           else (float("nan"), (None, None)))
    failure = (f"no b in [T, {b_max:g}] is certified by the {method} robust LMI of the {model} "
               "model at max "
               f"delta_theta = {dtheta.max():.6g} (Clarabel statuses: "
               f"{sorted(set(i.status for i in search.infos))})")
    design = robust_design(form, method, "gevp", b_val, P, lam_hat, b_lower=bracket.outer,
                           n_vertices=lmi.n_vertices, lmi_size=lmi.size, solves=search.infos,
                           log=search.log, t0=t0, failure_note=failure)
    return finish(design, Ledger(design.certificates, design.notes), strict,
                  "the direct robust-LMI design")
