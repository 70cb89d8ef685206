"""The paper's worked example (Section "Simulations", docs/conventions.md §7) and its reproduction.

A leader and four single-link manipulators on a path pinned at follower 1,
``K = [8, 9]``, ``G = [2, 2]``, ``rho = (1.8, 0.19)``, ``c1 = 0.9``,
``kappa_a = 0.001``, ``t_f = 1.98``, ``delta = 0.02`` (so ``T = 2``) and
``theta_k(t) = 1 + kappa_k |sin(10 t)|`` with
``kappa = (0, 0.08, 0.09, -0.08, -0.09)`` (leader first).

:func:`reproduce_paper` recomputes each published number under the
interpretation that reproduces it, or says why none does.
"""

from dataclasses import dataclass
from decimal import Decimal

import numpy as np

from .design import design_output_feedback
from .model import ConsensusProblem, Network, he
from . import inequalities as ineq
from ._results import Result, format_table, format_value
from .synthesis import lyapunov_equation_pair, synthesize_output_feedback
from .paper import PAPER
from .tolerances import NEAR_EQUALITY_MARGIN, REPORT_ROUNDING_FLOOR, REPRODUCTION_HALF_UNITS

__all__ = [
    "PAPER",
    "paper_problem",
    "paper_initial_state",
    "ReproductionRow",
    "reproduce_paper",
    "format_reproduction",
    "ModelCheck",
    "model_check",
]

def paper_problem(delta_theta=None):
    """The example's :class:`ConsensusProblem` (n = 2, N = 4, T = t_f + delta = 2).

    Parameters
    ----------
    delta_theta : float or (4,) array_like, optional
        Default: ``|kappa_k|`` of the example's sensitivities, (0.08, 0.09, 0.08, 0.09).
    """
    if delta_theta is None:
        delta_theta = np.abs(PAPER["sensitivity_amplitudes"][1:])
    return ConsensusProblem(
        n=2, network=Network.from_lbar(PAPER["lbar"]), K=PAPER["K"], G=PAPER["G"],
        delta_theta=delta_theta, rho=PAPER["rho"], T=PAPER["t_f"] + PAPER["delta"])


def paper_initial_state():
    """``x_k(0) = (k, k)`` for k = 0..4 (leader first), shape (5, 2)."""
    return np.array([[k, k] for k in range(5)], dtype=float)


@dataclass(frozen=True, repr=False)
class ReproductionRow(Result):
    """One published number against its recomputation.

    ``reproduced``: the recomputed value rounds to the published digits. ``certified``: the
    recomputed value is also a certificate, its inequality and (58) for its Pc, P0 holding
    (the certificates of the design that recomputed it); a value can be reproduced and not be
    a certificate (the published b, finding 1 of docs/findings.md).
    """

    quantity: str
    published: float
    recomputed: float
    reproduced: bool
    note: str
    certified: bool = False

    _repr_fields = ("quantity", "published", "recomputed", "reproduced", "certified")


def format_reproduction(rows):
    """The reproduction table of :func:`reproduce_paper`'s rows as plain text, then each row's
    note: what ``lmi-ptc paper`` prints."""
    table = format_table(["quantity", "published", "recomputed", "reproduced", "certificate"],
                         [[r.quantity, format_value(r.published), format_value(r.recomputed),
                           format_value(r.reproduced), format_value(r.certified)] for r in rows])
    return "\n".join([table, ""] + [f"* {r.quantity}: {r.note}" for r in rows])


def _certifies(design, name):
    """Whether ``design``'s value ``name`` is a certificate: its inequality and (58) for its
    Pc and P0 hold (none of them among ``design.failed``)."""
    return not ({name, "lyapunov_Pc", "lyapunov_P0"} & set(design.failed))


def _rounds_to(recomputed, published_text):
    """Does ``recomputed`` round to the printed value (within half a unit of its last digit)?"""
    exponent = Decimal(published_text).as_tuple().exponent
    unit = 10.0 ** exponent
    return bool(abs(recomputed - float(published_text)) <= REPRODUCTION_HALF_UNITS * unit)


def _c_value(problem, Pc, P0, c1):
    return design_output_feedback(problem, c1=c1, kappa_a=PAPER["kappa_a"], Pc=Pc, P0=P0,
                                  strict=False).c


def reproduce_paper():
    """Recompute the published constants of the example (docs/conventions.md §7).

    Returns
    -------
    list of ReproductionRow
        ``delta_Ac``, ``delta_A0``, ``c``, ``b``, ``1/|Pc Ag|`` and the
        allowable 0.1, each with the interpretation that reproduces it or
        the reason none does.
    """
    pub = PAPER["published"]
    c1, kappa_a = PAPER["c1"], PAPER["kappa_a"]
    problem = paper_problem()
    uniform = paper_problem(delta_theta=0.1)
    rows = []

    # The paper's Pc, P0: Lyapunov equations with (58) met with equality.
    Pc_eq, P0_eq = lyapunov_equation_pair(problem, 2.0 / c1, 1.0)
    eq = design_output_feedback(problem, c1=c1, kappa_a=kappa_a, Pc=Pc_eq, P0=P0_eq, strict=False)
    sdp = design_output_feedback(problem, c1=c1, kappa_a=kappa_a, strict=False)
    for name in ("delta_Ac", "delta_A0"):
        value = getattr(eq, name)
        rows.append(ReproductionRow(
            name, float(pub[name]), value, _rounds_to(value, pub[name]),
            "Pc, P0 from Lyapunov equations with scaled-identity right sides (then He(P A) is "
            f"diagonal); the SDP design (objective 'allowable', margin 0.1) gives "
            f"{getattr(sdp, name):.6f}" + _certified_text(sdp, name), _certifies(eq, name)))

    # 1/|Pc Ag|: the spectral norm with He(Pc Ac) = -2 I.
    Pc_2, _ = lyapunov_equation_pair(problem, 2.0, 1.0)
    paper_pc = design_output_feedback(problem, c1=c1, kappa_a=kappa_a, Pc=Pc_2, P0=P0_eq,
                                      strict=False)
    PcAg = Pc_2 @ problem.Ag
    inv_spec = 1.0 / np.linalg.norm(PcAg, 2)
    inv_fro = 1.0 / np.linalg.norm(PcAg)
    sdp_opt = synthesize_output_feedback(problem, c1=c1, margin=NEAR_EQUALITY_MARGIN,
                                         objective="allowable").objective_value
    rows.append(ReproductionRow(
        "1/|Pc Ag|", float(pub["inv_PcAg"]), inv_spec, _rounds_to(inv_spec, pub["inv_PcAg"]),
        f"spectral norm with He(Pc Ac) = -2 I, which violates (58) for c1 = {c1}; the paper's "
        f"Frobenius norm gives {inv_fro:.4f} for that Pc, and {eq.delta_theta_bound:.4f} with "
        f"c1 He(Pc Ac) = -2 I as (58) asks (the SDP optimum of max 1/|Pc Ag|_F under (58) is "
        f"{1.0 / sdp_opt:.4f})", _certifies(paper_pc, "allowable")))

    # allowable 0.1: the exact condition of (49-2) at delta_theta = 0.1 for every follower.
    exact_paper = 1.0 / np.linalg.norm(PcAg[:, ::problem.n] * 0.1, 2) * 0.1
    eq_uniform = design_output_feedback(uniform, c1=c1, kappa_a=kappa_a, Pc=Pc_eq, P0=P0_eq,
                                        strict=False)
    rows.append(ReproductionRow(
        "allowable max delta_theta", float(pub["allowable"]), exact_paper, bool(0.1 <= exact_paper),
        f"0.1 <= {exact_paper:.4f}, the largest uniform delta_theta of the exact condition "
        f"||Pc Ag kron(I_dtheta, I_n)||_2 <= 1 with the paper's Pc (He(Pc Ac) = -2 I); with a Pc "
        f"that meets (58) the bound is {eq_uniform.delta_theta_bound_spectral:.4f} < 0.1 "
        f"(Frobenius {eq_uniform.delta_theta_bound:.4f}), while the example's own profile "
        f"(0.08, 0.09, 0.08, 0.09) is allowable up to a factor {eq.delta_theta_scale_exact:.3f}",
        _certifies(paper_pc, "allowable")))

    # c: no variant reproduces 565.79.
    zero = paper_problem(delta_theta=0.0)
    variants = {
        "(58) with equality, |kappa_k| profile": eq.c,
        "(58) with equality, delta_theta = 0": _c_value(zero, Pc_eq, P0_eq, c1),
        "(58) with equality, delta_theta = 0.1": eq_uniform.c,
        "He(Pc Ac) = -2 I, |kappa_k| profile": _c_value(problem, Pc_2, P0_eq, c1),
        "He(Pc Ac) = -2 I, delta_theta = 0.1": _c_value(uniform, Pc_2, P0_eq, c1),
        "SDP (allowable, margin 0.1), |kappa_k| profile": sdp.c,
    }
    listing = "; ".join(f"{k}: {v:.1f}" for k, v in variants.items())
    rows.append(ReproductionRow(
        "c", float(pub["c"]), eq.c, _rounds_to(eq.c, pub["c"]),
        f"not reproduced by any interpretation tried: {listing} "
        f"(all {min(variants.values()):.0f} to {max(variants.values()):.0f})",
        _certifies(eq, "c")))

    # b: (b) with the D terms, from its eps block.
    args = dict(Pc=Pc_eq, P0=P0_eq, HcA=he(Pc_eq @ problem.Ac), H0A=he(P0_eq @ problem.A0))
    b_B = max(ineq.matrix_b_star(problem, c1, kappa_a, **args).blocks[0].threshold().value,
              problem.T)
    n_inf = ineq.matrix_b(problem, c1, kappa_a, **args).blocks[1].threshold().n_infinite
    rows.append(ReproductionRow(
        "b", float(pub["b"]), eq.b_pencil, _rounds_to(eq.b_pencil, pub["b"]),
        f"the largest finite eigenvalue of (b) with the D terms (its eps block, independent of c); "
        f"with (58) met with equality the eta block of -Q_b1 is singular ({n_inf} infinite "
        f"eigenvalues), so no finite b satisfies (47) and this value is not a certificate; the (B) "
        f"formula the text cites gives {b_B:.4f}; the certified design (margin 0.1) has "
        f"b = {sdp.b:.2f}", _certifies(eq, "b")))
    return rows


def _certified_text(design, name):
    """``" (certified)"`` when ``design``'s value ``name`` is a certificate, else ``""``."""
    return " (certified)" if _certifies(design, name) else ""


@dataclass(frozen=True, repr=False)
class ModelCheck(Result):
    """Which model a number of the example belongs to: the paper's (33) against the real loop.

    Attributes
    ----------
    omitted_norm : float
        ``max_v ||M_paper(Theta_v) - M_real(Theta_v)||_2`` over the vertices of the example's
        box: the two ``-Ag Dl`` terms (33) omits (docs/conventions.md §8).
    theta_unstable : float
        The constant sensitivity of every follower in the next three numbers (1.8).
    abscissa_paper, abscissa_real : float
        Spectral abscissae of (33)'s etahat block and of the real loop's M at that theta.
    error_at_T_unstable : float
        The final tracking error of the certified Theorem 3 design's real loop at that theta
        (linear plant, relative to the initial one).
    leader_x01, leader_theta : float
        A leader at rest at ``x_0 = (leader_x01, 0)`` and a constant ``theta_k = leader_theta``.
    follower_x1_at_T : float
        Where the followers' first states end (``x_0,1 / theta``, not ``x_0,1``).
    leader_bias_bound : float
        :func:`lmi_ptc.error_systems.leader_bias_bound` of that run.
    certified_paper, certified_real : float
        The largest uniform delta_theta certified by the direct robust LMI of each model.
    """

    omitted_norm: float
    theta_unstable: float
    abscissa_paper: float
    abscissa_real: float
    error_at_T_unstable: float
    leader_x01: float
    leader_theta: float
    follower_x1_at_T: float
    leader_bias_bound: float
    certified_paper: float
    certified_real: float

    def summary(self):
        return "\n".join([
            "Model check: the paper's error system (33) against the loop that runs",
            f"* (33) omits two terms of the real loop: the -Ag kron(Theta - I, I_n) couplings "
            f"into eps (up to {self.omitted_norm:.3g} in norm over the example's box).",
            f"* constant theta = {self.theta_unstable:g} on every follower: (33)'s etahat block "
            f"has spectral abscissa {self.abscissa_paper:+.3g} (unstable), the real loop "
            f"{self.abscissa_real:+.3g}; the certified design's real loop "
            + (f"converges there (final / initial tracking error below {REPORT_ROUNDING_FLOOR:g})."
               if self.error_at_T_unstable < REPORT_ROUNDING_FLOOR else
               f"ends at final / initial tracking error {self.error_at_T_unstable:.2g}."),
            f"* a leader at rest at x_0,1 = {self.leader_x01:g} with theta = "
            f"{self.leader_theta:g}: every follower ends at {self.follower_x1_at_T:.4g} = "
            f"x_0,1 / theta, not at the leader (bias bound {self.leader_bias_bound:.4g}); "
            "exact consensus needs the leader's first state identically zero.",
            f"* largest uniform delta_theta certified by the direct robust LMI: "
            f"{self.certified_paper:.4f} for (33), {self.certified_real:.4f} for the real loop.",
        ])


def _abscissa(M):
    return float(np.linalg.eigvals(M).real.max())


def _final_error(design, x0, theta):
    """The design's run on the linear plant with a constant theta, outside its box allowed."""
    import warnings
    from .exceptions import SimulationWarning
    from .simulation import ConstantSensitivity, IntegratorChain, simulate
    pb = design.problem
    with warnings.catch_warnings():
        # both runs leave the analysis on purpose
        warnings.simplefilter("ignore", SimulationWarning)
        return simulate(design, IntegratorChain(pb.n, pb.N), x0=x0,
                        theta=ConstantSensitivity(theta), t_end=pb.T, enforce_bounds=False,
                        lyapunov=False, n_points=201)


def model_check(design=None, *, theta_unstable=1.8, leader_x01=1.0, leader_theta=1.05):
    """The example's numbers by model: what (33) omits and what that changes (docs/findings.md).

    Parameters
    ----------
    design : OutputFeedbackDesign, optional
        The certified Theorem 3 design of the example (default: c1 = 0.9, kappa_a = 0.001).
    theta_unstable, leader_x01, leader_theta : float
        The constant sensitivity at which (33) is unstable, and the moving-leader run.

    Returns
    -------
    ModelCheck
    """
    from .error_systems import PaperErrorSystem, RealErrorSystem, leader_bias_bound
    from .robust import certified_delta_theta
    problem = paper_problem()
    design = design or design_output_feedback(problem, c1=PAPER["c1"], kappa_a=PAPER["kappa_a"])
    box = problem.delta_theta
    paper, real = PaperErrorSystem(problem, box), RealErrorSystem(problem, box)
    omitted = max(np.linalg.norm(a - b, 2) for a, b in zip(paper.vertex_matrices(),
                                                            real.vertex_matrices()))
    dev = np.full(problem.N, theta_unstable - 1.0)
    x0 = paper_initial_state()
    run = _final_error(design, x0, theta_unstable)
    moving = x0.copy()
    moving[0] = [leader_x01, 0.0]
    biased = _final_error(design, moving, leader_theta)
    uniform = paper_problem(delta_theta=0.0)
    return ModelCheck(
        omitted_norm=float(omitted), theta_unstable=float(theta_unstable),
        abscissa_paper=_abscissa(paper.eta_block(dev)), abscissa_real=_abscissa(real.matrix(dev)),
        error_at_T_unstable=float(run.metrics["tracking_error_final"]
                                  / run.metrics["tracking_error_initial"]),
        leader_x01=float(leader_x01), leader_theta=float(leader_theta),
        follower_x1_at_T=float(np.mean(biased.x[-1, 1:, 0])),
        leader_bias_bound=float(leader_bias_bound(abs(leader_theta - 1.0), leader_x01)),
        certified_paper=certified_delta_theta(uniform, profile="uniform", design=False,
                                              model="paper").max_delta_theta,
        certified_real=certified_delta_theta(uniform, profile="uniform", design=False,
                                             model="real").max_delta_theta)
