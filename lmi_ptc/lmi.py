"""Direct LMI feasibility: the pencil inequalities as SDPs, and the robust LMI (SPEC §5).

Two comparisons the toolbox exists for:

SPEC §5.1 — *the same inequalities, solved as SDPs.*
    :func:`compare_pencil_lmi` rebuilds, for a finished design, every
    threshold inequality exactly as :mod:`lmi_ptc.design` builds it
    ((59-A), (Matrix-C)/(c), (Matrix-b)/(b), (kappa-1)/(Matrix-K), and for
    Theorem 2 (14)/(26), (Matrix-P)/(kappa); (B) for Theorem 4) and solves
    ``min s`` (or ``max s``) subject to ``F0 + s F1 <= 0`` with Clarabel. The
    LMI value agrees with the pencil value when the pencil's definite side is
    definite and is infeasible when it is not, which is how a non-certified
    pencil number is exposed.

SPEC §5.2 — *the direct robust LMI, without the element-wise and norm bounds.*
    With theta frozen, the linear part of (33) in tau is
    ``d/dtau [etahat; eps] = b Acl(Theta) [etahat; eps] + D2 [etahat; eps] + b [0; Phi]``,
    ``Acl(Theta) = [[Ac + Ag kron(Theta - I, I_n), Ag kron(Theta, I_n)], [0, A0]]``
    (``D2 = blockdiag(D, D)``). With ``P = blockdiag(Pc, P0t)`` (``P0t = c P0``
    as one variable), ``dV/dtau <= -kappa_a V`` (Phi aside) for every theta in
    the box iff ``b He(P Acl(Theta)) + He(P D2) + kappa_a P <= 0`` at the 2^m
    vertices of the box (m = number of followers with ``delta_theta_k > 0``),
    or — sufficient, one LMI — in S-procedure form with diagonal multipliers,
    the uncertain term being ``Ag kron(Theta - I, I_n) = H diag(theta - 1) F``,
    ``H = kron(I_N, G')``, ``F = kron(I_N, e_1')``. Both forms hold for
    time-varying theta (quadratic stability).

    :func:`certified_delta_theta` bisects on the scale s of a delta_theta
    profile with the etahat-block test ``He(Pc (Ac + Ag kron(Theta - I, I_n))) < 0``
    (an nN-sized LMI; nN + m with the S-procedure), then builds the full
    design there from the certificate as SPEC §5.2's Schur-complement argument
    does (``P0t = gamma P0`` large, b the exact pencil threshold).
    :func:`min_b_gevp` minimizes b at a given sensitivity by bisection with one
    LMI feasibility problem per step (a quasi-convex generalized-eigenvalue
    problem, LMI Lab's ``gevp``). The Phi term is handled as in (52)-(58-1)
    with the direct P (kappa_b_tilde, kappa_b).
    :func:`constant_theta_limit` is the largest scale at which every vertex
    matrix ``Ac + Ag kron(Theta - I, I_n)`` is Hurwitz (eigenvalues, no SDP): a
    necessary condition, hence an upper bound of every certified scale.
    :func:`conservatism_table` puts the paper's bounds and these side by side.

Normalization. Every SDP here is scaled so that Clarabel works on numbers of
order one: the scalar LMIs of §5.1 divide each block by its norm and solve for
``s / s_ref`` with ``s_ref = max ||F0|| / max ||F1||`` (the kappa's are of order
1e5); the robust LMIs of §5.2 are homogeneous in P and are posed as pure
feasibility problems ``LMI <= -I`` (with ``P >= I`` where the LMI does not
imply ``P > 0``) and no objective (Clarabel's
homogeneous embedding then returns ``Solved`` inside the feasible range and a
certificate of infeasibility, ``PrimalInfeasible``, outside it; objectives such
as ``max t`` or ``min trace(P)`` make the optimum degenerate and Clarabel stop
at ``AlmostSolved``). The system matrices are of order one to a few tens, and
the b-dependent LMI is divided by b. Every answer is rechecked with
eigenvalues (:func:`lmi_ptc.pencil.inequality_residual`); only the recheck
certifies.

References
----------
.. [1] H. Ye, C. Wen, Y. Song, "Distributed matrix pencil formulations for
   prescribed-time leader-following consensus of MASs with unknown sensor
   sensitivity": (33), (58), (59-A), (Matrix-C), (c), (47), (Matrix-b), (b),
   (52), (Matrix-K), (kappa-1), (58-1), (allowable), (42-2), (49-2), (14),
   (26), (Matrix-P), (kappa), (B).
.. [2] S. Boyd, L. El Ghaoui, E. Feron, V. Balakrishnan, *Linear Matrix
   Inequalities in System and Control Theory*, SIAM 1994: §5.1 (quadratic
   stability of polytopic and norm-bound systems), §2.3 (GEVP).
"""

from dataclasses import asdict, dataclass, field, fields
import itertools
import numbers
import time
import warnings

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from .design import (OutputFeedbackDesign, PracticalDesign, StateFeedbackDesign,
                     design_output_feedback)
from .exceptions import ModelError, NotCertifiedError, PencilError
from ._validation import per_follower as _per_follower
from .model import ConsensusProblem, he
from .pencil import inequality_residual, threshold
from .solver import ACCEPTED, FAILED, INFEASIBLE, solve_sdp
from .synthesis import check_c1, lyapunov_equation_pair
from .tolerances import (CERTIFICATE_RTOL, DEFAULT_MARGIN, DEFINITENESS_RTOL, HURWITZ_ATOL,
                         LMI_AGREEMENT_RTOL, SDP_FEASIBILITY_RTOL)

__all__ = [
    "LMI_AGREEMENT_RTOL",
    "VERTEX_N_LIMIT",
    "PUBLISHED_BOUND",
    "METHODS",
    "PencilLmiRow",
    "compare_pencil_lmi",
    "ConstantThetaLimit",
    "constant_theta_limit",
    "BisectionStep",
    "RobustDesign",
    "min_b_gevp",
    "CertifiedSensitivity",
    "certified_delta_theta",
    "ConservatismRow",
    "conservatism_table",
]

#: Largest number of uncertain followers (``delta_theta_k > 0``) for which the
#: vertex form (2^m LMIs) is built; beyond it use ``method="s-procedure"``.
VERTEX_N_LIMIT = 12

#: The paper's published allowable-sensitivity number ``1/|Pc Ag| = 0.1015`` (SPEC §7).
PUBLISHED_BOUND = 0.1015

#: Forms of the robust LMI (SPEC §5.2).
METHODS = ("vertices", "s-procedure")

_DEFAULT_KAPPA_A = 0.001      # the paper's kappa_a
_SCALE_RTOL = 1e-4            # default relative width of the final scale bracket
_B_RTOL = 1e-3                # default relative width of the final b bracket
_B_MAX = 1e8                  # default largest b tried by min_b_gevp
_B_GROWTH = 10.0              # factor by which min_b_gevp grows b until certified
_HURWITZ_GRID = 64            # grid points of the constant-theta scan before bisection
_GAMMA_B_SLACK = 1e-2         # Schur design: smallest P0t = gamma P0 whose b is within 1 % of the least
_DESIGN_ATTEMPTS = 8          # Schur design: certified bisection points tried, largest first
#: A certificate is moved to (1 -/+ the first of these that rechecks strictly) times its own pencil limit.
_EXTEND_BACKOFFS = (1e-6, 1e-4, 1e-3, 1e-2)
_GAIN_FACTOR = 2.0            # next trial: lo + this times the last extension gain
_MAX_B_STEPS = 60             # most bisection steps on b


# -- small helpers -----------------------------------------------------------

def _to_plain(value, matrices=True):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return value
    if hasattr(value, "to_dict"):
        try:
            return value.to_dict(matrices=matrices)
        except TypeError:
            return value.to_dict()
    if isinstance(value, dict):
        return {k: _to_plain(v, matrices) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [_to_plain(v, matrices) for v in value]
    return value


class _Plain:
    """``to_dict`` for the frozen dataclasses of this module."""

    _skip = ("problem",)

    def to_dict(self, matrices=True):
        """Plain-Python dict of every field (2-d arrays omitted unless ``matrices``)."""
        out = {}
        for f in fields(self):
            if f.name in self._skip:
                continue
            v = getattr(self, f.name)
            if not matrices and isinstance(v, np.ndarray) and v.ndim == 2:
                continue
            out[f.name] = _to_plain(v, matrices)
        return out


def _check_problem(problem):
    if not isinstance(problem, ConsensusProblem):
        raise ModelError(f"problem must be a lmi_ptc.ConsensusProblem; got {type(problem).__name__}")


def _check_method(method):
    if method not in METHODS:
        raise ModelError(f"method must be one of {METHODS}; got {method!r}")
    return method


def _check_positive(value, name):
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value) or value <= 0:
        raise ModelError(f"{name} must be a finite number > 0; got {value!r}")
    return float(value)


def _check_rtol(value, name):
    value = _check_positive(value, name)
    if value >= 1:
        raise ModelError(f"{name} must be a relative tolerance in (0, 1); got {value!r}")
    return value


def _check_vertex_count(m, method):
    if method == "vertices" and m > VERTEX_N_LIMIT:
        raise ModelError(
            f"method='vertices' needs 2^{m} vertex LMIs ({m} followers with delta_theta > 0); "
            f"it is built for at most {VERTEX_N_LIMIT} uncertain followers — use method='s-procedure'")


def _resolve_profile(problem, profile):
    """The delta_theta profile d (shape (N,), d >= 0, max > 0) and a note saying where it came from."""
    N = problem.N
    if profile is None:
        d = np.array(problem.delta_theta, dtype=float)
        if not np.any(d > 0):
            warnings.warn("problem.delta_theta is zero for every follower; bisecting on the scale of a "
                          "uniform profile of ones instead", UserWarning, stacklevel=3)
            return np.ones(N), "uniform profile of ones (problem.delta_theta is zero)"
        return d, "problem.delta_theta"
    if isinstance(profile, str):
        if profile != "uniform":
            raise ModelError(f"profile must be None, 'uniform' or an array of shape ({N},); got {profile!r}")
        return np.ones(N), "uniform profile of ones"
    d = _per_follower(profile, "profile", N)
    if np.any(d < 0) or not np.any(d > 0):
        raise ModelError(f"profile must be >= 0 and not all zero; got {d.tolist()}")
    return d, "given profile"


def _resolve_sensitivity(problem, delta_theta):
    """An explicit delta_theta (default the problem's), checked to lie in [0, 1)."""
    if delta_theta is None:
        return np.array(problem.delta_theta, dtype=float)
    d = _per_follower(delta_theta, "delta_theta", problem.N)
    if np.any(d < 0) or np.any(d >= 1):
        raise ModelError(f"delta_theta must lie in [0, 1) for every follower; got {d.tolist()}")
    return d


def _sign_vertices(m):
    """All 2^m sign vectors, shape (2^m, m) (one empty row for m = 0)."""
    return np.array(list(itertools.product((-1.0, 1.0), repeat=m)), dtype=float).reshape(2 ** m, m)


def _column_scale(Ag, delta, n):
    """``Ag kron(diag(delta), I_n)``: Ag with its agent-k columns scaled by delta_k."""
    return Ag * np.repeat(delta, n)[None, :]


def _is_strict(residual):
    return bool(np.isfinite(residual) and residual < -CERTIFICATE_RTOL)


def _positive_definite(M):
    if M is None or not np.all(np.isfinite(M)):
        return False
    w = np.linalg.eigvalsh(0.5 * (M + M.T))
    return bool(w[0] > DEFINITENESS_RTOL * max(abs(w[-1]), 1e-300))


def _sym_value(X):
    if X.value is None:
        return None
    V = np.array(X.value, dtype=float)
    return 0.5 * (V + V.T)


# -- SPEC §5.1: the same inequalities as SDPs -------------------------------

@dataclass(frozen=True)
class PencilLmiRow(_Plain):
    """One constant of a design: its pencil value against its LMI value (SPEC §5.1).

    Attributes
    ----------
    constant : str
        The design's name of the constant (``"c"``, ``"b"``, ``"kappa_b"``, ...).
    equation : str
        The inequality, with the paper's labels.
    pencil_value : float
        The value the design took from its pencil (for ``b``: ``max(b_pencil, T)``).
    lmi_value : float
        ``min s`` (``max s`` for the (59-A) deltas) subject to the inequality,
        by Clarabel. ``inf`` (``-inf`` for a max) when Clarabel certifies the
        LMI infeasible, NaN when it gives no trustworthy answer or the LMI is
        not defined (an upstream constant is NaN).
    relative_difference : float
        ``|lmi - pencil| / max(|pencil|, |lmi|)`` (0 when both are zero to
        solver precision; inf or NaN when the LMI value is).
    certified : bool
        The LMI is feasible, its solution passes the eigenvalue recheck, and it
        agrees with the pencil value to ``LMI_AGREEMENT_RTOL``. A pencil number
        with no feasible LMI behind it is ``False``.
    pencil_certified : bool
        The design's own certificate of the constant (not in ``design.failed``).
    lmi_status : str
        Clarabel's status (``""`` when no SDP was solved).
    lmi_residual : float
        ``inequality_residual`` of the inequality at ``lmi_value`` (NaN when
        there is none); at most ``SDP_FEASIBILITY_RTOL`` when accepted.
    note : str
        Why the row is not certified, or how it was computed.
    """

    constant: str
    equation: str
    pencil_value: float
    lmi_value: float
    relative_difference: float
    certified: bool
    pencil_certified: bool
    lmi_status: str
    lmi_residual: float
    note: str = ""


@dataclass(frozen=True)
class _Inequality:
    """``F0_j + s F1_j <= 0`` for every block j; the LMI value is the least (or largest) s."""

    name: str
    equation: str
    pencil_value: float
    blocks: tuple
    maximize: bool = False
    lower: float = None
    undefined: str = ""
    balance: int = None


def _solve_scalar(name, blocks, maximize, lower, time_limit, slack=False):
    """One normalized solve; returns (value or None, info, ref).

    ``slack=True`` writes each block as ``A0 + sigma A1 + Z = 0`` with a PSD
    variable Z (the same LMI in standard form).
    """
    n0 = max(np.linalg.norm(F0) for F0, _ in blocks)
    n1 = max(np.linalg.norm(F1) for _, F1 in blocks)
    if n1 == 0:
        raise PencilError(f"{name}: the LMI does not depend on its variable (every F1 block is zero)")
    ref = n0 / n1 if n0 > 0 else 1.0
    sigma = cp.Variable()
    cons = []
    for F0, F1 in blocks:
        w = max(np.linalg.norm(F0), ref * np.linalg.norm(F1))
        A0 = F0 / w
        A1 = (ref / w) * F1
        A0, A1 = 0.5 * (A0 + A0.T), 0.5 * (A1 + A1.T)
        if slack:
            Z = cp.Variable(A0.shape, PSD=True)
            cons.append(A0 + sigma * A1 + Z == 0)
        else:
            cons.append(A0 + sigma * A1 << 0)
    if lower is not None:
        cons.append(sigma >= lower / ref)
    objective = cp.Maximize(sigma) if maximize else cp.Minimize(sigma)
    info = solve_sdp(cp.Problem(objective, cons), name, time_limit=time_limit, raise_on_failure=False)
    value = float(sigma.value) * ref if info.outcome == ACCEPTED and sigma.value is not None else None
    return value, info, ref


def _scalar_lmi(name, blocks, *, maximize=False, lower=None, balance=None, time_limit=None):
    """Solve ``min`` (``max``) s s.t. ``F0_j + s F1_j <= 0``, ``s >= lower``; return (value, info, residual, ref).

    The variable is ``sigma = s / s_ref`` with ``s_ref = max ||F0|| / max ||F1||``
    and each block is divided by ``max(||F0_j||, s_ref ||F1_j||)``: the SDP
    Clarabel sees has entries and solution of order one.

    ``balance = k`` (single block only): the block is a 2 x 2 block matrix
    split after row k. When the null vector of ``F0 + s F1`` at the optimum
    is concentrated in one of the two parts (the (c) inequality with c large:
    its eps part is of relative size ``1 / sqrt(c)``), s is ill-conditioned
    there; the LMI is then solved again after the congruence
    ``T = diag(t I_k, I)`` with ``t = ||v_1|| / ||v_2||`` from that null
    vector: ``T (F0 + s F1) T <= 0`` has the same feasible set, and its null
    vector ``T^-1 v`` is balanced.

    When Clarabel gives no accepted answer (e.g. ``AlmostSolved`` when the
    whole matrix vanishes at the optimum, as for ``kappa_1`` with
    ``Pc`` proportional to I), the LMI is solved once more in standard form
    ``F0 + s F1 + Z = 0``, ``Z >= 0``; the row reports the status of the
    solve whose value it gives.
    """
    value, info, ref = _solve_scalar(name, blocks, maximize, lower, time_limit)
    if info.outcome == FAILED:
        value, info, ref = _solve_scalar(name + " (standard form)", blocks, maximize, lower, time_limit,
                                         slack=True)
    if value is not None and balance is not None and len(blocks) == 1:
        F0, F1 = blocks[0]
        w, V = np.linalg.eigh(F0 + value * F1)
        v = V[:, -1]
        n1, n2 = np.linalg.norm(v[:balance]), np.linalg.norm(v[balance:])
        if n1 > 0 and n2 > 0 and not 0.1 <= n1 / n2 <= 10.0:
            t = np.concatenate([np.full(balance, n1 / n2), np.ones(F0.shape[0] - balance)])
            scaled = [(F0 * t[:, None] * t[None, :], F1 * t[:, None] * t[None, :])]
            value2, info2, _ = _solve_scalar(name + " (balanced)", scaled, maximize, lower, time_limit)
            if value2 is not None:
                value, info = value2, info2
    if value is not None:
        residual = max(inequality_residual(F0, value * F1) for F0, F1 in blocks)
        return value, info, float(residual), ref
    if info.outcome == INFEASIBLE:
        return (-np.inf if maximize else np.inf), info, float("nan"), ref
    return float("nan"), info, float("nan"), ref


def _theorem3_inequalities(design):
    """The threshold inequalities of a Theorem 3 (or 4) design, built as :mod:`lmi_ptc.design` builds them.

    Each uses the design's own upstream constants (delta_Ac, delta_A0 for c;
    c for kappa_b_tilde; kappa_b_tilde and c for kappa_b), so each row compares
    one inequality. As in the design, the eps block of (Matrix-b) is taken with
    the positive factor c divided out.
    """
    problem = design.problem
    Pc, P0, c1, kappa_a = design.Pc, design.P0, design.c1, design.kappa_a
    nN = problem.nN
    I = np.eye(nN)
    Z = np.zeros((nN, nN))
    HcA = he(Pc @ problem.Ac)
    H0A = he(P0 @ problem.A0)
    Abar_c = np.diag(np.diag(HcA))
    Abar_0 = np.diag(np.diag(H0A))
    out = [
        _Inequality("delta_Ac", "(59-A) He(Pc Ac) - delta_Ac diag{He(Pc Ac)} <= 0 (max delta_Ac)",
                    design.delta_Ac, ((HcA, -Abar_c),), maximize=True),
        _Inequality("delta_A0", "(59-A) He(P0 A0) - delta_A0 diag{He(P0 A0)} <= 0 (max delta_A0)",
                    design.delta_A0, ((H0A, -Abar_0),), maximize=True),
    ]
    # (c) / (Matrix-C) on [|eps|_e; |etahat|_e]
    dA0, dAc = design.delta_A0, design.delta_Ac
    eq_c = "(Matrix-C) Q_c2 + c Q_c1 <= 0, (c)"
    if np.isfinite(dA0) and np.isfinite(dAc):
        Peps = Pc @ problem.Ag * np.repeat(1.0 + problem.delta_theta, problem.n)[None, :]
        absPeps = np.abs(Peps)
        Q_c1 = np.block([[(1 - c1) * dA0 * Abar_0, Z], [Z, Z]])
        Q_c2 = np.block([[Z, absPeps.T], [absPeps, (1 - c1) * dAc * Abar_c]])
        out.append(_Inequality("c", eq_c, design.c, ((Q_c2, Q_c1),), balance=nN))
    else:
        out.append(_Inequality("c", eq_c, design.c, (), undefined="delta_Ac or delta_A0 is not defined"))
    # (b) / (Matrix-b), block diagonal; b >= T
    D = problem.D
    Qb1_eps, Qb2_eps = c1 * H0A, he(P0 @ D) + kappa_a * P0
    Qb1_eta, Qb2_eta = c1 * HcA + 2.0 * I, he(Pc @ D) + kappa_a * Pc
    if isinstance(design, PracticalDesign):
        out.append(_Inequality("b", "(Matrix-b) b Q_b1 + Q_b2 <= 0, b >= T, (b) (before t_f)",
                               design.b_before, ((Qb2_eps, Qb1_eps), (Qb2_eta, Qb1_eta)), lower=problem.T))
        out.append(_Inequality("b_star", "(47-1) b Q_b1 + Q_b2* <= 0, b >= t_f + delta, (B)",
                               design.b_star, ((kappa_a * P0, Qb1_eps), (kappa_a * Pc, Qb1_eta)),
                               lower=problem.T))
    else:
        out.append(_Inequality("b", "(Matrix-b) b Q_b1 + Q_b2 <= 0, b >= T, (b)", design.b,
                               ((Qb2_eps, Qb1_eps), (Qb2_eta, Qb1_eta)), lower=problem.T))
    # (kappa-1) / (Matrix-K)
    c = design.c
    absP0 = np.abs(P0)
    Ar = problem.A_rho
    P0bar, Pcbar = np.diag(np.diag(P0)), np.diag(np.diag(Pc))
    eq_kbt = "Q_kb + kappa_b_tilde Q_ka <= 0, (kappa-1)"
    if np.isfinite(c):
        Q_ka = -np.block([[P0bar, Z], [Z, Pcbar]])
        Q_kb = c * np.block([[absP0 @ Ar + Ar.T @ absP0, absP0 @ Ar], [Ar.T @ absP0, Z]])
        out.append(_Inequality("kappa_b_tilde", eq_kbt, design.kappa_b_tilde, ((Q_kb, Q_ka),)))
    else:
        out.append(_Inequality("kappa_b_tilde", eq_kbt, design.kappa_b_tilde, (), undefined="c is not defined"))
    kbt = design.kappa_b_tilde
    eq_kb = "(Matrix-K) Q_kd + kappa_b Q_kc <= 0, (kappa-1)"
    if np.isfinite(kbt) and np.isfinite(c):
        out.append(_Inequality("kappa_b", eq_kb, design.kappa_b,
                               ((kbt * P0bar, -c * P0), (kbt * Pcbar, -Pc))))
    else:
        out.append(_Inequality("kappa_b", eq_kb, design.kappa_b, (),
                               undefined="kappa_b_tilde or c is not defined"))
    return out


def _theorem2_inequalities(design):
    """The threshold inequalities of a Theorem 2 design, built as :func:`design_state_feedback` builds them."""
    problem = design.problem
    Pc = design.Pc
    HcA = he(Pc @ problem.Ac)
    HcD = he(Pc @ problem.D)
    Ar, absPc = problem.A_rho, np.abs(Pc)
    Pcbar = np.diag(np.diag(Pc))
    out = [
        _Inequality("b_state", "(14) Q1 + b Q2 <= 0, b >= T, (26)", design.b,
                    ((HcD + design.kappa_0 * Pc, HcA),), lower=problem.T),
        _Inequality("kappa_2", "(Matrix-P) A_rho'|Pc|_e + |Pc|_e A_rho - kappa_2 diag{Pc} <= 0, (kappa)",
                    design.kappa_2, ((Ar.T @ absPc + absPc @ Ar, -Pcbar),)),
    ]
    k2 = design.kappa_2
    eq_k1 = "(Matrix-P) kappa_2 diag{Pc} - kappa_1 Pc <= 0, (kappa)"
    if np.isfinite(k2):
        out.append(_Inequality("kappa_1", eq_k1, design.kappa_1, ((k2 * Pcbar, -Pc),)))
    else:
        out.append(_Inequality("kappa_1", eq_k1, design.kappa_1, (), undefined="kappa_2 is not defined"))
    return out


def _relative_difference(pencil, lmi, ref):
    if not (np.isfinite(pencil) and np.isfinite(lmi)):
        return float("inf") if np.isfinite(pencil) and np.isinf(lmi) else float("nan")
    denom = max(abs(pencil), abs(lmi))
    if denom <= SDP_FEASIBILITY_RTOL * ref:
        return 0.0
    return float(abs(lmi - pencil) / denom)


def compare_pencil_lmi(design, *, time_limit=None):
    """Each pencil constant of a design against the same inequality solved as an SDP (SPEC §5.1).

    For fixed Pc (and P0) the design's constants are thresholds of matrix
    inequalities; here each inequality is rebuilt exactly as the design builds
    it and ``min s`` (``max s`` for (59-A)) subject to it is solved with
    Clarabel, normalized (see :func:`_scalar_lmi`), and rechecked by
    eigenvalues:

    * Theorem 3 (:class:`OutputFeedbackDesign`): ``delta_Ac``, ``delta_A0``
      (59-A); ``c_LMI = min c`` s.t. ``Q_c2 + c Q_c1 <= 0`` (Matrix-C), (c);
      ``b_LMI = min b >= T`` s.t. ``b Q_b1 + Q_b2 <= 0`` (Matrix-b), (b);
      ``kappa_b_tilde``, ``kappa_b`` (kappa-1), (Matrix-K).
    * Theorem 4 (:class:`PracticalDesign`): as Theorem 3, with ``b`` the (b)
      value before t_f and ``b_star`` from (B), (47-1).
    * Theorem 2 (:class:`StateFeedbackDesign`): ``b_state`` (14), (26);
      ``kappa_2``, ``kappa_1`` (Matrix-P), (kappa).

    Parameters
    ----------
    design : OutputFeedbackDesign, PracticalDesign or StateFeedbackDesign
    time_limit : float, optional
        Clarabel's time limit per SDP, seconds.

    Returns
    -------
    tuple of PencilLmiRow
        A row whose LMI Clarabel finds infeasible (e.g. ``b`` when (58) is met
        with equality, so that ``-Q_b1`` is singular) has ``lmi_value = inf``
        and ``certified = False``; a solver failure gives NaN and
        ``certified = False``. Nothing is raised for either.

    Raises
    ------
    ModelError
        When ``design`` is not one of the design classes.

    References
    ----------
    Paper: (59-A), (Matrix-C), (c), (Matrix-b), (b), (Matrix-K), (kappa-1),
    (14), (26), (Matrix-P), (kappa), (47-1), (B). SPEC §3, §4, §5.1.
    """
    if isinstance(design, OutputFeedbackDesign):
        inequalities = _theorem3_inequalities(design)
    elif isinstance(design, StateFeedbackDesign):
        inequalities = _theorem2_inequalities(design)
    else:
        raise ModelError("design must be an OutputFeedbackDesign, PracticalDesign or StateFeedbackDesign; "
                         f"got {type(design).__name__}")
    rows = []
    for ineq in inequalities:
        pencil_ok = ineq.name not in design.failed
        if ineq.undefined:
            rows.append(PencilLmiRow(ineq.name, ineq.equation, float(ineq.pencil_value), float("nan"),
                                     float("nan"), False, pencil_ok, "", float("nan"),
                                     f"LMI not defined: {ineq.undefined}"))
            continue
        try:
            value, info, residual, ref = _scalar_lmi(
                f"{ineq.name} LMI (SPEC 5.1)", ineq.blocks, maximize=ineq.maximize, lower=ineq.lower,
                balance=ineq.balance, time_limit=time_limit)
        except PencilError as exc:
            rows.append(PencilLmiRow(ineq.name, ineq.equation, float(ineq.pencil_value), float("nan"),
                                     float("nan"), False, pencil_ok, "", float("nan"), str(exc)))
            continue
        pencil = float(ineq.pencil_value)
        rel = _relative_difference(pencil, value, ref)
        notes = []
        if info.outcome == INFEASIBLE:
            notes.append(f"the LMI is infeasible (Clarabel {info.status}): no value of {ineq.name} satisfies "
                         f"the inequality, so the pencil number {pencil:.6g} is not a certificate")
        elif info.outcome == FAILED or not np.isfinite(value):
            notes.append(f"Clarabel gave no trustworthy answer (status {info.status})")
        else:
            if residual > SDP_FEASIBILITY_RTOL:
                notes.append(f"the LMI solution fails the eigenvalue recheck (residual {residual:.3g})")
            if not np.isfinite(pencil):
                notes.append("the pencil value is not finite")
            elif not rel <= LMI_AGREEMENT_RTOL:
                notes.append(f"pencil {pencil:.10g} and LMI {value:.10g} differ by {rel:.3g} (relative)")
        if not pencil_ok:
            notes.append(f"the design's own certificate fails: {design.notes.get(ineq.name, '')}")
        certified = (info.outcome == ACCEPTED and np.isfinite(value) and np.isfinite(pencil)
                     and residual <= SDP_FEASIBILITY_RTOL and rel <= LMI_AGREEMENT_RTOL)
        rows.append(PencilLmiRow(ineq.name, ineq.equation, pencil, float(value), rel, bool(certified),
                                 pencil_ok, info.status, residual, "; ".join(notes)))
    return tuple(rows)


# -- SPEC §5.2: the constant-theta limit (eigenvalues only) ------------------

@dataclass(frozen=True)
class ConstantThetaLimit(_Plain):
    """Largest scale at which every vertex of ``Ac + Ag kron(Theta - I, I_n)`` is Hurwitz.

    Attributes
    ----------
    profile : (N,) ndarray
        The delta_theta profile d; the box is ``|theta_k - 1| <= s d_k``.
    profile_note : str
    scale : float
        Largest scale found Hurwitz at every vertex (lower end of the final bracket).
    scale_upper : float
        Smallest scale found non-Hurwitz at some vertex (``inf`` when none below
        ``1 / max d`` is).
    max_delta_theta, max_delta_theta_upper : float
        ``scale * max(d)`` and ``scale_upper * max(d)``.
    critical_theta : (N,) ndarray or None
        The vertex ``theta`` that loses stability first (at ``scale_upper``).
    capped : bool
        True when every vertex stays Hurwitz up to ``delta_theta = 1``
        (``scale = 1 / max d``, the end of the allowed range).
    n_vertices : int
        Vertices tested.
    exhaustive : bool
        False when a random sample of vertices was used (then ``scale`` is an
        upper bound of the exhaustive limit).
    """

    profile: np.ndarray
    profile_note: str
    scale: float
    scale_upper: float
    max_delta_theta: float
    max_delta_theta_upper: float
    critical_theta: np.ndarray
    capped: bool
    n_vertices: int
    exhaustive: bool


def _worst_abscissa(Ac, E, s):
    """Spectral abscissa of each ``Ac + s E_v`` (E of shape (m, nN, nN)); returns (max, argmax)."""
    ab = np.linalg.eigvals(Ac[None] + s * E).real.max(axis=1)
    k = int(np.argmax(ab))
    return float(ab[k]), k


def _hurwitz_limit(problem, d, signs, rtol):
    """Grid scan and bisection of the worst spectral abscissa over the given vertices; (lo, hi, critical theta)."""
    n, N = problem.n, problem.N
    active = d > 0
    Ac, Ag = problem.Ac, problem.Ag
    delta = np.zeros((signs.shape[0], N))
    delta[:, active] = signs * d[active][None, :]
    E = np.stack([_column_scale(Ag, row, n) for row in delta])
    s_cap = 1.0 / d.max()
    lo, hi, k_hi = 0.0, np.inf, None
    for s in s_cap * np.arange(1, _HURWITZ_GRID + 1) / _HURWITZ_GRID:
        ab, k = _worst_abscissa(Ac, E, s)
        if ab >= -HURWITZ_ATOL:
            hi, k_hi = float(s), k
            break
        lo = float(s)
    if np.isfinite(hi):
        while hi - lo > rtol * hi:
            mid = 0.5 * (lo + hi)
            ab, k = _worst_abscissa(Ac, E, mid)
            if ab >= -HURWITZ_ATOL:
                hi, k_hi = mid, k
            else:
                lo = mid
    crit = None if k_hi is None else 1.0 + hi * delta[k_hi]
    return lo, hi, crit


def constant_theta_limit(problem, *, profile=None, rtol=1e-10, n_samples=None, seed=0):
    """The constant-theta vertex limit: every vertex matrix Hurwitz (SPEC §5.2; no SDP).

    For the box ``theta_k in [1 - s d_k, 1 + s d_k]`` the etahat block of
    (33) at a constant vertex theta is ``Ac + Ag kron(Theta - I, I_n)``; the
    limit is the largest s at which every vertex is Hurwitz. Being Hurwitz at
    the vertices is necessary for the quadratic stability the direct LMI
    certifies, so every certified scale is at most this limit.

    The scan evaluates the worst spectral abscissa on a grid of
    ``_HURWITZ_GRID`` scales in ``(0, 1 / max d]`` and bisects between the
    last Hurwitz and the first non-Hurwitz grid point (a loss of stability
    narrower than the grid spacing that is regained before the next grid
    point would be missed).

    Parameters
    ----------
    problem : ConsensusProblem
    profile : None, "uniform" or (N,) array_like
        The direction d. Default ``problem.delta_theta`` (ones, with a
        warning, when it is all zero).
    rtol : float
        Relative width of the final bracket.
    n_samples : int, optional
        Required when more than ``VERTEX_N_LIMIT`` followers are uncertain:
        test this many random vertices plus the two uniform ones; the result is
        then an upper bound of the exhaustive limit (``exhaustive=False``).
    seed : int
        Seed of the vertex sample.

    Returns
    -------
    ConstantThetaLimit

    Raises
    ------
    ModelError
        Bad arguments, or more than ``VERTEX_N_LIMIT`` uncertain followers
        without ``n_samples``.

    References
    ----------
    Paper (33), (Ag); SPEC §5.2.
    """
    _check_problem(problem)
    rtol = _check_rtol(rtol, "rtol")
    d, note = _resolve_profile(problem, profile)
    active = d > 0
    m = int(active.sum())
    if m > VERTEX_N_LIMIT:
        if n_samples is None:
            raise ModelError(f"{m} uncertain followers give 2^{m} vertices; pass n_samples= to test a random "
                             f"sample (an upper bound) or reduce the problem (limit {VERTEX_N_LIMIT})")
        if isinstance(n_samples, bool) or not isinstance(n_samples, numbers.Integral) or n_samples < 1:
            raise ModelError(f"n_samples must be a positive integer; got {n_samples!r}")
        rng = np.random.default_rng(seed)
        signs = np.vstack([np.ones((1, m)), -np.ones((1, m)), rng.choice((-1.0, 1.0), size=(int(n_samples), m))])
        exhaustive = False
    else:
        signs = _sign_vertices(m)
        exhaustive = True
    lo, hi, crit = _hurwitz_limit(problem, d, signs, rtol)
    capped = not np.isfinite(hi)
    dmax = float(d.max())
    return ConstantThetaLimit(profile=d, profile_note=note, scale=lo, scale_upper=hi,
                              max_delta_theta=lo * dmax, max_delta_theta_upper=hi * dmax,
                              critical_theta=crit, capped=capped, n_vertices=int(signs.shape[0]),
                              exhaustive=exhaustive)


# -- SPEC §5.2: the robust LMIs -------------------------------------------------

@dataclass(frozen=True)
class BisectionStep(_Plain):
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


def _norm_or_nan(P):
    return float(np.linalg.eigvalsh(P)[-1]) if P is not None else float("nan")


class _EtaBlockLmi:
    """The etahat-block quadratic-stability LMI over the box of scale s (DPP: compiled once).

    vertices:     ``He(Pc (Ac + s Ag kron(diag(v d), I_n))) <= -I`` for every sign vector v;
    s-procedure:  ``[[He(Pc Ac) + s^2 F' Lam diag(d)^2 F, Pc H], [H' Pc, -Lam]] <= -I``;
    a feasibility problem (no objective). The LMI is homogeneous in (Pc, Lam),
    so the normalization ``<= -I`` loses nothing, and it implies
    ``He(Pc Ac) < 0`` (the vertex matrices average to Ac; the S-procedure
    matrix contains ``He(Pc Ac)`` plus a positive semidefinite term), hence
    ``Pc > 0`` because Ac is Hurwitz: no separate ``Pc >= I`` cone is needed
    (it would double the cost of the large problems).
    """

    def __init__(self, problem, d, method):
        self.problem, self.d, self.method = problem, d, method
        n, N, nN = problem.n, problem.N, problem.nN
        active = d > 0
        self.m = m = int(active.sum())
        Ac, Ag = problem.Ac, problem.Ag
        self.H = np.kron(np.eye(N), problem.G.T)[:, active]
        self.F = np.kron(np.eye(N), np.eye(1, n))[active, :]
        self.d2 = d[active] ** 2
        self.Pc = Pc = cp.Variable((nN, nN), symmetric=True)
        self.s = cp.Parameter(nonneg=True)
        cons = []
        if method == "vertices":
            signs = _sign_vertices(m)
            self.E = []
            for v in signs:
                delta = np.zeros(N)
                delta[active] = v * d[active]
                E = _column_scale(Ag, delta, n)
                self.E.append(E)
                X = Pc @ Ac + self.s * (Pc @ E)
                cons.append(X + X.T << -np.eye(nN))
            self.lam = None
            self.size = nN
            self.n_vertices = len(signs)
        else:
            self.lam = lam = cp.Variable(m)
            self.s2 = cp.Parameter(nonneg=True)
            X = Pc @ Ac
            top = X + X.T + self.s2 * (self.F.T @ cp.diag(cp.multiply(lam, self.d2)) @ self.F)
            M = cp.bmat([[top, Pc @ self.H], [self.H.T @ Pc, -cp.diag(lam)]])
            cons.append(0.5 * (M + M.T) << -np.eye(nN + m))
            self.size = nN + m
            self.n_vertices = 0
        self.prob = cp.Problem(cp.Minimize(0), cons)

    def _sproc_parts(self, Pc, lam):
        """``M(s) = M0 + s^2 N0`` of the S-procedure LMI."""
        L = np.diag(lam)
        PH = Pc @ self.H
        M0 = np.block([[he(Pc @ self.problem.Ac), PH], [PH.T, -L]])
        N0 = sla.block_diag(self.F.T @ (L * self.d2) @ self.F, np.zeros((self.m, self.m)))
        return M0, N0

    def residual(self, s, Pc, lam):
        """Eigenvalue recheck of the LMI at (Pc, lam); < -CERTIFICATE_RTOL certifies."""
        Ac = self.problem.Ac
        if self.method == "vertices":
            return max(inequality_residual(he(Pc @ Ac), s * he(Pc @ E)) for E in self.E)
        M0, N0 = self._sproc_parts(Pc, lam)
        return inequality_residual(M0, s * s * N0)

    def extend(self, Pc, lam):
        """Largest scale at which (Pc, lam) keeps the LMI negative definite: a symmetric-definite pencil.

        vertices: ``min_v 1 / lambda_max(He(Pc E_v), -He(Pc Ac))``; s-procedure:
        ``1 / sqrt(lambda_max(N0, -M0))``. NaN when ``He(Pc Ac)`` (``M0``) is not negative definite.
        """
        try:
            if self.method == "vertices":
                S0 = -he(Pc @ self.problem.Ac)
                mus = [sla.eigh(he(Pc @ E), S0, eigvals_only=True, subset_by_index=[S0.shape[0] - 1] * 2)[0]
                       for E in self.E]
                mu = max(mus)
                return float(1.0 / mu) if mu > 0 else float("inf")
            M0, N0 = self._sproc_parts(Pc, lam)
            mu = sla.eigh(N0, -M0, eigvals_only=True, subset_by_index=[M0.shape[0] - 1] * 2)[0]
            return float(1.0 / np.sqrt(mu)) if mu > 0 else float("inf")
        except (np.linalg.LinAlgError, ValueError):
            return float("nan")

    def analytic_start(self):
        """A certificate without SDP: Pc from ``He(Pc Ac) = -I``; for the S-procedure ``Lam = 2 ||Pc H||^2 I``.

        With that Lam the S-procedure LMI holds for ``s < 1 / (2 max(d) ||Pc H||)`` (a norm bound);
        :meth:`extend` then gives the exact limit of this certificate.
        """
        Pc, _ = lyapunov_equation_pair(self.problem, 1.0, 1.0)
        lam = None
        if self.method == "s-procedure":
            lam = np.full(self.m, 2.0 * np.linalg.norm(Pc @ self.H, 2) ** 2)
        return Pc, lam

    def step(self, s, time_limit):
        self.s.value = s
        if self.method == "s-procedure":
            self.s2.value = s * s
        info = solve_sdp(self.prob, f"etahat-block robust LMI ({self.method}, scale {s:.6g}) (SPEC 5.2)",
                         time_limit=time_limit, raise_on_failure=False)
        Pc = lam = None
        residual = float("nan")
        certified = False
        if info.outcome == ACCEPTED and self.Pc.value is not None:
            Pc = _sym_value(self.Pc)
            lam = None if self.lam is None else np.array(self.lam.value, dtype=float)
            residual = float(self.residual(s, Pc, lam))
            certified = _is_strict(residual) and _positive_definite(Pc)
        step = BisectionStep("scale", float(s), float(s * self.d.max()), certified, info.status, info.outcome,
                             _norm_or_nan(Pc), residual, info.solve_time, info.iterations)
        return step, info, Pc, lam


def _vertex_closed_loops(problem, delta_theta):
    """``Acl(Theta_v)`` at every vertex of the box ``|theta - 1| <= delta_theta``, (33)."""
    n, N, nN = problem.n, problem.N, problem.nN
    active = delta_theta > 0
    Ac, Ag, A0 = problem.Ac, problem.Ag, problem.A0
    Z = np.zeros((nN, nN))
    out = []
    for v in _sign_vertices(int(active.sum())):
        dev = np.zeros(N)
        dev[active] = v * delta_theta[active]
        out.append(np.block([[Ac + _column_scale(Ag, dev, n), _column_scale(Ag, 1.0 + dev, n)], [Z, A0]]))
    return out


class _RobustForm:
    """Constant matrices of the full robust condition at a fixed box ``|theta_k - 1| <= delta_theta_k``.

    ``Acl(Theta) = Acl_I + E diag(theta - 1) Fb`` with
    ``Acl_I = [[Ac, Ag], [0, A0]]``, ``E = [H; 0]``, ``Fb = [F, F]`` restricted to
    the m uncertain followers, ``R = diag(delta_theta)`` on them (SPEC §5.2).
    """

    def __init__(self, problem, delta_theta, kappa_a, *, vertices=True):
        self.problem, self.kappa_a = problem, kappa_a
        n, N, nN = problem.n, problem.N, problem.nN
        self.delta_theta = delta_theta
        active = delta_theta > 0
        self.m = m = int(active.sum())
        self.D2 = sla.block_diag(problem.D, problem.D)
        Z = np.zeros((nN, nN))
        H = np.kron(np.eye(N), problem.G.T)[:, active]
        F = np.kron(np.eye(N), np.eye(1, n))[active, :]
        self.E = np.vstack([H, np.zeros((nN, m))])
        self.Fb = np.hstack([F, F])
        self.r2 = delta_theta[active] ** 2
        self.Acl0 = np.block([[problem.Ac, problem.Ag], [Z, problem.A0]])
        self.Acl = _vertex_closed_loops(problem, delta_theta) if vertices and m <= VERTEX_N_LIMIT else None

    def decay(self, P):
        """``He(P D2) + kappa_a P``."""
        return he(P @ self.D2) + self.kappa_a * P

    def sproc_parts(self, P, lam_hat):
        """``(U, K)`` with the S-procedure LMI ``b U + K <= 0``:
        ``U = [[He(P Acl_I), P E], [E' P, 0]]``,
        ``K = [[He(P D2) + kappa_a P + Fb' Lam R^2 Fb, 0], [0, -Lam]]``."""
        m = self.m
        PE = P @ self.E
        U = np.block([[he(P @ self.Acl0), PE], [PE.T, np.zeros((m, m))]])
        L = np.diag(lam_hat)
        K = sla.block_diag(self.decay(P) + self.Fb.T @ (L * self.r2) @ self.Fb, -L)
        return U, K

    def residual(self, method, b, P, lam_hat):
        """Recheck of the robust decay LMI at b (``<= CERTIFICATE_RTOL`` holds, ``< -CERTIFICATE_RTOL`` strictly).

        vertices: ``max_v inequality_residual(b He(P Acl_v), He(P D2) + kappa_a P)``;
        s-procedure: ``inequality_residual(b U, K)`` of :meth:`sproc_parts`.
        """
        if method == "vertices":
            AP = self.decay(P)
            return max(inequality_residual(b * he(P @ Acl), AP) for Acl in self.Acl)
        U, K = self.sproc_parts(P, lam_hat)
        return inequality_residual(b * U, K)

    def threshold_b(self, method, P, lam):
        """Least b with the robust decay LMI for fixed P (and, S-procedure, multipliers ``b lam``).

        vertices: ``max_v sigma_max(He(P D2) + kappa_a P, -He(P Acl_v))``; s-procedure:
        ``sigma_max(K0, -M0)`` with ``M0 = [[He(P Acl_I) + Fb' Lam R^2 Fb, P E], [E' P, -Lam]]``,
        ``K0 = blockdiag(He(P D2) + kappa_a P, 0)``. inf when the definite side is not definite.
        """
        try:
            if method == "vertices":
                AP = self.decay(P)
                vals = []
                for Acl in self.Acl:
                    t = threshold(AP, -he(P @ Acl))
                    if not t.certified:
                        return np.inf
                    vals.append(t.value)
                return float(max(vals))
            m = self.m
            L = np.diag(lam)
            PE = P @ self.E
            M0 = np.block([[he(P @ self.Acl0) + self.Fb.T @ (L * self.r2) @ self.Fb, PE], [PE.T, -L]])
            K0 = sla.block_diag(self.decay(P), np.zeros((m, m)))
            t = threshold(K0, -M0)
            return float(t.value) if t.certified else np.inf
        except PencilError:
            return np.inf


class _GevpLmi:
    """The full robust LMI at fixed b, divided by b (beta = 1/b; DPP: compiled once).

    vertices:    ``He(P Acl_v) + beta (He(P D2) + kappa_a P) <= -I`` and ``He(P Acl_v) <= 0``;
    s-procedure: ``M(beta) = [[He(P Acl_I) + beta (He(P D2) + kappa_a P) + Fb' Lam R^2 Fb, P E],
    [E' P, -Lam]] <= -I`` and ``M(0) <= 0``;
    both with ``Pc >= I``, ``P0t >= I`` (``P = blockdiag(Pc, P0t)``) and no
    objective. The second constraint, ``-He(P Acl) >= 0`` (``-M(0) >= 0``), is
    the GEVP's positivity condition: with it, P certified at b is, rescaled,
    certified at every b' > b, so the set of certified b is an interval
    ``[b_min, inf)``. The multipliers of the LMI not divided by b are ``b Lam``.
    """

    def __init__(self, form, method):
        self.form, self.method = form, method
        problem = form.problem
        nN, m = problem.nN, form.m
        Zv = np.zeros((nN, nN))
        self.Pc = Pc = cp.Variable((nN, nN), symmetric=True)
        self.P0t = P0t = cp.Variable((nN, nN), symmetric=True)
        P = cp.bmat([[Pc, Zv], [Zv, P0t]])
        self.beta = cp.Parameter(nonneg=True)
        PD = P @ form.D2
        AP = PD + PD.T + form.kappa_a * P
        I2 = np.eye(2 * nN)
        cons = [Pc >> np.eye(nN), P0t >> np.eye(nN)]
        if method == "vertices":
            for Acl in form.Acl:
                X = P @ Acl
                HX = X + X.T
                cons += [HX + self.beta * AP << -I2, HX << 0]
            self.lam = None
            self.size = 2 * nN
            self.n_vertices = len(form.Acl)
        else:
            self.lam = lam = cp.Variable(m)
            X = P @ form.Acl0
            base = X + X.T + form.Fb.T @ cp.diag(cp.multiply(lam, form.r2)) @ form.Fb
            off = P @ form.E
            M0 = cp.bmat([[base, off], [off.T, -cp.diag(lam)]])
            M1 = cp.bmat([[base + self.beta * AP, off], [off.T, -cp.diag(lam)]])
            cons += [0.5 * (M1 + M1.T) << -np.eye(2 * nN + m), 0.5 * (M0 + M0.T) << 0]
            self.size = 2 * nN + m
            self.n_vertices = 0
        self.prob = cp.Problem(cp.Minimize(0), cons)

    def step(self, b, time_limit):
        self.beta.value = 1.0 / b
        info = solve_sdp(self.prob, f"robust decay LMI ({self.method}, b = {b:.6g}) (SPEC 5.2)",
                         time_limit=time_limit, raise_on_failure=False)
        P = lam_hat = None
        residual = float("nan")
        certified = False
        if info.outcome == ACCEPTED and self.Pc.value is not None:
            P = sla.block_diag(_sym_value(self.Pc), _sym_value(self.P0t))
            lam_hat = None if self.lam is None else b * np.array(self.lam.value, dtype=float)
            residual = float(self.form.residual(self.method, b, P, lam_hat))
            certified = _is_strict(residual) and _positive_definite(P)
        step = BisectionStep("b", float(b), float("nan"), certified, info.status, info.outcome, _norm_or_nan(P),
                             residual, info.solve_time, info.iterations)
        return step, info, P, lam_hat


@dataclass(frozen=True)
class RobustDesign(_Plain):
    """Direct robust-LMI design at one sensitivity: P, P0t, b and kappa_b (SPEC §5.2).

    ``b He(P Acl(Theta)) + He(P D2) + kappa_a P <= 0`` holds at every vertex of
    the box ``|theta_k - 1| <= delta_theta_k`` (``method="vertices"``), or the
    S-procedure LMI that implies it for every theta in the box holds
    (``method="s-procedure"``), with ``P = blockdiag(Pc, P0t)``. Then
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
        (:func:`certified_delta_theta`).
    delta_theta : (N,) ndarray
        The sensitivity-error bounds of the box.
    kappa_a : float
    Pc, P0t : (nN, nN) ndarray or None
        None when no b was certified.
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
        S-procedure multipliers ``Lam`` of
        ``[[b He(P Acl_I) + He(P D2) + kappa_a P + Fb' Lam R^2 Fb, b P E], [b E' P, -Lam]] <= 0``;
        None for vertices.
    kappa_b_tilde, kappa_b : float
        (kappa-1) with ``c P0`` replaced by ``P0t``:
        ``Q_ka = -blockdiag(diag{P0t}, diag{Pc})``,
        ``Q_kb = [[|P0t|_e A_rho + A_rho' |P0t|_e, |P0t|_e A_rho], [A_rho' |P0t|_e, 0]]``,
        ``Q_kc = -blockdiag(P0t, Pc)``, ``Q_kd = kappa_b_tilde blockdiag(diag{P0t}, diag{Pc})``.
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
    """

    problem: ConsensusProblem
    method: str
    construction: str
    delta_theta: np.ndarray
    kappa_a: float
    Pc: np.ndarray
    P0t: np.ndarray
    b: float
    b_lower: float
    gamma: float
    multipliers: np.ndarray
    kappa_b_tilde: float
    kappa_b: float
    certificates: dict = field(default_factory=dict)
    failed: tuple = ()
    notes: dict = field(default_factory=dict)
    certified: bool = False
    n_vertices: int = 0
    lmi_size: int = 0
    solves: tuple = ()
    log: tuple = ()
    wall_time: float = 0.0

    @property
    def max_delta_theta(self):
        return float(self.delta_theta.max()) if self.delta_theta.size else 0.0


def _direct_kappa(problem, Pc, P0t):
    """kappa_b_tilde and kappa_b of (kappa-1) for the direct P (c = 1, P0 = P0t), with residuals and reasons."""
    nN = problem.nN
    Z = np.zeros((nN, nN))
    Ar = problem.A_rho
    absP0 = np.abs(P0t)
    P0bar, Pcbar = np.diag(np.diag(P0t)), np.diag(np.diag(Pc))
    Q_ka = -np.block([[P0bar, Z], [Z, Pcbar]])
    Q_kb = np.block([[absP0 @ Ar + Ar.T @ absP0, absP0 @ Ar], [Ar.T @ absP0, Z]])
    res, notes = {}, {}
    try:
        t_kbt = threshold(Q_kb, -Q_ka)
    except PencilError as exc:
        res["kappa_b_tilde"] = res["kappa_b"] = float("nan")
        notes["kappa_b_tilde"] = notes["kappa_b"] = f"(kappa-1) pencil not defined: {exc}"
        return float("nan"), float("nan"), res, notes
    kbt = t_kbt.value
    res["kappa_b_tilde"] = t_kbt.residual
    if not t_kbt.certified:
        notes["kappa_b_tilde"] = f"(kappa-1) Q_kb + kappa_b_tilde Q_ka <= 0: {t_kbt.reason}"
    try:
        k_eps = threshold(kbt * P0bar, P0t)
        k_eta = threshold(kbt * Pcbar, Pc)
    except PencilError as exc:
        res["kappa_b"] = float("nan")
        notes["kappa_b"] = f"(Matrix-K) pencil not defined: {exc}"
        return kbt, float("nan"), res, notes
    kb = max(k_eps.value, k_eta.value)
    res["kappa_b"] = float(max(inequality_residual(kbt * P0bar, -kb * P0t),
                               inequality_residual(kbt * Pcbar, -kb * Pc)))
    if not (res["kappa_b"] <= CERTIFICATE_RTOL):
        notes["kappa_b"] = f"(Matrix-K) Q_kd + kappa_b Q_kc <= 0: residual {res['kappa_b']:.3g}"
    return float(kbt), float(kb), res, notes


def _finish_design(form, method, construction, b, b_lower, gamma, P, lam_hat, n_vertices, lmi_size, infos, log,
                   t0, failure_note):
    """Certificates, kappa's and the RobustDesign for a candidate (b, P) (or none)."""
    problem = form.problem
    certificates, notes = {}, {}
    if P is None:
        Pc = P0t = lam_hat = None
        b = kbt = kb = float("nan")
        certificates["robust_decay"] = float("nan")
        notes["robust_decay"] = failure_note
    else:
        nN = problem.nN
        Pc, P0t = P[:nN, :nN], P[nN:, nN:]
        certificates["robust_decay"] = float(form.residual(method, b, P, lam_hat))
        if not certificates["robust_decay"] <= CERTIFICATE_RTOL:
            notes["robust_decay"] = (f"b He(P Acl) + He(P D2) + kappa_a P <= 0 ({method}) fails: residual "
                                     f"{certificates['robust_decay']:.3g}")
        if method == "s-procedure" and form.m <= VERTEX_N_LIMIT:
            if form.Acl is None:
                form.Acl = _vertex_closed_loops(problem, form.delta_theta)
            certificates["robust_decay_vertices"] = float(form.residual("vertices", b, P, None))
            if not certificates["robust_decay_vertices"] <= CERTIFICATE_RTOL:
                notes["robust_decay_vertices"] = "the vertex form does not hold at the S-procedure P"
        kbt, kb, kres, knotes = _direct_kappa(problem, Pc, P0t)
        certificates.update(kres)
        notes.update(knotes)
    return RobustDesign(
        problem=problem, method=method, construction=construction, delta_theta=form.delta_theta,
        kappa_a=form.kappa_a, Pc=Pc, P0t=P0t, b=float(b), b_lower=float(b_lower), gamma=float(gamma),
        multipliers=lam_hat, kappa_b_tilde=float(kbt), kappa_b=float(kb), certificates=certificates,
        failed=tuple(notes), notes=notes, certified=not notes, n_vertices=n_vertices, lmi_size=lmi_size,
        solves=tuple(infos), log=tuple(log), wall_time=time.perf_counter() - t0)


def min_b_gevp(problem, *, delta_theta=None, kappa_a=_DEFAULT_KAPPA_A, method="vertices", b_rtol=_B_RTOL,
               b_max=_B_MAX, strict=True, time_limit=None):
    """Least b of the direct robust LMI at a given sensitivity: a GEVP by bisection on b (SPEC §5.2).

    ``min b >= T`` such that some ``P = blockdiag(Pc, P0t) > 0`` satisfies
    ``b He(P Acl(Theta_v)) + He(P D2) + kappa_a P < 0`` at every vertex v of the
    box (``method="vertices"``), or the S-procedure LMI with diagonal
    multipliers that implies it (``method="s-procedure"``, one LMI of size
    2nN + m). For fixed b the condition is an LMI in P; with the GEVP's
    positivity condition ``He(P Acl_v) <= 0`` also imposed, the set of feasible
    b is an interval ``[b_min, inf)`` (quasi-convexity), so bisection on b with
    one LMI feasibility problem per step finds b_min. Each step is the
    feasibility problem ``LMI / b <= -I``, ``He(P Acl_v) <= 0``, ``P >= I``
    (homogeneous in P, so the normalization loses nothing) and counts as
    certified only when the eigenvalue recheck of Clarabel's P holds strictly.

    b starts at T and grows by a factor 10 until certified (up to ``b_max``),
    then the bracket is bisected (geometrically while wide) to relative width
    ``b_rtol``. Each certified P is tightened to its own least b, the exact
    pencil threshold of ``b He(P Acl_v) + He(P D2) + kappa_a P <= 0`` (for the
    S-procedure with the multipliers scaled with b), backed off by
    ``_EXTEND_BACKOFFS`` and rechecked; a certified b below a failed trial
    refutes the failure. A step that Clarabel finds infeasible (``PrimalInfeasible``),
    at which it fails (``AlmostSolved``, ``MaxIterations``, ``MaxTime``,
    ``NumericalError``, ...) or whose solution fails the recheck counts as
    *not certified at this b*: the bisection continues above it, so a failure
    can only make b larger (conservative), never uncertified. As the
    sensitivity approaches the certified limit of :func:`certified_delta_theta`,
    b_min grows without bound and these SDPs become too ill-conditioned to
    solve; there use the ``"schur"`` design of :func:`certified_delta_theta`.

    The Phi term is handled as in (52)-(58-1) with the direct P: kappa_b_tilde
    and kappa_b from (kappa-1) with ``c P0`` replaced by ``P0t``.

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
    method : {"vertices", "s-procedure"}
    b_rtol : float
        Relative width of the final b bracket.
    b_max : float
        Largest b tried.
    strict : bool
        Raise :class:`NotCertifiedError` (with the design attached) when no b
        is certified or a certificate fails.
    time_limit : float, optional
        Clarabel's time limit per solve, seconds.

    Returns
    -------
    RobustDesign
        With ``construction = "gevp"``.

    Raises
    ------
    ModelError
        Bad arguments; ``method="vertices"`` with more than ``VERTEX_N_LIMIT``
        uncertain followers.
    NotCertifiedError
        With ``strict=True`` only.

    References
    ----------
    Paper (33), (35), (dV-final), (52), (Matrix-K), (kappa-1), (58-1);
    SPEC §5.2; Boyd et al. 1994, §2.3 (GEVP) and §5.1.
    """
    t0 = time.perf_counter()
    _check_problem(problem)
    method = _check_method(method)
    kappa_a = _check_positive(kappa_a, "kappa_a")
    b_rtol = _check_rtol(b_rtol, "b_rtol")
    b_max = _check_positive(b_max, "b_max")
    dtheta = _resolve_sensitivity(problem, delta_theta)
    m = int((dtheta > 0).sum())
    _check_vertex_count(m, method)
    if m == 0:
        method = "vertices"  # exact sensors: both forms are the single LMI at theta = 1
    T = problem.T
    if b_max < T:
        raise ModelError(f"b_max = {b_max:g} must be at least T = {T:g}")
    form = _RobustForm(problem, dtheta, kappa_a, vertices=(method == "vertices"))
    lmi = _GevpLmi(form, method)
    log, infos = [], []
    best = None  # (b, P, lam_hat): the least certified b so far
    not_certified = []

    def lower():
        """Largest b tried and not certified that no certified b lies below."""
        below = [x for x in not_certified if best is None or x < best[0]]
        return max(below) if below else float("nan")

    def tighten(b, P, lam_hat):
        """The least b for this P (S-procedure: multipliers b lam): its pencil threshold, backed off, rechecked."""
        lam = None if lam_hat is None else lam_hat / b
        b_P = form.threshold_b(method, P, lam)
        if np.isfinite(b_P) and b_P < b:
            for backoff in _EXTEND_BACKOFFS:
                cand = max(b_P * (1.0 + backoff), T)
                if cand >= b:
                    break
                lam_c = None if lam is None else cand * lam
                if _is_strict(form.residual(method, cand, P, lam_c)):
                    return cand, lam_c, b_P
        return b, lam_hat, b_P

    def attempt(b):
        nonlocal best
        step, info, P, lam_hat = lmi.step(b, time_limit)
        infos.append(info)
        if step.certified:
            b_new, lam_new, b_P = tighten(b, P, lam_hat)
            step = BisectionStep(**{**asdict(step), "extended_to": b_P})
            if best is None or b_new < best[0]:
                best = (b_new, P, lam_new)
        else:
            not_certified.append(b)
        log.append(step)
        return step.certified

    b = T
    while not attempt(b) and b < b_max:
        b = min(b * _B_GROWTH, b_max)
    for _ in range(_MAX_B_STEPS):
        lo = lower()
        if best is None or not np.isfinite(lo) or best[0] - lo <= b_rtol * best[0]:
            break
        hi = best[0]
        attempt(np.sqrt(lo * hi) if hi > 2.0 * lo else 0.5 * (lo + hi))
    lo = lower()
    b_val, P, lam_hat = best if best is not None else (float("nan"), None, None)
    failure = (f"no b in [T, {b_max:g}] is certified by the {method} robust LMI at max delta_theta = "
               f"{dtheta.max():.6g} (Clarabel statuses: {sorted(set(i.status for i in infos))})")
    design = _finish_design(form, method, "gevp", b_val, lo, float("nan"), P, lam_hat, lmi.n_vertices,
                            lmi.size, infos, log, t0, failure)
    if strict and design.notes:
        lines = "; ".join(f"{k}: {v}" for k, v in design.notes.items())
        raise NotCertifiedError(f"the direct robust-LMI design is not certified: {lines}",
                                failed=design.failed, design=design)
    return design


def _schur_design(problem, dtheta, Pc, lam_eta, method, kappa_a, t0):
    """Full design from the etahat-block certificate: ``P = blockdiag(Pc, gamma P0)``, b the exact threshold.

    ``He(P0 A0) = -I`` (Lyapunov equation on the observer block). For the
    S-procedure the etahat-block multipliers ``Lam`` are kept and the full
    LMI's are ``b Lam``. b(gamma) is evaluated on a grid of gamma (quarter
    decades from 1e-3 to 1e12 times ``||Pc|| / ||P0||``, stopped once b has
    levelled off); b decreases towards a limit as gamma grows while kappa_b
    grows with gamma (the eps-etahat cross term of (kappa-1)), so gamma is the
    smallest grid value whose b is within ``_GAMMA_B_SLACK`` of the least b
    on the grid.
    """
    form = _RobustForm(problem, dtheta, kappa_a, vertices=(method == "vertices"))
    nN = problem.nN
    p0 = sla.solve_continuous_lyapunov(problem.observer_block.T, -np.eye(problem.n))
    P0 = np.kron(np.eye(problem.N), 0.5 * (p0 + p0.T))
    g0 = np.linalg.norm(Pc, 2) / np.linalg.norm(P0, 2)
    gammas = g0 * 10.0 ** np.arange(-3.0, 12.01, 0.25)
    values = np.full(gammas.size, np.inf)
    for i, g in enumerate(gammas):
        values[i] = form.threshold_b(method, sla.block_diag(Pc, g * P0), lam_eta)
        # b(gamma) does not increase with gamma (a larger P0t only shrinks the Schur complement of the
        # coupling): stop after two decades without a gain of _GAMMA_B_SLACK / 10.
        if i >= 8 and np.isfinite(values[i]) and values[i] >= values[i - 8] * (1.0 - 0.1 * _GAMMA_B_SLACK):
            break
    n_vertices = len(form.Acl) if method == "vertices" else 0
    size = 2 * nN + (form.m if method == "s-procedure" else 0)
    if not np.any(np.isfinite(values)):
        note = ("no P0t = gamma P0 makes -He(P Acl) definite for the etahat-block certificate Pc "
                "(gamma / (||Pc|| / ||P0||) from 1e-3 to 1e12)")
        return _finish_design(form, method, "schur", float("nan"), float("nan"), float("nan"), None, None,
                              n_vertices, size, (), (), t0, note)
    best = np.nanmin(np.where(np.isfinite(values), values, np.nan))
    k = int(np.flatnonzero(values <= best * (1.0 + _GAMMA_B_SLACK))[0])
    gamma = float(gammas[k])
    P = sla.block_diag(Pc, gamma * P0)
    b = max(float(values[k]), problem.T)
    lam_hat = None if method == "vertices" else b * lam_eta
    return _finish_design(form, method, "schur", b, float("nan"), gamma, P, lam_hat, n_vertices, size, (), (),
                          t0, "")


@dataclass(frozen=True)
class CertifiedSensitivity(_Plain):
    """Largest sensitivity error certified by the direct robust LMI (SPEC §5.2).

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
        The full design at ``design_scale``: ``P = blockdiag(Pc, P0t)``
        satisfies ``b He(P Acl) + He(P D2) + kappa_a P <= 0`` over that box
        (without the design: ``Pc = Pc_stability``, ``P0t = None``).
    b, kappa_b : float
        From the full design (NaN without it).
    Pc_stability : ndarray or None
        The etahat-block certificate at ``scale``:
        ``He(Pc (Ac + Ag kron(Theta - I, I_n))) < 0`` over the box.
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
    """

    problem: ConsensusProblem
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

    @property
    def delta_theta(self):
        """The certified box ``scale * profile``."""
        return self.scale * self.profile


def certified_delta_theta(problem, *, method="vertices", profile=None, kappa_a=_DEFAULT_KAPPA_A, rtol=_SCALE_RTOL,
                          max_iter=60, design=True, time_limit=None):
    """Largest delta_theta scale certified by the direct robust LMI, and the design there (SPEC §5.2).

    Bisects on the scale s of the profile d (the box
    ``|theta_k - 1| <= s d_k``) with the etahat-block test: Acl is block upper
    triangular and its eps block A0 does not depend on theta, so the full
    robust condition holds for some P0t (large: Schur complement) and some b
    iff ``He(Pc (Ac + Ag kron(Theta - I, I_n))) < 0`` over the box —

    * ``method="vertices"``: at all 2^m vertices (m uncertain followers, at
      most ``VERTEX_N_LIMIT``), nN-sized LMIs;
    * ``method="s-procedure"``: one LMI of size nN + m with diagonal
      multipliers, ``Ag kron(Theta - I, I_n) = H diag(theta - 1) F``,
      ``H = kron(I_N, G')``, ``F = kron(I_N, e_1')`` (sufficient, hence at most
      the vertex scale).

    Each step is the feasibility problem ``LMI <= -I`` (the LMI is homogeneous
    in (Pc, multipliers), so the normalization loses nothing, and it implies
    Pc > 0); it certifies the scale only when the eigenvalue recheck of
    Clarabel's Pc holds strictly (and Pc > 0). A step that Clarabel finds
    infeasible (``PrimalInfeasible``), at which it fails (``AlmostSolved``,
    ``MaxIterations``, ``MaxTime``, ``NumericalError``, ...) or whose solution
    fails the recheck counts as *not certified at this scale*: the upper end
    of the bracket moves down, so failures can only make the result smaller,
    never uncertified.

    The bracket and the steps, chosen to need few SDPs (each costs seconds at
    nN + m = 60):

    * upper end: ``min(1 / max d, 2 s_u)`` with ``s_u`` the Hurwitz limit of
      the two uniform vertices ``theta = 1 +- s d`` (necessary; the factor 2
      keeps the SDPs, not this bound, deciding — :func:`constant_theta_limit`
      stays an independent check);
    * lower end: the Lyapunov certificate ``He(Pc Ac) = -I`` (S-procedure
      multipliers ``2 ||Pc H||^2 I``), no SDP;
    * every certificate (Pc and multipliers) is extended to the largest scale
      at which it still holds, from a symmetric-definite pencil (vertices:
      ``He(Pc Ac) + s He(Pc E_v) < 0``; S-procedure: ``M0 + s^2 N0 < 0``),
      backed off by ``_EXTEND_BACKOFFS`` and rechecked; the lower end moves
      there;
    * the next trial is the (geometric, while the bracket is wide) midpoint,
      or — nearer — the lower end plus ``_GAIN_FACTOR`` times the last
      extension, but at least ``rtol`` beyond it;
    * the upper end is the least trial scale not certified that no extended
      certificate has passed (a failed solve is refuted by a certificate that
      holds beyond it; a rechecked certificate outranks Clarabel's claim).

    Then, with ``design=True``, the full design near the certified scale, built
    as SPEC §5.2 describes: ``P = blockdiag(Pc, P0t)`` with Pc a certificate,
    ``P0t = gamma P0`` (``He(P0 A0) = -I``) with gamma large enough (see
    :func:`_schur_design`), b the exact pencil threshold of the robust decay
    LMI for that P (at least T), and kappa_b from (52)-(58-1) with the direct P
    (``construction="schur"``, eigenvalues only). At the edge of the certified
    range Pc is ill-conditioned and P0t / Pc must be huge, so the design is
    built from the certificates Clarabel returned at the certified trial
    scales (each has a margin there), the largest first, until one passes its
    eigenvalue recheck (at most ``_DESIGN_ATTEMPTS``; ``design_scale`` says
    which — within a few ``rtol`` of ``scale`` in practice). b grows without
    bound towards the limit; :func:`min_b_gevp` gives the least b at any
    smaller sensitivity.

    Parameters
    ----------
    problem : ConsensusProblem
    method : {"vertices", "s-procedure"}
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

    Returns
    -------
    CertifiedSensitivity

    Raises
    ------
    ModelError
        Bad arguments; ``method="vertices"`` with more than ``VERTEX_N_LIMIT``
        uncertain followers.

    References
    ----------
    Paper (33), (Ag), (allowable), (49-2), (52), (kappa-1), (58-1); SPEC §5.2;
    Boyd et al. 1994, §5.1.
    """
    t0 = time.perf_counter()
    _check_problem(problem)
    method = _check_method(method)
    kappa_a = _check_positive(kappa_a, "kappa_a")
    rtol = _check_rtol(rtol, "rtol")
    if isinstance(max_iter, bool) or not isinstance(max_iter, numbers.Integral) or max_iter < 1:
        raise ModelError(f"max_iter must be a positive integer; got {max_iter!r}")
    d, note = _resolve_profile(problem, profile)
    m = int((d > 0).sum())
    _check_vertex_count(m, method)
    lmi = _EtaBlockLmi(problem, d, method)
    s_cap = 1.0 / d.max()
    # Upper end: delta_theta < 1, and twice the Hurwitz limit of the two uniform vertices (a necessary
    # condition, so the factor 2 only keeps the SDPs independent of the constant-theta limit).
    m_signs = np.vstack([np.ones((1, m)), -np.ones((1, m))])
    _, hu, _ = _hurwitz_limit(problem, d, m_signs, 1e-6)
    hi0 = min(s_cap, 2.0 * hu) if np.isfinite(hu) else s_cap
    lo = 0.0
    not_certified = []  # trial scales not certified (an extended certificate beyond one refutes it)
    Pc_stab = lam_stab = None
    certified_points = []  # (scale, Pc, lam), ascending
    log, infos = [], []

    def upper():
        return min([x for x in not_certified if x > lo] + [hi0])

    def extend(s, Pc, lam):
        """Move to the certificate's own limit (slightly inside, delta_theta < 1) when it rechecks strictly."""
        s_ext = lmi.extend(Pc, lam)
        if np.isnan(s_ext):
            return s, float("nan")
        for backoff in _EXTEND_BACKOFFS:
            target = min(s_ext, s_cap) * (1.0 - backoff)
            if target <= s:
                break
            if _is_strict(lmi.residual(target, Pc, lam)):
                return target, s_ext
        return s, s_ext

    # Lower end: the Lyapunov certificate He(Pc Ac) = -I (no SDP), extended to its own limit.
    Pc0, lam0 = lmi.analytic_start()
    s0, s0_ext = extend(0.0, Pc0, lam0)
    gain = float("nan")  # how far the last certificate extended beyond the scale it was solved at
    if s0 > 0:
        lo, Pc_stab, lam_stab, gain = s0, Pc0, lam0, s0
        certified_points.append((s0 * (1.0 - 1e-3), Pc0, lam0))
        log.append(BisectionStep("scale", s0, s0 * float(d.max()), True, "analytic", "Lyapunov equation",
                                 _norm_or_nan(Pc0), float(lmi.residual(s0, Pc0, lam0)), 0.0, 0, s0_ext))
    for _ in range(int(max_iter)):
        hi = upper()
        if hi - lo <= rtol * hi:
            break
        mid = np.sqrt(lo * hi) if 0 < lo < 0.25 * hi else 0.5 * (lo + hi)
        if np.isfinite(gain) and gain > 0:
            # The remaining gap is comparable to the last extension: try just beyond it (at least
            # rtol beyond lo, so that a negative answer can close the bracket).
            mid = min(mid, lo + max(_GAIN_FACTOR * gain, 1.01 * rtol * lo / (1.0 - rtol)))
        step, info, Pc, lam = lmi.step(mid, time_limit)
        infos.append(info)
        if step.certified:
            new, s_ext = extend(mid, Pc, lam)
            step = BisectionStep(**{**asdict(step), "extended_to": s_ext})
            gain = new - mid
            lo, Pc_stab, lam_stab = new, Pc, lam
            certified_points.append((mid, Pc, lam))
        else:
            not_certified.append(mid)
        log.append(step)
    hi = upper()
    converged = bool(hi - lo <= rtol * hi)
    rd = None
    design_scale = float("nan")
    if design:
        for s_k, Pc_k, lam_k in reversed(certified_points[-_DESIGN_ATTEMPTS:]):
            rd = _schur_design(problem, s_k * d, Pc_k, lam_k, method, kappa_a, time.perf_counter())
            design_scale = s_k
            if rd.certified:
                break
    dmax = float(d.max())
    if rd is not None and rd.Pc is not None:
        Pc_out, P0t_out, b_out, kb_out = rd.Pc, rd.P0t, rd.b, rd.kappa_b
    else:
        Pc_out, P0t_out, b_out, kb_out = Pc_stab, None, float("nan"), float("nan")
    return CertifiedSensitivity(
        problem=problem, method=method, profile=d, profile_note=note, scale=float(lo),
        max_delta_theta=float(lo * dmax), scale_upper=float(hi), max_delta_theta_upper=float(hi * dmax),
        converged=converged, capped=bool(hi == s_cap and not [x for x in not_certified if x > lo]),
        design_scale=float(design_scale), design_max_delta_theta=float(design_scale * dmax),
        Pc=Pc_out, P0t=P0t_out, b=float(b_out), kappa_b=float(kb_out), Pc_stability=Pc_stab,
        multipliers=lam_stab, design=rd, statuses=tuple(infos), log=tuple(log), n_vertices=lmi.n_vertices,
        lmi_size=lmi.size, wall_time=time.perf_counter() - t0)


# -- the conservatism table ---------------------------------------------------------

@dataclass(frozen=True)
class ConservatismRow(_Plain):
    """One sensitivity bound of :func:`conservatism_table`, as ``max_k delta_theta_k``.

    Attributes
    ----------
    quantity : str
    kind : str
        ``"published"``, ``"pencil bound"`` (sufficient, Theorem 3),
        ``"direct LMI"`` (sufficient, SPEC §5.2) or ``"necessary"`` (the
        constant-theta limit: no method can certify more).
    max_delta_theta : float
    ratio_to_published : float
        ``max_delta_theta / published``.
    reference : str
        Equation labels and SPEC sections.
    note : str
    """

    quantity: str
    kind: str
    max_delta_theta: float
    ratio_to_published: float
    reference: str
    note: str = ""


def conservatism_table(problem, *, c1=0.9, kappa_a=_DEFAULT_KAPPA_A, margin=DEFAULT_MARGIN, profile=None,
                       published=PUBLISHED_BOUND, methods=METHODS, rtol=_SCALE_RTOL, time_limit=None):
    """The sensitivity bounds of one problem side by side, as ``max_k delta_theta_k`` (SPEC §3, §5.2).

    Rows, each with its ratio to the paper's published ``1/|Pc Ag| = 0.1015``:

    1. the published number itself;
    2. Theorem 3 with the paper's Pc (Lyapunov equations, (58) met with
       equality: ``c1 He(Pc Ac) = -2 I``, ``He(P0 A0) = -I``): the paper's
       Frobenius bound ``1/|Pc Ag|`` (allowable), the spectral bound
       ``1/||Pc Ag||_2``, and the exact condition of (49-2)
       ``||Pc Ag kron(I_dtheta, I_n)||_2 <= 1`` along the profile
       (``delta_theta_scale_exact * max(profile)``);
    3. the same three for the SDP-optimized pencil design
       (``objective="allowable"``, strictness margin ``margin``);
    4. the direct robust LMI for each of ``methods`` (:func:`certified_delta_theta`,
       etahat-block bisection only);
    5. the constant-theta vertex limit (:func:`constant_theta_limit`), necessary
       (over 512 random vertices plus the two uniform ones when more than
       ``VERTEX_N_LIMIT`` followers are uncertain: then an upper bound of it).

    The Frobenius and spectral bounds hold for any profile with that maximum;
    the exact, direct-LMI and constant-theta values are along ``profile``.

    Parameters
    ----------
    problem : ConsensusProblem
    c1 : float
        In (0, 1), (58).
    kappa_a : float
        > 0; enters the pencil designs only through constants not reported here.
    margin : float
        Strictness margin of the SDP design.
    profile : None, "uniform" or (N,) array_like
        Default ``problem.delta_theta`` (ones when it is all zero).
    published : float
        The reference of the ratios.
    methods : sequence of {"vertices", "s-procedure"}
    rtol : float
        Relative width of the direct-LMI scale bracket.
    time_limit : float, optional

    Returns
    -------
    tuple of ConservatismRow

    References
    ----------
    Paper (58), (allowable), (42-2), (49-2); SPEC §3 (Theorem 3, allowable
    sensitivity), §5.2, §7.
    """
    _check_problem(problem)
    c1 = check_c1(c1)
    kappa_a = _check_positive(kappa_a, "kappa_a")
    published = _check_positive(published, "published")
    for method in methods:
        _check_method(method)
    d, note = _resolve_profile(problem, profile)
    # The bounds are scale-invariant along the profile; a valid delta_theta in the profile's direction.
    along = problem.replace(delta_theta=0.5 * d / d.max())
    dmax = float(along.delta_theta.max())
    Pc_eq, P0_eq = lyapunov_equation_pair(along, 2.0 / c1, 1.0)
    paper = design_output_feedback(along, c1=c1, kappa_a=kappa_a, Pc=Pc_eq, P0=P0_eq, strict=False)
    sdp = design_output_feedback(along, c1=c1, kappa_a=kappa_a, margin=margin, objective="allowable",
                                 strict=False, time_limit=time_limit)

    def row(quantity, kind, value, reference, text=""):
        return ConservatismRow(quantity, kind, float(value), float(value) / published, reference, text)

    rows = [row("published 1/|Pc Ag|", "published", published, "(allowable), SPEC §7",
                "the paper's number; SPEC §7: 1/||Pc Ag||_2 with He(Pc Ac) = -2 I, which violates (58)")]
    for label, dsg, src in (("paper Pc", paper, "(58) met with equality (Lyapunov equations)"),
                            ("SDP Pc", sdp, f"(58) with margin {margin:g}, objective 'allowable'")):
        rows += [
            row(f"{label}: Frobenius 1/|Pc Ag|_F", "pencil bound", dsg.delta_theta_bound,
                "(allowable), (42-2), SPEC §3", src),
            row(f"{label}: spectral 1/||Pc Ag||_2", "pencil bound", dsg.delta_theta_bound_spectral,
                "(49-2), SPEC §3", src),
            row(f"{label}: exact ||Pc Ag kron(I_dtheta, I_n)||_2 <= 1", "pencil bound",
                dsg.delta_theta_scale_exact * dmax, "(49-2), SPEC §3", f"{src}; along the profile ({note})"),
        ]
    for method in methods:
        cert = certified_delta_theta(problem, method=method, profile=d, kappa_a=kappa_a, rtol=rtol,
                                     design=False, time_limit=time_limit)
        rows.append(row(f"direct LMI ({method})", "direct LMI", cert.max_delta_theta, "(33), SPEC §5.2",
                        f"along the profile ({note}); not certified at {cert.max_delta_theta_upper:.6g}; "
                        f"{len(cert.log)} SDPs, {cert.wall_time:.2f} s"))
    ct = constant_theta_limit(problem, profile=d, n_samples=None if (d > 0).sum() <= VERTEX_N_LIMIT else 512)
    rows.append(row("constant-theta vertex limit", "necessary", ct.max_delta_theta, "(33), SPEC §5.2",
                    f"every vertex of Ac + Ag kron(Theta - I, I_n) Hurwitz; along the profile ({note})"
                    + ("" if ct.exhaustive else "; sampled vertices (upper bound)")))
    return tuple(rows)
