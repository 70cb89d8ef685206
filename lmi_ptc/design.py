"""Design procedures of Theorems 2, 3 and 4, every constant with its certificate (SPEC §3–4).

Each constant that comes out of a pencil is the threshold of a matrix
inequality; the design records that inequality's residual
(:func:`lmi_ptc.pencil.inequality_residual`) under the constant's name in
``certificates``. A residual counts as holding when it is at most
``CERTIFICATE_RTOL`` (non-strict inequalities) or below ``-CERTIFICATE_RTOL``
(the strict ones, marked in :data:`CERTIFICATES`).

With ``strict=True`` (default) a certificate that fails raises
:class:`~lmi_ptc.exceptions.NotCertifiedError` naming the inequality and the
remedy; with ``strict=False`` the design comes back with ``certified=False``,
the failing names in ``failed`` and the reasons in ``notes``.
"""

from dataclasses import dataclass, field, fields
import numbers

import numpy as np

from .exceptions import ModelError, NotCertifiedError, PencilError
from .model import ConsensusProblem, he
from .pencil import extreme_eigenvalue, inequality_residual, threshold
from .synthesis import (SynthesisResult, check_c1, synthesize_output_feedback,
                        synthesize_state_feedback)
from .tolerances import CERTIFICATE_RTOL, DEFAULT_MARGIN, DEFINITENESS_RTOL, SYMMETRY_RTOL

__all__ = [
    "CERTIFICATES",
    "OutputFeedbackDesign",
    "StateFeedbackDesign",
    "PracticalDesign",
    "design_output_feedback",
    "design_state_feedback",
    "design_practical",
    "initial_lyapunov_value",
]

#: name -> (equation label, inequality whose residual is reported, strict?)
CERTIFICATES = {
    "lyapunov_Pc": ("(58)", "c1 He(Pc Ac) + 2 I < 0", True),
    "lyapunov_P0": ("(58)", "He(P0 A0) + I <= 0", False),
    "delta_Ac": ("(59-A)", "He(Pc Ac) - delta_Ac diag{He(Pc Ac)} <= 0", False),
    "delta_A0": ("(59-A)", "He(P0 A0) - delta_A0 diag{He(P0 A0)} <= 0", False),
    "c": ("(c)", "Q_c2 + c Q_c1 <= 0  (Matrix-C)", False),
    "b": ("(b)", "b Q_b1 + Q_b2 <= 0  (Matrix-b)", False),
    "kappa_b_tilde": ("(kappa-1)", "Q_kb + kappa_b_tilde Q_ka <= 0", False),
    "kappa_b": ("(kappa-1)", "Q_kd + kappa_b Q_kc <= 0  (Matrix-K)", False),
    "allowable": ("(allowable)", "||Pc Ag kron(I_dtheta, I_n)||_2 - 1 <= 0  (49-2)", False),
    # Theorem 2
    "lyapunov_Ac": ("(17)", "He(Pc Ac) + I <= 0", False),
    "lyapunov_D": ("(17)", "I - He(Pc D) <= 0", False),
    "b_state": ("(26)", "Q1 + b Q2 <= 0  (14)", False),
    "kappa_2": ("(kappa)", "A_rho'|Pc|_e + |Pc|_e A_rho - kappa_2 diag{Pc} <= 0  (Matrix-P)", False),
    "kappa_1": ("(kappa)", "kappa_2 diag{Pc} - kappa_1 Pc <= 0  (Matrix-P)", False),
    # Theorem 4
    "b_star": ("(B)", "b Q_b1 + Q_b2* <= 0  (47-1)", False),
    "Kp": ("(Kp)", "kappa_b (t_f + delta) - kappa_a < 0", True),
}

_REMEDY = {
    "lyapunov_Pc": ("(58) is not met strictly, so -Q_b1 is singular or indefinite and no finite b "
                    "satisfies (47); synthesize Pc with a margin > 0 (e.g. margin=0.1)"),
    "lyapunov_P0": "(58) fails for P0; synthesize P0 from (58) (He(P0 A0) <= -(1 + mu) I)",
    "allowable": ("the sensitivity errors exceed the allowable bound; reduce delta_theta, or "
                  "synthesize with objective='allowable', or use lmi_ptc.lmi's direct LMI"),
    "Kp": "(Kp) fails; increase kappa_a above kappa_b (t_f + delta)",
}


def _holds(name, residual):
    strict = CERTIFICATES[name][2]
    if not np.isfinite(residual):
        return False
    return residual < -CERTIFICATE_RTOL if strict else residual <= CERTIFICATE_RTOL


class _Ledger:
    """Collects residuals and failure reasons while a design is computed."""

    def __init__(self, residuals=None, notes=None):
        self.residuals = dict(residuals or {})
        self.notes = dict(notes or {})

    def record(self, name, residual, reason="", certified=True):
        """Record a residual; it fails when it does not hold or ``certified`` is False."""
        self.residuals[name] = float(residual)
        self.notes.pop(name, None)
        if certified and _holds(name, residual):
            return
        label, ineq, _ = CERTIFICATES[name]
        why = reason or _REMEDY.get(name, "")
        self.notes[name] = f"{label} {ineq}: residual {residual:.3g}" + (f"; {why}" if why else "")

    @property
    def failed(self):
        return tuple(self.notes)


def _to_plain(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if hasattr(value, "to_dict"):
        return value.to_dict()
    if isinstance(value, dict):
        return {k: _to_plain(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [_to_plain(v) for v in value]
    return value


class _DesignBase:
    @property
    def T(self):
        """The prescribed time of the design's problem."""
        return self.problem.T

    def to_dict(self, matrices=True):
        """Plain-Python dict of every field (matrices as nested lists unless ``matrices=False``)."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if not matrices and isinstance(v, np.ndarray) and v.ndim == 2:
                continue
            if f.name == "synthesis" and v is not None:
                out[f.name] = v.to_dict(matrices=matrices)
            else:
                out[f.name] = _to_plain(v)
        return out


def _check_positive(value, name):
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value) or value <= 0:
        raise ModelError(f"{name} must be a finite number > 0; got {value!r}")
    return float(value)


def _check_given_matrix(M, name, nN):
    try:
        M = np.array(M, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{name} must be a numeric ({nN}, {nN}) matrix") from exc
    if M.shape != (nN, nN):
        raise ModelError(f"{name} must have shape ({nN}, {nN}) (nN for this problem); got {M.shape}")
    if not np.all(np.isfinite(M)):
        raise ModelError(f"{name} contains NaN or inf")
    if np.linalg.norm(M - M.T) > SYMMETRY_RTOL * max(np.linalg.norm(M), 1e-300):
        raise ModelError(f"{name} must be symmetric; ||{name} - {name}'||_F = {np.linalg.norm(M - M.T):.3g}")
    M = 0.5 * (M + M.T)
    lmin = np.linalg.eigvalsh(M)[0]
    if lmin <= DEFINITENESS_RTOL * np.linalg.norm(M, 2):
        raise ModelError(f"{name} must be positive definite; its smallest eigenvalue is {lmin:.3g}")
    return M


def _finish(design, ledger, strict, what):
    if strict and ledger.failed:
        lines = "; ".join(f"{k}: {v}" for k, v in ledger.notes.items())
        raise NotCertifiedError(f"{what} is not certified: {lines}", failed=ledger.failed, design=design)
    return design


# -- Theorem 3 ------------------------------------------------------------------

@dataclass(frozen=True)
class OutputFeedbackDesign(_DesignBase):
    """Theorem 3 design: output feedback with unknown sensor sensitivity.

    Attributes
    ----------
    problem : ConsensusProblem
    c1, kappa_a : float
    Pc, P0 : (nN, nN) ndarray
    delta_Ac, delta_A0 : float
        (59-A).
    c : float
        (c).
    b_pencil : float
        Largest finite eigenvalue of the (b) pencil ``sigma(Q_b2, -Q_b1)``.
    b : float
        ``max(b_pencil, T)``, (b).
    delta_theta_bound : float
        The paper's bound ``1 / |Pc Ag|`` with the Frobenius norm, (allowable).
    delta_theta_bound_spectral : float
        ``1 / ||Pc Ag||_2``.
    delta_theta_scale_exact : float
        ``1 / ||Pc Ag kron(I_dtheta, I_n)||_2``: the largest factor by which the
        delta_theta profile may be scaled under the exact condition of (49-2).
    allowable : bool
        The exact condition ``||Pc Ag kron(I_dtheta, I_n)||_2 <= 1``.
    kappa_b_tilde, kappa_b : float
        (kappa-1).
    certificates : dict
        name -> residual (see :data:`CERTIFICATES`).
    failed : tuple of str
    notes : dict
        name -> why it failed.
    certified : bool
    synthesis : SynthesisResult or None
        None when Pc and P0 were given.
    """

    problem: ConsensusProblem
    c1: float
    kappa_a: float
    Pc: np.ndarray
    P0: np.ndarray
    delta_Ac: float
    delta_A0: float
    c: float
    b: float
    b_pencil: float
    delta_theta_bound: float
    delta_theta_bound_spectral: float
    delta_theta_scale_exact: float
    allowable: bool
    kappa_b_tilde: float
    kappa_b: float
    certificates: dict = field(default_factory=dict)
    failed: tuple = ()
    notes: dict = field(default_factory=dict)
    certified: bool = False
    synthesis: SynthesisResult = None


def _pencil_or_nan(ledger, name, Q1, Q2, q2_scale=None):
    try:
        result = threshold(Q1, Q2, q2_scale=q2_scale)
    except PencilError as exc:
        ledger.record(name, np.nan, f"pencil not defined: {exc}")
        return float("nan"), None
    ledger.record(name, result.residual, result.reason, result.certified)
    return result.value, result


def _spectral_norm(X):
    """``||X||_2`` as the square root of the largest eigenvalue of the smaller Gram matrix."""
    gram = X.T @ X if X.shape[0] >= X.shape[1] else X @ X.T
    return float(np.sqrt(max(extreme_eigenvalue(0.5 * (gram + gram.T), "max"), 0.0)))


def _sensitivity_bounds(problem, Pc, ledger):
    PcAg = Pc @ problem.Ag[:, ::problem.n]  # the nonzero columns of Pc Ag
    fro = np.linalg.norm(PcAg)
    spec = _spectral_norm(PcAg)
    exact = _spectral_norm(PcAg * problem.delta_theta[None, :])
    ledger.record("allowable", exact - 1.0,
                  f"||Pc Ag kron(I_dtheta, I_n)||_2 = {exact:.6g} > 1 (delta_theta may be at most "
                  f"{1 / exact if exact > 0 else np.inf:.4g} times the given profile); "
                  + _REMEDY["allowable"])
    return 1.0 / fro, 1.0 / spec, (1.0 / exact if exact > 0 else np.inf), bool(exact - 1.0 <= CERTIFICATE_RTOL)


def _theorem3_constants(problem, Pc, P0, c1, kappa_a, ledger):
    """Every constant of Theorem 3 for given Pc, P0 (SPEC §3)."""
    nN = problem.nN
    I = np.eye(nN)
    HcA = he(Pc @ problem.Ac)
    H0A = he(P0 @ problem.A0)
    ledger.record("lyapunov_Pc", inequality_residual(c1 * HcA, 2.0 * I))
    ledger.record("lyapunov_P0", inequality_residual(H0A, I))
    Abar_c = np.diag(np.diag(HcA))
    Abar_0 = np.diag(np.diag(H0A))
    # (59-A): largest delta with He(P A) - delta diag{He(P A)} <= 0 (Q2 negative definite).
    delta_Ac, _ = _pencil_or_nan(ledger, "delta_Ac", HcA, Abar_c)
    delta_A0, _ = _pencil_or_nan(ledger, "delta_A0", H0A, Abar_0)

    # (c) / (Matrix-C) on [|eps|_e; |etahat|_e]; -Q_c1 is singular (its eta block is zero).
    Peps = Pc @ problem.Ag * np.repeat(1.0 + problem.delta_theta, problem.n)[None, :]
    absPeps = np.abs(Peps)
    Z = np.zeros((nN, nN))
    Q_c1 = np.block([[(1 - c1) * delta_A0 * Abar_0, Z], [Z, Z]])
    Q_c2 = np.block([[Z, absPeps.T], [absPeps, (1 - c1) * delta_Ac * Abar_c]])
    if np.isfinite(delta_A0) and np.isfinite(delta_Ac):
        c, _ = _pencil_or_nan(ledger, "c", Q_c2, -Q_c1)
    else:
        c = float("nan")
        ledger.record("c", np.nan, "delta_Ac or delta_A0 is not defined")

    # (b) / (Matrix-b): block diagonal, so one pencil per block; the eps block does not depend on c.
    D = problem.D
    Qb1_eps, Qb2_eps = c1 * H0A, he(P0 @ D) + kappa_a * P0
    Qb1_eta, Qb2_eta = c1 * HcA + 2.0 * I, he(Pc @ D) + kappa_a * Pc
    try:
        t_eps = threshold(Qb2_eps, -Qb1_eps)
        # -Q_b1's eta block is the difference -(c1 He(Pc Ac) + 2 I): judge its null space against 2.
        t_eta = threshold(Qb2_eta, -Qb1_eta, q2_scale=2.0)
    except PencilError as exc:
        b_pencil = b = float("nan")
        ledger.record("b", np.nan, f"pencil not defined: {exc}")
    else:
        finite = [t.value for t in (t_eps, t_eta) if np.isfinite(t.value)]
        b_pencil = max(finite) if finite else float("nan")
        b = max(b_pencil, problem.T) if finite else float("nan")
        res_b = (max(inequality_residual(b * Qb1_eps, Qb2_eps), inequality_residual(b * Qb1_eta, Qb2_eta))
                 if finite else np.nan)
        ledger.record("b", res_b, "; ".join(t.reason for t in (t_eps, t_eta) if t.reason),
                      t_eps.certified and t_eta.certified)

    # (kappa-1)
    absP0, absPc = np.abs(P0), np.abs(Pc)
    Ar = problem.A_rho
    P0bar, Pcbar = np.diag(np.diag(P0)), np.diag(np.diag(Pc))
    Q_ka = -np.block([[P0bar, Z], [Z, Pcbar]])
    Q_kb = c * np.block([[absP0 @ Ar + Ar.T @ absP0, absP0 @ Ar], [Ar.T @ absP0, Z]]) if np.isfinite(c) else None
    if Q_kb is not None:
        kbt, _ = _pencil_or_nan(ledger, "kappa_b_tilde", Q_kb, -Q_ka)
    else:
        kbt = float("nan")
        ledger.record("kappa_b_tilde", np.nan, "c is not defined")
    if np.isfinite(kbt) and np.isfinite(c):
        k_eps = threshold(kbt * P0bar, c * P0)
        k_eta = threshold(kbt * Pcbar, Pc)
        kb = max(k_eps.value, k_eta.value)
        res = max(inequality_residual(kbt * P0bar, -kb * c * P0), inequality_residual(kbt * Pcbar, -kb * Pc))
        ledger.record("kappa_b", res)
    else:
        kb = float("nan")
        ledger.record("kappa_b", np.nan, "kappa_b_tilde is not defined")

    bounds = _sensitivity_bounds(problem, Pc, ledger)
    return dict(delta_Ac=delta_Ac, delta_A0=delta_A0, c=c, b=b, b_pencil=b_pencil,
                delta_theta_bound=bounds[0], delta_theta_bound_spectral=bounds[1],
                delta_theta_scale_exact=bounds[2], allowable=bounds[3],
                kappa_b_tilde=kbt, kappa_b=kb)


def _lyapunov_pair(problem, c1, Pc, P0, margin, objective, method, time_limit):
    if (Pc is None) != (P0 is None):
        raise ModelError("give both Pc and P0, or neither (then they are synthesized from (58))")
    if Pc is None:
        synth = synthesize_output_feedback(problem, c1=c1, margin=margin, objective=objective,
                                           method=method, time_limit=time_limit)
        return synth.Pc, synth.P0, synth
    return _check_given_matrix(Pc, "Pc", problem.nN), _check_given_matrix(P0, "P0", problem.nN), None


def design_output_feedback(problem, *, c1, kappa_a, Pc=None, P0=None, margin=DEFAULT_MARGIN,
                           objective="allowable", method="decomposed", strict=True, time_limit=None):
    """Theorem 3: observer-based output feedback, prescribed-time exact consensus.

    Computes ``delta_Ac, delta_A0`` (59-A), ``c`` (c), ``b`` (b), the three
    allowable-sensitivity bounds (allowable) and ``kappa_b_tilde, kappa_b``
    (kappa-1), each with its certificate (SPEC §3–4).

    Parameters
    ----------
    problem : ConsensusProblem
    c1 : float
        In (0, 1), (58).
    kappa_a : float
        > 0, the decay rate of (dV-final).
    Pc, P0 : (nN, nN) array_like, optional
        Used as given (after checks of shape, symmetry and definiteness; (58)
        is then a certificate). When omitted they are synthesized.
    margin, objective, method, time_limit
        Passed to :func:`lmi_ptc.synthesis.synthesize_output_feedback`.
    strict : bool
        Raise :class:`NotCertifiedError` when a certificate fails.

    Returns
    -------
    OutputFeedbackDesign

    References
    ----------
    Paper, Theorem 3: (58), (59-A), (Matrix-C), (c), (Matrix-b), (b),
    (kappa-1), (Matrix-K), (allowable) with the exact condition of (49-2),
    and the decay (dV-final) that they certify.
    """
    if not isinstance(problem, ConsensusProblem):
        raise ModelError(f"problem must be a lmi_ptc.ConsensusProblem; got {type(problem).__name__}")
    c1 = check_c1(c1)
    kappa_a = _check_positive(kappa_a, "kappa_a")
    Pc, P0, synth = _lyapunov_pair(problem, c1, Pc, P0, margin, objective, method, time_limit)
    ledger = _Ledger()
    consts = _theorem3_constants(problem, Pc, P0, c1, kappa_a, ledger)
    design = OutputFeedbackDesign(problem=problem, c1=c1, kappa_a=kappa_a, Pc=Pc, P0=P0, **consts,
                                  certificates=dict(ledger.residuals), failed=ledger.failed,
                                  notes=dict(ledger.notes), certified=not ledger.failed, synthesis=synth)
    return _finish(design, ledger, strict, "the Theorem 3 design")


# -- Theorem 2 ------------------------------------------------------------------

@dataclass(frozen=True)
class StateFeedbackDesign(_DesignBase):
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
        As for :class:`OutputFeedbackDesign`.
    """

    problem: ConsensusProblem
    kappa_0: float
    Pc: np.ndarray
    b: float
    b_pencil: float
    kappa_2: float
    kappa_1: float
    certificates: dict = field(default_factory=dict)
    failed: tuple = ()
    notes: dict = field(default_factory=dict)
    certified: bool = False
    synthesis: SynthesisResult = None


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

    Returns
    -------
    StateFeedbackDesign

    References
    ----------
    Paper, Theorem 2: (17), (14), (26), (Matrix-P), (kappa).
    """
    if not isinstance(problem, ConsensusProblem):
        raise ModelError(f"problem must be a lmi_ptc.ConsensusProblem; got {type(problem).__name__}")
    kappa_0 = _check_positive(kappa_0, "kappa_0")
    if Pc is None:
        synth = synthesize_state_feedback(problem, margin=margin, objective=objective, method=method,
                                          time_limit=time_limit)
        Pc = synth.Pc
    else:
        synth = None
        Pc = _check_given_matrix(Pc, "Pc", problem.nN)
    ledger = _Ledger()
    I = np.eye(problem.nN)
    HcA = he(Pc @ problem.Ac)
    HcD = he(Pc @ problem.D)
    ledger.record("lyapunov_Ac", inequality_residual(HcA, I))
    ledger.record("lyapunov_D", inequality_residual(I, -HcD))
    # (26): Q1 + b Q2 <= 0 with Q1 = He(Pc D) + kappa_0 Pc, Q2 = He(Pc Ac).
    Q1 = HcD + kappa_0 * Pc
    b_pencil, t_b = _pencil_or_nan(ledger, "b_state", Q1, -HcA)
    b = max(b_pencil, problem.T) if np.isfinite(b_pencil) else float("nan")
    if np.isfinite(b):
        ledger.record("b_state", inequality_residual(Q1, b * HcA), t_b.reason, t_b.certified)
    Ar, absPc = problem.A_rho, np.abs(Pc)
    Pcbar = np.diag(np.diag(Pc))
    k2, _ = _pencil_or_nan(ledger, "kappa_2", Ar.T @ absPc + absPc @ Ar, Pcbar)
    if np.isfinite(k2):
        k1, _ = _pencil_or_nan(ledger, "kappa_1", k2 * Pcbar, Pc)
    else:
        k1 = float("nan")
        ledger.record("kappa_1", np.nan, "kappa_2 is not defined")
    design = StateFeedbackDesign(problem=problem, kappa_0=kappa_0, Pc=Pc, b=b, b_pencil=b_pencil,
                                 kappa_2=k2, kappa_1=k1, certificates=dict(ledger.residuals),
                                 failed=ledger.failed, notes=dict(ledger.notes),
                                 certified=not ledger.failed, synthesis=synth)
    return _finish(design, ledger, strict, "the Theorem 2 design")


# -- Theorem 4 ------------------------------------------------------------------

@dataclass(frozen=True)
class PracticalDesign(OutputFeedbackDesign):
    """Theorem 4 design: practical prescribed time with the saturated gain (alpha0-t).

    Adds to :class:`OutputFeedbackDesign` (whose ``b`` here meets both stages):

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


def initial_lyapunov_value(design, x0, xhat0=None):
    """``V(0) = etahat' Pc etahat + c eps' P0 eps`` at t = 0, (35) with (29).

    Parameters
    ----------
    design : OutputFeedbackDesign
    x0 : (N + 1, n) array_like
        Initial states, leader first.
    xhat0 : (N + 1, n) array_like, optional
        Initial observer states (default zero: the paper gives none).

    Returns
    -------
    float
    """
    problem = design.problem
    N, n = problem.N, problem.n
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (N + 1, n):
        raise ModelError(f"x0 must have shape ({N + 1}, {n}) (leader first); got {x0.shape}")
    xhat0 = np.zeros_like(x0) if xhat0 is None else np.asarray(xhat0, dtype=float)
    if xhat0.shape != (N + 1, n):
        raise ModelError(f"xhat0 must have shape ({N + 1}, {n}) (leader first); got {xhat0.shape}")
    if not (np.all(np.isfinite(x0)) and np.all(np.isfinite(xhat0))):
        raise ModelError("x0 and xhat0 must be finite")
    r = design.b / problem.T
    lam = r ** np.arange(n, 0, -1, dtype=float)
    etahat = ((xhat0[1:] - xhat0[0]) * lam).ravel()
    eps = ((x0[1:] - x0[0]) * lam).ravel() - etahat
    return float(etahat @ design.Pc @ etahat + design.c * eps @ design.P0 @ eps)


def design_practical(problem, *, c1, kappa_a, t_f, delta, x0=None, xhat0=None, V0=None, Pc=None,
                     P0=None, margin=DEFAULT_MARGIN, objective="allowable", method="decomposed",
                     strict=True, time_limit=None):
    """Theorem 4: practical prescribed-time consensus with the saturated gain (alpha0-t).

    ``b`` must satisfy (b) before ``t_f`` and (B) after it; the design takes
    the larger of the two. (Kp) asks ``kappa_a > kappa_b (t_f + delta)``;
    ``gamma`` is the margin and (omega) the radius of Omega at t_f.

    Parameters
    ----------
    problem : ConsensusProblem
        Its ``T`` must equal ``t_f + delta``.
    c1, kappa_a, Pc, P0, margin, objective, method, strict, time_limit
        As for :func:`design_output_feedback`.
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
    t_f = _check_positive(t_f, "t_f")
    delta = _check_positive(delta, "delta")
    if not isinstance(problem, ConsensusProblem):
        raise ModelError(f"problem must be a lmi_ptc.ConsensusProblem; got {type(problem).__name__}")
    if abs(problem.T - (t_f + delta)) > 1e-12 * max(1.0, problem.T):
        raise ModelError(f"problem.T = {problem.T:g} must equal t_f + delta = {t_f + delta:g} (Theorem 4)")
    base = design_output_feedback(problem, c1=c1, kappa_a=kappa_a, Pc=Pc, P0=P0, margin=margin,
                                  objective=objective, method=method, strict=False, time_limit=time_limit)
    ledger = _Ledger(base.certificates, base.notes)
    Pc, P0, c, T = base.Pc, base.P0, base.c, problem.T
    I = np.eye(problem.nN)
    Qb1_eps, Qb1_eta = c1 * he(P0 @ problem.A0), c1 * he(Pc @ problem.Ac) + 2.0 * I
    b_star = float("nan")
    if np.isfinite(c):
        ts = [threshold(base.kappa_a * P0, -Qb1_eps), threshold(base.kappa_a * Pc, -Qb1_eta, q2_scale=2.0)]
        vals = [t.value for t in ts if np.isfinite(t.value)]
        b_star = max(max(vals), T) if vals else float("nan")
    b = max(base.b, b_star) if np.isfinite(base.b) and np.isfinite(b_star) else float("nan")
    if np.isfinite(b):
        # b only grows from each stage's threshold, and Q_b1 <= 0, so both inequalities hold at b.
        ledger.record("b", max(inequality_residual(b * Qb1_eps, he(P0 @ problem.D) + kappa_a * P0),
                               inequality_residual(b * Qb1_eta, he(Pc @ problem.D) + kappa_a * Pc)),
                      base.notes.get("b", ""), "b" not in base.notes)
        ledger.record("b_star", max(inequality_residual(b * Qb1_eps, kappa_a * P0),
                                    inequality_residual(b * Qb1_eta, kappa_a * Pc)))
    else:
        ledger.record("b_star", np.nan, "(B) is not defined")
    kappa_a_min = base.kappa_b * T
    gamma = base.kappa_a - kappa_a_min
    ledger.record("Kp", -gamma / max(base.kappa_a, kappa_a_min) if np.isfinite(gamma) else np.nan,
                  f"kappa_a = {base.kappa_a:g} but kappa_b (t_f + delta) = {kappa_a_min:.6g}; "
                  f"choose kappa_a > {kappa_a_min:.6g}")
    design = PracticalDesign(**{f.name: getattr(base, f.name) for f in fields(OutputFeedbackDesign)})
    object.__setattr__(design, "b", b)
    if V0 is None and x0 is not None:
        V0 = initial_lyapunov_value(design, x0, xhat0)
    elif V0 is not None:
        V0 = _check_positive(V0, "V0")
    radius = None
    if V0 is not None and np.isfinite(b) and gamma > 0:
        lmin = min(np.linalg.eigvalsh(Pc)[0], c * np.linalg.eigvalsh(P0)[0])
        radius = float(2 * delta * np.sqrt(V0) * (delta / T) ** (gamma / 2) / (b * np.sqrt(lmin)))
    for name, value in dict(t_f=t_f, delta=delta, b_before=base.b, b_star=b_star, gamma=gamma,
                            kappa_a_min=kappa_a_min, V0=V0, omega_radius=radius,
                            certificates=dict(ledger.residuals), failed=ledger.failed,
                            notes=dict(ledger.notes), certified=not ledger.failed).items():
        object.__setattr__(design, name, value)
    return _finish(design, ledger, strict, "the Theorem 4 design")
