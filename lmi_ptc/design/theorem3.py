"""Theorem 3: observer-based output feedback, prescribed-time exact consensus."""

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .._results import format_table, format_value
from .._validation import (check_c1, check_problem, finite_array, flag, given_spd_matrix,
                           optional_time_limit, positive_real)
from ..eigenbasis import Eigenbasis
from ..exceptions import ModelError
from ..lyapunov import QuadraticLyapunov
from ..synthesis import SynthesisResult, synthesize_output_feedback
from ..tolerances import DEFAULT_MARGIN, SUMMARY_VERTEX_LIMIT
from .certificates import DesignResult, Ledger, finish
from .constants import theorem3_constants
from .real_loop import real_loop_check

__all__ = ["OutputFeedbackDesign", "design_output_feedback", "initial_lyapunov_value",
           "initial_error_state", "initial_states", "check_initial_value_inputs"]

#: The certificates of a Theorem 3 design, in the order of its report.
THEOREM3_CERTIFICATES = ("lyapunov_Pc", "lyapunov_P0", "delta_Ac", "delta_A0", "c", "b",
                         "kappa_b_tilde", "kappa_b")


@dataclass(frozen=True, repr=False)
class OutputFeedbackDesign(DesignResult):
    """Theorem 3 design: output feedback with unknown sensor sensitivity.

    Every constant certifies the paper's error system (33) (``model == "paper"``):
    its V decreases as (dV-final) says along (33), which is not the closed loop
    that runs (docs/findings.md).

    Attributes
    ----------
    problem : ConsensusProblem
    c1, kappa_a : float
    Pc, P0 : (nN, nN) ndarray
    delta_Ac, delta_A0 : float
        (59-A).
    c : float
        (c).
    b_pencil : float
        Largest finite eigenvalue of the (b) pencil ``sigma(Q_b2, -Q_b1)`` (with the eigenbasis,
        of its blocks).
    b : float
        ``max(b_pencil, T)``, (b); raised to the returned matrices' own threshold when the
        blocks' value does not hold on them (docs/conventions.md §4).
    delta_theta_bound : float
        The paper's bound ``1 / |Pc Ag|`` with the Frobenius norm, (allowable).
    delta_theta_bound_spectral : float
        ``1 / ||Pc Ag||_2``.
    delta_theta_scale_exact : float
        ``1 / ||Pc Ag kron(I_dtheta, I_n)||_2``: the largest factor by which the
        delta_theta profile may be scaled under the exact condition of (49-2).
    allowable : bool
        The exact condition ``||Pc Ag kron(I_dtheta, I_n)||_2 <= 1``.
    kappa_b_tilde, kappa_b : float
        (kappa-1).
    certificates : dict
        name -> residual (see :data:`lmi_ptc.design.CERTIFICATES`).
    failed : tuple of str
    notes : dict
        name -> why it failed.
    certified : bool
    synthesis : SynthesisResult or None
        None when Pc and P0 were given.
    structure : str
        ``"eigenbasis"`` when Pc and P0 came with their Laplacian-eigenbasis
        blocks: (58), (59-A) for P0, (b) and (Matrix-K)'s eps block are then
        solved block by block; (58) for Pc and (b) are certified on the
        returned Pc and P0 all the same (docs/conventions.md §4);
        ``"dense"`` when every inequality was handled as a full matrix.
    model : str
        The error system the certificates are of: ``"paper"``, (33).
    """

    problem: object
    c1: float
    kappa_a: float
    Pc: np.ndarray
    P0: np.ndarray
    delta_Ac: float
    delta_A0: float
    c: float
    b: float
    b_pencil: float
    delta_theta_bound: float
    delta_theta_bound_spectral: float
    delta_theta_scale_exact: float
    allowable: bool
    kappa_b_tilde: float
    kappa_b: float
    synthesis: SynthesisResult = None
    structure: str = "dense"
    model: str = "paper"

    _repr_fields = ("c", "b", "kappa_b", "delta_theta_bound", "allowable", "certified", "model")

    def real_loop_check(self):
        """Whether this design's own V also decreases along the real loop (it certifies (33)):
        :func:`lmi_ptc.design.real_loop.real_loop_check`."""
        return real_loop_check(self)

    @cached_property
    def lyapunov(self):
        """``V = etahat' Pc etahat + c eps' P0 eps`` (35) as a
        :class:`~lmi_ptc.lyapunov.QuadraticLyapunov`."""
        Pc, P0 = self.require_matrices("Pc", "P0")
        return QuadraticLyapunov(blocks=(Pc, float(self.c) * P0))

    def summary(self):
        """The certificate table, the allowable-sensitivity bounds and the synthesis account
        (what ``lmi-ptc design`` prints)."""
        lines = [self.certificate_table(THEOREM3_CERTIFICATES)]
        if self.b_pencil != self.b:
            lines.append(f"b = max(b_pencil, T) with b_pencil = {format_value(self.b_pencil)}")
        dmax = float(self.problem.delta_theta.max())
        rows = [["1/|Pc Ag|_F (paper, Frobenius)", format_value(self.delta_theta_bound),
                 format_value(dmax <= self.delta_theta_bound)],
                ["1/||Pc Ag||_2 (spectral)", format_value(self.delta_theta_bound_spectral),
                 format_value(dmax <= self.delta_theta_bound_spectral)],
                ["exact: ||Pc Ag kron(I_dtheta, I_n)||_2 <= 1",
                 f"profile x {format_value(self.delta_theta_scale_exact)}",
                 format_value(self.allowable)]]
        lines.append(f"allowable sensitivity, max delta_theta = {dmax:g}: "
                     + ("allowable" if self.allowable else "NOT allowable")
                     + " by the exact condition (the two norm bounds are sufficient only: a NO "
                     "there is not a failure)")
        lines.append(format_table(["bound", "value", "met"], rows))
        if self.synthesis is not None:
            lines.append(self.synthesis.summary())
        lines.append(f"error system certified: {self.model} ((33) of the paper)")
        lines.append(self._real_loop_line())
        lines.append(f"assumes: {self.assumption}")
        lines.append(self.certified_line())
        return "\n".join(lines)


    def _real_loop_line(self):
        if int((self.problem.delta_theta > 0).sum()) > SUMMARY_VERTEX_LIMIT:
            return "along the real loop: not checked here (call design.real_loop_check())"
        if self.Pc is None or self.P0 is None:
            return "along the real loop: not checked (the design was loaded without its matrices)"
        check = self.real_loop_check()
        return ("along the real loop this design's V " + ("also decreases" if check.holds else
                "does NOT decrease as (dV-final) says") + f" (vertex residual {check.residual:.3g}"
                f" over {check.n_vertices} vertices; lmi_ptc.design_real_loop certifies the real "
                "loop)")


def lyapunov_pair(problem, c1, Pc, P0, margin, objective, method, time_limit, synthesis=None):
    """``(Pc, P0, synthesis)`` of a design: from ``synthesis``, given, or synthesized from (58)."""
    if synthesis is not None:
        if Pc is not None or P0 is not None:
            raise ModelError("give either synthesis or Pc and P0, not both")
        if not isinstance(synthesis, SynthesisResult) or synthesis.inequality != "(58)":
            raise ModelError("synthesis must be a SynthesisResult of (58) "
                             "(from lmi_ptc.synthesize_output_feedback)")
        if synthesis.Pc.shape != (problem.nN, problem.nN):
            raise ModelError(f"synthesis.Pc has shape {synthesis.Pc.shape}; this problem needs "
                             f"({problem.nN}, {problem.nN})")
        return synthesis.Pc, synthesis.P0, synthesis
    if (Pc is None) != (P0 is None):
        raise ModelError("give both Pc and P0, or neither (then they are synthesized from (58))")
    if Pc is None:
        synth = synthesize_output_feedback(problem, c1=c1, margin=margin, objective=objective,
                                           method=method, time_limit=time_limit)
        return synth.Pc, synth.P0, synth
    return (given_spd_matrix(Pc, "Pc", problem.nN), given_spd_matrix(P0, "P0", problem.nN), None)


def design_output_feedback(problem, *, c1, kappa_a, Pc=None, P0=None, synthesis=None,
                           margin=DEFAULT_MARGIN, objective="allowable", method="decomposed",
                           strict=True, time_limit=None):
    """Theorem 3: observer-based output feedback, prescribed-time exact consensus.

    Computes ``delta_Ac, delta_A0`` (59-A), ``c`` (c), ``b`` (b), the three
    allowable-sensitivity bounds (allowable) and ``kappa_b_tilde, kappa_b``
    (kappa-1), each with its certificate (docs/conventions.md §3–4).

    Parameters
    ----------
    problem : ConsensusProblem
    c1 : float
        In (0, 1), (58).
    kappa_a : float
        > 0, the decay rate of (dV-final).
    Pc, P0 : (nN, nN) array_like, optional
        Used as given (after checks of shape, symmetry and definiteness; (58)
        is then a certificate). When omitted they are synthesized.
    synthesis : SynthesisResult, optional
        A synthesis of (58) to use instead of synthesizing (instead of Pc, P0).
        When it kept its eigenbasis blocks (decomposed and Lyapunov methods),
        the inequalities that are block diagonal in that basis are certified
        block by block (``structure == "eigenbasis"``, docs/conventions.md §6).
    margin, objective, method, time_limit
        Passed to :func:`lmi_ptc.synthesis.synthesize_output_feedback`.
    strict : bool
        Raise :class:`~lmi_ptc.exceptions.NotCertifiedError` when a certificate fails.

    Returns
    -------
    OutputFeedbackDesign

    References
    ----------
    Paper, Theorem 3: (58), (59-A), (Matrix-C), (c), (Matrix-b), (b),
    (kappa-1), (Matrix-K), (allowable) with the exact condition of (49-2),
    and the decay (dV-final) that they certify.

    Examples
    --------
    >>> from lmi_ptc.examples import paper_problem
    >>> d = design_output_feedback(paper_problem(), c1=0.9, kappa_a=0.001)
    >>> d.certified, round(d.b, 2)
    (True, 149.46)
    """
    check_problem(problem)
    c1 = check_c1(c1)
    kappa_a = positive_real(kappa_a, "kappa_a")
    strict, time_limit = flag(strict, "strict"), optional_time_limit(time_limit)
    Pc, P0, synth = lyapunov_pair(problem, c1, Pc, P0, margin, objective, method, time_limit,
                                  synthesis)
    basis = Eigenbasis.of(problem, synth)
    ledger = Ledger()
    consts = theorem3_constants(problem, Pc, P0, c1, kappa_a, ledger, basis)
    design = OutputFeedbackDesign(problem=problem, c1=c1, kappa_a=kappa_a, Pc=Pc, P0=P0, **consts,
                                  **ledger.fields(), synthesis=synth,
                                  structure="dense" if basis is None else "eigenbasis")
    return finish(design, ledger, strict, "the Theorem 3 design")


def initial_lyapunov_value(design, x0, xhat0=None):
    """``V(0) = etahat' Pc etahat + c eps' P0 eps`` at t = 0, (35) with (29) (the design's own
    V, ``design.lyapunov``).

    Parameters
    ----------
    design : OutputFeedbackDesign or RobustDesign
    x0 : (N + 1, n) array_like
        Initial states, leader first.
    xhat0 : (N + 1, n) array_like, optional
        Initial observer states (default zero: the paper gives none).

    Returns
    -------
    float
    """
    return design.lyapunov.value(initial_error_state(design.problem, design.b, x0, xhat0))


def initial_error_state(problem, b, x0, xhat0=None):
    """``(etahat(0), eps(0))`` of (29) at ``r(0) = b / T``, from checked initial states (leader
    first; the observers start at zero when ``xhat0`` is None)."""
    x0, xhat0 = initial_states(problem, x0, xhat0)
    lam = (b / problem.T) ** np.arange(problem.n, 0, -1, dtype=float)
    etahat = ((xhat0[1:] - xhat0[0]) * lam).ravel()
    return etahat, ((x0[1:] - x0[0]) * lam).ravel() - etahat


def initial_states(problem, x0, xhat0=None):
    """``x0`` and ``xhat0`` (zero when None) checked: finite, shape (N + 1, n), leader first."""
    N, n = problem.N, problem.n
    x0 = finite_array(x0, "x0")
    if x0.shape != (N + 1, n):
        raise ModelError(f"x0 must have shape ({N + 1}, {n}) (leader first); got {x0.shape}")
    xhat0 = np.zeros_like(x0) if xhat0 is None else finite_array(xhat0, "xhat0")
    if xhat0.shape != (N + 1, n):
        raise ModelError(f"xhat0 must have shape ({N + 1}, {n}) (leader first); got {xhat0.shape}")
    return x0, xhat0


def check_initial_value_inputs(problem, x0, xhat0, V0):
    """The practical designs' V(0) inputs checked before any SDP: ``x0`` (with ``xhat0``) or
    ``V0`` (> 0), not both, and no ``xhat0`` without ``x0``. Returns ``V0`` (checked or None)."""
    if x0 is not None and V0 is not None:
        raise ModelError("give the initial states x0 (and xhat0) or V0 = V(0), not both")
    if xhat0 is not None and x0 is None:
        raise ModelError("xhat0 is used with x0 (V(0) from the initial states); x0 is missing")
    if x0 is not None:
        initial_states(problem, x0, xhat0)
    return None if V0 is None else positive_real(V0, "V0")
