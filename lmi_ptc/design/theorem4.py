"""Theorem 4: practical prescribed-time consensus with the saturated gain (alpha0-t)."""

from dataclasses import dataclass, fields

import numpy as np

from .._results import format_value
from .._validation import check_problem, flag, prescribed_time_split
from .. import inequalities as ineq
from ..eigenbasis import Eigenbasis
from ..model import he
from ..tolerances import DEFAULT_MARGIN
from .certificates import Ledger, certify_on_returned, finish
from .theorem3 import (OutputFeedbackDesign, check_initial_value_inputs, design_output_feedback,
                       initial_lyapunov_value)

__all__ = ["PracticalDesign", "design_practical"]


@dataclass(frozen=True, repr=False)
class PracticalDesign(OutputFeedbackDesign):
    """Theorem 4 design: practical prescribed time with the saturated gain (alpha0-t).

    Adds to :class:`~lmi_ptc.design.OutputFeedbackDesign` (whose ``b`` here meets both stages):

    Attributes
    ----------
    t_f, delta : float
        ``T = t_f + delta``.
    b_before : float
        b from (b), valid before t_f.
    b_star : float
        b from (B), valid after t_f.
    gamma : float
        ``kappa_a - kappa_b (t_f + delta)``; (Kp) needs ``gamma > 0``.
    kappa_a_min : float
        ``kappa_b (t_f + delta)``: (Kp) holds for every kappa_a above it.
    V0 : float or None
        Initial value of ``V = etahat' Pc etahat + c eps' P0 eps``.
    omega_radius : float or None
        Radius of Omega at t_f, (omega) (None without V0).
    """

    t_f: float = float("nan")
    delta: float = float("nan")
    b_before: float = float("nan")
    b_star: float = float("nan")
    gamma: float = float("nan")
    kappa_a_min: float = float("nan")
    V0: float = None
    omega_radius: float = None

    _repr_fields = ("b", "b_star", "gamma", "omega_radius", "certified", "model")

    def summary(self):
        """The Theorem 3 report of the design, then the Theorem 4 constants."""
        return "\n".join([super().summary(), (
            f"Theorem 4: b_before = {format_value(self.b_before)}, b_star = "
            f"{format_value(self.b_star)}, b = {format_value(self.b)}, gamma = "
            f"{format_value(self.gamma)}, kappa_a_min = {format_value(self.kappa_a_min)}, "
            f"omega radius = {format_value(self.omega_radius)}")])


def _b_both_stages(problem, base, basis, ledger):
    """b valid before t_f, (b), and after it, (B) with (47-1): ``(b, b_star)``, both certified
    at b on the returned matrices."""
    returned = dict(Pc=base.Pc, P0=base.P0, HcA=he(problem.times_Ac(base.Pc)),
                    H0A=he(problem.times_A0(base.P0)))
    star_returned = ineq.matrix_b_star(problem, base.c1, base.kappa_a, **returned)
    star = (star_returned if basis is None
            else ineq.matrix_b_star(problem, base.c1, base.kappa_a, **returned, basis=basis))
    b_star = float("nan")
    if np.isfinite(base.c):
        vals = [t.value for t in star.thresholds() if np.isfinite(t.value)]
        b_star = max(max(vals), problem.T) if vals else float("nan")
    b = max(base.b, b_star) if np.isfinite(base.b) and np.isfinite(b_star) else float("nan")
    if np.isfinite(b):
        # b only grows from each stage's threshold, and Q_b1 <= 0, so both inequalities hold at b.
        b = certify_on_returned(ledger, b, star_returned)
        before = ineq.matrix_b(problem, base.c1, base.kappa_a, **returned)
        ledger.recheck("b", before.threshold_residual(b))
    else:
        ledger.fail("b_star", "(B) is not defined")
    return b, b_star


def design_practical(problem, *, c1, kappa_a, t_f, delta, x0=None, xhat0=None, V0=None, Pc=None,
                     P0=None, synthesis=None, margin=DEFAULT_MARGIN, objective="allowable",
                     method="decomposed", strict=True, time_limit=None):
    """Theorem 4: practical prescribed-time consensus with the saturated gain (alpha0-t).

    ``b`` must satisfy (b) before ``t_f`` and (B) after it; the design takes
    the larger of the two. (Kp) asks ``kappa_a > kappa_b (t_f + delta)``;
    ``gamma`` is the margin and (omega) the radius of Omega at t_f.

    Parameters
    ----------
    problem : ConsensusProblem
        Its ``T`` must equal ``t_f + delta``.
    c1, kappa_a, Pc, P0, synthesis, margin, objective, method, strict, time_limit
        As for :func:`lmi_ptc.design.design_output_feedback`.
    t_f, delta : float
        > 0.
    x0, xhat0 : (N + 1, n) array_like, optional
        Initial states (leader first) for V(0); or give ``V0`` directly.

    Returns
    -------
    PracticalDesign

    References
    ----------
    Paper, Theorem 4: (alpha0-t), (b), (B) with (47-1), (Kp), (omega), (59-1).
    """
    check_problem(problem)
    t_f, delta = prescribed_time_split(problem, t_f, delta)
    strict = flag(strict, "strict")
    V0 = check_initial_value_inputs(problem, x0, xhat0, V0)   # before the SDPs
    base = design_output_feedback(problem, c1=c1, kappa_a=kappa_a, Pc=Pc, P0=P0,
                                  synthesis=synthesis, margin=margin, objective=objective,
                                  method=method, strict=False, time_limit=time_limit)
    ledger = Ledger(base.certificates, base.notes)
    basis = Eigenbasis.of(problem, base.synthesis)
    b, b_star = _b_both_stages(problem, base, basis, ledger)
    kp, gamma, kappa_a_min = ineq.kp_residual(base.kappa_a, base.kappa_b, problem.T)
    ledger.record("Kp", kp, f"kappa_a = {base.kappa_a:g} but kappa_b (t_f + delta) = "
                            f"{kappa_a_min:.6g}; choose kappa_a > {kappa_a_min:.6g}")
    inherited = {f.name: getattr(base, f.name) for f in fields(OutputFeedbackDesign)}
    inherited.update(b=b, **ledger.fields())
    if x0 is not None:
        V0 = initial_lyapunov_value(OutputFeedbackDesign(**inherited), x0, xhat0)
    radius = None
    if V0 is not None and np.isfinite(b) and gamma > 0:
        lmin = (basis.lambda_min(base.c) if basis is not None else
                min(np.linalg.eigvalsh(base.Pc)[0], base.c * np.linalg.eigvalsh(base.P0)[0]))
        radius = ineq.omega_radius(delta, problem.T, gamma, b, V0, lmin)
    design = PracticalDesign(**inherited, t_f=t_f, delta=delta, b_before=base.b, b_star=b_star,
                             gamma=gamma, kappa_a_min=kappa_a_min, V0=V0, omega_radius=radius)
    return finish(design, ledger, strict, "the Theorem 4 design")
