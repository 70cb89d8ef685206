"""The paper's worked example (Section "Simulations", docs/conventions.md §7) and its reproduction.

A leader and four single-link manipulators on a path pinned at follower 0,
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
from ._results import Result
from .synthesis import lyapunov_equation_pair, synthesize_output_feedback
from .paper import PAPER
from .tolerances import NEAR_EQUALITY_MARGIN, REPRODUCTION_HALF_UNITS

__all__ = [
    "PAPER",
    "paper_problem",
    "paper_initial_state",
    "ReproductionRow",
    "reproduce_paper",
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
    """One published number against its recomputation."""

    quantity: str
    published: float
    recomputed: float
    reproduced: bool
    note: str

    _repr_fields = ("quantity", "published", "recomputed", "reproduced")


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
            f"{getattr(sdp, name):.6f}"))

    # 1/|Pc Ag|: the spectral norm with He(Pc Ac) = -2 I.
    Pc_2, _ = lyapunov_equation_pair(problem, 2.0, 1.0)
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
        f"{1.0 / sdp_opt:.4f})"))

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
        f"(0.08, 0.09, 0.08, 0.09) is allowable up to a factor {eq.delta_theta_scale_exact:.3f}"))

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
        f"(all {min(variants.values()):.0f} to {max(variants.values()):.0f})"))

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
        f"b = {sdp.b:.2f}"))
    return rows
