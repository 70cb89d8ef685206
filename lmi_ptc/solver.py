"""Clarabel through CVXPY: status constants and their explicit mapping.

CVXPY folds Clarabel's statuses into its own (``MaxIterations`` and
``MaxTime`` both become ``user_limit``). The toolbox keeps Clarabel's own
status string by solving with a thin subclass of CVXPY's Clarabel interface
that records it, and maps each status explicitly to an outcome here.
"""

from dataclasses import dataclass
from functools import lru_cache
import warnings

from ._results import Result
from ._validation import memory_budget, optional_time_limit
from .exceptions import InfeasibleError, SolverError
from .tolerances import SDP_BASE_BYTES, SDP_CONE_BYTES, SDP_FACTOR_BYTES

__all__ = [
    "SOLVED", "ALMOST_SOLVED", "PRIMAL_INFEASIBLE", "DUAL_INFEASIBLE",
    "ALMOST_PRIMAL_INFEASIBLE", "ALMOST_DUAL_INFEASIBLE", "MAX_ITERATIONS",
    "MAX_TIME", "NUMERICAL_ERROR", "INSUFFICIENT_PROGRESS", "UNSOLVED",
    "ACCEPTED", "INFEASIBLE", "FAILED", "OUTCOME",
    "SolveInfo", "solve_sdp", "worst_status", "svec_size", "sdp_memory", "check_sdp_memory",
]

# Clarabel's statuses (clarabel.SolverStatus names).
SOLVED = "Solved"                                    #: Clarabel: solved to its accuracy
ALMOST_SOLVED = "AlmostSolved"                       #: Clarabel: solved to a reduced accuracy
PRIMAL_INFEASIBLE = "PrimalInfeasible"               #: Clarabel: primal infeasible (certified)
DUAL_INFEASIBLE = "DualInfeasible"                   #: Clarabel: dual infeasible (certified)
ALMOST_PRIMAL_INFEASIBLE = "AlmostPrimalInfeasible"  #: Clarabel: primal infeasible, less accurate
ALMOST_DUAL_INFEASIBLE = "AlmostDualInfeasible"      #: Clarabel: dual infeasible, less accurate
MAX_ITERATIONS = "MaxIterations"                     #: Clarabel: iteration limit reached
MAX_TIME = "MaxTime"                                 #: Clarabel: time limit reached
NUMERICAL_ERROR = "NumericalError"                   #: Clarabel: numerical failure
INSUFFICIENT_PROGRESS = "InsufficientProgress"       #: Clarabel: terminated for lack of progress
UNSOLVED = "Unsolved"                                #: Clarabel: not solved (did not run)

# Outcomes.
ACCEPTED = "accepted"      #: a solution to be rechecked by eigenvalues
INFEASIBLE = "infeasible"  #: the SDP has no solution
FAILED = "failed"          #: no trustworthy answer

#: Clarabel status -> outcome. "AlmostSolved" is not accepted: the toolbox
#: rechecks every inequality itself, but an inaccurate solve is reported as a
#: failure rather than silently used.
OUTCOME = {
    SOLVED: ACCEPTED,
    ALMOST_SOLVED: FAILED,
    PRIMAL_INFEASIBLE: INFEASIBLE,
    ALMOST_PRIMAL_INFEASIBLE: INFEASIBLE,
    DUAL_INFEASIBLE: FAILED,
    ALMOST_DUAL_INFEASIBLE: FAILED,
    MAX_ITERATIONS: FAILED,
    MAX_TIME: FAILED,
    NUMERICAL_ERROR: FAILED,
    INSUFFICIENT_PROGRESS: FAILED,
    UNSOLVED: FAILED,
}


@lru_cache(maxsize=1)
def _recording_clarabel():
    """CVXPY's Clarabel interface, keeping Clarabel's own status string (built on first use:
    cvxpy loads in about a second, which ``import lmi_ptc`` does not pay)."""
    import cvxpy.settings as cps
    from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import CLARABEL

    class RecordingClarabel(CLARABEL):
        def name(self):
            return "LMI_PTC_CLARABEL"

        def invert(self, solution, inverse_data):
            result = super().invert(solution, inverse_data)
            result.attr[cps.EXTRA_STATS] = {"clarabel_status": str(solution.status)}
            return result

    return RecordingClarabel()


@dataclass(frozen=True, repr=False)
class SolveInfo(Result):
    """Outcome of one Clarabel solve.

    Attributes
    ----------
    problem : str
        Which SDP (e.g. ``"(58) Pc block 2"``).
    status : str
        Clarabel's status.
    outcome : str
        ``OUTCOME[status]``.
    solve_time : float
        Clarabel's solve time, seconds.
    iterations : int
    """

    problem: str
    status: str
    outcome: str
    solve_time: float
    iterations: int

    _repr_fields = ("problem", "status", "outcome", "iterations")


def solve_sdp(problem, name, *, time_limit=None, raise_on_failure=True):
    """Solve a CVXPY problem with Clarabel and map the status explicitly.

    Parameters
    ----------
    problem : cvxpy.Problem
    name : str
        Name of the SDP, carried by errors.
    time_limit : float, optional
        Clarabel's ``time_limit`` in seconds.
    raise_on_failure : bool
        Raise :class:`InfeasibleError` / :class:`SolverError` (carrying
        Clarabel's status) unless the status is accepted.

    Returns
    -------
    SolveInfo
    """
    import cvxpy as cp
    opts = {}
    if optional_time_limit(time_limit) is not None:
        opts["time_limit"] = float(time_limit)
    with warnings.catch_warnings():
        # CVXPY warns about inaccurate solutions; the status is handled below.
        warnings.simplefilter("ignore", UserWarning)
        try:
            # warm_start=False: a new Clarabel solver per solve, equilibrated for this data.
            # CVXPY's warm start would update the previous solver's data in place and keep
            # its equilibration, so results would depend on what was solved before.
            problem.solve(solver=_recording_clarabel(), warm_start=False, **opts)
        except cp.error.SolverError as exc:
            if raise_on_failure:
                raise SolverError(f"Clarabel failed on {name}: {exc}", status=UNSOLVED,
                                  problem=name) from exc
            return SolveInfo(name, UNSOLVED, FAILED, float("nan"), 0)
    stats = problem.solver_stats
    status = (stats.extra_stats or {}).get("clarabel_status", UNSOLVED)
    info = SolveInfo(name, status, OUTCOME.get(status, FAILED),
                     float(stats.solve_time or 0.0), int(stats.num_iters or 0))
    if raise_on_failure and info.outcome == INFEASIBLE:
        raise InfeasibleError(f"{name} is infeasible (Clarabel status {status})", status=status,
                              problem=name)
    if raise_on_failure and info.outcome == FAILED:
        raise SolverError(f"Clarabel did not solve {name} accurately (status {status})",
                          status=status, problem=name)
    return info


def svec_size(d):
    """``d (d + 1) / 2``: the scalars of a symmetric (d x d) matrix, the svec dimension of a PSD
    cone of size d (and the variables of a symmetric (d x d) CVXPY variable)."""
    return d * (d + 1) // 2


def sdp_memory(cones, n_variables):
    """Bytes that Clarabel is estimated to need for an SDP, from its sizes alone.

    ``SDP_CONE_BYTES sum_i t_i^2 + SDP_FACTOR_BYTES (n + sum_i t_i)^2 + SDP_BASE_BYTES`` with
    ``t_i`` the svec dimension of PSD cone i and n the variables (the constants and the
    measurements behind them: :mod:`lmi_ptc.tolerances`, benchmarks/bench_sdp_memory.py). Each
    PSD cone of svec dimension t keeps dense (t x t) blocks (its Nesterov-Todd scaling in the KKT
    matrix), and the KKT matrix's LDL factor may fill up to ``(n + sum t_i)^2 / 2`` entries;
    linear and second-order cones add rows with diagonal blocks only and are left out. The
    estimate is computed before CVXPY builds anything, and is monotone in every size.

    Parameters
    ----------
    cones : iterable of (int, int)
        ``(d, count)``: ``count`` PSD cones (LMIs) of matrix size d.
    n_variables : int
        Scalar variables (a symmetric (d x d) matrix variable has :func:`svec_size` ``(d)``).

    Returns
    -------
    float
    """
    s1 = s2 = 0.0
    for d, count in cones:
        t = float(svec_size(d))
        s1 += count * t
        s2 += count * t * t
    return SDP_CONE_BYTES * s2 + SDP_FACTOR_BYTES * (float(n_variables) + s1) ** 2 + SDP_BASE_BYTES


def check_sdp_memory(what, cones, n_variables, instead):
    """Refuse an SDP whose :func:`sdp_memory` exceeds the memory budget, before it is built.

    Parameters
    ----------
    what : str
        The SDP, e.g. ``"the real loop's robust decay LMI (S-procedure, size 2nN + m = 200)"``.
    cones, n_variables
        As for :func:`sdp_memory`.
    instead : str
        What would fit (``'use method="decomposed" ...'``), quoted by the error.

    Raises
    ------
    MemoryBudgetError
        A :class:`~lmi_ptc.exceptions.ModelError` and a :class:`MemoryError`, naming the SDP, its
        sizes, the estimate, the budget (:data:`lmi_ptc.tolerances.DENSE_MEMORY_MAX_BYTES`, or
        the process's address-space limit when smaller) and ``instead``. Clarabel itself would
        abort the process (SIGABRT) when an allocation fails, or be killed by the kernel.
    """
    cones = tuple(cones)
    sizes = ", ".join(f"{count} x {d}" for d, count in cones)
    memory_budget(sdp_memory(cones, n_variables),
                  f"{what} (PSD cones {sizes}; {n_variables} variables): Clarabel's "
                  "Nesterov-Todd blocks and KKT factor", instead)


def worst_status(infos):
    """The first status that is not ``"Solved"`` among SolveInfos (``"Solved"`` when all are,
    ``""`` for none)."""
    for info in infos:
        if info.status != SOLVED:
            return info.status
    return SOLVED if infos else ""
