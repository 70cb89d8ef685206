"""Design procedures of Theorems 2, 3 and 4, every constant with its certificate (SPEC §3–4).

Each constant that comes out of a pencil is the threshold of a matrix
inequality; the design records that inequality's residual
(:func:`lmi_ptc.pencil.inequality_residual`) under the constant's name in
``certificates``. A residual counts as holding when it is at most
``CERTIFICATE_RTOL`` (non-strict inequalities) or below ``-CERTIFICATE_RTOL``
(the strict ones, marked in :data:`CERTIFICATES`).

When Pc and P0 come from a synthesis that kept their Laplacian-eigenbasis
blocks (the default decomposed method), the inequalities that are block
diagonal (in that basis or per agent) are solved and certified block by block
(SPEC §6): (58), (59-A) for P0, (b), (B), kappa_b_tilde and the eps block of
(Matrix-K). For those built from P0 alone, or per agent, the block residual is
exactly that of the full matrix; for (58)'s Pc part and (b)'s eta block it is
the residual of the block-diagonal form ``W' M W`` (W orthogonal, so the same
eigenvalues, equilibrated in that basis). (59-A) for Pc, (c) and the eta block
of (Matrix-K) involve ``diag{}`` or ``|.|_e`` and are always checked on the full
matrices; large ones take the Schur/Gram form of (Matrix-C) and shift-invert
Lanczos for kappa_b (``structure`` says which path a design took).

Residuals of thresholds larger than ``SMALL_EIGEN_SIZE`` whose largest
eigenvalue Lanczos does not give cheaply (the eta block of (Matrix-K), and any
threshold up to ``DENSE_EIGEN_MAX_SIZE``) are rigorous upper bounds from one
Cholesky factorization (:func:`lmi_ptc.pencil.threshold_residual`), of the
order of ``4 nN u`` (about 1e-13 at nN = 600) instead of an exact value of the
order of 1e-17; a violated inequality still reports its exact residual.

With ``strict=True`` (default) a certificate that fails raises
:class:`~lmi_ptc.exceptions.NotCertifiedError` naming the inequality and the
remedy; with ``strict=False`` the design comes back with ``certified=False``,
the failing names in ``failed`` and the reasons in ``notes``.
"""

from dataclasses import dataclass, field, fields
import numbers

import numpy as np
import scipy.linalg as sla

from .exceptions import ModelError, NotCertifiedError, PencilError
from .model import ConsensusProblem, he
from .pencil import (block_inequality_residual, block_threshold, extreme_eigenvalue,
                     inequality_residual, largest_eigenvalue_operator, threshold, threshold_residual)
from .synthesis import (SynthesisResult, check_c1, synthesize_output_feedback,
                        synthesize_state_feedback)
from .tolerances import (CERTIFICATE_RTOL, DEFAULT_MARGIN, DEFINITENESS_RTOL, DENSE_EIGEN_MAX_SIZE,
                         SMALL_EIGEN_SIZE, SYMMETRY_RTOL)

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
    structure : str
        ``"eigenbasis"`` when Pc and P0 came with their Laplacian-eigenbasis
        blocks: (58), (59-A) for P0, (b) and (Matrix-K)'s eps block are then
        solved and certified block by block (for He(Pc Ac) and (b)'s eta
        block, with the residual of the block-diagonal form in that basis);
        ``"dense"`` when every inequality was handled as a full matrix.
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
    structure: str = "dense"


def _pencil_or_nan(ledger, name, Q1, Q2, q2_scale=None):
    try:
        result = threshold(Q1, Q2, q2_scale=q2_scale)
    except PencilError as exc:
        ledger.record(name, np.nan, f"pencil not defined: {exc}")
        return float("nan"), None
    ledger.record(name, result.residual, result.reason, result.certified)
    return result.value, result


def _block_pencil_or_nan(ledger, name, Q1, Q2, counts=None, q2_scale=None):
    try:
        result = block_threshold(Q1, Q2, counts=counts, q2_scale=q2_scale)
    except PencilError as exc:
        ledger.record(name, np.nan, f"pencil not defined: {exc}")
        return float("nan"), None
    ledger.record(name, result.residual, result.reason, result.certified)
    return result.value, result


def _norm_from_gram(gram):
    """``||X||_2`` from the Gram matrix ``X' X``: the square root of its largest eigenvalue."""
    return float(np.sqrt(max(extreme_eigenvalue(0.5 * (gram + gram.T), "max"), 0.0)))


def _largest_singular_value(X):
    """``||X||_2`` by Lanczos on ``X' X`` as an operator, or by LAPACK's SVD: a route
    independent of the Gram eigenvalue that :func:`_norm_from_gram` takes."""
    if X.shape[1] > SMALL_EIGEN_SIZE:
        lam = largest_eigenvalue_operator(lambda v: X.T @ (X @ v), X.shape[1])
        if lam is not None:
            return float(np.sqrt(lam))
    return float(sla.svdvals(X, check_finite=False)[0])


def _sensitivity_bounds(problem, Pc, ledger):
    PcAg = problem.times_Ag_columns(Pc)
    fro = np.linalg.norm(PcAg)
    gram = PcAg.T @ PcAg   # N x N: Pc Ag has N nonzero columns and nN rows
    dtheta = problem.delta_theta
    spec = _norm_from_gram(gram)
    exact = _norm_from_gram(gram * dtheta[:, None] * dtheta[None, :])   # of Pc Ag kron(I_dtheta, I_n)
    ledger.record("allowable", exact - 1.0,
                  f"||Pc Ag kron(I_dtheta, I_n)||_2 = {exact:.6g} > 1 (delta_theta may be at most "
                  f"{1 / exact if exact > 0 else np.inf:.4g} times the given profile); "
                  + _REMEDY["allowable"])
    return 1.0 / fro, 1.0 / spec, (1.0 / exact if exact > 0 else np.inf), bool(exact - 1.0 <= CERTIFICATE_RTOL)


def _he_blocks(X):
    return X + X.transpose(0, 2, 1)


class _Eigenbasis:
    """``Pc = W blockdiag(P_i) W'``, ``W = kron(U, I_n)``, and ``P0 = kron(I_N, p0)`` (SPEC §6).

    In this basis ``W' He(Pc Ac) W = blockdiag(He(P_i (A - lambda_i B K)))`` and,
    since ``W' D W = D``, ``W' He(Pc D) W = blockdiag(He(P_i Dc))``: the
    inequalities built only from Pc, Ac, D and I split into n×n blocks, those
    built from P0 into N copies of one block.
    """

    def __init__(self, problem, Pc_blocks, p0):
        self.U = problem.network.eigenvectors
        self.N, self.n = problem.N, problem.n
        self.Pc_blocks = np.asarray(Pc_blocks, dtype=float)
        self.p0 = np.asarray(p0, dtype=float)
        self.HcA_blocks = _he_blocks(self.Pc_blocks @ problem.block_closed_loops())
        self.H0A_block = he(self.p0 @ problem.observer_block)

    @classmethod
    def of(cls, problem, synthesis):
        """The eigenbasis of a synthesis that kept its blocks, else None.

        The blocks are used only if they reproduce the synthesis' own Pc and P0 in
        *this* problem's eigenbasis (checked on random probes), so that a synthesis
        of another network of the same size falls back to the dense certificates.
        """
        if synthesis is None or synthesis.Pc_blocks is None or synthesis.P0_block is None:
            return None
        U, N, n = problem.network.eigenvectors, problem.N, problem.n
        blocks, p0 = np.asarray(synthesis.Pc_blocks), np.asarray(synthesis.P0_block)
        if blocks.shape != (N, n, n) or p0.shape != (n, n):
            return None
        V = np.random.default_rng(0).standard_normal((N, n, 2))
        Pc_V = np.einsum("ki,iaj->kaj", U, np.einsum("iab,ibj->iaj", blocks, np.einsum("ki,kbj->ibj", U, V)))
        P0_V = np.einsum("ab,kbj->kaj", p0, V)
        for M, MV in ((synthesis.Pc, Pc_V), (synthesis.P0, P0_V)):
            if np.linalg.norm(M @ V.reshape(N * n, 2) - MV.reshape(N * n, 2)) > \
                    SYMMETRY_RTOL * np.linalg.norm(M) * np.linalg.norm(V):
                return None
        return cls(problem, blocks, p0)


class _MatrixB:
    """The diagonal blocks (eps, eta) of (Matrix-b): ``Q_b1``, and ``Q_b2`` of (b) and ``Q_b2*``
    of (B), as full matrices or, with an eigenbasis, as stacks of blocks (SPEC §6), with their
    thresholds and residuals in that form."""

    def __init__(self, problem, Pc, P0, c1, kappa_a, basis, HcA, H0A):
        """``HcA``, ``H0A``: He(Pc Ac) and He(P0 A0), needed (and computed by the caller) only
        without a basis."""
        if basis is None:
            D = problem.D
            self.P = (P0, Pc)
            self.Qb1 = (c1 * H0A, c1 * HcA + 2.0 * np.eye(problem.nN))
            self.Qb2 = (he(P0 @ D) + kappa_a * P0, he(Pc @ D) + kappa_a * Pc)
            self.counts = None
        else:
            p0, Pb, Dc = basis.p0, basis.Pc_blocks, problem.Dc
            self.P = (p0[None], Pb)
            self.Qb1 = (c1 * basis.H0A_block[None], c1 * basis.HcA_blocks + 2.0 * np.eye(problem.n))
            self.Qb2 = ((he(p0 @ Dc) + kappa_a * p0)[None], _he_blocks(Pb @ Dc) + kappa_a * Pb)
            self.counts = ([problem.N], None)
        self.kappa_a = kappa_a

    @property
    def Qb2_star(self):
        return tuple(self.kappa_a * P for P in self.P)

    def pencil(self, k, Q2s):
        """Block k (0: eps, 1: eta) of ``b Q_b1 + Q2s <= 0`` as a pencil: (Q1, Q2, q2_scale)."""
        # -Q_b1's eta block is the difference -(c1 He(Pc Ac) + 2 I): judge its null space against 2.
        return Q2s[k], -self.Qb1[k], (2.0 if k else None)

    def threshold(self, k, Q2s):
        """Threshold of block k of ``b Q_b1 + Q2s <= 0``."""
        Q1, Q2, q2_scale = self.pencil(k, Q2s)
        if self.counts is None:
            return threshold(Q1, Q2, q2_scale=q2_scale)
        return block_threshold(Q1, Q2, counts=self.counts[k], q2_scale=q2_scale)

    def residual(self, b, Q2s):
        """The larger residual of the two blocks of ``b Q_b1 + Q2s <= 0``."""
        if self.counts is None:
            return max(inequality_residual(b * self.Qb1[k], Q2s[k]) for k in (0, 1))
        return max(block_inequality_residual(b * self.Qb1[k], Q2s[k], counts=self.counts[k]) for k in (0, 1))


def _delta_Ac(HcA, ledger):
    """(59-A) for He(Pc Ac): the pencil ``(He(Pc Ac), diag{He(Pc Ac)})``, scaled by its diagonal."""
    return _pencil_or_nan(ledger, "delta_Ac", HcA, np.diag(np.diagonal(HcA)))[0]


def _c_constant(problem, PcAg, diag_H0A, diag_HcA, delta_A0, delta_Ac, c1, ledger):
    """(c) / (Matrix-C): the least c with ``Q_c2 + c Q_c1 <= 0`` (SPEC §3).

    Through the Schur complement of the eta block (the exact deflation of the
    singular ``-Q_c1``): ``Q_c1`` and the eta block of ``Q_c2`` are diagonal and
    ``|Peps|_e`` has N nonzero columns, so c is the largest eigenvalue of the
    N×N Gram matrix of ``Y = (-d_eta)^{-1/2} |Peps|_e (-d_eps)^{-1/2}``
    (when a diagonal is not negative, the 2nN pencil goes to :func:`threshold`,
    which says why no threshold exists). The residual is that of
    (Matrix-C) itself: equilibrated, its matrix is ``[[-I, Yh'], [Yh, -I]]``
    with ``Yh = Y / sqrt(c)``, whose largest eigenvalue is ``||Yh||_2 - 1``;
    ``||Yh||_2`` is computed from Yh by a route independent of the Gram matrix.
    """
    nN, n = problem.nN, problem.n
    if not (np.isfinite(delta_A0) and np.isfinite(delta_Ac)):
        ledger.record("c", np.nan, "delta_Ac or delta_A0 is not defined")
        return float("nan")
    absPeps, d_eps, d_eta = _matrix_c_parts(problem, PcAg, diag_H0A, diag_HcA, delta_A0, delta_Ac, c1)
    if np.all(d_eps < 0) and np.all(d_eta < 0):
        Y = absPeps / np.sqrt(-d_eta)[:, None] / np.sqrt(-d_eps[::n])[None, :]
        c = extreme_eigenvalue(Y.T @ Y, "max")
        if c > 0:
            Yh = Y / np.sqrt(c)
            scale = np.sqrt(2.0 * np.sum(Yh * Yh) + nN)
            ledger.record("c", (_largest_singular_value(Yh) - 1.0) / scale)
            return float(c)
    return _pencil_or_nan(ledger, "c", *_matrix_c_pencil(n, absPeps, d_eps, d_eta))[0]


def _matrix_c_parts(problem, PcAg, diag_H0A, diag_HcA, delta_A0, delta_Ac, c1):
    """The pieces of (Matrix-C) (SPEC §3): the N nonzero columns of ``|Peps|_e`` and the
    diagonals ``d_eps = (1 - c1) delta_A0 diag{He(P0 A0)}``, ``d_eta = (1 - c1) delta_Ac diag{He(Pc Ac)}``."""
    absPeps = np.abs(PcAg * (1.0 + problem.delta_theta)[None, :])
    return absPeps, (1 - c1) * delta_A0 * diag_H0A, (1 - c1) * delta_Ac * diag_HcA


def _matrix_c_pencil(n, absPeps, d_eps, d_eta):
    """(Matrix-C) as the full 2nN pencil ``(Q_c2, -Q_c1)``, whose threshold is c;
    ``Q_c1 = blockdiag(diag(d_eps), 0)``, ``Q_c2 = [[0, |Peps|_e'], [|Peps|_e, diag(d_eta)]]``."""
    nN = absPeps.shape[0]
    Z = np.zeros((nN, nN))
    full = np.zeros((nN, nN))
    full[:, ::n] = absPeps
    Q_c1 = np.block([[np.diag(d_eps), Z], [Z, Z]])
    Q_c2 = np.block([[Z, full.T], [full, np.diag(d_eta)]])
    return Q_c2, -Q_c1


def _theorem3_constants(problem, Pc, P0, c1, kappa_a, ledger, basis=None):
    """Every constant of Theorem 3 for given Pc, P0 (SPEC §3).

    With ``basis`` (an :class:`_Eigenbasis` of Pc and P0) the inequalities that
    are block diagonal in it are solved and certified block by block (their
    residuals are those of the block-diagonal form); the others use the full
    matrices, with the structure only where it replaces a dense eigensolver.
    """
    nN, n, N = problem.nN, problem.n, problem.N
    In = np.eye(n)
    PcAc = problem.times_Ac(Pc)
    HcA = PcAc + PcAc.T
    if basis is None:
        I = np.eye(nN)
        H0A = he(P0 @ problem.A0)
        ledger.record("lyapunov_Pc", inequality_residual(c1 * HcA, 2.0 * I))
        ledger.record("lyapunov_P0", inequality_residual(H0A, I))
        diag_H0A = np.diagonal(H0A).copy()
        delta_A0, _ = _pencil_or_nan(ledger, "delta_A0", H0A, np.diag(diag_H0A))
    else:
        Hb, h0, H0A = basis.HcA_blocks, basis.H0A_block, None
        ledger.record("lyapunov_Pc", block_inequality_residual(c1 * Hb, np.broadcast_to(2.0 * In, Hb.shape)))
        ledger.record("lyapunov_P0", block_inequality_residual(h0[None], In[None], counts=[N]))
        diag_H0A = np.tile(np.diagonal(h0), N)
        delta_A0, _ = _block_pencil_or_nan(ledger, "delta_A0", h0[None], np.diag(np.diag(h0))[None], counts=[N])
    # (59-A): largest delta with He(P A) - delta diag{He(P A)} <= 0 (Q2 negative definite).
    delta_Ac = _delta_Ac(HcA, ledger)
    PcAg = problem.times_Ag_columns(Pc)
    c = _c_constant(problem, PcAg, diag_H0A, np.diagonal(HcA), delta_A0, delta_Ac, c1, ledger)

    # (b) / (Matrix-b): block diagonal, so one pencil per block; the eps block does not depend on c.
    try:
        mb = _MatrixB(problem, Pc, P0, c1, kappa_a, basis, HcA, H0A)
        t_eps, t_eta = mb.threshold(0, mb.Qb2), mb.threshold(1, mb.Qb2)
    except PencilError as exc:
        b_pencil = b = float("nan")
        ledger.record("b", np.nan, f"pencil not defined: {exc}")
    else:
        finite = [t.value for t in (t_eps, t_eta) if np.isfinite(t.value)]
        b_pencil = max(finite) if finite else float("nan")
        b = max(b_pencil, problem.T) if finite else float("nan")
        res_b = mb.residual(b, mb.Qb2) if finite else np.nan
        ledger.record("b", res_b, "; ".join(t.reason for t in (t_eps, t_eta) if t.reason),
                      t_eps.certified and t_eta.certified)

    kbt, kb = _kappa_constants(problem, Pc, P0, c, ledger, basis)
    bounds = _sensitivity_bounds(problem, Pc, ledger)
    return dict(delta_Ac=delta_Ac, delta_A0=delta_A0, c=c, b=b, b_pencil=b_pencil,
                delta_theta_bound=bounds[0], delta_theta_bound_spectral=bounds[1],
                delta_theta_scale_exact=bounds[2], allowable=bounds[3],
                kappa_b_tilde=kbt, kappa_b=kb)


def _kappa_constants(problem, Pc, P0, c, ledger, basis):
    """(kappa-1): kappa_b_tilde and kappa_b (Matrix-K).

    With P0 = kron(I_N, p0), Q_kb and Q_ka are block diagonal over the agents
    (blocks [eps_k; eta_k] of size 2n, a permutation), and the eps block of
    (Matrix-K) is N copies of one n×n pencil. The eta block
    ``kappa_b_tilde diag{Pc} - kappa_b Pc <= 0`` gives ``kappa_b_tilde
    lambda_max(S^-1 Pc^-1 S^-1)``, ``S = diag{Pc}^{-1/2}`` (:func:`_kappa_b_eta`),
    rechecked on Pc.
    """
    nN, n, N = problem.nN, problem.n, problem.N
    if not np.isfinite(c):
        ledger.record("kappa_b_tilde", np.nan, "c is not defined")
        ledger.record("kappa_b", np.nan, "kappa_b_tilde is not defined")
        return float("nan"), float("nan")
    diag_Pc = np.diagonal(Pc).copy()
    Pcbar = np.diag(diag_Pc)
    if basis is None:
        absP0, Ar, Z = np.abs(P0), problem.A_rho, np.zeros((nN, nN))
        P0bar = np.diag(np.diag(P0))   # also the eps side of (Matrix-K) below
        Q_ka = -np.block([[P0bar, Z], [Z, Pcbar]])
        Q_kb = c * np.block([[absP0 @ Ar + Ar.T @ absP0, absP0 @ Ar], [Ar.T @ absP0, Z]])
        kbt, _ = _pencil_or_nan(ledger, "kappa_b_tilde", Q_kb, -Q_ka)
    else:
        p0 = basis.p0
        ap0 = np.abs(p0)[None]
        Ar = np.tril(np.repeat(problem.rho[:, None, :], n, axis=1))   # A_rho_k[i, j] = rho[k, j], j <= i
        upper = ap0 @ Ar
        Q_kb = np.zeros((N, 2 * n, 2 * n))
        Q_kb[:, :n, :n] = upper + upper.transpose(0, 2, 1)
        Q_kb[:, :n, n:] = upper
        Q_kb[:, n:, :n] = upper.transpose(0, 2, 1)
        side = np.concatenate([np.tile(np.diagonal(p0), (N, 1)), diag_Pc.reshape(N, n)], axis=1)
        kbt, _ = _block_pencil_or_nan(ledger, "kappa_b_tilde", c * Q_kb, side[:, :, None] * np.eye(2 * n))
    if not np.isfinite(kbt):
        ledger.record("kappa_b", np.nan, "kappa_b_tilde is not defined")
        return kbt, float("nan")
    k_eta = _kappa_b_eta(Pc, diag_Pc, kbt, basis)
    if basis is None:
        kb = max(threshold(kbt * P0bar, c * P0).value, k_eta)
        res_eps = inequality_residual(kbt * P0bar, -kb * c * P0)
    else:
        p0bar = np.diag(np.diag(basis.p0))[None]
        kb = max(block_threshold(kbt * p0bar, c * basis.p0[None], counts=[N]).value, k_eta)
        res_eps = block_inequality_residual(kbt * p0bar, -kb * c * basis.p0[None], counts=[N])
    # Equilibrated, the eta block is (kbt / kb) I - S Pc S: its top end is the clustered small end
    # of S Pc S, where Lanczos stalls, so its recheck is the Cholesky bound (or dense LAPACK).
    ledger.record("kappa_b", max(res_eps, threshold_residual(kbt * Pcbar, -kb * Pc, lanczos=False)))
    return kbt, kb


def _kappa_b_eta(Pc, diag_Pc, kbt, basis=None):
    """Least k with ``kbt diag{Pc} - k Pc <= 0``: ``kbt / lambda_min(S Pc S)``, ``S = diag{Pc}^{-1/2}``
    (the pencil is definite on both sides, so its eigenvalues are ``kbt`` over those of S Pc S).

    Large Pc: shift-invert at the small end (where plain Lanczos on an ill-conditioned
    Pc stalls), Lanczos on ``(S Pc S)^{-1} = S^-1 W blockdiag(P_i^-1) W' S^-1`` when the
    eigenbasis is known (two products with U per step), else through the Cholesky factor
    of S Pc S; small Pc, or no convergence: :func:`extreme_eigenvalue`. The value is
    rechecked on the assembled Pc by the caller.
    """
    if not np.all(diag_Pc > 0):
        return threshold(kbt * np.diag(diag_Pc), Pc).value   # not definite: let the pencil say why
    s = 1.0 / np.sqrt(diag_Pc)
    m = Pc.shape[0]
    if m > DENSE_EIGEN_MAX_SIZE:
        lam = None
        if basis is not None:
            inv_blocks = np.linalg.inv(basis.Pc_blocks)
            U, N, n, root = basis.U, basis.N, basis.n, np.sqrt(diag_Pc)

            def apply_inverse(v):
                y = U.T @ (v * root).reshape(N, n)                       # W' S^-1 v
                return (U @ np.einsum("iab,ib->ia", inv_blocks, y)).ravel() * root
            lam = largest_eigenvalue_operator(apply_inverse, m)
        else:
            try:
                factor = sla.cho_factor(Pc * s[:, None] * s[None, :], lower=True, check_finite=False)
            except np.linalg.LinAlgError:
                factor = None
            if factor is not None:
                lam = largest_eigenvalue_operator(lambda v: sla.cho_solve(factor, v, check_finite=False), m)
        if lam is not None:
            return kbt * lam
    return kbt / extreme_eigenvalue(Pc * s[:, None] * s[None, :], "min")


def _lyapunov_pair(problem, c1, Pc, P0, margin, objective, method, time_limit, synthesis=None):
    if synthesis is not None:
        if Pc is not None or P0 is not None:
            raise ModelError("give either synthesis or Pc and P0, not both")
        if not isinstance(synthesis, SynthesisResult) or synthesis.inequality != "(58)":
            raise ModelError("synthesis must be a SynthesisResult of (58) "
                             "(from lmi_ptc.synthesize_output_feedback)")
        if synthesis.Pc.shape != (problem.nN, problem.nN):
            raise ModelError(f"synthesis.Pc has shape {synthesis.Pc.shape}; this problem needs "
                             f"({problem.nN}, {problem.nN})")
        return synthesis.Pc, synthesis.P0, synthesis
    if (Pc is None) != (P0 is None):
        raise ModelError("give both Pc and P0, or neither (then they are synthesized from (58))")
    if Pc is None:
        synth = synthesize_output_feedback(problem, c1=c1, margin=margin, objective=objective,
                                           method=method, time_limit=time_limit)
        return synth.Pc, synth.P0, synth
    return _check_given_matrix(Pc, "Pc", problem.nN), _check_given_matrix(P0, "P0", problem.nN), None


def design_output_feedback(problem, *, c1, kappa_a, Pc=None, P0=None, synthesis=None,
                           margin=DEFAULT_MARGIN, objective="allowable", method="decomposed",
                           strict=True, time_limit=None):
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
    synthesis : SynthesisResult, optional
        A synthesis of (58) to use instead of synthesizing (instead of Pc, P0).
        When it kept its eigenbasis blocks (decomposed and Lyapunov methods),
        the inequalities that are block diagonal in that basis are certified
        block by block (``structure == "eigenbasis"``, SPEC §6).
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
    Pc, P0, synth = _lyapunov_pair(problem, c1, Pc, P0, margin, objective, method, time_limit, synthesis)
    basis = _Eigenbasis.of(problem, synth)
    ledger = _Ledger()
    consts = _theorem3_constants(problem, Pc, P0, c1, kappa_a, ledger, basis)
    design = OutputFeedbackDesign(problem=problem, c1=c1, kappa_a=kappa_a, Pc=Pc, P0=P0, **consts,
                                  certificates=dict(ledger.residuals), failed=ledger.failed,
                                  notes=dict(ledger.notes), certified=not ledger.failed, synthesis=synth,
                                  structure="dense" if basis is None else "eigenbasis")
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
    base = design_output_feedback(problem, c1=c1, kappa_a=kappa_a, Pc=Pc, P0=P0, synthesis=synthesis,
                                  margin=margin, objective=objective, method=method, strict=False,
                                  time_limit=time_limit)
    ledger = _Ledger(base.certificates, base.notes)
    Pc, P0, c, T = base.Pc, base.P0, base.c, problem.T
    basis = _Eigenbasis.of(problem, base.synthesis)
    dense = basis is None
    mb = _MatrixB(problem, Pc, P0, c1, base.kappa_a, basis, he(problem.times_Ac(Pc)) if dense else None,
                  he(P0 @ problem.A0) if dense else None)
    b_star = float("nan")
    if np.isfinite(c):
        vals = [t.value for t in (mb.threshold(0, mb.Qb2_star), mb.threshold(1, mb.Qb2_star))
                if np.isfinite(t.value)]
        b_star = max(max(vals), T) if vals else float("nan")
    b = max(base.b, b_star) if np.isfinite(base.b) and np.isfinite(b_star) else float("nan")
    if np.isfinite(b):
        # b only grows from each stage's threshold, and Q_b1 <= 0, so both inequalities hold at b.
        ledger.record("b", mb.residual(b, mb.Qb2), base.notes.get("b", ""), "b" not in base.notes)
        ledger.record("b_star", mb.residual(b, mb.Qb2_star))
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
        if basis is None:
            lmin = min(np.linalg.eigvalsh(Pc)[0], c * np.linalg.eigvalsh(P0)[0])
        else:   # W is orthogonal: the eigenvalues of Pc are those of its blocks
            lmin = min(np.linalg.eigvalsh(basis.Pc_blocks).min(), c * np.linalg.eigvalsh(basis.p0)[0])
        radius = float(2 * delta * np.sqrt(V0) * (delta / T) ** (gamma / 2) / (b * np.sqrt(lmin)))
    for name, value in dict(t_f=t_f, delta=delta, b_before=base.b, b_star=b_star, gamma=gamma,
                            kappa_a_min=kappa_a_min, V0=V0, omega_radius=radius,
                            certificates=dict(ledger.residuals), failed=ledger.failed,
                            notes=dict(ledger.notes), certified=not ledger.failed).items():
        object.__setattr__(design, name, value)
    return _finish(design, ledger, strict, "the Theorem 4 design")
