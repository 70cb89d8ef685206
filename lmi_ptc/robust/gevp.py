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
                          PHI_WEIGHT_STEPS)
from .bisection import Bracket, back_off
from .common import (DEFAULT_KAPPA_A, check_model, check_spectrum, check_vertex_count,
                     is_strict, resolve_method, resolve_sensitivity, uniform_box_note)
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
    P : (2nN, 2nN) ndarray, EigenbasisMatrix or None
        The Lyapunov matrix of ``V = xi' P xi``, ``xi = [etahat; eps]``: block diagonal
        ``blockdiag(Pc, P0t)`` for the paper's model (as (35)), full for the real loop; for
        ``method="eigenbasis"`` an :class:`~lmi_ptc.eigenbasis.EigenbasisMatrix` (one block per
        piece of the spectrum, ``P.toarray()`` the dense matrix); None when no b was certified.
    Pc, P0t : (nN, nN) ndarray or None
        The diagonal blocks of P for the paper's model (None for the real loop and for the
        eigenbasis method, whose blocks are ``blockdiag(Pc_mu, P0t_mu)``).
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
        The weight of Young's inequality that gives kappa_b (the real loop, and every
        eigenbasis design; NaN otherwise).
    spectrum : SpectralSet or None
        ``method="eigenbasis"``: what the certificate covers, every distinct eigenvalue of Lbar
        (``spectrum.mode == "eigenvalues"``) or an enclosure of the spectrum (``"interval"``);
        None for the other methods.
    box_note : str
        ``method="eigenbasis"`` with a box that is not uniform: it is certified through the
        uniform box of its largest entry (``delta_theta`` is that box; sufficient).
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
    spectrum: object = None
    box_note: str = ""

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
        return "\n".join([head, *self._eigenbasis_lines(),
                          format_table(["certificate", "residual", ""], rows),
                          f"assumes: {self.assumption}", self.certified_line()])

    def _eigenbasis_lines(self):
        """What an eigenbasis design covers: the spectrum, its pieces, a non-uniform box."""
        if self.method != "eigenbasis" or self.spectrum is None:
            return []
        sp = self.spectrum
        covered = (f"every eigenvalue of Lbar ({sp.n_atoms} distinct)" if sp.mode == "eigenvalues"
                   else "an enclosure of the spectrum of Lbar")
        pieces = "" if self.P is None else f" in {len(self.P.pieces)} pieces"
        return [f"eigenbasis: {covered} on [{sp.lower:.6g}, {sp.upper:.6g}]{pieces}, one "
                f"{self.lmi_size}-sized LMI each"] + ([self.box_note] if self.box_note else [])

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
        lam = None if self.multipliers is None else self.multipliers * (b / self.b)
        return float(self.form().residual(self.method, b, self.P, lam))

    def form(self):
        """The robust decay LMI this design certifies, as its numpy form: a
        :class:`~lmi_ptc.robust.forms.RobustDecayForm`, or for the eigenbasis method a
        :class:`~lmi_ptc.robust.spectral.SpectralForm`."""
        if self.method == "eigenbasis":
            from .spectral import SpectralForm
            return SpectralForm(self.problem, self.max_delta_theta, self.kappa_a, self.model,
                                self.spectrum)
        return RobustDecayForm(self.problem, self.delta_theta, self.kappa_a, model=self.model)

    @cached_property
    def lyapunov(self):
        """``V = xi' P xi`` as a :class:`~lmi_ptc.lyapunov.QuadraticLyapunov` (block diagonal for
        the paper's model, full for the real loop, in the eigenbasis for the eigenbasis method);
        None without a certified P."""
        if self.P is None:
            return None
        if self.model == "paper" and self.Pc is not None:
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


def _young_kappa(rho, young, ledger):
    """kappa_b from Young's inequality (:func:`lmi_ptc.inequalities.phi_young`; ``young(w)`` its
    inequality at weight w) with the weight that minimizes it (golden-section search in log w,
    kappa_b(w) convex), recorded; ``(kappa_b, weight)``. ``rho = ||A_rho||_2``."""
    if rho == 0:   # rho = 0: Phi vanishes (Assumption 1), kappa_b = 0 with nothing to bound
        return 0.0, float("nan")

    def value(logw):
        t = young(float(np.exp(logw))).blocks[0].threshold()
        return t.value if t.certified else np.inf

    span = PHI_WEIGHT_DECADES * np.log(10.0)
    lo, hi = np.log(rho) - span, np.log(rho) + span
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
    return solve_threshold(ledger, young(float(np.exp(logw))))[0], float(np.exp(logw))


def _design_kappa(form, method, P, ledger):
    """``(kappa_b_tilde, kappa_b, weight, Pc, P0t)`` of a certified P: (kappa-1) with ``c P0 ->
    P0t`` for (33)'s block-diagonal P, Young's inequality for the real loop's full P and for
    every eigenbasis design (its bound commutes with the eigenbasis, docs/conventions.md §9)."""
    from .spectral import rho_norm
    problem, nan = form.problem, float("nan")
    if form.model == "paper" and method != "eigenbasis":
        nN = problem.nN
        Pc, P0t = P[:nN, :nN], P[nN:, nN:]
        kbt, kb = _direct_kappa(problem, Pc, P0t, ledger)
        return kbt, kb, nan, Pc, P0t
    rho = rho_norm(problem)
    if method == "eigenbasis":   # block by block, each standing for its eigenvalues
        blocks, counts = P.blocks, form.piece_counts(P)
        if P.affine:
            # both ends of every piece, each standing for the piece's eigenvalues: Young's bound
            # is an LMI in the block (a Schur complement), so holding at the ends of an affine
            # piece it holds along it
            blocks = P.end_blocks().reshape(-1, *P.blocks.shape[1:])
            counts = None if counts is None else np.repeat(counts, 2)
        kb, weight = _young_kappa(rho, lambda w: ineq.phi_young(blocks, form.system, rho, w,
                                                                counts), ledger)
    else:
        kb, weight = _young_kappa(rho, lambda w: ineq.phi_young(P, form.system, rho, w), ledger)
    return nan, kb, weight, None, None


def robust_design(form, method, construction, b, P, lam_hat, *, b_lower=float("nan"),
                  gamma=float("nan"), n_vertices=0, lmi_size=0, solves=(), log=(), t0,
                  failure_note="", box_note=""):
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
        ledger.record("robust_decay", form.residual(method, b, P, lam_hat),
                      f"method {method}, model {form.model}")
        form.recheck(ledger, method, b, P, lam_hat)
        kbt, kb, weight, Pc, P0t = _design_kappa(form, method, P, ledger)
    return RobustDesign(
        problem=problem, method=method, construction=construction, delta_theta=form.delta_theta,
        kappa_a=form.kappa_a, P=P, Pc=Pc, P0t=P0t, b=float(b), b_lower=float(b_lower),
        gamma=float(gamma), multipliers=lam_hat, kappa_b_tilde=float(kbt), kappa_b=float(kb),
        **ledger.fields(), n_vertices=n_vertices, lmi_size=lmi_size, solves=tuple(solves),
        log=tuple(log), wall_time=time.perf_counter() - t0, model=form.model, phi_weight=weight,
        spectrum=getattr(form, "sset", None), box_note=box_note)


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
        step, infos, P, lam_hat = self.lmi.step(b, self.time_limit)
        self.infos.extend(infos)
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


def _decay_lmi(problem, dtheta, kappa_a, model, method, spectrum):
    """The numpy form and the SDP at fixed b of the robust decay LMI in ``method``, and the
    eigenbasis method's note on a box that is not uniform."""
    if method == "eigenbasis":
        from .spectral import SpectralForm, SpectralGevpLmi, spectral_set
        form = SpectralForm(problem, dtheta.max(), kappa_a, model,
                            spectral_set(problem.network, spectrum))
        return form, SpectralGevpLmi(form), uniform_box_note(dtheta)
    form = RobustDecayForm(problem, dtheta, kappa_a, model=model)
    return form, GevpLmi(form, method), ""


def min_b_gevp(problem, *, delta_theta=None, kappa_a=DEFAULT_KAPPA_A, method="auto",
               b_rtol=B_RTOL, b_max=B_MAX, strict=True, time_limit=None, model="paper",
               progress=None, spectrum="auto"):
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
    method : {"auto", "vertices", "s-procedure", "eigenbasis"}
        As for :func:`lmi_ptc.robust.certified_delta_theta`. ``"eigenbasis"``: one
        (2n + 1)-sized GEVP step per piece of the spectrum of Lbar (docs/conventions.md §9),
        the least b the largest of the pieces' (exact for a uniform box against the full-block
        S-procedure; a box that is not uniform through the uniform box of its largest entry,
        said in ``box_note``); P an :class:`~lmi_ptc.eigenbasis.EigenbasisMatrix`, kappa_b from
        Young's inequality for either model.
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
    spectrum : {"auto", "eigenvalues", "interval"}
        The eigenbasis method: cover every distinct eigenvalue of Lbar (exact), or a rigorous
        enclosure of its spectrum (scalable; sufficient); ``"auto"`` the eigenvalues up to
        ``EXACT_SPECTRUM_MAX_N`` followers (:func:`lmi_ptc.robust.spectral.spectral_set`).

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
    spectrum = check_spectrum(spectrum)
    dtheta = resolve_sensitivity(problem, delta_theta)
    m = int((dtheta > 0).sum())
    method = resolve_method(method, problem, dtheta, model)
    check_vertex_count(m, method)
    if m == 0 and method != "eigenbasis":
        method = "vertices"  # exact sensors: both forms are the single LMI at theta = 1
    if b_max < problem.T:
        raise ModelError(f"b_max = {b_max:g} must be at least T = {problem.T:g}")
    form, lmi, box_note = _decay_lmi(problem, dtheta, kappa_a, model, method, spectrum)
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
                           log=search.log, t0=t0, failure_note=failure, box_note=box_note)
    return finish(design, Ledger(design.certificates, design.notes), strict,
                  "the direct robust-LMI design")
