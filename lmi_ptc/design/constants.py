"""Every constant of Theorem 3 for given Pc and P0, with its certificate (docs/conventions.md §3).

The inequalities come from :mod:`lmi_ptc.inequalities`; here they are solved,
with the structure of the problem where it replaces a dense eigensolver:

* With an :class:`~lmi_ptc.eigenbasis.Eigenbasis` of Pc and P0 (the default
  decomposed synthesis keeps one) the inequalities that are block diagonal in
  it are solved block by block (docs/conventions.md §6): (58), (59-A) for P0,
  (b), (B), kappa_b_tilde and the eps block of (Matrix-K). For those built
  from P0 alone, or per agent, the block residual is that of the full matrix.
  (58)'s Pc part, (b) and (B) are certified on the returned (assembled)
  matrices: ``W blockdiag(P_i) W'`` in floating point is not exactly the block
  form, and on ill-conditioned pencils b's threshold moves in the seventh
  digit (:func:`~lmi_ptc.design.certificates.certify_on_returned`).
* (59-A) for Pc, (c) and the eta block of (Matrix-K) involve ``diag{}`` or
  ``|.|_e`` and are always checked on the full matrices: (c) through the
  Schur complement of (Matrix-C)'s etahat block (an N x N Gram matrix), and
  kappa_b's eta block by shift-invert Lanczos for large Pc.

Residuals of thresholds larger than ``SMALL_EIGEN_SIZE`` whose largest
eigenvalue Lanczos does not give cheaply (the eta block of (Matrix-K), and any
threshold up to ``DENSE_EIGEN_MAX_SIZE``) are rigorous upper bounds from one
Cholesky factorization (:func:`lmi_ptc.eigen.threshold_residual`), of the
order of ``4 nN u`` (about 1e-13 at nN = 600) instead of an exact value of the
order of 1e-17; a violated inequality still reports its exact residual.
"""

import numpy as np
import scipy.linalg as sla

from .. import inequalities as ineq
from ..eigen import extreme_eigenvalue, largest_eigenvalue_operator, threshold_residual
from ..model import he
from ..pencil import threshold
from ..tolerances import DENSE_EIGEN_MAX_SIZE, SMALL_EIGEN_SIZE
from .certificates import REMEDIES, certify_on_returned, holds, solve_threshold

__all__ = ["theorem3_constants", "c_constant", "sensitivity_bounds"]


def theorem3_constants(problem, Pc, P0, c1, kappa_a, ledger, basis=None):
    """Every constant of Theorem 3 for given Pc, P0, as the keyword fields of the design.

    Parameters
    ----------
    problem : ConsensusProblem
    Pc, P0 : (nN, nN) ndarray
    c1, kappa_a : float
    ledger : lmi_ptc.design.certificates.Ledger
        Receives every certificate.
    basis : Eigenbasis, optional
        The eigenbasis of Pc and P0, for the block-diagonal inequalities.

    References
    ----------
    Paper (58), (59-A), (Matrix-C), (c), (Matrix-b), (b), (kappa-1), (Matrix-K), (allowable).
    """
    HcA = he(problem.times_Ac(Pc))
    H0A, delta_A0, diag_H0A = _lyapunov_and_delta_A0(problem, HcA, P0, c1, ledger, basis)
    delta_Ac, _ = solve_threshold(ledger, ineq.delta_59A(HcA, "delta_Ac"))
    c = c_constant(problem, problem.times_Ag_columns(Pc), diag_H0A, np.diagonal(HcA), delta_A0,
                   delta_Ac, c1, ledger)
    b, b_pencil = solve_threshold(ledger, ineq.matrix_b(problem, c1, kappa_a, Pc=Pc, P0=P0,
                                                        HcA=HcA, H0A=H0A, basis=basis))
    if basis is not None:
        b = certify_on_returned(ledger, b, ineq.matrix_b(problem, c1, kappa_a, Pc=Pc, P0=P0,
                                                         HcA=HcA, H0A=he(problem.times_A0(P0))))
    kbt, kb = _kappa_constants(problem, Pc, P0, c, ledger, basis)
    bounds = sensitivity_bounds(problem, Pc, ledger)
    return dict(delta_Ac=delta_Ac, delta_A0=delta_A0, c=c, b=b, b_pencil=b_pencil,
                delta_theta_bound=bounds[0], delta_theta_bound_spectral=bounds[1],
                delta_theta_scale_exact=bounds[2], allowable=bounds[3],
                kappa_b_tilde=kbt, kappa_b=kb)


def _lyapunov_and_delta_A0(problem, HcA, P0, c1, ledger, basis):
    """(58) for Pc and P0, and (59-A) for P0; returns ``(He(P0 A0) or None, delta_A0,
    diag{He(P0 A0)})`` (dense, or block by block in the eigenbasis)."""
    if basis is None:
        H0A = he(problem.times_A0(P0))
        lyap_pc, lyap_p0 = ineq.lyapunov_58(HcA, H0A, c1)
        delta_A0_ineq = ineq.delta_59A(H0A, "delta_A0")
        diag_H0A = np.diagonal(H0A).copy()
    else:
        H0A, h0 = None, basis.H0A_block
        # (58) for Pc on the returned Pc (the blocks' residual is that of W' Pc W, not of Pc)
        lyap_pc, lyap_p0 = ineq.lyapunov_58(HcA, h0[None], c1, counts_P0=[problem.N])
        delta_A0_ineq = ineq.delta_59A(h0[None], "delta_A0", counts=[problem.N])
        diag_H0A = np.tile(np.diagonal(h0), problem.N)
    ledger.record("lyapunov_Pc", lyap_pc.residual())
    ledger.record("lyapunov_P0", lyap_p0.residual())
    delta_A0, _ = solve_threshold(ledger, delta_A0_ineq)
    return H0A, delta_A0, diag_H0A


def _largest_singular_value(X):
    """``||X||_2`` by Lanczos on ``X' X`` as an operator, or by LAPACK's SVD: a route
    independent of the Gram eigenvalue that gives c."""
    if X.shape[1] > SMALL_EIGEN_SIZE:
        lam = largest_eigenvalue_operator(lambda v: X.T @ (X @ v), X.shape[1])
        if lam is not None:
            return float(np.sqrt(lam))
    return float(sla.svdvals(X, check_finite=False)[0])


def c_constant(problem, PcAg, diag_H0A, diag_HcA, delta_A0, delta_Ac, c1, ledger):
    """(c) / (Matrix-C): the least c with ``Q_c2 + c Q_c1 <= 0``, its certificate recorded.

    Through the Schur complement of the etahat block (the exact deflation of the
    singular ``-Q_c1``): ``Q_c1`` and the etahat block of ``Q_c2`` are diagonal and
    ``|Peps|_e`` has N nonzero columns, so c is the largest eigenvalue of the
    N x N Gram matrix of ``Y = (-d_eta)^{-1/2} |Peps|_e (-d_eps)^{-1/2}``
    (when a diagonal is not negative, the 2nN pencil of
    :func:`lmi_ptc.inequalities.matrix_c` goes to the general routine, which
    says why no threshold exists). The residual is that of (Matrix-C) itself:
    equilibrated, its matrix is ``[[-I, Yh'], [Yh, -I]]`` with ``Yh = Y / sqrt(c)``,
    whose largest eigenvalue is ``||Yh||_2 - 1``; ``||Yh||_2`` is computed from Yh
    by a route independent of the Gram matrix.
    """
    if not (np.isfinite(delta_A0) and np.isfinite(delta_Ac)):
        ledger.fail("c", "delta_Ac or delta_A0 is not defined")
        return float("nan")
    parts = ineq.matrix_c_parts(problem, PcAg, diag_H0A, diag_HcA, delta_A0, delta_Ac, c1)
    if np.all(parts.d_eps < 0) and np.all(parts.d_eta < 0):
        Y = (parts.absPeps / np.sqrt(-parts.d_eta)[:, None]
             / np.sqrt(-parts.d_eps[::problem.n])[None, :])
        c = extreme_eigenvalue(Y.T @ Y, "max")
        if c > 0:
            Yh = Y / np.sqrt(c)
            scale = np.sqrt(2.0 * np.sum(Yh * Yh) + problem.nN)
            ledger.record("c", (_largest_singular_value(Yh) - 1.0) / scale)
            return float(c)
    return solve_threshold(ledger, ineq.matrix_c(parts))[0]


def _kappa_constants(problem, Pc, P0, c, ledger, basis):
    """(kappa-1): kappa_b_tilde and kappa_b (Matrix-K).

    With P0 = kron(I_N, p0), Q_kb and Q_ka are block diagonal over the agents and the eps
    block of (Matrix-K) is N copies of one n x n pencil. The eta block
    ``kappa_b_tilde diag{Pc} - kappa_b Pc <= 0`` gives ``kappa_b_tilde
    lambda_max(S^-1 Pc^-1 S^-1)``, ``S = diag{Pc}^{-1/2}`` (:func:`_kappa_b_eta`),
    rechecked on Pc.
    """
    if not np.isfinite(c):
        ledger.fail("kappa_b_tilde", "c is not defined")
        ledger.fail("kappa_b", "kappa_b_tilde is not defined")
        return float("nan"), float("nan")
    p0 = None if basis is None else basis.p0
    kbt, _ = solve_threshold(ledger, ineq.kappa_tilde(problem, Pc, P0, c, p0=p0))
    if not np.isfinite(kbt):
        ledger.fail("kappa_b", "kappa_b_tilde is not defined")
        return kbt, float("nan")
    eps, eta = ineq.matrix_k(Pc, P0, c, kbt, p0=p0, N=problem.N).blocks
    diag_Pc = np.diagonal(Pc).copy()
    kb = max(eps.threshold().value, _kappa_b_eta(Pc, diag_Pc, kbt, basis))
    # Equilibrated, the eta block is (kbt / kb) I - S Pc S: its top end is the clustered small end
    # of S Pc S, where Lanczos stalls, so its recheck is the Cholesky bound (or dense LAPACK).
    ledger.record("kappa_b", max(eps.residual(kb),
                                 threshold_residual(eta.F0, kb * eta.F1, lanczos=False)))
    return kbt, kb


def _kappa_b_eta(Pc, diag_Pc, kbt, basis=None):
    """Least k with ``kbt diag{Pc} - k Pc <= 0``: ``kbt / lambda_min(S Pc S)``,
    ``S = diag{Pc}^{-1/2}`` (the pencil is definite on both sides, so its eigenvalues are
    ``kbt`` over those of S Pc S).

    Large Pc: shift-invert at the small end (where plain Lanczos on an ill-conditioned
    Pc stalls), Lanczos on ``(S Pc S)^{-1} = S^-1 W blockdiag(P_i^-1) W' S^-1`` when the
    eigenbasis is known (two products with U per step), else through the Cholesky factor
    of S Pc S; small Pc, or no convergence: :func:`extreme_eigenvalue`. The value is
    rechecked on the assembled Pc by the caller.
    """
    if not np.all(diag_Pc > 0):
        return threshold(kbt * np.diag(diag_Pc), Pc).value   # not definite: let the pencil say why
    s = 1.0 / np.sqrt(diag_Pc)
    if Pc.shape[0] > DENSE_EIGEN_MAX_SIZE:
        lam = _inverse_top_eigenvalue(Pc, diag_Pc, s, basis)
        if lam is not None:
            return kbt * lam
    return kbt / extreme_eigenvalue(Pc * s[:, None] * s[None, :], "min")


def _inverse_top_eigenvalue(Pc, diag_Pc, s, basis):
    """``lambda_max((S Pc S)^-1)`` by Lanczos, or None when it does not converge."""
    m = Pc.shape[0]
    if basis is not None:
        inv_blocks = np.linalg.inv(basis.Pc_blocks)
        U, N, n, root = basis.U, basis.N, basis.n, np.sqrt(diag_Pc)

        def apply_inverse(v):
            y = U.T @ (v * root).reshape(N, n)                       # W' S^-1 v
            return (U @ np.einsum("iab,ib->ia", inv_blocks, y)).ravel() * root
        return largest_eigenvalue_operator(apply_inverse, m)
    try:
        factor = sla.cho_factor(Pc * s[:, None] * s[None, :], lower=True, check_finite=False)
    except np.linalg.LinAlgError:
        return None
    return largest_eigenvalue_operator(lambda v: sla.cho_solve(factor, v, check_finite=False), m)


def sensitivity_bounds(problem, Pc, ledger):
    """(allowable), (49-2): ``(1/|Pc Ag|_F, 1/||Pc Ag||_2, the exact scale, allowable)``, the
    exact condition ``||Pc Ag kron(I_dtheta, I_n)||_2 <= 1`` recorded as the certificate
    ``"allowable"`` (its residual ``exact - 1``)."""
    fro, spec, exact = ineq.sensitivity_norms(problem, Pc)
    scale = 1.0 / exact if exact > 0 else np.inf
    ledger.record("allowable", exact - 1.0,
                  f"||Pc Ag kron(I_dtheta, I_n)||_2 = {exact:.6g} > 1 (delta_theta may be at most "
                  f"{scale:.4g} times the given profile); " + REMEDIES["allowable"])
    return 1.0 / fro, 1.0 / spec, scale, holds("allowable", exact - 1.0)
