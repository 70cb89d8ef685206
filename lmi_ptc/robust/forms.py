"""The robust LMIs of an error system ((33) or the real loop) as CVXPY problems, and their
rechecks.

Each inequality is built by :mod:`lmi_ptc.inequalities` (the same builder
constrains the SDP and rechecks Clarabel's answer by eigenvalues) over a
:class:`~lmi_ptc.error_systems.ErrorSystem` (``model="paper"`` or ``"real"``):

:class:`QuadraticStabilityLmi`
    quadratic stability over the box of scale s (for (33) its etahat block),
    the test of the certified-scale bisection;
:class:`RobustDecayForm` and :class:`GevpLmi`
    the full robust decay LMI ``b He(P M(Theta)) + He(P D2) + kappa_a P <= 0``
    at a fixed box, rechecked, its least b for fixed P, and its SDP at fixed b.

Every SDP is a pure feasibility problem ``LMI <= -I`` (homogeneous in its
variables, so the normalization loses nothing): Clarabel's homogeneous
embedding then returns ``Solved`` inside the feasible range and a certificate
of infeasibility outside it; objectives such as ``max t`` make the optimum
degenerate and Clarabel stop at ``AlmostSolved`` (docs/conventions.md §5.2).

References
----------
Paper (33), (dV-final); Boyd et al., *Linear Matrix Inequalities in System and
Control Theory*, SIAM 1994, §5.1.
"""

from dataclasses import dataclass
from functools import cached_property

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from .._results import Result
from .. import inequalities as ineq
from ..eigen import inequality_residual
from ..error_systems import error_system, vertex_deviations
from ..exceptions import PencilError
from ..pencil import threshold
from ..solver import ACCEPTED, solve_sdp
from ..synthesis import lyapunov_equation_pair
from ..tolerances import VERTEX_N_LIMIT
from .common import is_strict, largest_eigenvalue_or_nan, positive_definite, symmetric_value
from .memory import check_gevp_memory, check_stability_memory

__all__ = ["BisectionStep", "QuadraticStabilityLmi", "RobustDecayForm", "GevpLmi"]


@dataclass(frozen=True, repr=False)
class BisectionStep(Result):
    """One LMI solve of a bisection.

    Attributes
    ----------
    variable : str
        ``"scale"`` (the delta_theta scale) or ``"b"``.
    value : float
        The scale or b tried.
    max_delta_theta : float
        ``max_k delta_theta_k`` at this step.
    certified : bool
        The eigenvalue recheck of Clarabel's solution holds strictly.
    status, outcome : str
        Clarabel's status and its outcome (:data:`lmi_ptc.solver.OUTCOME`).
    norm_P : float
        ``lambda_max(P)`` of Clarabel's solution under the normalization
        ``P >= I`` (large near the feasibility boundary); NaN without a solution.
    residual : float
        Largest ``inequality_residual`` over the LMI's blocks, rechecked
        (certified when below ``-CERTIFICATE_RTOL``); NaN without a solution.
    solve_time : float
    iterations : int
    extended_to : float
        Scale steps: the largest scale at which the same certificate (Pc and
        multipliers) still holds, from its pencil; the bisection's lower end
        moves (just below) there. b steps: the least b for the same P (and
        multipliers scaled with b), the pencil threshold; the upper end moves
        (just above) there. NaN when not certified.
    """

    variable: str
    value: float
    max_delta_theta: float
    certified: bool
    status: str
    outcome: str
    norm_P: float
    residual: float
    solve_time: float
    iterations: int
    extended_to: float = float("nan")

    _repr_fields = ("variable", "value", "certified", "status", "extended_to")


class QuadraticStabilityLmi:
    """Quadratic stability over the box of scale s (DPP: compiled once): the test of the
    certified-scale bisection.

    ``model="paper"``: the etahat block of (33), ``A = Ac``, uncertainty ``H diag(theta - 1) F``
    (nN-sized; the eps block ``A0`` does not depend on theta). ``model="real"``: the whole real
    loop, ``A = M(I)``, uncertainty ``E diag(theta - 1) Fb`` (2nN-sized; its eps block depends
    on theta, so there is no reduction).

    vertices:     ``He(P A) + s He(P E_v) <= -I`` for every vertex v;
    s-procedure:  ``M0 + s^2 N0 <= -I``
    (:func:`lmi_ptc.inequalities.quadratic_stability_sprocedure`);
    a feasibility problem (no objective). The LMI implies ``He(P A) < 0`` (the
    vertex matrices average to A; the S-procedure matrix contains ``He(P A)``
    plus a positive semidefinite term), hence ``P > 0`` because A is Hurwitz: no
    separate ``P >= I`` cone is needed (it would double the cost of the large
    problems).
    """

    def __init__(self, problem, d, method, model="paper"):
        self.problem, self.d, self.method, self.model = problem, d, method, model
        system = error_system(problem, d, model)
        self.m = system.m
        self.d2 = d[system.active] ** 2
        self.A, self.H, self.F = system.stability_system()
        check_stability_memory(model, method, self.A.shape[0], self.m)
        self.E = ([system.stability_perturbation(dev) for dev in vertex_deviations(d)]
                  if method == "vertices" else [])
        size = self.A.shape[0]
        self.P = P = cp.Variable((size, size), symmetric=True)
        self.s = cp.Parameter(nonneg=True)
        if method == "vertices":
            cons = []
            for E in self.E:
                t0, t1 = ineq.quadratic_stability_vertex(P, self.A, E)
                cons.append(t0 + self.s * t1 << -np.eye(size))
            self.lam, self.size, self.n_vertices = None, size, len(self.E)
        else:
            self.lam = cp.Variable(self.m)
            self.s2 = cp.Parameter(nonneg=True)
            M0, N0 = ineq.quadratic_stability_sprocedure(P, self.A, self.H, self.F, self.d2,
                                                         self.lam)
            M = M0 + self.s2 * N0
            cons = [0.5 * (M + M.T) << -np.eye(size + self.m)]
            self.size, self.n_vertices = size + self.m, 0
        self.prob = cp.Problem(cp.Minimize(0), cons)

    def _vertex_terms(self, P):
        return (ineq.quadratic_stability_vertex(P, self.A, E) for E in self.E)

    def residual(self, s, P, lam):
        """Eigenvalue recheck of the LMI at (P, lam); < -CERTIFICATE_RTOL certifies."""
        if self.method == "vertices":
            return max(inequality_residual(t0, s * t1) for t0, t1 in self._vertex_terms(P))
        M0, N0 = ineq.quadratic_stability_sprocedure(P, self.A, self.H, self.F, self.d2, lam)
        return inequality_residual(M0, s * s * N0)

    def extend(self, P, lam):
        """Largest scale at which (P, lam) keeps the LMI negative definite: a symmetric-definite
        pencil. vertices: ``min_v 1 / lambda_max(He(P E_v), -He(P A))``; s-procedure:
        ``1 / sqrt(lambda_max(N0, -M0))``. NaN when ``He(P A)`` (``M0``) is not negative
        definite."""
        try:
            if self.method == "vertices":
                mu = max(_top_generalized(t1, -t0) for t0, t1 in self._vertex_terms(P))
                return float(1.0 / mu) if mu > 0 else float("inf")
            M0, N0 = ineq.quadratic_stability_sprocedure(P, self.A, self.H, self.F, self.d2, lam)
            mu = _top_generalized(N0, -M0)
            return float(1.0 / np.sqrt(mu)) if mu > 0 else float("inf")
        except (np.linalg.LinAlgError, ValueError):
            return float("nan")

    def analytic_start(self):
        """A certificate without SDP: P from ``He(P A) = -I``; for the S-procedure
        ``Lam = 2 ||P H||^2 I``. With that Lam the S-procedure LMI holds for
        ``s < 1 / (2 max(d) ||P H||)`` (a norm bound); :meth:`extend` then gives the exact
        limit of this certificate."""
        if self.model == "paper":
            P, _ = lyapunov_equation_pair(self.problem, 1.0, 1.0)
        else:
            X = sla.solve_continuous_lyapunov(self.A.T, -np.eye(self.A.shape[0]))
            P = 0.5 * (X + X.T)
        lam = None
        if self.method == "s-procedure":
            lam = np.full(self.m, 2.0 * np.linalg.norm(P @ self.H, 2) ** 2)
        return P, lam

    def step(self, s, time_limit):
        """Solve at scale s: ``(BisectionStep, (SolveInfo,), P or None, lam or None)``."""
        self.s.value = s
        if self.method == "s-procedure":
            self.s2.value = s * s
        what = "etahat-block" if self.model == "paper" else "real-loop"
        info = solve_sdp(self.prob, f"{what} robust LMI ({self.method}, scale {s:.6g})",
                         time_limit=time_limit, raise_on_failure=False)
        P = lam = None
        residual, certified = float("nan"), False
        if info.outcome == ACCEPTED and self.P.value is not None:
            P = symmetric_value(self.P)
            lam = None if self.lam is None else np.array(self.lam.value, dtype=float)
            residual = float(self.residual(s, P, lam))
            certified = is_strict(residual) and positive_definite(P)
        step = BisectionStep("scale", float(s), float(s * self.d.max()), certified, info.status,
                             info.outcome, largest_eigenvalue_or_nan(P), residual,
                             info.solve_time, info.iterations)
        return step, (info,), P, lam


def _top_generalized(A, B):
    """Largest eigenvalue of the symmetric-definite pencil (A, B), B > 0."""
    return sla.eigh(A, B, eigvals_only=True, subset_by_index=[B.shape[0] - 1] * 2)[0]


class RobustDecayForm:
    """The full robust decay LMI of an error system (``model``: (33) or the real loop) at a
    fixed box ``|theta_k - 1| <= delta_theta_k`` (numpy: rechecks and pencil thresholds).

    Its vertex form is :func:`lmi_ptc.inequalities.robust_decay_vertex` at every
    ``M(Theta_v)``, its S-procedure form :func:`lmi_ptc.inequalities.robust_decay_sprocedure`.
    """

    def __init__(self, problem, delta_theta, kappa_a, *, model="paper"):
        self.problem, self.kappa_a, self.model = problem, kappa_a, model
        self.delta_theta = delta_theta
        self.system = error_system(problem, delta_theta, model)
        self.D2 = self.system.D2
        self.m = self.system.m

    @cached_property
    def vertex_matrices(self):
        """``M(Theta_v)`` at every vertex (built on first use: only the vertex form needs it)."""
        return self.system.vertex_matrices()

    def n_vertices(self, method):
        """The number of vertex LMIs of ``method`` (0 for the S-procedure)."""
        return len(self.vertex_matrices) if method == "vertices" else 0

    def constant_gain_D2(self):
        """D2 after t_f: the gain of (alpha0-t) is constant, d Lambda_r / dt = 0, no D terms
        ((47-1))."""
        return np.zeros_like(self.D2)

    def recheck(self, ledger, method, b, P, lam_hat):
        """Record the independent recheck of a certified P: an S-procedure P at every vertex
        (``robust_decay_vertices``, up to ``VERTEX_N_LIMIT`` uncertain followers)."""
        if method == "s-procedure" and self.m <= VERTEX_N_LIMIT:
            ledger.record("robust_decay_vertices", self.residual("vertices", b, P, None))

    def residual(self, method, b, P, lam_hat, D2=None):
        """Recheck of the robust decay LMI at b (``<= CERTIFICATE_RTOL`` holds,
        ``< -CERTIFICATE_RTOL`` strictly): vertices, the largest over the vertices;
        s-procedure, ``inequality_residual(b U, K_decay + K_lam)``. ``D2`` defaults to the
        system's (:meth:`constant_gain_D2` after t_f)."""
        D2 = self.D2 if D2 is None else D2
        if method == "vertices":
            return max(ineq.robust_decay_residuals(P, self.vertex_matrices, D2, self.kappa_a, b))
        U, K_decay, K_lam = ineq.robust_decay_sprocedure(P, self.system, self.kappa_a, lam_hat,
                                                         D2)
        return inequality_residual(b * U, K_decay + K_lam)

    def threshold_b(self, method, P, lam, D2=None):
        """Least b with the robust decay LMI for fixed P (and, S-procedure, multipliers
        ``b lam``): the pencil threshold; inf when the definite side is not definite. ``D2`` as
        for :meth:`residual`."""
        D2 = self.D2 if D2 is None else D2
        try:
            if method == "vertices":
                vals = []
                for M in self.vertex_matrices:
                    t0, t1 = ineq.robust_decay_vertex(P, M, D2, self.kappa_a)
                    t = threshold(t1, -t0)
                    if not t.certified:
                        return np.inf
                    vals.append(t.value)
                return float(max(vals))
            U, K_decay, K_lam = ineq.robust_decay_sprocedure(P, self.system, self.kappa_a, lam,
                                                             D2)
            t = threshold(K_decay, -(U + K_lam))
            return float(t.value) if t.certified else np.inf
        except PencilError:
            return np.inf


class GevpLmi:
    """The full robust decay LMI at fixed b, divided by b (beta = 1/b; DPP: compiled once).

    vertices: ``He(P M_v) + beta (He(P D2) + kappa_a P) <= -I`` and ``He(P M_v) <= 0``;
    s-procedure: ``U + beta K_decay + K_lam <= -I`` and ``U + K_lam <= 0``; both with
    ``Pc >= I``, ``P0t >= I`` (``P = blockdiag(Pc, P0t)``; the real loop: a full ``P >= I``)
    and no objective. The second
    constraint is the GEVP's positivity condition: with it, P certified at b is, rescaled,
    certified at every b' > b, so the set of certified b is an interval ``[b_min, inf)``. The
    multipliers of the LMI not divided by b are ``b lam``.
    """

    def __init__(self, form, method):
        self.form, self.method = form, method
        nN, m = form.problem.nN, form.m
        check_gevp_memory(form.model, method, nN, m)
        Zv = np.zeros((nN, nN))
        self.beta = cp.Parameter(nonneg=True)
        if form.model == "paper":   # V = etahat' Pc etahat + eps' P0t eps, as (35)
            self.Pc = Pc = cp.Variable((nN, nN), symmetric=True)
            self.P0t = P0t = cp.Variable((nN, nN), symmetric=True)
            P = cp.bmat([[Pc, Zv], [Zv, P0t]])
            cons = [Pc >> np.eye(nN), P0t >> np.eye(nN)]
        else:                       # the real loop couples etahat and eps: a full P
            self.Pc, self.P0t = cp.Variable((2 * nN, 2 * nN), symmetric=True), None
            P = self.Pc
            cons = [P >> np.eye(2 * nN)]
        if method == "vertices":
            for M in form.vertex_matrices:
                HX, AP = ineq.robust_decay_vertex(P, M, form.D2, form.kappa_a)
                cons += [HX + self.beta * AP << -np.eye(2 * nN), HX << 0]
            self.lam, self.size, self.n_vertices = None, 2 * nN, len(form.vertex_matrices)
        else:
            self.lam = cp.Variable(m)
            U, K_decay, K_lam = ineq.robust_decay_sprocedure(P, form.system, form.kappa_a,
                                                             self.lam, form.D2)
            M1, M0 = U + self.beta * K_decay + K_lam, U + K_lam
            cons += [0.5 * (M1 + M1.T) << -np.eye(2 * nN + m), 0.5 * (M0 + M0.T) << 0]
            self.size, self.n_vertices = 2 * nN + m, 0
        self.prob = cp.Problem(cp.Minimize(0), cons)

    def step(self, b, time_limit):
        """Solve at b: ``(BisectionStep, (SolveInfo,), P or None, b lam or None)``."""
        self.beta.value = 1.0 / b
        info = solve_sdp(self.prob, f"robust decay LMI ({self.method}, b = {b:.6g})",
                         time_limit=time_limit, raise_on_failure=False)
        P = lam_hat = None
        residual, certified = float("nan"), False
        if info.outcome == ACCEPTED and self.Pc.value is not None:
            P = (symmetric_value(self.Pc) if self.P0t is None else
                 sla.block_diag(symmetric_value(self.Pc), symmetric_value(self.P0t)))
            lam_hat = None if self.lam is None else b * np.array(self.lam.value, dtype=float)
            residual = float(self.form.residual(self.method, b, P, lam_hat))
            certified = is_strict(residual) and positive_definite(P)
        step = BisectionStep("b", float(b), float("nan"), certified, info.status, info.outcome,
                             largest_eigenvalue_or_nan(P), residual, info.solve_time,
                             info.iterations)
        return step, (info,), P, lam_hat
