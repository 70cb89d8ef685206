"""Synthesis of the Lyapunov matrices: (58) for output feedback, (17) for state feedback.

Three methods solve the same inequalities:

``"decomposed"`` (default)
    docs/conventions.md §6: with ``Lbar = U diag(lambda) U'`` and ``W = kron(U, I_n)``,
    ``W' Ac W = blockdiag(A - lambda_i B K)`` while ``Ag``, ``D`` and
    ``kron(I_N, X)`` are unchanged by W. For every objective here (the
    Frobenius norm ``||Pc Ag||_F``, the trace, plain feasibility) replacing
    ``W' Pc W`` by its block-diagonal part keeps the constraints and does not
    increase the objective, so an optimal Pc is ``W blockdiag(P_1..P_N) W'``
    with one n×n SDP per eigenvalue — exact, not an approximation. Likewise
    ``P0 = kron(I_N, p0)``. Each block is a DPP-parametrized CVXPY problem,
    compiled once and re-solved with Clarabel for every eigenvalue.
``"full"``
    The (nN)×(nN) SDPs as written; a validation path for small nN.
``"lyapunov"``
    The paper's own choice: Lyapunov *equations* with scaled-identity right
    sides, ``c1 He(Pc Ac) = -(2 + mu) I`` and ``He(P0 A0) = -(1 + mu) I``
    (scipy, block by block in the eigenbasis). Then ``He(P A)`` is diagonal
    and ``delta_Ac = delta_A0 = 1``.

Strictness margin ``mu`` (docs/conventions.md §3): (Matrix-b) needs ``-(c1 He(Pc Ac) + 2 I)``
positive definite, so the SDPs impose ``c1 He(Pc Ac) <= -(2 + mu) I`` and
``He(P0 A0) <= -(1 + mu) I`` (and for (17): ``He(Pc Ac) <= -(1 + mu) I``,
``He(Pc D) >= (1 + mu) I``). The default is ``tolerances.DEFAULT_MARGIN``.
"""

from dataclasses import dataclass, field
import threading
import time

import numpy as np
import scipy.linalg as sla

from ._results import Result
from ._validation import check_c1, check_problem, one_of, optional_time_limit, real_number
from .eigen import lambda_max
from .eigenbasis import assemble_from_eigenbasis
from .exceptions import ModelError, SolverError
from .inequalities import lyapunov_17_d, lyapunov_block
from .model import he
from .solver import check_sdp_memory, solve_sdp, svec_size, worst_status
from .tolerances import (BLOCK_RESCALE_MAX, DEFAULT_MARGIN, EIGENVALUE_MERGE_RTOL,
                         SDP_FEASIBILITY_RTOL)

__all__ = [
    "OBJECTIVES",
    "METHODS",
    "SynthesisResult",
    "synthesize_output_feedback",
    "synthesize_state_feedback",
    "assemble_from_eigenbasis",
    "lyapunov_equation_pair",
    "clear_cache",
]

#: Objectives of the synthesis SDPs. For Pc: "allowable" minimizes
#: ``||Pc Ag||_F`` (maximizes the paper's allowable sensitivity bound
#: ``1/|Pc Ag|``), "trace" minimizes ``trace(Pc)``, "feasibility" has none.
#: P0 does not enter the allowable bound; it minimizes ``trace(P0)`` under
#: "allowable" and "trace".
OBJECTIVES = ("allowable", "trace", "feasibility")
#: The synthesis methods (``method=``), described in the module's docstring.
METHODS = ("decomposed", "full", "lyapunov")


@dataclass(frozen=True, repr=False)
class SynthesisResult(Result):
    """Lyapunov matrices from (58) or (17), with the solver's account.

    Attributes
    ----------
    Pc : (nN, nN) ndarray
    P0 : (nN, nN) ndarray or None
        None for the state-feedback inequalities (17).
    inequality : str
        ``"(58)"`` or ``"(17)"``.
    method, objective : str
    margin : float
        The strictness margin ``mu`` imposed.
    c1 : float or None
    objective_value : float
        Pc's objective at the solution (``||Pc Ag||_F``, ``trace(Pc)`` or 0).
    objective_value_P0 : float
        ``trace(P0)`` (0 for "feasibility", NaN for (17)).
    margins : dict
        Margins rechecked by eigenvalues on the returned matrices, each to be
        compared with ``margin``: ``"Pc"`` is ``-lambda_max(c1 He(Pc Ac)) - 2``
        for (58) and ``-lambda_max(He(Pc Ac)) - 1`` for (17); ``"P0"`` is
        ``-lambda_max(He(P0 A0)) - 1``; ``"D"`` (17 only) is
        ``lambda_min(He(Pc D)) - 1``.
    solves : tuple of lmi_ptc.solver.SolveInfo
        Every Clarabel solve (one per distinct eigenvalue block when decomposed).
    status : str
        Clarabel's worst status over ``solves`` (``"Solved"`` when all are),
        or ``"lyapunov"``.
    wall_time : float
        Seconds spent in the synthesis, compilation included.
    Pc_blocks : (N, n, n) ndarray or None
        The eigenbasis blocks with ``Pc = W blockdiag(Pc_blocks) W'``,
        ``W = kron(U, I_n)`` (docs/conventions.md §6), kept by the decomposed and Lyapunov
        methods (None for the full SDP). The designs certify the inequalities
        that are block diagonal in that basis block by block.
    P0_block : (n, n) ndarray or None
        ``p0`` with ``P0 = kron(I_N, p0)`` (None for the full SDP and for (17)).
    """

    Pc: np.ndarray
    P0: np.ndarray
    inequality: str
    method: str
    objective: str
    margin: float
    c1: float
    objective_value: float
    objective_value_P0: float
    margins: dict = field(default_factory=dict)
    solves: tuple = ()
    status: str = ""
    wall_time: float = 0.0
    Pc_blocks: np.ndarray = None
    P0_block: np.ndarray = None

    @property
    def solve_time(self):
        """Clarabel's solve time summed over all solves, seconds."""
        return float(sum(s.solve_time for s in self.solves))

    _repr_fields = ("inequality", "method", "objective", "margin", "status", "objective_value")

    def to_dict(self, matrices=True):
        d = super().to_dict(matrices)
        d["solve_time"] = self.solve_time
        return d

    def summary(self):
        """One line: the inequality, method, objective, margin, Clarabel's account, the
        rechecked margins."""
        return (f"synthesis: {self.inequality} by {self.method!r}, objective {self.objective!r}, "
                f"margin mu = {self.margin:g}; Clarabel status {self.status} over "
                f"{len(self.solves)} solve(s), {self.solve_time * 1e3:.1f} ms solver time, "
                f"{self.wall_time * 1e3:.1f} ms wall; rechecked margins "
                + ", ".join(f"{k} {v:.6g}" for k, v in self.margins.items()))


# -- argument checks --------------------------------------------------------

def _check_common(problem, objective, method, margin, allow_zero_margin):
    check_problem(problem)
    one_of(objective, "objective", OBJECTIVES)
    one_of(method, "method", METHODS)
    mu = real_number(margin, "margin (strictness mu)")
    if not (mu >= 0 if allow_zero_margin else mu > 0):
        need = ">= 0" if allow_zero_margin else "> 0"
        raise ModelError(f"margin (strictness mu) must be a finite number {need}; got {margin!r}")
    return mu


def _check_memory(what, size, count, objective, instead):
    """Refuse a synthesis SDP beyond the memory budget before it is built: ``count`` LMIs of
    ``size`` in a symmetric (size x size) P (and the norm's epigraph variable for "allowable")."""
    check_sdp_memory(what, ((size, count),), svec_size(size) + (objective == "allowable"),
                     instead)


#: What fits when the full SDP does not, and when a block SDP does not.
_DECOMPOSED_HINT = ('use method="decomposed" (one n x n SDP per distinct eigenvalue of Lbar, '
                    'exact: docs/conventions.md §6)')
_LYAPUNOV_HINT = 'use method="lyapunov" (Lyapunov equations, no SDP)'


# -- eigenbasis assembly ------------------------------------------------------

def _unique_blocks(lams, rtol=EIGENVALUE_MERGE_RTOL):
    """Indices of distinct eigenvalues and, per eigenvalue, which distinct one it is."""
    order = np.argsort(lams)
    reps, which = [], np.empty(lams.size, dtype=int)
    for i in order:
        if reps and abs(lams[i] - lams[reps[-1]]) <= rtol * max(1.0, abs(lams[i])):
            which[i] = len(reps) - 1
        else:
            reps.append(i)
            which[i] = len(reps) - 1
    return np.array(reps, dtype=int), which


def lyapunov_equation_pair(problem, rhs_c, rhs_0):
    """Pc, P0 solving ``He(Pc Ac) = -rhs_c I`` and ``He(P0 A0) = -rhs_0 I`` exactly.

    Solved block by block in the eigenbasis of Lbar (docs/conventions.md §6) with
    :func:`scipy.linalg.solve_continuous_lyapunov`: n×n equations only.
    """
    blocks, p0 = _lyapunov_blocks(problem, rhs_c, rhs_0)
    return (assemble_from_eigenbasis(problem.network.eigenvectors, blocks),
            np.kron(np.eye(problem.N), p0))


def _lyapunov_blocks(problem, rhs_c, rhs_0):
    n = problem.n
    loops = problem.block_closed_loops()
    blocks = np.array([sla.solve_continuous_lyapunov(Acl.T, -rhs_c * np.eye(n)) for Acl in loops])
    p0 = sla.solve_continuous_lyapunov(problem.observer_block.T, -rhs_0 * np.eye(n))
    return 0.5 * (blocks + blocks.transpose(0, 2, 1)), 0.5 * (p0 + p0.T)


# -- the per-block SDPs (DPP, compiled once per (n, kind, objective)) ----------

# A compiled CVXPY problem holds its parameter and variable values: one lock makes "set the
# parameters, solve, read P" atomic, so designs can run from threads. A per-thread cache cost
# more (16 designs on 8 new threads: 0.64 s against 0.43 s with the lock), as Clarabel and
# CVXPY hold the GIL and threads do not solve in parallel anyway (benchmarks/bench_threads.py).
_BLOCK_PROBLEMS = {}
_BLOCK_LOCK = threading.Lock()


def clear_cache():
    """Forget the compiled per-block SDPs (they are compiled again on next use)."""
    with _BLOCK_LOCK:
        _BLOCK_PROBLEMS.clear()


def _block_problem(n, kind, objective):
    """Cached n×n SDP: ``He(P Acl) <= -rhs I`` (+ ``He(P Dc) >= rhs_d I`` for (17)).

    Call with ``_BLOCK_LOCK`` held.
    """
    import cvxpy as cp   # on first use: import lmi_ptc does not load cvxpy
    key = (n, kind, objective)
    if key in _BLOCK_PROBLEMS:
        return _BLOCK_PROBLEMS[key]
    _check_memory(f"the ({kind}) block SDP (size n = {n})", n, 2 if kind == "17" else 1, objective,
                  _LYAPUNOV_HINT)
    P = cp.Variable((n, n), symmetric=True)
    Acl = cp.Parameter((n, n))
    rhs = cp.Parameter(nonneg=True)
    g = cp.Parameter(n)
    # (58) divided by c1 for Pc, as is for P0; (17)'s Ac side: He(P Acl) + rhs I <= 0
    cons = [lyapunov_block(he(P @ Acl), rhs, f"({kind})", "He(P Acl) + q I <= 0").matrix() << 0]
    params = {"Acl": Acl, "rhs": rhs, "g": g}
    if kind == "17":
        rhs_d = cp.Parameter(nonneg=True)
        Dc = np.diag(np.arange(n, 0, -1, dtype=float))
        cons.append(lyapunov_17_d(he(P @ Dc), rhs_d).matrix() << 0)
        params["rhs_d"] = rhs_d
    if objective == "allowable":
        obj = cp.norm(P @ g, 2)
    elif objective == "trace":
        obj = cp.trace(P)
    else:
        obj = cp.Constant(0.0)
    prob = cp.Problem(cp.Minimize(obj), cons)
    _BLOCK_PROBLEMS[key] = (prob, P, params)
    return _BLOCK_PROBLEMS[key]


def _solve_block(n, kind, objective, values, name, time_limit):
    """Solve the cached block SDP with the given parameter values; P's value and the SolveInfo."""
    with _BLOCK_LOCK:
        prob, P, params = _block_problem(n, kind, objective)
        for key, value in values.items():
            params[key].value = value
        info = solve_sdp(prob, name, time_limit=time_limit)
        return np.array(P.value), info


def _solve_blocks(problem, kind, objective, closed_loops, rhs, rhs_d, name, time_limit):
    """Solve one block SDP per distinct closed loop; return blocks and SolveInfos."""
    n = problem.n
    blocks, infos = [], []
    Dc = problem.Dc
    for label, Acl in closed_loops:
        # Time scaling: He(P_s (s Acl)) <= -rhs I with P = s P_s is the same SDP, and
        # s = |det Acl|^(-1/n) (the eigenvalues' geometric mean) keeps P_s of order one
        # where Acl is nearly marginal (lambda_i of a long path ~ 1e-6; Clarabel then
        # reports a feasible block as infeasible without it).
        det = abs(np.linalg.det(Acl))
        scale = det ** (-1.0 / n) if det > 0 and np.isfinite(det ** (-1.0 / n)) else 1.0
        values = {"rhs": rhs, "g": problem.G.ravel(), "Acl": scale * Acl}
        if kind == "17":
            values["rhs_d"] = rhs_d / scale
        Ps, info = _solve_block(n, kind, objective, values, f"{name} {label}", time_limit)
        infos.append(info)
        Pi = scale * 0.5 * (Ps + Ps.T)
        # The constraints are homogeneous in P: a block that meets its margin only to the
        # solver's accuracy (large P_i for small eigenvalues of Lbar) is scaled up to meet
        # it exactly; a scaling beyond BLOCK_RESCALE_MAX means an inaccurate solve.
        achieved = -np.linalg.eigvalsh(he(Pi @ Acl)).max()
        alpha = rhs / achieved if achieved > 0 else np.inf
        if kind == "17":
            achieved_d = np.linalg.eigvalsh(he(Pi @ Dc)).min()
            alpha = max(alpha, rhs_d / achieved_d if achieved_d > 0 else np.inf)
        if alpha > 1.0:
            if alpha > BLOCK_RESCALE_MAX:
                raise SolverError(
                    f"{name} {label}: Clarabel's solution misses the margin by a factor "
                    f"{alpha:.6g} (status {infos[-1].status}); the block is ill-conditioned",
                    status=infos[-1].status, problem=f"{name} {label}")
            Pi = alpha * Pi
        blocks.append(Pi)
    return blocks, infos


def _eigen_closed_loops(problem):
    lams = problem.network.eigenvalues
    reps, which = _unique_blocks(lams)
    blocks = problem.block_closed_loops()
    loops = [(f"block {i} (lambda_{i} = {lams[i]:.6g})", blocks[i]) for i in reps]
    return loops, which


# -- (58) ---------------------------------------------------------------------

def synthesize_output_feedback(problem, *, c1, margin=DEFAULT_MARGIN, objective="allowable",
                               method="decomposed", time_limit=None):
    """Pc and P0 from the Lyapunov inequalities (58) with a strictness margin.

    Solves ``c1 He(Pc Ac) <= -(2 + mu) I`` and ``He(P0 A0) <= -(1 + mu) I``
    (docs/conventions.md §3) with Clarabel, or the corresponding Lyapunov equations.

    Parameters
    ----------
    problem : ConsensusProblem
    c1 : float
        In (0, 1).
    margin : float
        ``mu > 0`` (``>= 0`` for ``method="lyapunov"``; 0 reproduces the
        paper's equality case, whose b is not a certificate).
    objective : {"allowable", "trace", "feasibility"}
    method : {"decomposed", "full", "lyapunov"}
    time_limit : float, optional
        Clarabel's time limit per solve, seconds.

    Returns
    -------
    SynthesisResult

    Raises
    ------
    InfeasibleError, SolverError
        Carrying Clarabel's status and the name of the failing SDP (block).
    SolverError
        Also when the eigenvalue recheck finds the margin not met.
    MemoryBudgetError
        ``method="full"`` when its (nN x nN) SDP would not fit in the memory budget
        (:func:`lmi_ptc.solver.sdp_memory`), before it is built; the message gives the estimate
        and names ``method="decomposed"``.

    References
    ----------
    Paper, (58); the margin keeps (47) solvable (docs/conventions.md §3, strictness);
    docs/conventions.md §6 (decomposition).
    """
    c1 = check_c1(c1)
    mu = _check_common(problem, objective, method, margin, allow_zero_margin=(method == "lyapunov"))
    time_limit = optional_time_limit(time_limit)
    t0 = time.perf_counter()
    N = problem.N
    U = problem.network.eigenvectors
    rhs_c, rhs_0 = (2.0 + mu) / c1, 1.0 + mu
    infos, blocks, p0 = [], None, None
    if method == "lyapunov":
        blocks, p0 = _lyapunov_blocks(problem, rhs_c, rhs_0)
    elif method == "decomposed":
        loops, which = _eigen_closed_loops(problem)
        reps, binfo = _solve_blocks(problem, "58", objective, loops, rhs_c, None, "(58) Pc",
                                    time_limit)
        blocks = np.array([reps[w] for w in which])
        obj0 = "feasibility" if objective == "feasibility" else "trace"
        p0s, pinfo = _solve_blocks(problem, "58", obj0,
                                   [("observer block", problem.observer_block)],
                                   rhs_0, None, "(58) P0", time_limit)
        p0 = p0s[0]
        infos = binfo + pinfo
    if blocks is None:
        Pc, P0, infos = _full_58(problem, c1, rhs_c, rhs_0, objective, time_limit)
    else:
        Pc, P0 = assemble_from_eigenbasis(U, blocks), np.kron(np.eye(N), p0)
    margins = {
        "Pc": -lambda_max(c1 * he(problem.times_Ac(Pc))) - 2.0,
        # P0 = kron(I_N, p0) here gives He(P0 A0) = kron(I_N, He(p0 (A - G'C))): the same
        # eigenvalues
        "P0": -lambda_max(he((P0 @ problem.A0) if p0 is None
                             else (p0 @ problem.observer_block))) - 1.0,
    }
    _recheck(margins, mu, {"Pc": 2.0 + mu, "P0": 1.0 + mu}, "(58)", infos, method,
             {"Pc": _roundoff(Pc, problem.Ac, c1), "P0": _roundoff(P0, problem.A0)})
    return SynthesisResult(
        Pc=Pc, P0=P0, inequality="(58)", method=method, objective=objective, margin=mu, c1=c1,
        objective_value=_objective_value(problem, Pc, objective),
        objective_value_P0=0.0 if objective == "feasibility" else float(np.trace(P0)),
        margins=margins, solves=tuple(infos),
        status="lyapunov" if method == "lyapunov" else worst_status(infos),
        wall_time=time.perf_counter() - t0, Pc_blocks=blocks, P0_block=p0)


def _objective_value(problem, Pc, objective):
    if objective == "allowable":
        # the other columns of Pc Ag are zero
        return float(np.linalg.norm(problem.times_Ag_columns(Pc)))
    if objective == "trace":
        return float(np.trace(Pc))
    return 0.0


def _roundoff(P, A, weight=1.0):
    """Floating-point error bound of forming ``weight He(P A)``: ``2 m eps ||P||_F ||A||_F``."""
    m = P.shape[0]
    return 2.0 * m * np.finfo(float).eps * weight * np.linalg.norm(P) * np.linalg.norm(A)


def _recheck(margins, mu, scales, label, infos, method, roundoff):
    """Raise unless every rechecked margin meets mu to the SDP's accuracy.

    ``roundoff[key]`` bounds the error of forming the matrix whose eigenvalue
    gives the margin; it matters when Pc is huge (Lbar nearly singular).
    """
    for key, achieved in margins.items():
        allowance = SDP_FEASIBILITY_RTOL * scales[key] + roundoff.get(key, 0.0)
        if achieved < mu - allowance:
            status = worst_status(infos) if infos else "lyapunov"
            raise SolverError(
                f"{label} {key}: the eigenvalue recheck finds margin {achieved:.6g} < mu = {mu:g} "
                f"(allowance {allowance:.3g}) on the {method} solution (Clarabel status {status}); "
                "the solve is inaccurate", status=status, problem=f"{label} {key}")


def _lyapunov_58_constraint(H, q):
    """(58) (divided by c1 for Pc): ``He(P A) + q I <= 0`` as a CVXPY constraint."""
    return lyapunov_block(H, q, "(58)", "He(P A) + q I <= 0").matrix() << 0


def _full_58(problem, c1, rhs_c, rhs_0, objective, time_limit):
    import cvxpy as cp   # on first use: import lmi_ptc does not load cvxpy
    nN = problem.nN
    _check_memory(f"(58)'s full SDP of Pc, then of P0 (size nN = {nN})", nN, 1, objective,
                  _DECOMPOSED_HINT)
    Pc = cp.Variable((nN, nN), symmetric=True)
    PA = Pc @ problem.Ac
    if objective == "allowable":
        obj = cp.norm(Pc @ problem.Ag[:, ::problem.n], "fro")
    elif objective == "trace":
        obj = cp.trace(Pc)
    else:
        obj = cp.Constant(0.0)
    prob_c = cp.Problem(cp.Minimize(obj), [_lyapunov_58_constraint(PA + PA.T, rhs_c)])
    info_c = solve_sdp(prob_c, "(58) Pc (full SDP)", time_limit=time_limit)
    P0 = cp.Variable((nN, nN), symmetric=True)
    PA0 = P0 @ problem.A0
    obj0 = cp.Constant(0.0) if objective == "feasibility" else cp.trace(P0)
    prob_0 = cp.Problem(cp.Minimize(obj0), [_lyapunov_58_constraint(PA0 + PA0.T, rhs_0)])
    info_0 = solve_sdp(prob_0, "(58) P0 (full SDP)", time_limit=time_limit)
    return 0.5 * (Pc.value + Pc.value.T), 0.5 * (P0.value + P0.value.T), [info_c, info_0]


# -- (17) ---------------------------------------------------------------------

def synthesize_state_feedback(problem, *, margin=DEFAULT_MARGIN, objective="trace",
                              method="decomposed", time_limit=None):
    """Pc from the two-sided inequalities (17) with a strictness margin.

    ``He(Pc Ac) <= -(1 + mu) I`` and ``He(Pc D) >= (1 + mu) I`` (docs/conventions.md §3,
    Theorem 2), as an SDP with Clarabel. ``method="lyapunov"`` solves
    ``He(Pc Ac) = -q I`` with q the least scaling that also meets the D side.

    Returns
    -------
    SynthesisResult
        With ``P0 = None`` and ``inequality = "(17)"``.

    Raises
    ------
    InfeasibleError, SolverError
        As for :func:`synthesize_output_feedback`.
    MemoryBudgetError
        ``method="full"`` beyond the memory budget, as for :func:`synthesize_output_feedback`.

    References
    ----------
    Paper, (17).
    """
    import cvxpy as cp   # on first use: import lmi_ptc does not load cvxpy
    mu = _check_common(problem, objective, method, margin, allow_zero_margin=(method == "lyapunov"))
    time_limit = optional_time_limit(time_limit)
    t0 = time.perf_counter()
    n = problem.n
    U = problem.network.eigenvectors
    rhs = 1.0 + mu
    infos, blocks = [], None
    if method == "lyapunov":
        loops = problem.block_closed_loops()
        X = np.array([sla.solve_continuous_lyapunov(Acl.T, -np.eye(n)) for Acl in loops])
        X = 0.5 * (X + X.transpose(0, 2, 1))
        Dc = problem.Dc
        # He(q X_i Dc) >= (1 + mu) I needs q >= (1 + mu) / lambda_min(He(X_i Dc)).
        dmin = min(np.linalg.eigvalsh(he(Xi @ Dc)).min() for Xi in X)
        if dmin <= 0:
            raise SolverError("(17): the Lyapunov solution has He(Pc D) not positive definite; "
                              "use an SDP method", status="lyapunov", problem="(17) Pc")
        q = max(rhs, rhs / dmin)
        blocks = q * X
        Pc = assemble_from_eigenbasis(U, blocks)
    elif method == "decomposed":
        loops, which = _eigen_closed_loops(problem)
        reps, infos = _solve_blocks(problem, "17", objective, loops, rhs, rhs, "(17) Pc",
                                    time_limit)
        blocks = np.array([reps[w] for w in which])
        Pc = assemble_from_eigenbasis(U, blocks)
    else:
        nN = problem.nN
        _check_memory(f"(17)'s full SDP (size nN = {nN})", nN, 2, objective, _DECOMPOSED_HINT)
        P = cp.Variable((nN, nN), symmetric=True)
        PA = P @ problem.Ac
        obj = {"allowable": lambda: cp.norm(P @ problem.Ag[:, ::n], "fro"),
               "trace": lambda: cp.trace(P), "feasibility": lambda: cp.Constant(0.0)}[objective]()
        cons = [lyapunov_block(PA + PA.T, rhs, "(17)", "He(Pc Ac) + q I <= 0").matrix() << 0,
                lyapunov_17_d(P @ problem.D + problem.D @ P, rhs).matrix() << 0]
        prob = cp.Problem(cp.Minimize(obj), cons)
        infos = [solve_sdp(prob, "(17) Pc (full SDP)", time_limit=time_limit)]
        Pc = 0.5 * (P.value + P.value.T)
    margins = {
        "Pc": -lambda_max(he(problem.times_Ac(Pc))) - 1.0,
        "D": -lambda_max(-he(Pc @ problem.D)) - 1.0,
    }
    _recheck(margins, mu, {"Pc": rhs, "D": rhs}, "(17)", infos, method,
             {"Pc": _roundoff(Pc, problem.Ac), "D": _roundoff(Pc, problem.D)})
    return SynthesisResult(
        Pc=Pc, P0=None, inequality="(17)", method=method, objective=objective, margin=mu, c1=None,
        objective_value=_objective_value(problem, Pc, objective), objective_value_P0=float("nan"),
        margins=margins, solves=tuple(infos),
        status="lyapunov" if method == "lyapunov" else worst_status(infos),
        wall_time=time.perf_counter() - t0, Pc_blocks=blocks)
