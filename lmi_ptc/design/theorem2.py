"""Theorem 2: state feedback with exact sensitivity, b from (26), kappa_1, kappa_2 from (kappa)."""

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .._validation import check_problem, flag, given_spd_matrix, optional_time_limit, positive_real
from .. import inequalities as ineq
from ..lyapunov import QuadraticLyapunov
from ..model import he
from ..synthesis import SynthesisResult, synthesize_state_feedback
from ..tolerances import DEFAULT_MARGIN
from .certificates import DesignResult, Ledger, finish, solve_threshold

__all__ = ["StateFeedbackDesign", "design_state_feedback"]


@dataclass(frozen=True, repr=False)
class StateFeedbackDesign(DesignResult):
    """Theorem 2 design: state feedback, exact sensitivity.

    Attributes
    ----------
    problem : ConsensusProblem
    kappa_0 : float
    Pc : (nN, nN) ndarray
        From (17).
    b_pencil : float
        ``sigma_max(Q1, -Q2)``, (26).
    b : float
        ``max(b_pencil, T)``.
    kappa_2, kappa_1 : float
        (kappa).
    certificates, failed, notes, certified, synthesis
        As for :class:`~lmi_ptc.design.OutputFeedbackDesign`.
    """

    problem: object
    kappa_0: float
    Pc: np.ndarray
    b: float
    b_pencil: float
    kappa_2: float
    kappa_1: float
    synthesis: SynthesisResult = None

    _repr_fields = ("b", "kappa_2", "kappa_1", "certified")

    @cached_property
    def lyapunov(self):
        """``V_c = eta' Pc eta`` (12) as a :class:`~lmi_ptc.lyapunov.QuadraticLyapunov`."""
        return QuadraticLyapunov(blocks=self.require_matrices("Pc"))

    def summary(self):
        """The certificate table (what ``lmi-ptc design`` prints for Theorem 2)."""
        entries = ("lyapunov_Ac", "lyapunov_D", ("b_state", "b"), "kappa_2", "kappa_1")
        return "\n".join([self.certificate_table(entries), self.certified_line()])


def design_state_feedback(problem, *, kappa_0, Pc=None, margin=DEFAULT_MARGIN, objective="trace",
                          method="decomposed", strict=True, time_limit=None):
    """Theorem 2: state feedback with b from (26) and kappa_1, kappa_2 from (kappa).

    Parameters
    ----------
    problem : ConsensusProblem
        ``delta_theta`` is not used (exact sensitivity).
    kappa_0 : float
        > 0, the decay rate in (14).
    Pc : array_like, optional
        Used as given (then (17) is a certificate); otherwise synthesized from
        (17) with :func:`lmi_ptc.synthesis.synthesize_state_feedback`.
    margin, objective, method, time_limit
        Passed to the synthesis.
    strict : bool
        Raise :class:`~lmi_ptc.exceptions.NotCertifiedError` when a certificate fails.

    Returns
    -------
    StateFeedbackDesign

    References
    ----------
    Paper, Theorem 2: (17), (14), (26), (Matrix-P), (kappa).
    """
    check_problem(problem)
    kappa_0 = positive_real(kappa_0, "kappa_0")
    strict, time_limit = flag(strict, "strict"), optional_time_limit(time_limit)
    if Pc is None:
        synth = synthesize_state_feedback(problem, margin=margin, objective=objective,
                                          method=method, time_limit=time_limit)
        Pc = synth.Pc
    else:
        synth = None
        Pc = given_spd_matrix(Pc, "Pc", problem.nN)
    ledger = Ledger()
    HcA, HcD = he(Pc @ problem.Ac), he(Pc @ problem.D)
    lyap_ac, lyap_d = ineq.lyapunov_17(HcA, HcD)
    ledger.record("lyapunov_Ac", lyap_ac.residual())
    ledger.record("lyapunov_D", lyap_d.residual())
    b, b_pencil = solve_threshold(ledger, ineq.matrix_14(Pc, HcA, HcD, kappa_0, problem.T))
    k2, _ = solve_threshold(ledger, ineq.matrix_p_kappa_2(Pc, problem.A_rho))
    if np.isfinite(k2):
        k1, _ = solve_threshold(ledger, ineq.matrix_p_kappa_1(Pc, k2))
    else:
        k1 = float("nan")
        ledger.fail("kappa_1", "kappa_2 is not defined")
    design = StateFeedbackDesign(problem=problem, kappa_0=kappa_0, Pc=Pc, b=b, b_pencil=b_pencil,
                                 kappa_2=k2, kappa_1=k1, **ledger.fields(), synthesis=synth)
    return finish(design, ledger, strict, "the Theorem 2 design")
