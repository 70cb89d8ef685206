"""The largest sensitivity error certified by the direct robust LMI of (33), and the design there.

Acl of (33) is block upper triangular and its eps block A0 does not depend on
theta, so the full robust condition holds for some P0t (large: Schur
complement) and some b iff the etahat block alone is quadratically stable over
the box (docs/conventions.md §5.2). :func:`certified_delta_theta` bisects on
that nN-sized LMI (:class:`~lmi_ptc.robust.forms.QuadraticStabilityLmi`), then builds the
full design from the certificate (:func:`schur_design`). For the real loop
(``model="real"``, docs/conventions.md §8) the eps block depends on theta and
there is no such reduction: the bisection is on the quadratic stability of the
whole 2nN system, and its certificate P is itself the design's Lyapunov matrix
(:func:`direct_design`). With ``method="eigenbasis"`` the test is the cover of the spectrum of
Lbar by small block LMIs (:class:`~lmi_ptc.robust.spectral.SpectralStabilityLmi`,
docs/conventions.md §9), for either model.

References
----------
Paper (33), (Ag), (allowable), (49-2), (52), (kappa-1), (58-1); Boyd et al. 1994, §5.1.
"""

from dataclasses import dataclass, replace
import time

import numpy as np
import scipy.linalg as sla

from .._progress import reporter
from .._results import Result
from .._validation import (check_problem, flag, optional_time_limit, positive_int, positive_real,
                           relative_tolerance)
from ..eigenbasis import EigenbasisMatrix
from ..tolerances import (ANALYTIC_START_BACKOFF, DESIGN_ATTEMPTS, GAIN_FACTOR, GAIN_MIN_RTOL,
                          GAMMA_B_SLACK, GAMMA_DECADES, HURWITZ_BRACKET_RTOL, SCALE_RTOL)
from .bisection import Bracket, back_off
from .common import (DEFAULT_KAPPA_A, check_model, check_spectrum, check_vertex_count, is_strict,
                     largest_eigenvalue_or_nan, resolve_method, resolve_profile,
                     uniform_box_note)
from .forms import BisectionStep, QuadraticStabilityLmi, RobustDecayForm
from .gevp import RobustDesign, robust_design
from .hurwitz import hurwitz_limit
from .spectral import SpectralForm, SpectralStabilityLmi, spectral_set

__all__ = ["CertifiedSensitivity", "certified_delta_theta", "design_form", "schur_design",
           "direct_design"]


def _with_observer_block(Pc, p0, gamma):
    """``P = blockdiag(Pc, gamma kron(I_N, p0))``: dense, or for an eigenbasis certificate Pc
    (n-sized blocks) the eigenbasis matrix with blocks ``blockdiag(Pc_j, gamma p0)`` (the
    observer block ``kron(I_N, p0)`` is the same in every basis)."""
    if isinstance(Pc, EigenbasisMatrix):
        ends = [[sla.block_diag(B, gamma * p0) for B in pair] for pair in Pc.end_blocks()]
        ends = np.array(ends)
        return EigenbasisMatrix(Pc.network, Pc.n, Pc.pieces, ends[:, 0], Pc._eigenvalue_piece,
                                blocks_hi=ends[:, 1] if Pc.affine else None)
    return sla.block_diag(Pc, np.kron(np.eye(Pc.shape[0] // p0.shape[0]), gamma * p0))


def _norm2(P):
    return P.lambda_max() if isinstance(P, EigenbasisMatrix) else np.linalg.norm(P, 2)


def _gamma_grid_values(form, method, Pc, p0, lam_eta):
    """b(gamma) for ``P = blockdiag(Pc, gamma kron(I_N, p0))`` on quarter decades of
    ``GAMMA_DECADES`` times ``||Pc|| / ||p0||``, stopped once b has levelled off; returns
    ``(gammas, values)``."""
    g0 = _norm2(Pc) / np.linalg.norm(p0, 2)
    gammas = g0 * 10.0 ** np.arange(GAMMA_DECADES[0], GAMMA_DECADES[1] + 0.01, 0.25)
    values = np.full(gammas.size, np.inf)
    for i, g in enumerate(gammas):
        values[i] = form.threshold_b(method, _with_observer_block(Pc, p0, g), lam_eta)
        # b(gamma) does not increase with gamma (a larger P0t only shrinks the Schur complement of
        # the coupling): stop after two decades without a gain of GAMMA_B_SLACK / 10.
        if i >= 8 and np.isfinite(values[i]) and \
                values[i] >= values[i - 8] * (1.0 - 0.1 * GAMMA_B_SLACK):
            break
    return gammas, values


def _sizes(form, method, t0):
    """The size fields of a design built from a certificate (no SDP of its own)."""
    if method == "eigenbasis":
        lmi_size = 2 * form.problem.n + 1
    else:
        lmi_size = 2 * form.problem.nN + (form.m if method == "s-procedure" else 0)
    return dict(n_vertices=form.n_vertices(method), lmi_size=lmi_size, t0=t0)


def design_form(problem, dtheta, kappa_a, model, method, sset=None):
    """The numpy form of the robust decay LMI a design from a certificate is rechecked on: the
    dense :class:`~lmi_ptc.robust.forms.RobustDecayForm`, or for the eigenbasis method the
    :class:`~lmi_ptc.robust.spectral.SpectralForm` over the spectral set ``sset``."""
    if method == "eigenbasis":
        return SpectralForm(problem, float(np.max(dtheta)), kappa_a, model, sset)
    return RobustDecayForm(problem, dtheta, kappa_a, model=model)


def schur_design(form, Pc, lam_eta, method, t0, box_note=""):
    """Full design of (33) from the etahat-block certificate: ``P = blockdiag(Pc, gamma P0)``, b
    the exact threshold.

    ``P0 = kron(I_N, p0)``, ``He(p0 (A - G'C)) = -I`` (Lyapunov equation on the observer block).
    For the S-procedure the etahat-block multipliers ``Lam`` are kept and the full LMI's are
    ``b Lam``. b decreases towards a limit as gamma grows while kappa_b grows with gamma (the
    eps-etahat cross term of (kappa-1)), so gamma is the smallest grid value whose b is within
    ``GAMMA_B_SLACK`` of the least b on the grid.
    """
    problem = form.problem
    p0 = sla.solve_continuous_lyapunov(problem.observer_block.T, -np.eye(problem.n))
    p0 = 0.5 * (p0 + p0.T)
    gammas, values = _gamma_grid_values(form, method, Pc, p0, lam_eta)
    sizes = _sizes(form, method, t0)
    if not np.any(np.isfinite(values)):
        note = ("no P0t = gamma P0 makes -He(P Acl) definite for the etahat-block certificate Pc "
                f"(gamma / (||Pc|| / ||P0||) from 1e{GAMMA_DECADES[0]:g} to "
                f"1e{GAMMA_DECADES[1]:g})")
        return robust_design(form, method, "schur", float("nan"), None, None, failure_note=note,
                             box_note=box_note, **sizes)
    best = np.nanmin(np.where(np.isfinite(values), values, np.nan))
    k = int(np.flatnonzero(values <= best * (1.0 + GAMMA_B_SLACK))[0])
    gamma = float(gammas[k])
    b = max(float(values[k]), problem.T)
    lam_hat = None if method == "vertices" else b * lam_eta
    return robust_design(form, method, "schur", b, _with_observer_block(Pc, p0, gamma), lam_hat,
                         gamma=gamma, box_note=box_note, **sizes)


def direct_design(form, P, lam, method, t0, box_note=""):
    """Full real-loop design from a quadratic-stability certificate P of the real loop: the same
    P, b the exact pencil threshold of the robust decay LMI for it (finite, since
    ``He(P M(Theta_v)) < 0``), multipliers ``b lam`` for the S-procedure and the eigenbasis
    method, kappa_b from Young's inequality."""
    sizes = _sizes(form, method, t0)
    b = form.threshold_b(method, P, lam)
    if not np.isfinite(b):
        return robust_design(form, method, "direct", float("nan"), None, None, failure_note=(
            "the quadratic-stability certificate P does not make -He(P M) definite"),
            box_note=box_note, **sizes)
    b = max(float(b), form.problem.T)
    lam_hat = None if method == "vertices" else b * lam
    return robust_design(form, method, "direct", b, P, lam_hat, box_note=box_note, **sizes)


@dataclass(frozen=True, repr=False)
class CertifiedSensitivity(Result):
    """Largest sensitivity error certified by the direct robust LMI of (33).

    Attributes
    ----------
    problem : ConsensusProblem
    method : str
    profile : (N,) ndarray
        The direction d: the box is ``|theta_k - 1| <= s d_k``.
    profile_note : str
        Where d came from (e.g. "uniform profile of ones (problem.delta_theta is zero)").
    scale : float
        Largest scale certified (the etahat-block LMI with an eigenvalue-checked
        Pc); 0 when none was.
    max_delta_theta : float
        ``scale * max(d)``.
    scale_upper, max_delta_theta_upper : float
        Smallest scale tried and not certified (``1 / max d``, the end of the
        allowed range, when every step was certified).
    converged : bool
        The bracket reached relative width ``rtol``.
    capped : bool
        No trial scale failed: the upper end is ``1 / max d``, the end of the
        allowed range (delta_theta < 1), not a limit of the LMI.
    design_scale, design_max_delta_theta : float
        Where the full design was built: the largest certified trial scale
        whose design passes its eigenvalue recheck, at most ``scale`` (NaN
        without a design).
    Pc, P0t : ndarray or None
        The paper's model: the full design at ``design_scale``, ``P = blockdiag(Pc, P0t)``
        satisfies ``b He(P Acl) + He(P D2) + kappa_a P <= 0`` over that box
        (without the design: ``Pc = Pc_stability``, ``P0t = None``). The real loop: None (its
        design's P is full, see ``P``).
    b, kappa_b : float
        From the full design (NaN without it).
    Pc_stability : ndarray or None
        The quadratic-stability certificate at ``scale``: for (33) the etahat block,
        ``He(Pc (Ac + Ag kron(Theta - I, I_n))) < 0`` over the box; for the real loop the whole
        ``He(P M(Theta)) < 0`` (2nN).
    multipliers : ndarray or None
        S-procedure multipliers of that certificate.
    design : RobustDesign or None
        ``construction = "schur"``.
    statuses : tuple of SolveInfo
        Every Clarabel solve of the scale bisection.
    log : tuple of BisectionStep
    n_vertices, lmi_size : int
    wall_time : float
        Seconds, the design included.
    model : str
        The error system certified: ``"paper"``, (33), or ``"real"``, the closed loop that runs.
    P : ndarray, EigenbasisMatrix or None
        The design's Lyapunov matrix (``blockdiag(Pc, P0t)`` for (33), full for the real loop;
        an :class:`~lmi_ptc.eigenbasis.EigenbasisMatrix` for the eigenbasis method, whose
        ``Pc_stability`` is one too).
    spectrum : SpectralSet or None
        ``method="eigenbasis"``: what its certificate covers (every distinct eigenvalue of Lbar,
        or an enclosure of the spectrum); the box is then the uniform one of the profile's
        largest entry (``profile_note`` says so when the profile is not uniform).
    """

    problem: object
    method: str
    profile: np.ndarray
    profile_note: str
    scale: float
    max_delta_theta: float
    scale_upper: float
    max_delta_theta_upper: float
    converged: bool
    capped: bool
    design_scale: float
    design_max_delta_theta: float
    Pc: np.ndarray
    P0t: np.ndarray
    b: float
    kappa_b: float
    Pc_stability: np.ndarray
    multipliers: np.ndarray
    design: RobustDesign
    statuses: tuple
    log: tuple
    n_vertices: int
    lmi_size: int
    wall_time: float
    model: str = "paper"
    P: np.ndarray = None
    spectrum: object = None

    _repr_fields = ("method", "max_delta_theta", "max_delta_theta_upper", "converged", "b",
                    "model")

    @property
    def delta_theta(self):
        """The certified box: ``scale * profile``, or for the eigenbasis method the uniform box
        ``scale * max(profile)`` (which contains it)."""
        if self.method == "eigenbasis":
            return np.full(self.profile.size, self.max_delta_theta)
        return self.scale * self.profile


class _ScaleSearch:
    """The bisection on the scale of :func:`certified_delta_theta`: certified below its limit."""

    def __init__(self, lmi, d, s_cap, hi0, rtol, time_limit, report):
        self.lmi, self.d, self.s_cap, self.rtol, self.time_limit = lmi, d, s_cap, rtol, time_limit
        self.report = report
        self.bracket = Bracket(+1, certified=0.0, outer_default=hi0)
        self.bracket.certificate = (None, None)
        self.points = []       # (scale, Pc, lam) of every certificate, ascending
        self.log, self.infos = [], []
        self.gain = float("nan")   # how far the last certificate extended beyond its trial scale

    def extend(self, s, Pc, lam):
        """Move to the certificate's own limit (slightly inside, delta_theta < 1) when it
        rechecks strictly; ``(new scale, the certificate's limit)``."""
        s_ext = self.lmi.extend(Pc, lam)
        if np.isnan(s_ext):
            return s, float("nan")
        target = back_off(min(s_ext, self.s_cap), s, +1,
                          lambda x: is_strict(self.lmi.residual(x, Pc, lam)))
        return (s if target is None else target), s_ext

    def analytic_start(self):
        """Lower end: the Lyapunov certificate ``He(Pc Ac) = -I`` (no SDP), extended."""
        Pc0, lam0 = self.lmi.analytic_start()
        if Pc0 is None:      # the eigenbasis method has none: the search starts from 0
            return
        s0, s0_ext = self.extend(0.0, Pc0, lam0)
        if s0 > 0:
            self.bracket.certify(s0, (Pc0, lam0))
            self.gain = s0
            self.points.append((s0 * (1.0 - ANALYTIC_START_BACKOFF), Pc0, lam0))
            self.log.append(BisectionStep(
                "scale", s0, s0 * float(self.d.max()), True, "analytic", "Lyapunov equation",
                largest_eigenvalue_or_nan(Pc0), float(self.lmi.residual(s0, Pc0, lam0)), 0.0, 0,
                s0_ext))

    def next_trial(self):
        lo, rtol = self.bracket.certified, self.rtol
        mid = self.bracket.midpoint(4.0)
        if np.isfinite(self.gain) and self.gain > GAIN_MIN_RTOL * lo:
            # The remaining gap is comparable to the last extension: try just beyond it (at least
            # rtol beyond lo, so that a negative answer can close the bracket).
            mid = min(mid, lo + max(GAIN_FACTOR * self.gain, 1.01 * rtol * lo / (1.0 - rtol)))
        return mid

    def attempt(self, s):
        step, infos, Pc, lam = self.lmi.step(s, self.time_limit)
        self.infos.extend(infos)
        if step.certified:
            new, s_ext = self.extend(s, Pc, lam)
            step = replace(step, extended_to=s_ext)
            self.gain = new - s
            self.bracket.certify(new, (Pc, lam))
            self.points.append((s, Pc, lam))
        else:
            self.bracket.fail(s)
        self.log.append(step)
        self.report.step(f"max delta_theta {s * float(self.d.max()):.6g}: "
                         + ("certified" if step.certified else "not certified"))

    def run(self, max_iter):
        self.analytic_start()
        for _ in range(max_iter):
            if self.bracket.converged(self.rtol):
                break
            self.attempt(self.next_trial())


def _upper_end(problem, d, s_cap, model):
    """``min(1 / max d, 2 s_u)``, ``s_u`` the Hurwitz limit of the two uniform vertices
    ``theta = 1 +- s d`` (necessary, so the factor 2 keeps the SDPs, not this bound, deciding)."""
    m = int((d > 0).sum())
    signs = np.vstack([np.ones((1, m)), -np.ones((1, m))])
    _, hu, _ = hurwitz_limit(problem, d, signs, HURWITZ_BRACKET_RTOL, model)
    return min(s_cap, 2.0 * hu) if np.isfinite(hu) else s_cap


def _design_near_limit(form_at, points, method, model, box_note):
    """The design from the certified trial scales, the largest first, until one passes its
    recheck (at most ``DESIGN_ATTEMPTS``): :func:`schur_design` for (33), :func:`direct_design`
    for the real loop, each on ``form_at(scale)``; ``(design or None, its scale)``."""
    rd, design_scale = None, float("nan")
    for s_k, Pc_k, lam_k in reversed(points[-DESIGN_ATTEMPTS:]):
        build = schur_design if model == "paper" else direct_design
        rd = build(form_at(s_k), Pc_k, lam_k, method, time.perf_counter(), box_note)
        design_scale = s_k
        if rd.certified:
            break
    return rd, design_scale


def _stability_lmi(problem, d, method, model, spectrum, time_limit):
    """The scale search's test in ``method``, its upper end, its spectral set (None unless the
    eigenbasis method) and the note on a box that is not uniform."""
    s_cap = 1.0 / d.max()
    if method == "eigenbasis":
        sset = spectral_set(problem.network, spectrum)
        lmi = SpectralStabilityLmi(problem, float(d.max()), model, sset, time_limit)
        return lmi, s_cap, sset, uniform_box_note(d)
    lmi = QuadraticStabilityLmi(problem, d, method, model)
    return lmi, _upper_end(problem, d, s_cap, model), None, ""


def certified_delta_theta(problem, *, method="auto", profile=None, kappa_a=DEFAULT_KAPPA_A,
                          rtol=SCALE_RTOL, max_iter=60, design=True, time_limit=None,
                          model="paper", progress=None, spectrum="auto"):
    """Largest delta_theta scale certified by the direct robust LMI, and the design there.

    ``model="paper"`` certifies the paper's error system (33) (below); ``model="real"`` the
    closed loop that runs (docs/conventions.md §8): the same bisection on the quadratic
    stability of the whole real-loop matrix ``M(Theta)`` over the box (2nN-sized; 2nN + m with
    the S-procedure), and the design from its certificate (:func:`direct_design`,
    ``construction="direct"``).

    Bisects on the scale s of the profile d (the box ``|theta_k - 1| <= s d_k``)
    with the etahat-block test ``He(Pc (Ac + Ag kron(Theta - I, I_n))) < 0`` —

    * ``method="vertices"``: at all 2^m vertices (m uncertain followers, at
      most ``VERTEX_N_LIMIT``), nN-sized LMIs;
    * ``method="s-procedure"``: one LMI of size nN + m with diagonal
      multipliers, ``Ag kron(Theta - I, I_n) = H diag(theta - 1) F``
      (sufficient, hence at most the vertex scale).

    Each step is the feasibility problem ``LMI <= -I``; it certifies the scale
    only when the eigenvalue recheck of Clarabel's Pc holds strictly (and
    Pc > 0). A step that Clarabel finds infeasible, at which it fails or whose
    solution fails the recheck counts as *not certified at this scale*: the
    upper end of the bracket moves down, so failures can only make the result
    smaller, never uncertified.

    The bracket and the steps, chosen to need few SDPs:

    * upper end: ``min(1 / max d, 2 s_u)`` with ``s_u`` the Hurwitz limit of
      the two uniform vertices (:func:`lmi_ptc.robust.constant_theta_limit`
      stays an independent check);
    * lower end: the Lyapunov certificate ``He(Pc Ac) = -I`` (S-procedure
      multipliers ``2 ||Pc H||^2 I``), no SDP;
    * every certificate is extended to the largest scale at which it still
      holds, from a symmetric-definite pencil, backed off by
      ``EXTEND_BACKOFFS`` and rechecked (:mod:`lmi_ptc.robust.bisection`);
    * the next trial is the (geometric, while the bracket is wide) midpoint,
      or — nearer — the lower end plus ``GAIN_FACTOR`` times the last
      extension, but at least ``rtol`` beyond it.

    Then, with ``design=True``, the full design near the certified scale
    (:func:`schur_design`, ``construction="schur"``, eigenvalues only), built
    from the certificates Clarabel returned at the certified trial scales, the
    largest first, until one passes its eigenvalue recheck (at most
    ``DESIGN_ATTEMPTS``; ``design_scale`` says which). b grows without bound
    towards the limit; :func:`lmi_ptc.robust.min_b_gevp` gives the least b at
    any smaller sensitivity.

    Parameters
    ----------
    problem : ConsensusProblem
    method : {"auto", "vertices", "s-procedure", "eigenbasis"}
        ``"eigenbasis"``: one (2n + 1)-sized LMI (n + 1 for (33)'s etahat block) per piece of
        the spectrum of Lbar with a full-block multiplier, exact for a uniform box; a profile
        that is not uniform is certified through the uniform box of its largest entry
        (docs/conventions.md §9). ``"s-procedure"``: one LMI of size nN + m (2nN + m for the
        real loop) with diagonal multipliers, instead of 2^m vertex LMIs. ``"vertices"`` is
        exact for quadratic stability for at most ``VERTEX_N_LIMIT`` uncertain followers.
        ``"auto"`` (default): the eigenbasis method for a uniform profile, the S-procedure for
        another while its LMI is small, the eigenbasis method beyond
        (:func:`lmi_ptc.robust.common.resolve_method`). The result's ``method`` says which
        form was used.
    profile : None, "uniform" or (N,) array_like
        The direction d. Default ``problem.delta_theta``; when that is all
        zero, a uniform profile of ones (with a warning, and said so in
        ``profile_note``).
    kappa_a : float
        For the design, > 0.
    rtol : float
        Relative width of the final scale bracket.
    max_iter : int
        Most bisection steps.
    design : bool
        Build the full design at the certified scale.
    time_limit : float, optional
        Clarabel's time limit per solve, seconds.
    model : {"paper", "real"}
        The error system certified.
    progress : None, bool or callable
        Progress of the bisection (the library never prints): None or False (default)
        silent; True a tqdm bar when tqdm is installed (silent without it); a callable
        ``progress(done, total, message)`` is called after each SDP step (``total = max_iter``,
        the message the trial max delta_theta and whether it is certified), before the design
        and once more with ``done == total`` at the end.
    spectrum : {"auto", "eigenvalues", "interval"}
        The eigenbasis method: cover every distinct eigenvalue of Lbar (exact), or a rigorous
        enclosure of its spectrum (sufficient; few pieces on well-connected networks, many on
        long paths); ``"auto"`` the eigenvalues up to ``EXACT_SPECTRUM_MAX_N`` followers
        (:func:`lmi_ptc.robust.spectral.spectral_set`).

    Returns
    -------
    CertifiedSensitivity

    Raises
    ------
    ModelError
        Bad arguments; ``method="vertices"`` with more than ``VERTEX_N_LIMIT``
        uncertain followers.
    MemoryBudgetError
        The LMI would not fit in the memory budget (:func:`lmi_ptc.solver.sdp_memory`),
        before it is built; the message names the estimate and the form that fits.

    References
    ----------
    Paper (33), (Ag), (allowable), (49-2), (52), (kappa-1), (58-1); docs/conventions.md §5.2;
    Boyd et al. 1994, §5.1.
    """
    t0 = time.perf_counter()
    check_problem(problem)
    kappa_a = positive_real(kappa_a, "kappa_a")
    rtol = relative_tolerance(rtol, "rtol")
    max_iter = positive_int(max_iter, "max_iter")
    design, time_limit = flag(design, "design"), optional_time_limit(time_limit)
    model = check_model(model)
    d, note = resolve_profile(problem, profile)
    spectrum = check_spectrum(spectrum)
    method = resolve_method(method, problem, d, model)
    check_vertex_count(int((d > 0).sum()), method)
    if method == "eigenbasis" and uniform_box_note(d):
        note = f"{note}; {uniform_box_note(d)}"
    lmi, hi0, sset, box_note = _stability_lmi(problem, d, method, model, spectrum, time_limit)
    s_cap = 1.0 / d.max()
    dmax = float(d.max())
    with reporter(progress, max_iter, "certified delta_theta") as report:
        search = _ScaleSearch(lmi, d, s_cap, hi0, rtol, time_limit, report)
        search.run(max_iter)
        lo, hi = search.bracket.certified, search.bracket.outer
        Pc_stab, lam_stab = search.bracket.certificate
        if design:
            report.note(f"the design near max delta_theta {lo * dmax:.6g}")
        def form_at(scale):
            return design_form(problem, scale * d, kappa_a, model, method, sset)
        rd, design_scale = (_design_near_limit(form_at, search.points, method, model, box_note)
                            if design else (None, float("nan")))
        report.finish(f"certified max delta_theta {lo * dmax:.6g}")
    if rd is not None and rd.P is not None:
        Pc_out, P0t_out, b_out, kb_out = rd.Pc, rd.P0t, rd.b, rd.kappa_b
    else:
        Pc_out, P0t_out, b_out, kb_out = (Pc_stab if model == "paper" else None), None, \
            float("nan"), float("nan")
    return CertifiedSensitivity(
        problem=problem, method=method, profile=d, profile_note=note, scale=float(lo),
        max_delta_theta=float(lo * dmax), scale_upper=float(hi),
        max_delta_theta_upper=float(hi * dmax), converged=search.bracket.converged(rtol),
        capped=bool(hi == s_cap and not [x for x in search.bracket.failed if x > lo]),
        design_scale=float(design_scale), design_max_delta_theta=float(design_scale * dmax),
        Pc=Pc_out, P0t=P0t_out, b=float(b_out), kappa_b=float(kb_out), Pc_stability=Pc_stab,
        multipliers=lam_stab, design=rd, statuses=tuple(search.infos), log=tuple(search.log),
        n_vertices=lmi.n_vertices, lmi_size=lmi.size, wall_time=time.perf_counter() - t0,
        model=model, P=None if rd is None else rd.P, spectrum=sset)
