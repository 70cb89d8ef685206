"""Designs certified for the closed loop that runs: Theorem 3 and Theorem 4 for the real loop.

The paper's designs certify its error system (33); the real loop differs from it by two terms
(docs/conventions.md §8, docs/findings.md). :func:`design_real_loop` certifies the real loop
with the machinery of the direct robust LMI: a full ``P`` (``V = xi' P xi``), the least b of

``b He(P M(Theta_v)) + He(P D2) + kappa_a P <= 0`` at every vertex (or its S-procedure form),

kappa_b from Young's inequality (:func:`lmi_ptc.inequalities.phi_young`), so that
``dV/dtau <= -(kappa_a - kappa_b / alpha) V`` along the real loop for every theta(t) in the box
and (dV-final)'s argument gives prescribed-time convergence of the real loop — with the
leader at rest at the origin (the only case in which exact consensus under unknown
sensitivity is possible). With ``t_f`` and ``delta`` the gain is the saturated one of
(alpha0-t) and the design is Theorem 4's for the real loop: b must also satisfy the
constant-gain condition ``b He(P M(Theta_v)) + kappa_a P <= 0`` after t_f ((47-1)'s analogue),
(Kp) asks ``kappa_a > kappa_b (t_f + delta)``, and (omega) bounds the error at t_f.

References
----------
Paper (dV-final), (alpha0-t), (47-1), (B), (Kp), (omega); docs/conventions.md §8.
"""

from dataclasses import dataclass, fields


from .._results import format_value
from .._validation import check_problem, flag, prescribed_time_split
from .. import inequalities as ineq
from ..design.certificates import Ledger, finish
from ..design.theorem3 import check_initial_value_inputs, initial_error_state
from ..exceptions import ModelError
from ..tolerances import B_MAX, B_RTOL
from .common import DEFAULT_KAPPA_A
from .gevp import RobustDesign, min_b_gevp

__all__ = ["RobustPracticalDesign", "design_real_loop"]

@dataclass(frozen=True, repr=False)
class RobustPracticalDesign(RobustDesign):
    """A real-loop design with the saturated gain (alpha0-t) (Theorem 4 for the real loop).

    Adds to :class:`~lmi_ptc.robust.RobustDesign` (whose ``b`` here meets both stages):

    Attributes
    ----------
    t_f, delta : float
        ``T = t_f + delta``.
    b_before, b_star : float
        The least b for this P before t_f (the robust decay LMI) and after it (constant gain,
        no D terms).
    gamma, kappa_a_min : float
        ``kappa_a - kappa_b T`` and ``kappa_b T``; (Kp) needs ``gamma > 0`` (``gamma`` is
        Theorem 4's margin here, as for :class:`~lmi_ptc.design.PracticalDesign`: the Schur
        factor that a :class:`~lmi_ptc.robust.RobustDesign` of (33) keeps there does not exist
        for the real loop's full P).
    V0, omega_radius : float or None
        ``V(0) = xi(0)' P xi(0)`` and the radius of Omega at t_f, (omega) with
        ``lambda_min(P)``.
    """

    t_f: float = float("nan")
    delta: float = float("nan")
    b_before: float = float("nan")
    b_star: float = float("nan")
    kappa_a_min: float = float("nan")
    V0: float = None
    omega_radius: float = None

    is_practical = True
    _repr_fields = ("method", "b", "b_star", "kappa_b", "gamma", "certified", "model")

    def summary(self):
        """The robust design's report, then the constants of the two stages."""
        return "\n".join([super().summary(), (
            f"Theorem 4 for the real loop: b_before = {format_value(self.b_before)}, b_star = "
            f"{format_value(self.b_star)}, b = {format_value(self.b)}, gamma = "
            f"{format_value(self.gamma)}, kappa_a_min = {format_value(self.kappa_a_min)}, "
            f"omega radius = {format_value(self.omega_radius)}")])


def _after_tf(base, ledger):
    """b_star of the constant-gain stage for the design's P (multipliers scaled with b), and the
    certificates of both stages at ``b = max(b_before, b_star)``."""
    pb = base.problem
    form = base.form()
    after = form.constant_gain_D2()
    lam = None if base.multipliers is None else base.multipliers / base.b
    b_star = max(float(form.threshold_b(base.method, base.P, lam, D2=after)), pb.T)
    b = max(base.b, b_star)
    lam_b = None if lam is None else b * lam
    ledger.record("robust_decay", form.residual(base.method, b, base.P, lam_b),
                  f"method {base.method}, model {base.model}, before t_f")
    ledger.record("b_star", form.residual(base.method, b, base.P, lam_b, D2=after),
                  "(47-1) for the real loop: b He(P M) + kappa_a P <= 0 after t_f")
    return b, b_star, lam_b


def _practical(base, t_f, delta, x0, xhat0, V0, strict):
    ledger = Ledger(base.certificates, base.notes)
    b, b_star, lam_b = _after_tf(base, ledger)
    kp, gamma, kappa_a_min = ineq.kp_residual(base.kappa_a, base.kappa_b, base.problem.T)
    ledger.record("Kp", kp, f"kappa_a = {base.kappa_a:g} but kappa_b (t_f + delta) = "
                            f"{kappa_a_min:.6g}; choose kappa_a > {kappa_a_min:.6g}")
    if x0 is not None:
        V0 = base.lyapunov.value(initial_error_state(base.problem, b, x0, xhat0))
    radius = None
    if V0 is not None and gamma > 0:
        radius = ineq.omega_radius(delta, base.problem.T, gamma, b, V0,
                                   base.lyapunov.lambda_min())
    inherited = {f.name: getattr(base, f.name) for f in fields(RobustDesign)}
    inherited.update(b=b, multipliers=lam_b, gamma=gamma, **ledger.fields())
    design = RobustPracticalDesign(**inherited, t_f=t_f, delta=delta, b_before=base.b,
                                   b_star=b_star, kappa_a_min=kappa_a_min, V0=V0,
                                   omega_radius=radius)
    return finish(design, ledger, strict, "the real-loop practical design")


def design_real_loop(problem, *, kappa_a=DEFAULT_KAPPA_A, delta_theta=None, method="auto",
                     t_f=None, delta=None, x0=None, xhat0=None, V0=None, b_rtol=B_RTOL,
                     b_max=B_MAX, strict=True, time_limit=None, progress=None, spectrum="auto"):
    """A design certified for the real closed loop (Theorem 3, or with ``t_f`` Theorem 4).

    The least b of the real loop's robust decay LMI at the box ``delta_theta`` (default the
    problem's) with a full P (:func:`lmi_ptc.robust.min_b_gevp` with ``model="real"``), and
    kappa_b from Young's inequality; with ``t_f`` and ``delta`` (``T = t_f + delta``) also the
    constant-gain condition after t_f, (Kp) and (omega). Every certificate is rechecked by
    eigenvalues on the returned P.

    Parameters
    ----------
    problem : ConsensusProblem
    kappa_a : float
        The decay rate of (dV-final), > 0.
    delta_theta : float or (N,) array_like, optional
        The box; default ``problem.delta_theta``.
    method : {"auto", "vertices", "s-procedure", "eigenbasis"}
        ``"auto"`` (default): the eigenbasis method for a uniform box (one (2n + 1)-sized LMI
        per piece of the spectrum of Lbar, exact for it; docs/conventions.md §9), the
        S-procedure for another box while its 2nN + m LMI is small, the eigenbasis method
        through the uniform box of the largest entry beyond
        (:func:`lmi_ptc.robust.common.resolve_method`). The real loop's vertex LMIs are
        2nN-sized: on the example both full forms certify the same box, the vertices about 80
        times slower (docs/benchmarks.md, robust LMIs).
    spectrum : {"auto", "eigenvalues", "interval"}
        The eigenbasis method: every distinct eigenvalue of Lbar, or an enclosure of the
        spectrum (:func:`lmi_ptc.robust.spectral.spectral_set`).
    t_f, delta : float, optional
        The saturated gain of (alpha0-t); both or neither.
    x0, xhat0 : (N + 1, n) array_like, optional
        Initial states (leader first) for V(0), or ``V0`` directly (practical designs).
    b_rtol, b_max, strict, time_limit, progress
        As for :func:`lmi_ptc.robust.min_b_gevp` (progress: of its bisection on b; None,
        bool or a callable ``progress(done, total, message)``).

    Returns
    -------
    RobustDesign or RobustPracticalDesign
        ``model == "real"``; ``design.assumption`` states what it is certified under.

    Raises
    ------
    MemoryBudgetError
        The real loop's robust decay LMI (2nN + m-sized for the S-procedure) would not fit in
        the memory budget (:func:`lmi_ptc.solver.sdp_memory`; a path of 40 followers with
        n = 2 needs ~92 GiB), before it is built; the message names the form that fits.
    ModelError, NotCertifiedError
        As for :func:`lmi_ptc.robust.min_b_gevp`.

    Examples
    --------
    >>> from lmi_ptc.examples import paper_problem
    >>> d = design_real_loop(paper_problem(), kappa_a=0.001)
    >>> d.model, d.certified, d.method          # the example's box is not uniform
    ('real', True, 's-procedure')
    >>> u = design_real_loop(paper_problem(), kappa_a=0.001, delta_theta=0.09)
    >>> u.method, u.certified, u.spectrum.mode  # a uniform box: one LMI per eigenvalue
    ('eigenbasis', True, 'eigenvalues')
    """
    check_problem(problem)
    strict = flag(strict, "strict")
    if (t_f is None) != (delta is None):
        raise ModelError("give both t_f and delta (the saturated gain of (alpha0-t)), or neither")
    if t_f is not None:
        t_f, delta = prescribed_time_split(problem, t_f, delta)
        V0 = check_initial_value_inputs(problem, x0, xhat0, V0)   # before the SDPs
    elif x0 is not None or xhat0 is not None or V0 is not None:
        raise ModelError("x0, xhat0 and V0 give V(0) of a practical design: pass t_f and delta "
                         "too, or leave them out")
    base = min_b_gevp(problem, delta_theta=delta_theta, kappa_a=kappa_a, method=method,
                      b_rtol=b_rtol, b_max=b_max, strict=strict and t_f is None,
                      time_limit=time_limit, model="real", progress=progress, spectrum=spectrum)
    if t_f is None or base.P is None:
        return base if t_f is None else finish(base, Ledger(base.certificates, base.notes),
                                               strict, "the real-loop practical design")
    return _practical(base, t_f, delta, x0, xhat0, V0, strict)
