"""The pencil inequalities solved as SDPs: each constant of a design against its LMI value
(docs/conventions.md §5.1).

For fixed Pc (and P0) every constant of a design is the threshold of a matrix
inequality ``F0 + s F1 <= 0`` built by :mod:`lmi_ptc.inequalities`; here the
same inequality (the same builder) is handed to Clarabel as ``min s`` (or
``max s``). The LMI value agrees with the pencil value when the pencil's
definite side is definite, and is infeasible when it is not — which is how a
non-certified pencil number is exposed.

Normalization: each scalar LMI is solved for ``s / s_ref`` with
``s_ref = max ||F0|| / max ||F1||`` and each block divided by its norm, so that
Clarabel works on numbers of order one (the kappa's are of order 1e5).

References
----------
Paper (59-A), (Matrix-C), (c), (Matrix-b), (b), (Matrix-K), (kappa-1), (14), (26), (Matrix-P),
(kappa), (47-1), (B).
"""

from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from .._progress import reporter
from .._results import Result
from .._validation import optional_time_limit
from .. import inequalities as ineq
from ..design import (CERTIFICATES, OutputFeedbackDesign, PracticalDesign,
                      StateFeedbackDesign)
from ..eigen import inequality_residual
from ..exceptions import ModelError, PencilError
from ..model import he
from ..solver import ACCEPTED, FAILED, INFEASIBLE, check_sdp_memory, solve_sdp, svec_size
from ..tolerances import BALANCE_RATIO, LMI_AGREEMENT_RTOL, SDP_FEASIBILITY_RTOL

__all__ = ["PencilLmiRow", "compare_pencil_lmi", "scalar_lmi"]


@dataclass(frozen=True, repr=False)
class PencilLmiRow(Result):
    """One constant of a design: its pencil value against its LMI value.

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

    _repr_fields = ("constant", "pencil_value", "lmi_value", "certified")


def _check_memory(name, blocks, slack=False):
    """Refuse the scalar LMI ``F0_j + s F1_j <= 0`` beyond the memory budget before it is built:
    one PSD cone per block and the variable s; in standard form also each block's Z and its
    equality rows (KKT rows like the variables')."""
    sizes = [np.shape(F0)[-1] for F0, _ in blocks]
    n_var = 1 + (sum(svec_size(d) + d * d for d in sizes) if slack else 0)
    check_sdp_memory(f"the scalar LMI {name} ({'standard form, ' if slack else ''}blocks of "
                     f"sizes {sizes})", [(d, 1) for d in sizes], n_var,
                     "its pencil threshold (lmi_ptc.pencil.threshold, a design's own value) "
                     "needs no SDP")


def _solve_scalar(name, blocks, maximize, lower, time_limit, slack=False):
    """One normalized solve; returns (value or None, info, ref).

    ``slack=True`` writes each block as ``A0 + sigma A1 + Z = 0`` with a PSD
    variable Z (the same LMI in standard form).
    """
    _check_memory(name, blocks, slack)
    n0 = max(np.linalg.norm(F0) for F0, _ in blocks)
    n1 = max(np.linalg.norm(F1) for _, F1 in blocks)
    if n1 == 0:
        raise PencilError(f"{name}: the LMI does not depend on its variable (every F1 block is "
                          "zero)")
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
    info = solve_sdp(cp.Problem(objective, cons), name, time_limit=time_limit,
                     raise_on_failure=False)
    ok = info.outcome == ACCEPTED and sigma.value is not None
    return (float(sigma.value) * ref if ok else None), info, ref


def _balanced(name, blocks, value, split, maximize, lower, time_limit):
    """Solve again after the congruence ``T = diag(t I_split, I)`` when the null vector of
    ``F0 + s F1`` at the optimum is concentrated in one of its two parts (``t`` from it): the
    same feasible set, a balanced null vector. None when not needed or not solved."""
    F0, F1 = blocks[0]
    _, V = np.linalg.eigh(F0 + value * F1)
    v = V[:, -1]
    n1, n2 = np.linalg.norm(v[:split]), np.linalg.norm(v[split:])
    if not (n1 > 0 and n2 > 0) or 1.0 / BALANCE_RATIO <= n1 / n2 <= BALANCE_RATIO:
        return None
    t = np.concatenate([np.full(split, n1 / n2), np.ones(F0.shape[0] - split)])
    scaled = [(F0 * t[:, None] * t[None, :], F1 * t[:, None] * t[None, :])]
    value2, info2, _ = _solve_scalar(name + " (balanced)", scaled, maximize, lower, time_limit)
    return None if value2 is None else (value2, info2)


def scalar_lmi(name, blocks, *, maximize=False, lower=None, split=None, time_limit=None):
    """Solve ``min`` (``max``) s s.t. ``F0_j + s F1_j <= 0``, ``s >= lower``; return
    ``(value, info, residual, ref)``.

    The variable is ``sigma = s / s_ref`` with ``s_ref = max ||F0|| / max ||F1||``
    and each block is divided by ``max(||F0_j||, s_ref ||F1_j||)``: the SDP
    Clarabel sees has entries and solution of order one.

    ``split = k`` (single block only): the block is a 2 x 2 block matrix
    split after row k. When the null vector of ``F0 + s F1`` at the optimum
    is concentrated in one of the two parts (the (c) inequality with c large:
    its eps part is of relative size ``1 / sqrt(c)``), s is ill-conditioned
    there; the LMI is then solved again after a balancing congruence with the
    same feasible set.

    When Clarabel gives no accepted answer (e.g. ``AlmostSolved`` when the
    whole matrix vanishes at the optimum, as for ``kappa_1`` with
    ``Pc`` proportional to I), the LMI is solved once more in standard form
    ``F0 + s F1 + Z = 0``, ``Z >= 0``; the result reports the status of the
    solve whose value it gives.

    Raises
    ------
    PencilError
        When no block depends on s.
    MemoryBudgetError
        When the SDP (or its standard form, when needed) would not fit in the memory budget
        (:func:`lmi_ptc.solver.sdp_memory`), before it is built.
    """
    value, info, ref = _solve_scalar(name, blocks, maximize, lower, time_limit)
    if info.outcome == FAILED:
        value, info, ref = _solve_scalar(name + " (standard form)", blocks, maximize, lower,
                                         time_limit, slack=True)
    if value is not None and split is not None and len(blocks) == 1:
        again = _balanced(name, blocks, value, split, maximize, lower, time_limit)
        if again is not None:
            value, info = again
    if value is not None:
        residual = max(inequality_residual(F0, value * F1) for F0, F1 in blocks)
        return value, info, float(residual), ref
    if info.outcome == INFEASIBLE:
        return (-np.inf if maximize else np.inf), info, float("nan"), ref
    return float("nan"), info, float("nan"), ref


def _theorem3_inequalities(design):
    """The threshold inequalities of a Theorem 3 (or 4) design, each from its builder, with the
    design's own upstream constants: ``[(inequality, pencil value, ""), ...]``, or
    ``(name, pencil value, why)`` for an inequality that cannot be built (an upstream constant
    is NaN)."""
    problem = design.problem
    Pc, P0, c1, kappa_a = design.Pc, design.P0, design.c1, design.kappa_a
    HcA, H0A = he(problem.times_Ac(Pc)), he(problem.times_A0(P0))
    out = [(ineq.delta_59A(HcA, "delta_Ac"), design.delta_Ac, ""),
           (ineq.delta_59A(H0A, "delta_A0"), design.delta_A0, "")]
    if np.isfinite(design.delta_A0) and np.isfinite(design.delta_Ac):
        parts = ineq.matrix_c_parts(problem, problem.times_Ag_columns(Pc), np.diagonal(H0A),
                                    np.diagonal(HcA), design.delta_A0, design.delta_Ac, c1)
        out.append((ineq.matrix_c(parts), design.c, ""))
    else:
        out.append(("c", design.c, "delta_Ac or delta_A0 is not defined"))
    args = dict(Pc=Pc, P0=P0, HcA=HcA, H0A=H0A)
    if isinstance(design, PracticalDesign):
        out.append((ineq.matrix_b(problem, c1, kappa_a, **args), design.b_before, ""))
        out.append((ineq.matrix_b_star(problem, c1, kappa_a, **args), design.b_star, ""))
    else:
        out.append((ineq.matrix_b(problem, c1, kappa_a, **args), design.b, ""))
    c, kbt = design.c, design.kappa_b_tilde
    if np.isfinite(c):
        out.append((ineq.kappa_tilde(problem, Pc, P0, c), kbt, ""))
    else:
        out.append(("kappa_b_tilde", kbt, "c is not defined"))
    if np.isfinite(kbt) and np.isfinite(c):
        out.append((ineq.matrix_k(Pc, P0, c, kbt), design.kappa_b, ""))
    else:
        out.append(("kappa_b", design.kappa_b, "kappa_b_tilde or c is not defined"))
    return out


def _theorem2_inequalities(design):
    """The threshold inequalities of a Theorem 2 design, each from its builder."""
    problem, Pc = design.problem, design.Pc
    HcA, HcD = he(Pc @ problem.Ac), he(Pc @ problem.D)
    out = [(ineq.matrix_14(Pc, HcA, HcD, design.kappa_0, problem.T), design.b, ""),
           (ineq.matrix_p_kappa_2(Pc, problem.A_rho), design.kappa_2, "")]
    if np.isfinite(design.kappa_2):
        out.append((ineq.matrix_p_kappa_1(Pc, design.kappa_2), design.kappa_1, ""))
    else:
        out.append(("kappa_1", design.kappa_1, "kappa_2 is not defined"))
    return out


def _equation(inequality):
    text = f"{inequality.label} {inequality.statement}"
    if inequality.maximize:
        text += f" (max {inequality.variable})"
    if inequality.lower is not None:
        text += f", {inequality.variable} >= T"   # the only lower bound of the designs
    return text


def _relative_difference(pencil, lmi, ref):
    if not (np.isfinite(pencil) and np.isfinite(lmi)):
        return float("inf") if np.isfinite(pencil) and np.isinf(lmi) else float("nan")
    denom = max(abs(pencil), abs(lmi))
    if denom <= SDP_FEASIBILITY_RTOL * ref:
        return 0.0
    return float(abs(lmi - pencil) / denom)


def _row(design, inequality, pencil, time_limit):
    """The :class:`PencilLmiRow` of one defined inequality."""
    name = inequality.variable
    pencil_ok = name not in design.failed
    equation = _equation(inequality)
    try:
        value, info, residual, ref = scalar_lmi(
            f"{name} LMI (docs/conventions.md 5.1)", inequality.lmi_blocks(),
            maximize=inequality.maximize, lower=inequality.lower, split=inequality.split,
            time_limit=time_limit)
    except PencilError as exc:
        return PencilLmiRow(name, equation, float(pencil), float("nan"), float("nan"), False,
                            pencil_ok, "", float("nan"), str(exc))
    pencil = float(pencil)
    rel = _relative_difference(pencil, value, ref)
    notes = []
    if info.outcome == INFEASIBLE:
        notes.append(f"the LMI is infeasible (Clarabel {info.status}): no value of {name} "
                     f"satisfies the inequality, so the pencil number {pencil:.6g} is not a "
                     "certificate")
    elif info.outcome == FAILED or not np.isfinite(value):
        notes.append(f"Clarabel gave no trustworthy answer (status {info.status})")
    else:
        if residual > SDP_FEASIBILITY_RTOL:
            notes.append(f"the LMI solution fails the eigenvalue recheck (residual {residual:.3g})")
        if not np.isfinite(pencil):
            notes.append("the pencil value is not finite")
        elif not rel <= LMI_AGREEMENT_RTOL:
            notes.append(f"pencil {pencil:.10g} and LMI {value:.10g} differ by {rel:.3g} "
                         "(relative)")
    if not pencil_ok:
        notes.append(f"the design's own certificate fails: {design.notes.get(name, '')}")
    certified = (info.outcome == ACCEPTED and np.isfinite(value) and np.isfinite(pencil)
                 and residual <= SDP_FEASIBILITY_RTOL and rel <= LMI_AGREEMENT_RTOL)
    return PencilLmiRow(name, equation, pencil, float(value), rel, bool(certified), pencil_ok,
                        info.status, residual, "; ".join(notes))


def compare_pencil_lmi(design, *, time_limit=None, progress=None):
    """Each pencil constant of a design against the same inequality solved as an SDP.

    For fixed Pc (and P0) the design's constants are thresholds of matrix
    inequalities; here each inequality comes from the same builder of
    :mod:`lmi_ptc.inequalities` that the design used, and ``min s`` (``max s``
    for (59-A)) subject to it is solved with Clarabel, normalized (see
    :func:`scalar_lmi`), and rechecked by eigenvalues:

    * Theorem 3 (:class:`~lmi_ptc.design.OutputFeedbackDesign`): ``delta_Ac``,
      ``delta_A0`` (59-A); ``c_LMI = min c`` s.t. ``Q_c2 + c Q_c1 <= 0``
      (Matrix-C), (c); ``b_LMI = min b >= T`` s.t. ``b Q_b1 + Q_b2 <= 0``
      (Matrix-b), (b); ``kappa_b_tilde``, ``kappa_b`` (kappa-1), (Matrix-K).
    * Theorem 4 (:class:`~lmi_ptc.design.PracticalDesign`): as Theorem 3, with
      ``b`` the (b) value before t_f and ``b_star`` from (B), (47-1).
    * Theorem 2 (:class:`~lmi_ptc.design.StateFeedbackDesign`): ``b_state``
      (14), (26); ``kappa_2``, ``kappa_1`` (Matrix-P), (kappa).

    Parameters
    ----------
    design : OutputFeedbackDesign, PracticalDesign or StateFeedbackDesign
    time_limit : float, optional
        Clarabel's time limit per SDP, seconds.
    progress : None, bool or callable
        Progress of the comparison (the library never prints; the full (nN)-sized SDPs take
        about a minute each at nN = 80): None or False (default) silent; True a tqdm bar when
        tqdm is installed (silent without it); a callable ``progress(done, total, message)`` is
        called after each inequality (``total`` the design's inequalities; the message names
        it) and once more at the end.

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
    MemoryBudgetError
        When one of the design's LMIs would not fit in the memory budget
        (:func:`lmi_ptc.solver.sdp_memory`): checked for all of them before the first solve.

    References
    ----------
    Paper: (59-A), (Matrix-C), (c), (Matrix-b), (b), (Matrix-K), (kappa-1),
    (14), (26), (Matrix-P), (kappa), (47-1), (B); docs/conventions.md §3, §4, §5.1.
    """
    if isinstance(design, OutputFeedbackDesign):
        inequalities = _theorem3_inequalities(design)
    elif isinstance(design, StateFeedbackDesign):
        inequalities = _theorem2_inequalities(design)
    else:
        raise ModelError("design must be an OutputFeedbackDesign, PracticalDesign or "
                         f"StateFeedbackDesign; got {type(design).__name__}")
    time_limit = optional_time_limit(time_limit)
    for inequality, _, undefined in inequalities:   # refuse before the first (long) solve
        if not undefined:
            _check_memory(f"{inequality.variable} LMI", inequality.lmi_blocks())
    rows = []
    with reporter(progress, len(inequalities), "pencil vs LMI") as report:
        for inequality, pencil, undefined in inequalities:
            if undefined:
                label, statement, _ = CERTIFICATES[inequality]
                rows.append(PencilLmiRow(inequality, f"{label} {statement}", float(pencil),
                                         float("nan"), float("nan"), False,
                                         inequality not in design.failed, "", float("nan"),
                                         f"LMI not defined: {undefined}"))
            else:
                rows.append(_row(design, inequality, pencil, time_limit))
            report.step(rows[-1].constant)
        report.finish(f"{len(rows)} inequalities")
    return tuple(rows)
