"""Extreme eigenvalues of symmetric matrices and the residuals of matrix inequalities.

The certificate of every constant of the toolbox is the residual of a matrix
inequality ``sum(terms) <= 0`` (:func:`inequality_residual`): its largest
eigenvalue after an equilibrating congruence, relative to the size of its
terms. This module computes those residuals and the extreme eigenvalues they
need, dense (LAPACK through numpy) or by Lanczos (ARPACK) for large matrices,
and the rigorous Cholesky upper bound :func:`cholesky_upper_bound` where that
is cheaper than an eigenvalue. Its helpers (``frobenius``, ``is_diagonal``,
``tril_inverse``, ``block_counts``) are shared with :mod:`lmi_ptc.pencil`.

The sizes at which the routes switch are ``tolerances.SMALL_EIGEN_SIZE`` and
``tolerances.DENSE_EIGEN_MAX_SIZE``.
"""

import numpy as np
import scipy.sparse.linalg as ssla

from ._validation import real_array
from .exceptions import PencilError
from .tolerances import (DENSE_EIGEN_MAX_SIZE, LANCZOS_MAX_RESTARTS, LANCZOS_RTOL,
                         SMALL_EIGEN_SIZE)

__all__ = [
    "lambda_max",
    "extreme_eigenvalue",
    "largest_eigenvalue_operator",
    "inequality_residual",
    "threshold_residual",
    "block_inequality_residual",
    "cholesky_upper_bound",
    "frobenius",
    "is_diagonal",
    "tril_inverse",
    "block_counts",
]


def frobenius(Q):
    """``||Q||_F`` (np.linalg.norm without its wrapper's overhead, which dominates at 8x8)."""
    q = Q.ravel()
    return float(np.sqrt(q @ q))


def is_diagonal(Q):
    """Whether every nonzero entry of the square array ``Q`` lies on its diagonal.

    Parameters
    ----------
    Q : (m, m) ndarray

    Returns
    -------
    bool
    """
    # one pass over Q, no copy: every nonzero lies on the diagonal
    return np.count_nonzero(Q) == np.count_nonzero(np.diagonal(Q))


def lambda_max(M, dense=False):
    """Largest eigenvalue of a symmetric matrix (only that eigenvalue is computed)."""
    M = np.asarray(M, dtype=float)
    if M.shape[0] == 0:
        return -np.inf
    if is_diagonal(M):
        return float(np.diagonal(M).max())
    return extreme_eigenvalue(0.5 * (M + M.T), "max", dense=dense)


def extreme_eigenvalue(M, which="max", dense=False):
    """Largest (``which="max"``) or smallest eigenvalue of a symmetric matrix.

    Dense LAPACK up to ``DENSE_EIGEN_MAX_SIZE``: all eigenvalues through numpy
    (syevd). scipy's one-eigenvalue drivers are faster on their own (20 ms against
    27 at 600) but, called between numpy's BLAS calls, slower in the constants
    (the two OpenBLAS thread pools, see ``docs/benchmarks.md``); beyond,
    Lanczos (ARPACK ``eigsh``) on the shifted matrix with a seeded random start,
    falling back to LAPACK if it does not converge (see ``tolerances.LANCZOS_RTOL``).
    ``dense=True`` skips Lanczos, for callers who know the wanted end is clustered
    (where Lanczos would only stall).
    """
    m = M.shape[0]
    if m == 0:
        return -np.inf if which == "max" else np.inf
    if m > DENSE_EIGEN_MAX_SIZE and not dense:
        value = _lanczos_extreme(M, which)
        if value is not None:
            return value
    w = np.linalg.eigvalsh(M)
    return float(w[-1] if which == "max" else w[0])


def _lanczos_extreme(M, which, max_matvecs=None):
    """Extreme eigenvalue of a symmetric M by Lanczos, or None when it does not converge
    (within about ``max_matvecs`` products, if given)."""
    shift = frobenius(M)
    if shift == 0:
        return 0.0
    sign = 1.0 if which == "max" else -1.0
    # sign M + shift I is positive semidefinite (shift >= ||M||_2), applied without forming it
    top = largest_eigenvalue_operator(lambda v: sign * (M @ v) + shift * v, M.shape[0], max_matvecs)
    return None if top is None else float(sign * (top - shift))


def largest_eigenvalue_operator(matvec, size, max_matvecs=None):
    """Largest eigenvalue of a symmetric positive semidefinite operator by Lanczos, or None.

    For the inverses and Gram operators of docs/conventions.md §6, whose top eigenvalue is
    the wanted one and is usually well separated; None when ARPACK does not
    converge to ``LANCZOS_RTOL`` within its restart budget (the caller then
    takes a dense route). The budget is about the cost of the dense solver, or
    about ``max_matvecs`` operator products when given.
    """
    if size < 3:
        return None
    op = ssla.LinearOperator((size, size), matvec=matvec, dtype=float)
    v0 = np.random.default_rng(0).standard_normal(size)
    ncv = min(size - 1, 40)
    restarts = (max(LANCZOS_MAX_RESTARTS, size // 100) if max_matvecs is None
                else max(1, max_matvecs // ncv))
    try:
        w = ssla.eigsh(op, k=1, which="LA", tol=LANCZOS_RTOL, ncv=ncv, maxiter=restarts, v0=v0,
                       return_eigenvectors=False)
    except ssla.ArpackNoConvergence:
        return None
    return float(w[0])


def tril_inverse(L, base=128):
    """Inverse of a nonsingular lower-triangular L by 2x2 blocks,
    ``[[A, 0], [B, C]]^-1 = [[A^-1, 0], [-C^-1 B A^-1, C^-1]]``: products instead of numpy's
    LU-based ``inv`` (numpy has no triangular solver; scipy's would run in the other BLAS pool),
    a third of its time from m = 600."""
    m = L.shape[0]
    if m <= base:
        return np.linalg.inv(L)
    k = m // 2
    A_inv, C_inv = tril_inverse(L[:k, :k], base), tril_inverse(L[k:, k:], base)
    out = np.zeros_like(L)
    out[:k, :k] = A_inv
    out[k:, k:] = C_inv
    out[k:, :k] = -(C_inv @ L[k:, :k]) @ A_inv
    return out


def _equilibrate(terms):
    """The terms after the congruence ``E (.) E`` of :func:`inequality_residual`, and their sum;
    matrices or stacks of blocks (the last two axes), each block equilibrated by its own
    diagonal."""
    terms = [np.asarray(t, dtype=float) for t in terms]
    d = np.max([np.abs(np.diagonal(t, axis1=-2, axis2=-1)) for t in terms], axis=0)
    e = np.where(d > 0, 1.0 / np.sqrt(np.where(d > 0, d, 1.0)), 1.0)
    scaled = [t * e[..., :, None] * e[..., None, :] for t in terms]
    return scaled, sum(scaled)


def _equilibrated(terms):
    """``(E sum(terms) E, scale)`` of :func:`inequality_residual`."""
    scaled, total = _equilibrate(terms)
    scale = max((frobenius(t) for t in scaled), default=0.0)
    return total, (scale if scale > 0 else 1.0)


def inequality_residual(*terms, dense=False):
    """Certificate residual of ``sum(terms) <= 0``.

    The inequality is first equilibrated by the congruence ``E (.) E`` with
    ``E = diag(d)^{-1/2}``, ``d_i = max_T |T_ii|`` over the terms (1 where all
    are zero): a congruence keeps the sign of every eigenvalue, so the
    inequality holds exactly when the equilibrated one does, and its size is
    then measured where all diagonal entries are of order one (constants here
    range over twenty orders of magnitude). Returns
    ``lambda_max(E sum(terms) E) / scale`` with ``scale`` the largest Frobenius
    norm of the equilibrated terms (1 if they are all zero). The inequality
    is certified when the residual is at most ``CERTIFICATE_RTOL``; a negative
    residual says it holds strictly, with that relative margin.
    """
    total, scale = _equilibrated(terms)
    return lambda_max(total, dense=dense) / scale


def threshold_residual(*terms, lanczos=True):
    """:func:`inequality_residual` of an inequality met with equality (a pencil threshold), or a
    rigorous upper bound on it where that is cheaper than the largest eigenvalue.

    At a threshold the exact residual is rounding error; what the certificate needs is that it
    does not exceed ``CERTIFICATE_RTOL``. Up to ``SMALL_EIGEN_SIZE``, and above
    ``DENSE_EIGEN_MAX_SIZE`` when Lanczos converges (``lanczos=True``) within about m / 16
    products (the cost of the bound), the largest eigenvalue is computed; otherwise one Cholesky
    factorization gives an upper bound (:func:`cholesky_upper_bound`, a third to a tenth of a dense
    eigenvalue's cost). When that factorization fails, the exact
    residual is computed densely, so a violated inequality still reports its size.
    """
    total, scale = _equilibrated(terms)
    m = total.shape[0]
    if m <= SMALL_EIGEN_SIZE or is_diagonal(total):
        return lambda_max(total) / scale
    if lanczos and m > DENSE_EIGEN_MAX_SIZE:
        # at most about as many products as cost the Cholesky bound below: each reads all of
        # total (memory-bound), so m / 16 of them rather than the m / 6 that flops would give
        top = _lanczos_extreme(total, "max", max_matvecs=m // 16)
        if top is not None:
            return top / scale
    bound = cholesky_upper_bound(total, scale)
    if bound is not None:
        return bound / scale
    return lambda_max(total, dense=True) / scale


def cholesky_upper_bound(T, scale):
    """An upper bound on ``lambda_max(T)`` (T symmetric) from the Cholesky factorization of
    ``A = -T + eps I``, or None when it breaks down.

    If Cholesky runs to completion on A in floating point, ``R'R = A + dA`` with
    ``|dA| <= gamma_{m+1} |R'| |R|``, ``gamma_k = k u / (1 - k u)`` (Higham, *Accuracy and
    Stability of Numerical Algorithms*, Thm 10.3; definiteness is not assumed, only
    completion), so ``||dA||_2 <= gamma ||R||_F^2 <= gamma trace(A) / (1 - gamma)``;
    ``A + dA >= 0`` then gives ``lambda_max(T) <= eps + gamma trace(A) / (1 - gamma)`` (plus
    the rounding of eps onto the diagonal). ``gamma_{2(m+1)}`` is used, a factor two of
    headroom for LAPACK's blocked factorization.
    ``eps = gamma max(scale, sum|T_ii|)``, ``scale`` the size of the terms T was summed from
    (its entries carry their rounding), is of the size of the rounding that a threshold
    computed in floating point leaves in ``lambda_max(T)``.
    """
    m = T.shape[0]
    u = np.finfo(float).eps / 2
    gamma = 2 * (m + 1) * u / (1 - 2 * (m + 1) * u)
    eps = gamma * max(scale, float(np.abs(np.diagonal(T)).sum()))
    A = -T
    A[np.diag_indices(m)] += eps
    trace = float(np.trace(A))
    rounding = u * float(np.abs(np.diagonal(A)).max())
    try:
        np.linalg.cholesky(A)
    except np.linalg.LinAlgError:
        return None
    return eps + gamma * trace / (1 - gamma) + rounding


def block_counts(counts, m):
    """The multiplicities of ``m`` diagonal blocks, checked (each block stands for that many).

    Parameters
    ----------
    counts : (m,) array_like or None
        One multiplicity >= 1 per block; None: every block once.
    m : int
        The number of blocks.

    Returns
    -------
    (m,) ndarray of float

    Raises
    ------
    PencilError
        ``counts`` is not a real array of shape (m,) or holds a multiplicity below 1 (or NaN).
    """
    counts = np.ones(m) if counts is None else real_array(counts, "counts", PencilError)
    if counts.shape != (m,) or not np.all(counts >= 1):  # NaN fails ">= 1" too
        raise PencilError(f"counts must hold one multiplicity >= 1 per block ({m}); got {counts!r}")
    return counts


def block_inequality_residual(*terms, counts=None):
    """:func:`inequality_residual` of ``blockdiag(sum of the terms' blocks) <= 0``, block by block.

    Equilibration by the diagonal acts block by block, so the largest
    eigenvalue is the largest over the blocks and the scale adds up the
    blocks' squared Frobenius norms: the value is exactly that of
    :func:`inequality_residual` on the assembled block-diagonal matrix.

    Parameters
    ----------
    *terms : (m, k, k) array_like
        Stacks of symmetric blocks.
    counts : (m,) array_like, optional
        How often each block occurs (``kron(I_N, X)`` is one block with count N).
    """
    scaled, total = _equilibrate(terms)
    counts = block_counts(counts, total.shape[0])
    lam = np.linalg.eigvalsh(0.5 * (total + total.transpose(0, 2, 1)))[:, -1].max()
    scale = max(float(np.sqrt(np.sum(counts * np.sum(t * t, axis=(1, 2))))) for t in scaled)
    return float(lam / (scale if scale > 0 else 1.0))
