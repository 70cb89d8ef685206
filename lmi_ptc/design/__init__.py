"""Design procedures of Theorems 2, 3 and 4, every constant with its certificate.

================  ==================================================================
``certificates``  the registry of inequalities, the ledger, the strict policy
``constants``     every constant of Theorem 3 for given Pc, P0 (dense or eigenbasis)
``theorem2``      state feedback, (17), (26), (kappa)
``theorem3``      output feedback, (58), (59-A), (c), (b), (kappa-1), (allowable)
``theorem4``      the saturated gain (alpha0-t), (B), (Kp), (omega)
``real_loop``     whether a design's own V also decreases along the real loop
================  ==================================================================

The inequalities themselves are built in :mod:`lmi_ptc.inequalities`. Every
constant comes with the residual of its matrix inequality on the matrices the
design returns (docs/conventions.md §4); with ``strict=True`` (default) a
certificate that fails raises :class:`~lmi_ptc.exceptions.NotCertifiedError`.
The certificates of Theorems 3 and 4 are of the paper's error system (33)
(``design.model == "paper"``).
"""
from .._lazy import lazy_names

#: Where each public name lives, imported on first use (lmi_ptc._lazy).
_WHERE = {
    "CERTIFICATES": ".certificates", "REMEDIES": ".certificates",
    "StateFeedbackDesign": ".theorem2", "design_state_feedback": ".theorem2",
    "OutputFeedbackDesign": ".theorem3", "design_output_feedback": ".theorem3",
    "initial_lyapunov_value": ".theorem3",
    "RealLoopCheck": ".real_loop", "real_loop_check": ".real_loop",
    "PracticalDesign": ".theorem4", "design_practical": ".theorem4",
}

__all__ = [
    "CERTIFICATES",
    "REMEDIES",
    "OutputFeedbackDesign",
    "StateFeedbackDesign",
    "PracticalDesign",
    "design_output_feedback",
    "design_state_feedback",
    "design_practical",
    "initial_lyapunov_value",
    "RealLoopCheck",
    "real_loop_check",
]

__getattr__, __dir__ = lazy_names(__name__, _WHERE)
