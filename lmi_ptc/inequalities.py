"""One builder per labelled matrix inequality of the paper (and of the direct LMIs).

Every inequality the toolbox certifies is built here, once, by the function
that carries its label; the designs (:mod:`lmi_ptc.design`), the LMI
comparisons and robust LMIs (:mod:`lmi_ptc.robust`), the synthesis SDPs
(:mod:`lmi_ptc.synthesis`) and the benchmarks all take it from here. A reader
finds the builder of an equation by grepping its label, e.g. ``(Matrix-C)``.

Two forms are returned:

:class:`MatrixInequality`
    ``sum(terms) <= 0`` (``< 0`` when strict), e.g. (58) for given Pc, P0.
    Its certificate is :meth:`MatrixInequality.residual`.
:class:`ThresholdInequality`
    ``F0 + s F1 <= 0`` in a scalar s, block diagonal with
    :class:`PencilBlock` blocks (e.g. the eps and etahat blocks of
    (Matrix-b)); the constant is its threshold (the least s when
    ``F1 <= 0``, the largest when ``F1 >= 0``), a symmetric pencil
    ``(F0, -F1)`` of :mod:`lmi_ptc.pencil`.

Each block is dense (``(m, m)`` arrays) or, in the Laplacian eigenbasis
(:mod:`lmi_ptc.eigenbasis`), a stack of blocks ``(k, n, n)`` with
multiplicities ``counts``; the builders take whichever form they are given.
Some builders also accept CVXPY expressions for the Lyapunov matrices (the
synthesis and robust SDPs), noted in their docstrings.

References
----------
Paper (17), (14), (26), (Matrix-P), (kappa), (58), (59-A), (42-A), (Matrix-C), (c),
(47), (Matrix-b), (b), (47-1), (B), (52), (Matrix-K), (kappa-1), (58-1), (allowable),
(42-2), (49-2), (Kp), (omega), (dV-final), (33); docs/conventions.md §3–§5, §8.
"""

from dataclasses import dataclass

import numpy as np

from .eigen import (block_inequality_residual, extreme_eigenvalue, inequality_residual,
                    threshold_residual)
from .eigenbasis import he_blocks
from .model import he
from .pencil import block_threshold, threshold

__all__ = [
    "MatrixInequality", "PencilBlock", "ThresholdInequality",
    # Theorem 2
    "lyapunov_17", "lyapunov_17_d", "matrix_14", "matrix_p_kappa_2", "matrix_p_kappa_1",
    # Theorem 3
    "lyapunov_58", "lyapunov_block", "delta_59A", "MatrixCParts", "matrix_c_parts", "matrix_c",
    "matrix_b", "matrix_b_star", "kappa_tilde", "matrix_k", "sensitivity_norms",
    # Theorem 4
    "kp_residual", "omega_radius",
    # direct LMIs
    "quadratic_stability_vertex", "quadratic_stability_sprocedure", "robust_decay_vertex",
    "robust_decay_sprocedure", "phi_young",
]


# -- the two forms -----------------------------------------------------------------------------

@dataclass(frozen=True)
class MatrixInequality:
    """``sum(terms) <= 0`` (``< 0`` when ``strict``).

    Attributes
    ----------
    label : str
        The paper's equation label, e.g. ``"(58)"``.
    statement : str
        The inequality in words.
    terms : tuple of ndarray
        Matrices, or stacks of blocks (``counts`` multiplicities each).
    counts : array_like or None
    strict : bool
    """

    label: str
    statement: str
    terms: tuple
    counts: object = None
    strict: bool = False

    def residual(self):
        """The certificate residual (:func:`lmi_ptc.eigen.inequality_residual`, or its block form
        for stacks): ``<= CERTIFICATE_RTOL`` holds, ``< -CERTIFICATE_RTOL`` holds strictly."""
        if np.ndim(self.terms[0]) == 3:
            return block_inequality_residual(*self.terms, counts=self.counts)
        return inequality_residual(*self.terms)

    def matrix(self):
        """``sum(terms)`` (for CVXPY expressions: the expression to constrain ``<< 0``)."""
        total = self.terms[0]
        for t in self.terms[1:]:
            total = total + t
        return total


@dataclass(frozen=True)
class PencilBlock:
    """One diagonal block ``F0 + s F1 <= 0`` of a :class:`ThresholdInequality`.

    ``F0``, ``F1`` are matrices or stacks of blocks (multiplicities ``counts``);
    ``q2_scale`` is the scale against which the null space of ``-F1`` is judged
    (:func:`lmi_ptc.pencil.pencil_spectrum`).
    """

    F0: np.ndarray
    F1: np.ndarray
    counts: object = None
    q2_scale: float = None

    @property
    def stacked(self):
        return np.ndim(self.F0) == 3

    def pencil(self):
        """``(Q1, Q2, q2_scale)``: the pencil ``Q1 - s Q2`` whose threshold is this block's."""
        return self.F0, -self.F1, self.q2_scale

    def threshold(self):
        """:class:`lmi_ptc.pencil.PencilThreshold` of this block (may raise PencilError)."""
        if self.stacked:
            return block_threshold(self.F0, -self.F1, counts=self.counts, q2_scale=self.q2_scale)
        return threshold(self.F0, -self.F1, q2_scale=self.q2_scale)

    def residual(self, s):
        """The certificate residual of ``F0 + s F1 <= 0``."""
        if self.stacked:
            return block_inequality_residual(s * self.F1, self.F0, counts=self.counts)
        return inequality_residual(s * self.F1, self.F0)

    def threshold_residual(self, s):
        """The residual at a threshold s, or a rigorous upper bound where that is cheaper
        (:func:`lmi_ptc.eigen.threshold_residual`)."""
        if self.stacked:
            return block_inequality_residual(s * self.F1, self.F0, counts=self.counts)
        return threshold_residual(s * self.F1, self.F0)


@dataclass(frozen=True)
class ThresholdInequality:
    """``F0_j + s F1_j <= 0`` for every block j; the constant is the extreme such s.

    Attributes
    ----------
    label, statement : str
    variable : str
        The constant's name (``"c"``, ``"b"``, ...).
    blocks : tuple of PencilBlock
    maximize : bool
        True when the constant is the largest s (``F1 >= 0``), e.g. (59-A).
    lower : float or None
        A lower bound on s (``b >= T``).
    split : int or None
        For a single 2 x 2 block matrix: the row after which it splits (the LMI
        comparison balances the two parts, :func:`lmi_ptc.robust.compare_pencil_lmi`).
    """

    label: str
    statement: str
    variable: str
    blocks: tuple
    maximize: bool = False
    lower: float = None
    split: int = None

    def thresholds(self):
        """The :class:`~lmi_ptc.pencil.PencilThreshold` of every block (may raise PencilError)."""
        return [blk.threshold() for blk in self.blocks]

    def combine(self, values):
        """The threshold of the whole inequality from its blocks' (finite) values."""
        return max(values) if not self.maximize else min(values)

    def residual(self, s):
        """The largest certificate residual over the blocks at s."""
        return max(blk.residual(s) for blk in self.blocks)

    def threshold_residual(self, s):
        """:meth:`residual` at a threshold s, or a rigorous upper bound on it (cheaper on large
        blocks, :meth:`PencilBlock.threshold_residual`)."""
        return max(blk.threshold_residual(s) for blk in self.blocks)

    def lmi_blocks(self):
        """``((F0, F1), ...)`` as dense matrices, for an SDP in s."""
        return tuple((blk.F0, blk.F1) for blk in self.blocks)


def _identity_like(H):
    """The identity of H's shape (a matrix, or a stack of identical identity blocks)."""
    return np.broadcast_to(np.eye(H.shape[-1]), H.shape)


def _diagonal_part(H):
    """``diag{H}`` of a matrix, or of every block of a stack."""
    d = np.diagonal(H, axis1=-2, axis2=-1)
    return d[..., :, None] * np.eye(H.shape[-1])


# -- Theorem 2 ---------------------------------------------------------------------------------

def lyapunov_block(H, q, label, statement):
    """The Lyapunov inequality ``H + q I <= 0`` with ``H = He(P A)`` (a matrix, a stack of blocks,
    or a CVXPY expression; q may be a CVXPY parameter): the form of (58) and (17)."""
    I = np.eye(H.shape[-1]) if np.ndim(H) != 3 else _identity_like(H)
    return MatrixInequality(label, statement, (H, q * I))


def lyapunov_17(HcA, HcD, margin=0.0):
    """(17): ``He(Pc Ac) + (1 + mu) I <= 0`` and ``(1 + mu) I - He(Pc D) <= 0``.

    ``HcA``, ``HcD`` are ``He(Pc Ac)``, ``He(Pc D)`` (matrices, stacks of eigenbasis blocks, or
    CVXPY expressions); ``margin`` is the strictness margin mu.
    """
    q = 1.0 + margin
    return lyapunov_block(HcA, q, "(17)", "He(Pc Ac) + I <= 0"), lyapunov_17_d(HcD, q)


def lyapunov_17_d(HcD, q):
    """(17), its D side ``q I - He(Pc D) <= 0`` (``q = 1 + mu``; q may be a CVXPY parameter)."""
    return lyapunov_block(-HcD, q, "(17)", "I - He(Pc D) <= 0")


def matrix_14(Pc, HcA, HcD, kappa_0, T):
    """(14) with (26): ``Q1 + b Q2 <= 0``, b >= T.

    ``Q1 = He(Pc D) + kappa_0 Pc``, ``Q2 = He(Pc Ac)``.
    """
    return ThresholdInequality("(26)", "Q1 + b Q2 <= 0  (14)", "b_state",
                               (PencilBlock(HcD + kappa_0 * Pc, HcA),), lower=T)


def matrix_p_kappa_2(Pc, A_rho):
    """(Matrix-P), (kappa): ``A_rho'|Pc|_e + |Pc|_e A_rho - kappa_2 diag{Pc} <= 0``."""
    absPc = np.abs(Pc)
    return ThresholdInequality(
        "(kappa)", "A_rho'|Pc|_e + |Pc|_e A_rho - kappa_2 diag{Pc} <= 0  (Matrix-P)", "kappa_2",
        (PencilBlock(A_rho.T @ absPc + absPc @ A_rho, -_diagonal_part(Pc)),))


def matrix_p_kappa_1(Pc, kappa_2):
    """(Matrix-P), (kappa): ``kappa_2 diag{Pc} - kappa_1 Pc <= 0``."""
    return ThresholdInequality("(kappa)", "kappa_2 diag{Pc} - kappa_1 Pc <= 0  (Matrix-P)",
                               "kappa_1", (PencilBlock(kappa_2 * _diagonal_part(Pc), -Pc),))


# -- Theorem 3 ---------------------------------------------------------------------------------

def lyapunov_58(HcA, H0A, c1, margin=0.0, counts_P0=None):
    """(58): ``c1 He(Pc Ac) + (2 + mu) I < 0`` and ``He(P0 A0) + (1 + mu) I <= 0``.

    The first is strict: (Matrix-b) needs ``-(c1 He(Pc Ac) + 2 I)`` positive
    definite (docs/conventions.md §3). ``HcA``, ``H0A`` are matrices, stacks of
    eigenbasis blocks (``counts_P0`` the multiplicity of P0's block), or CVXPY
    expressions; ``margin`` is mu.
    """
    pc = lyapunov_block(c1 * HcA, 2.0 + margin, "(58)", "c1 He(Pc Ac) + 2 I < 0")
    p0 = lyapunov_block(H0A, 1.0 + margin, "(58)", "He(P0 A0) + I <= 0")
    return (MatrixInequality(pc.label, pc.statement, pc.terms, strict=True),
            MatrixInequality(p0.label, p0.statement, p0.terms, counts=counts_P0))


def delta_59A(H, name, counts=None):
    """(59-A): the largest ``delta`` with ``He(P A) - delta diag{He(P A)} <= 0``.

    ``H = He(P A)`` (``name`` is ``"delta_Ac"`` or ``"delta_A0"``), a matrix or a stack of blocks.
    """
    which = "Pc Ac" if name == "delta_Ac" else "P0 A0"
    return ThresholdInequality("(59-A)", f"He({which}) - {name} diag{{He({which})}} <= 0", name,
                               (PencilBlock(H, -_diagonal_part(H), counts),), maximize=True)


@dataclass(frozen=True)
class MatrixCParts:
    """The pieces of (Matrix-C): the N nonzero columns of ``|Peps|_e`` (``Peps = Pc Ag
    kron(I_N + I_dtheta, I_n)``) and the diagonals ``d_eps = (1 - c1) delta_A0 diag{He(P0 A0)}``,
    ``d_eta = (1 - c1) delta_Ac diag{He(Pc Ac)}``; ``n`` the agents' order."""

    absPeps: np.ndarray
    d_eps: np.ndarray
    d_eta: np.ndarray
    n: int


def matrix_c_parts(problem, PcAg, diag_H0A, diag_HcA, delta_A0, delta_Ac, c1):
    """:class:`MatrixCParts` from the N nonzero columns ``PcAg`` of ``Pc Ag`` and the diagonals
    of ``He(P0 A0)`` and ``He(Pc Ac)``."""
    absPeps = np.abs(PcAg * (1.0 + problem.delta_theta)[None, :])
    return MatrixCParts(absPeps, (1 - c1) * delta_A0 * diag_H0A, (1 - c1) * delta_Ac * diag_HcA,
                        problem.n)


def matrix_c(parts):
    """(Matrix-C), (c): the least c with ``Q_c2 + c Q_c1 <= 0`` on ``[|eps|_e; |etahat|_e]``,
    ``Q_c1 = blockdiag((1 - c1) delta_A0 diag{He(P0 A0)}, 0)``,
    ``Q_c2 = [[0, |Peps|_e'], [|Peps|_e, (1 - c1) delta_Ac diag{He(Pc Ac)}]]`` (2nN x 2nN, dense).

    ``-Q_c1`` is singular (its etahat block is zero): the pencil has infinite eigenvalues and c
    is finite only when the etahat block of ``Q_c2`` is negative definite.
    """
    nN = parts.absPeps.shape[0]
    Z = np.zeros((nN, nN))
    full = np.zeros((nN, nN))
    full[:, ::parts.n] = parts.absPeps
    Q_c1 = np.block([[np.diag(parts.d_eps), Z], [Z, Z]])
    Q_c2 = np.block([[Z, full.T], [full, np.diag(parts.d_eta)]])
    return ThresholdInequality("(c)", "Q_c2 + c Q_c1 <= 0  (Matrix-C)", "c",
                               (PencilBlock(Q_c2, Q_c1),), split=nN)


def _matrix_b_blocks(problem, c1, F0_eps, F0_eta, H0A, HcA, counts_eps):
    """The eps and etahat blocks of ``b Q_b1 + F0 <= 0``; the eps block with the factor c divided
    out (c > 0 scales the whole block). ``-Q_b1``'s etahat block is the difference
    ``-(c1 He(Pc Ac) + 2 I)``: its null space is judged against 2."""
    Qb1_eta = c1 * HcA + 2.0 * (np.eye(problem.nN) if np.ndim(HcA) == 2 else np.eye(problem.n))
    return (PencilBlock(F0_eps, c1 * H0A, counts_eps), PencilBlock(F0_eta, Qb1_eta, None, 2.0))


def matrix_b(problem, c1, kappa_a, *, Pc, P0, HcA, H0A, basis=None):
    """(Matrix-b), (b): the least b (at least T) with ``b Q_b1 + Q_b2 <= 0``,
    ``Q_b1 = blockdiag(c1 c He(P0 A0), c1 He(Pc Ac) + 2 I)``,
    ``Q_b2 = blockdiag(c He(P0 D) + c kappa_a P0, He(Pc D) + kappa_a Pc)``.

    Block diagonal, and independent of c (the eps block is divided by c). With ``basis`` (an
    :class:`~lmi_ptc.eigenbasis.Eigenbasis`; then ``HcA``, ``H0A`` and Pc, P0 are not used) both
    blocks are stacks of eigenbasis blocks (docs/conventions.md §6).

    Examples
    --------
    >>> from lmi_ptc import design_output_feedback, inequalities as ineq
    >>> from lmi_ptc.examples import paper_problem
    >>> from lmi_ptc.model import he
    >>> pb = paper_problem()
    >>> d = design_output_feedback(pb, c1=0.9, kappa_a=0.001)
    >>> b = ineq.matrix_b(pb, 0.9, 0.001, Pc=d.Pc, P0=d.P0, HcA=he(pb.times_Ac(d.Pc)),
    ...                   H0A=he(d.P0 @ pb.A0))
    >>> [round(t.value, 2) for t in b.thresholds()]   # the eps and etahat blocks
    [4.45, 149.46]
    >>> b.residual(d.b) <= 1e-9                        # the certificate at the design's b
    True
    """
    if basis is None:
        D = problem.D
        F0 = (he(P0 @ D) + kappa_a * P0, he(Pc @ D) + kappa_a * Pc)
        blocks = _matrix_b_blocks(problem, c1, *F0, H0A, HcA, None)
    else:
        p0, Pb, Dc = basis.p0, basis.Pc_blocks, problem.Dc
        F0 = ((he(p0 @ Dc) + kappa_a * p0)[None], he_blocks(Pb @ Dc) + kappa_a * Pb)
        blocks = _matrix_b_blocks(problem, c1, *F0, basis.H0A_block[None], basis.HcA_blocks,
                                  [problem.N])
    return ThresholdInequality("(b)", "b Q_b1 + Q_b2 <= 0  (Matrix-b)", "b", blocks,
                               lower=problem.T)


def matrix_b_star(problem, c1, kappa_a, *, Pc, P0, HcA, H0A, basis=None):
    """(47-1), (B): the least b (at least ``T = t_f + delta``) with ``b Q_b1 + Q_b2* <= 0``,
    ``Q_b2* = blockdiag(c kappa_a P0, kappa_a Pc)``: (Matrix-b) after t_f, where the gain is
    constant and the D terms vanish. Arguments as for :func:`matrix_b`."""
    if basis is None:
        blocks = _matrix_b_blocks(problem, c1, kappa_a * P0, kappa_a * Pc, H0A, HcA, None)
    else:
        blocks = _matrix_b_blocks(problem, c1, kappa_a * basis.p0[None], kappa_a * basis.Pc_blocks,
                                  basis.H0A_block[None], basis.HcA_blocks, [problem.N])
    return ThresholdInequality("(B)", "b Q_b1 + Q_b2* <= 0  (47-1)", "b_star", blocks,
                               lower=problem.T)


def kappa_tilde(problem, Pc, P0, c, *, p0=None):
    """(kappa-1): the least ``kappa_b_tilde`` with ``Q_kb + kappa_b_tilde Q_ka <= 0``,
    ``Q_ka = -blockdiag(diag{P0}, diag{Pc})``,
    ``Q_kb = c [[|P0|_e A_rho + A_rho' |P0|_e, |P0|_e A_rho], [A_rho' |P0|_e, 0]]`` (from (52)).

    With ``p0`` (``P0 = kron(I_N, p0)``) both matrices are block diagonal over the agents, blocks
    ``[eps_k; etahat_k]`` of size 2n (a permutation): a stack of N blocks. The direct robust
    design uses it with ``c = 1`` and ``P0`` its ``P0t``.
    """
    if p0 is None:
        nN = problem.nN
        absP0, Ar, Z = np.abs(P0), problem.A_rho, np.zeros((nN, nN))
        Q_ka = -np.block([[_diagonal_part(P0), Z], [Z, _diagonal_part(Pc)]])
        Q_kb = c * np.block([[absP0 @ Ar + Ar.T @ absP0, absP0 @ Ar], [Ar.T @ absP0, Z]])
    else:
        n, N = problem.n, problem.N
        Ar = np.tril(np.repeat(problem.rho[:, None, :], n, axis=1))   # A_rho_k[i, j] = rho[k, j]
        upper = np.abs(p0)[None] @ Ar
        Q_kb = np.zeros((N, 2 * n, 2 * n))
        Q_kb[:, :n, :n] = upper + upper.transpose(0, 2, 1)
        Q_kb[:, :n, n:] = upper
        Q_kb[:, n:, :n] = upper.transpose(0, 2, 1)
        side = np.concatenate([np.tile(np.diagonal(p0), (N, 1)),
                               np.diagonal(Pc).reshape(N, n)], axis=1)
        Q_kb, Q_ka = c * Q_kb, -(side[:, :, None] * np.eye(2 * n))
    return ThresholdInequality("(kappa-1)", "Q_kb + kappa_b_tilde Q_ka <= 0", "kappa_b_tilde",
                               (PencilBlock(Q_kb, Q_ka),))


def matrix_k(Pc, P0, c, kappa_b_tilde, *, p0=None, N=None):
    """(Matrix-K), (kappa-1): the least ``kappa_b`` with ``Q_kd + kappa_b Q_kc <= 0``,
    ``Q_kc = -blockdiag(c P0, Pc)``, ``Q_kd = kappa_b_tilde blockdiag(diag{P0}, diag{Pc})``.

    Block diagonal: an eps block and an etahat block. With ``p0`` (``P0 = kron(I_N, p0)``) the
    eps block is N copies of one n x n block.
    """
    if p0 is None:
        eps = PencilBlock(kappa_b_tilde * _diagonal_part(P0), -c * P0)
    else:
        eps = PencilBlock(kappa_b_tilde * _diagonal_part(p0)[None], -c * p0[None], [N])
    eta = PencilBlock(kappa_b_tilde * _diagonal_part(Pc), -Pc)
    return ThresholdInequality("(kappa-1)", "Q_kd + kappa_b Q_kc <= 0  (Matrix-K)", "kappa_b",
                               (eps, eta))


def sensitivity_norms(problem, Pc, delta_theta=None):
    """The norms behind the allowable sensitivity error, (allowable), (42-2), (49-2).

    Returns ``(frobenius, spectral, exact)``: ``|Pc Ag|_F`` (the paper's
    (allowable) bound is its inverse), ``||Pc Ag||_2`` and
    ``||Pc Ag kron(I_dtheta, I_n)||_2``; the exact condition of (49-2) is
    ``exact <= 1``. Computed from the N x N Gram matrix of the N nonzero
    columns of ``Pc Ag``.
    """
    def norm_from_gram(gram):
        return float(np.sqrt(max(extreme_eigenvalue(0.5 * (gram + gram.T), "max"), 0.0)))

    dtheta = problem.delta_theta if delta_theta is None else delta_theta
    PcAg = problem.times_Ag_columns(Pc)
    gram = PcAg.T @ PcAg
    return (float(np.linalg.norm(PcAg)), norm_from_gram(gram),
            norm_from_gram(gram * dtheta[:, None] * dtheta[None, :]))


# -- Theorem 4 ---------------------------------------------------------------------------------

def kp_residual(kappa_a, kappa_b, T):
    """(Kp): ``kappa_b (t_f + delta) - kappa_a < 0``, relative to its larger term; returns
    ``(residual, gamma, kappa_a_min)`` with ``gamma = kappa_a - kappa_b T`` and
    ``kappa_a_min = kappa_b T``."""
    kappa_a_min = kappa_b * T
    gamma = kappa_a - kappa_a_min
    residual = -gamma / max(kappa_a, kappa_a_min) if np.isfinite(gamma) else np.nan
    return residual, gamma, kappa_a_min


def omega_radius(delta, T, gamma, b, V0, lambda_min):
    """(omega): the radius of Omega at t_f,
    ``2 delta sqrt(V(0)) (delta / T)^(gamma / 2) / (b sqrt(lambda_min))``, ``T = t_f + delta``,
    ``lambda_min = min(lambda_min(Pc), c lambda_min(P0))``."""
    return float(2 * delta * np.sqrt(V0) * (delta / T) ** (gamma / 2) / (b * np.sqrt(lambda_min)))


# -- direct LMIs (docs/conventions.md §5.2) ----------------------------------------------------

def _is_cvxpy(x):
    return type(x).__module__.startswith("cvxpy")


def _bmat(rows):
    if any(_is_cvxpy(x) for row in rows for x in row):
        import cvxpy as cp
        return cp.bmat(rows)
    return np.block(rows)


def _diag(v):
    if _is_cvxpy(v):
        import cvxpy as cp
        return cp.diag(v)
    return np.diag(v)


def quadratic_stability_vertex(P, A, E):
    """Quadratic stability at one vertex: ``He(P A) + s He(P E_v) < 0``; returns the terms
    ``(He(P A), He(P E_v))`` (numpy or CVXPY).

    For the paper's (33) it is the etahat block, ``A = Ac`` and ``E_v = Ag kron(diag(v d), I_n)``
    (docs/conventions.md §5.2); for the real loop the whole system, ``A = M(I)`` and
    ``E_v = E diag(v d) Fb`` (docs/conventions.md §8).
    """
    return he(P @ A), he(P @ E)


def quadratic_stability_sprocedure(P, A, H, F, d2, lam, gram=None):
    """Quadratic stability of ``A + H diag(theta - 1) F`` over the box of scale s, S-procedure
    with diagonal multipliers ``Lam = diag(lam)``: ``M0 + s^2 N0 < 0``,
    ``M0 = [[He(P A), P H], [H' P, -Lam]]``, ``N0 = blockdiag(F' Lam diag(d)^2 F, 0)``; returns
    ``(M0, N0)`` (numpy or CVXPY). (33)'s etahat block: ``(A, H, F) = (Ac, H, F)``; the real
    loop: ``(M(I), E, Fb)``. A single channel may come as ``gram = d^2 F' F`` instead of
    ``F, d2`` (:func:`_channel_term`)."""
    m, size = H.shape[1], H.shape[0]
    PH = P @ H
    M0 = _bmat([[he(P @ A), PH], [PH.T, -_diag(lam)]])
    N0 = _bmat([[_channel_term(F, lam, d2, gram), np.zeros((size, m))],
                [np.zeros((m, size)), np.zeros((m, m))]])
    return M0, N0


def _channel_term(F, lam, w2, gram=None):
    """``F' diag(lam w2) F``, the S-procedure's weighted uncertainty channels; a single channel
    may instead come as its weighted Gram matrix ``gram = w2 F' F`` (then ``lam gram``): the
    scaled eigenbasis SDPs of :mod:`lmi_ptc.robust.spectral` give it as a CVXPY parameter, which
    keeps them DPP (a parameter ``F`` would enter twice)."""
    if gram is not None:
        return lam[0] * gram
    return F.T @ _diag(_weighted(lam, w2)) @ F


def _weighted(lam, w):
    """``lam * w`` element-wise (numpy or CVXPY)."""
    if _is_cvxpy(lam):
        import cvxpy as cp
        return cp.multiply(lam, w)
    return lam * w


def robust_decay_vertex(P, M, D2, kappa_a):
    """The direct robust decay LMI at one vertex, from (dV-final) for ``V = xi' P xi``:
    ``b He(P M(Theta_v)) + He(P D2) + kappa_a P <= 0``; returns the terms
    ``(He(P M(Theta_v)), He(P D2) + kappa_a P)`` (the first to be scaled by b; numpy or CVXPY)."""
    return he(P @ M), he(P @ D2) + kappa_a * P


def robust_decay_residuals(P, matrices, D2, kappa_a, b):
    """The residual (:func:`lmi_ptc.eigen.inequality_residual`) of the robust decay LMI
    :func:`robust_decay_vertex` at b for each vertex matrix ``M(Theta_v)`` in ``matrices``."""
    return [inequality_residual(b * t0, t1) for t0, t1 in
            (robust_decay_vertex(P, M, D2, kappa_a) for M in matrices)]


def robust_decay_sprocedure(P, system, kappa_a, lam, D2=None):
    """The direct robust decay LMI in S-procedure form (diagonal multipliers ``Lam = diag(lam)``)
    for ``M(Theta) = M(I) + E diag(theta - 1) Fb`` over the box ``|theta - 1| <= delta_theta``:
    ``b U + K_decay + K_lam <= 0`` with ``U = [[He(P M(I)), P E], [E' P, 0]]``,
    ``K_decay = blockdiag(He(P D2) + kappa_a P, 0)``,
    ``K_lam = [[Fb' Lam R^2 Fb, 0], [0, -Lam]]``, ``R = diag(delta_theta)`` on the uncertain
    followers; ``D2`` (default ``system.D2``) is zero after t_f, where the gain is constant.
    Returns ``(U, K_decay, K_lam)`` (numpy or CVXPY). A system with one channel may give it as
    ``system.gram = R^2 Fb' Fb`` (:func:`_channel_term`)."""
    m = system.m
    r2 = system.delta_theta[system.active] ** 2
    PE = P @ system.E
    size = system.E.shape[0]
    U = _bmat([[he(P @ system.nominal), PE], [PE.T, np.zeros((m, m))]])
    decay = he(P @ (system.D2 if D2 is None else D2)) + kappa_a * P
    K_decay = _bmat([[decay, np.zeros((size, m))], [np.zeros((m, size)), np.zeros((m, m))]])
    gram = getattr(system, "gram", None)
    K_lam = _bmat([[_channel_term(system.Fb, lam, r2, gram), np.zeros((size, m))],
                   [np.zeros((m, size)), -_diag(lam)]])
    return U, K_decay, K_lam


def phi_young(P, system, rho_norm, weight, counts=None):
    """(52) for a full P (docs/conventions.md §8): the least ``kappa_b`` with
    ``Q_phi(w) - kappa_b P <= 0``, ``Q_phi(w) = w P E_phi E_phi' P + (||A_rho||_2^2 / w) J``,
    ``J = [I, I]' [I, I]``.

    Derivation. With ``eta = etahat + eps = [I, I] xi``, the growth assumption and ``r >= 1`` give
    ``|b Phi|_e <=_e (1/alpha) A_rho |eta|_e`` (Phi enters as ``E_phi = [0; I]``), so for any
    weight ``w > 0``, by Young's inequality,
    ``2 xi' P E_phi b Phi <= (2/alpha) |E_phi' P xi| ||A_rho||_2 |eta|
    <= (1/alpha) xi' Q_phi(w) xi <= (kappa_b/alpha) xi' P xi``.
    The caller minimizes kappa_b over w (a convex function of w).

    ``P E_phi E_phi' P`` and ``J`` are ``kron(I_N, .)`` in the Laplacian eigenbasis and
    ``||A_rho||_2`` is a number, so with P in that basis (``P`` a stack of blocks, ``system`` an
    :class:`~lmi_ptc.error_systems.EigenvalueBlock`, ``counts`` their multiplicities) the
    inequality splits into the same inequality block by block (docs/conventions.md §9).
    """
    PE = P @ system.E_phi
    half = system.E_phi.shape[1]
    J = np.kron(np.ones((2, 2)), np.eye(half))
    Q = weight * (PE @ np.swapaxes(PE, -1, -2)) + (rho_norm ** 2 / weight) * J
    return ThresholdInequality("(52)", "Q_phi(w) - kappa_b P <= 0  (Young's inequality)",
                               "kappa_b_young",
                               (PencilBlock(0.5 * (Q + np.swapaxes(Q, -1, -2)), -P, counts),))
