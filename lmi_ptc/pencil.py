"""Symmetric matrix pencils and their certificates (paper, Lemma "lemma-matrix" [1]_).

See docs/conventions.md §2, §4.

``sigma(Q1, Q2)`` is the set of finite generalized eigenvalues s of
``Q1 - s Q2``. Every pencil of the paper is symmetric with a *definite side*
``Q2``: positive or negative definite, or — for the (c) pencil — semidefinite
and singular. The routines here use symmetric solvers only:

* ``Q2`` definite: ``scipy.linalg.eigh(Q1, Q2)``; when ``Q2`` is diagonal the
  pencil is scaled to a standard symmetric problem, and for one extreme
  eigenvalue (a threshold) of a larger pencil it is reduced through the
  Cholesky factor of ``Q2``.
* ``Q2`` semidefinite and singular: its null space is deflated exactly. In a
  basis ``[range, null]`` of Q2 the part of ``Q1`` on the null space is
  eliminated by its Schur complement where it is nonsingular; where it is
  singular, the coupled range directions are projected out (they carry
  infinite eigenvalues of index two). No infinite or NaN value is ever
  produced and then filtered.

Numerical null spaces are judged relative to the pencil as given
(``tolerances.RANK_RTOL``); ``equilibrate=True`` judges them on the pencil
congruent to it by its diagonal, for rows in different units.

A *threshold* is the extreme s for which ``Q1 - s Q2 <= 0``: the largest
finite eigenvalue when ``Q2 >= 0`` (Lemma part 1), the smallest when
``Q2 <= 0`` (Lemma part 2). It exists if and only if ``Q1`` is negative
definite on the null space of ``Q2``; otherwise the routine says so instead of
returning a bare number.

References
----------
.. [1] P. Krishnamurthy, F. Khorrami, "A matrix pencil formulation for
   nonconservative realization of scaling-based controllers", 2020; the
   paper's Lemma (lemma-matrix).
"""

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ._results import Result
from ._validation import real_array
from .eigen import (block_counts, block_inequality_residual, cholesky_upper_bound,
                    extreme_eigenvalue, frobenius, inequality_residual, is_diagonal, lambda_max,
                    largest_eigenvalue_operator, threshold_residual, tril_inverse)
from .exceptions import PencilError
from .tolerances import (CERTIFICATE_RTOL, CHOLESKY_ROUTE_FLOOR, CHOLESKY_ROUTE_SHIFT,
                         CLEARLY_DEFINITE_FACTOR, RANK_RTOL, SMALL_EIGEN_SIZE, SYMMETRY_RTOL, TINY)

__all__ = [
    "PencilSpectrum",
    "PencilThreshold",
    "pencil_spectrum",
    "sigma",
    "sigma_max",
    "sigma_min",
    "threshold",
    "block_threshold",
    "block_inequality_residual",
    "lambda_max",
    "extreme_eigenvalue",
    "inequality_residual",
    "threshold_residual",
    "largest_eigenvalue_operator",
]


@dataclass(frozen=True, repr=False)
class PencilSpectrum(Result):
    """Finite spectrum of a symmetric pencil ``Q1 - s Q2``.

    Attributes
    ----------
    finite : ndarray
        Finite generalized eigenvalues, ascending (only the requested extreme
        one when computed with ``which``).
    n_infinite : int
        Number of infinite eigenvalues (``size - number of finite ones``).
    q2_sign : int
        +1 when ``Q2 >= 0``, -1 when ``Q2 <= 0``.
    null_definite : bool
        True when Q2 is nonsingular, or ``Q1`` is negative definite on the null
        space of ``Q2`` — exactly when a finite threshold exists.
    route : str
        How the eigenvalues were computed: ``"small-definite"`` (one
        eigendecomposition of a definite Q2 up to ``SMALL_EIGEN_SIZE``),
        ``"cholesky"`` (one extreme eigenvalue through the Cholesky factor of a
        clearly definite Q2) or ``"deflation"`` (the exact path, which deflates
        the null space of Q2).
    """

    finite: np.ndarray
    n_infinite: int
    q2_sign: int
    null_definite: bool
    route: str = "deflation"

    _repr_fields = ("n_infinite", "q2_sign", "null_definite", "route")


@dataclass(frozen=True, repr=False)
class PencilThreshold(Result):
    """Threshold of ``Q1 - s Q2 <= 0`` with its certificate.

    Attributes
    ----------
    value : float
        Least s with ``Q1 - s Q2 <= 0`` when ``Q2 >= 0``, largest s when
        ``Q2 <= 0``. When no finite threshold exists this is the extreme finite
        eigenvalue a generalized-eigenvalue routine would report (NaN if there
        is none) and ``certified`` is False.
    residual : float
        ``lambda_max(Q1 - value Q2) / scale`` (see :func:`inequality_residual`).
    certified : bool
        ``residual <= CERTIFICATE_RTOL`` and a finite threshold exists.
    n_infinite : int
    reason : str
        Empty when certified; otherwise why not.
    route : str
        The :attr:`PencilSpectrum.route` of the value (``"blocks"`` for
        :func:`block_threshold`).
    """

    value: float
    residual: float
    certified: bool
    n_infinite: int
    reason: str = ""
    route: str = ""

    _repr_fields = ("value", "residual", "certified", "n_infinite", "route")


def _check_pair(Q1, Q2):
    Q1 = real_array(Q1, "Q1", PencilError, copy=False)
    Q2 = real_array(Q2, "Q2", PencilError, copy=False)
    if Q1.ndim != 2 or Q1.shape[0] != Q1.shape[1]:
        raise PencilError(f"Q1 must be a square matrix; got shape {Q1.shape}")
    if Q2.shape != Q1.shape:
        raise PencilError(f"Q2 must have the shape of Q1 {Q1.shape}; got {Q2.shape}")
    for name, Q in (("Q1", Q1), ("Q2", Q2)):
        scale = frobenius(Q)
        # NaN and inf reach the norm; a finite matrix whose norm overflows is still checked
        if not np.isfinite(scale) and not np.all(np.isfinite(Q)):
            raise PencilError(f"{name} contains NaN or inf")
        asym = frobenius(Q - Q.T)
        if asym > SYMMETRY_RTOL * max(scale, TINY):
            raise PencilError(f"{name} must be symmetric; ||{name} - {name}'||_F = "
                              f"{asym:.3g} against ||{name}||_F = {scale:.3g}")
    return Q1, Q2


def _q2_sign(d, dscale, what):
    """Which eigenvalues d of Q2 are exact zeros (``|d| <= RANK_RTOL dscale``) and the sign of
    the rest; PencilError when both signs occur. ``dscale`` broadcasts against d."""
    zero = (np.abs(d) <= RANK_RTOL * np.maximum(dscale, TINY)) | (dscale <= 0)
    pos, neg = (d > 0) & ~zero, (d < 0) & ~zero
    if pos.any() and neg.any():
        raise PencilError(
            f"Q2 is indefinite ({what} from {d.min():.3g} to {d.max():.3g}); "
            "the pencil's definite side must be semidefinite of one sign")
    return zero, (-1 if neg.any() else 1)


def _certify(value, residual, n_infinite, null_definite, route):
    """The PencilThreshold of a value and its residual: certified iff a finite threshold exists
    (Q1 negative definite on the null space of Q2) and the residual is at most CERTIFICATE_RTOL."""
    if not null_definite:
        return PencilThreshold(
            value, residual, False, n_infinite,
            f"Q1 is not negative definite on the null space of Q2 ({n_infinite} infinite "
            "eigenvalues): no finite s gives Q1 - s Q2 <= 0; the finite value is not a certificate",
            route)
    certified = bool(residual <= CERTIFICATE_RTOL)
    reason = "" if certified else f"residual {residual:.3g} exceeds {CERTIFICATE_RTOL:g}"
    return PencilThreshold(value, residual, certified, n_infinite, reason, route)


def _extreme_eigh(M, N2=None, which=None, diagonal=False):
    """Eigenvalues of the symmetric-definite pencil (M, N2), N2 > 0; all or one extreme."""
    size = M.shape[0]
    if size == 0:
        return np.empty(0)
    if which is None:
        if N2 is None:
            return sla.eigh(M, eigvals_only=True, check_finite=False)
        if diagonal:
            s = 1.0 / np.sqrt(np.diagonal(N2))
            return sla.eigh(M * s[:, None] * s[None, :], eigvals_only=True, check_finite=False)
        return sla.eigh(M, N2, eigvals_only=True, check_finite=False)
    # One extreme eigenvalue: reduce to a standard symmetric problem.
    if N2 is None:
        C = M
    elif diagonal:
        s = 1.0 / np.sqrt(np.diagonal(N2))
        C = M * s[:, None] * s[None, :]
    else:
        L = sla.cholesky(N2, lower=True, check_finite=False)
        C = sla.solve_triangular(L, sla.solve_triangular(L, M, lower=True, check_finite=False).T,
                                 lower=True, check_finite=False)
        C = 0.5 * (C + C.T)
    return np.array([extreme_eigenvalue(C, which)])


def pencil_spectrum(Q1, Q2, which=None, q2_scale=None, equilibrate=False):
    """Finite generalized eigenvalues of the symmetric pencil ``Q1 - s Q2``.

    Parameters
    ----------
    Q1, Q2 : (m, m) array_like
        Symmetric. ``Q2`` definite of either sign, or semidefinite and singular.
    which : {None, "max", "min", "threshold"}
        Compute all finite eigenvalues (default) or only the largest or
        smallest; "threshold" is "max" when ``Q2 >= 0`` and "min" when ``Q2 <= 0``.
    q2_scale : float, optional
        Scale against which the null space of Q2 is judged (eigenvalues with
        ``|d| <= RANK_RTOL * q2_scale`` are exact zeros). Default ``max|d|``.
        Pass the size of the terms Q2 is made of when Q2 is a difference that
        may cancel, e.g. ``-(c1 He(Pc Ac) + 2 I)``: otherwise rounding noise
        would count as a (tiny) definite matrix.
    equilibrate : bool
        First apply the congruence ``E (.) E``, ``E = diag(e)``, ``e_i =
        |Q2_ii|^-1/2`` (``|Q1_ii|^-1/2`` where ``Q2_ii = 0``, 1 where both are
        zero), which keeps every eigenvalue: the null space of Q2 is then judged
        on ``E Q2 E`` (and ``q2_scale`` in its units, times the largest ``e_i^2``
        over the rows where ``Q2_ii != 0``). For pencils whose rows have different
        units (states of different orders of magnitude), where the small
        eigenvalues of an unscaled Q2 would count as zeros. Default False (Q2 as
        given).

    Returns
    -------
    PencilSpectrum

    Raises
    ------
    PencilError
        ``Q2`` indefinite or zero-and-``Q1``-singular, non-symmetric input, or a
        singular pencil (``det(Q1 - s Q2)`` identically zero).
    """
    return _spectrum(*_check_pair(Q1, Q2), which, q2_scale, equilibrate)


def _equilibrated_pair(Q1, Q2, q2_scale):
    """``(E Q1 E, E Q2 E, q2_scale)`` of ``pencil_spectrum(..., equilibrate=True)``."""
    d1, d2 = np.abs(np.diagonal(Q1)), np.abs(np.diagonal(Q2))
    d = np.where(d2 > 0, d2, d1)
    e = 1.0 / np.sqrt(np.where(d > 0, d, 1.0))
    if q2_scale is not None and np.any(d2 > 0):
        q2_scale = float(q2_scale) * float(np.max(e[d2 > 0]) ** 2)
    return Q1 * e[:, None] * e[None, :], Q2 * e[:, None] * e[None, :], q2_scale


def _spectrum(Q1, Q2, which, q2_scale, equilibrate=False):
    """:func:`pencil_spectrum` of a pair already checked by :func:`_check_pair`: the fast routes
    for a definite Q2 first, then the exact deflation of Q2's null space."""
    if equilibrate:
        Q1, Q2, q2_scale = _equilibrated_pair(Q1, Q2, q2_scale)
    size = Q1.shape[0]
    if 0 < size <= SMALL_EIGEN_SIZE:
        fast = _small_definite(Q1, Q2, which, q2_scale)
        if fast is not None:
            return fast
    diagonal = is_diagonal(Q2)
    if not diagonal and which is not None and size > SMALL_EIGEN_SIZE:
        # one extreme value: a Cholesky reduction costs a fraction of eigh(Q2) with vectors
        fast = _definite_extreme(Q1, Q2, which, q2_scale)
        if fast is not None:
            return fast
    return _deflated_spectrum(Q1, Q2, which, q2_scale, diagonal)


def _deflated_spectrum(Q1, Q2, which, q2_scale, diagonal):
    """The exact path: split along the range and null space of Q2, eliminate the null space."""
    if diagonal:
        d, V = np.diagonal(Q2).copy(), None
    else:   # numpy's LAPACK, as the eigenvalues below (extreme_eigenvalue: two thread pools)
        d, V = np.linalg.eigh(Q2)
    dscale = np.abs(d).max() if d.size else 0.0
    if q2_scale is not None:
        dscale = max(dscale, float(q2_scale))
    zero, sign = _q2_sign(d, np.float64(dscale), "eigenvalues")
    if which == "threshold":
        which = "max" if sign > 0 else "min"
    Q1rr, Q1r0, Q100 = _split_by_null_space(Q1, V, zero)
    Q2r = np.diag(d[~zero])
    if not zero.any():
        # Q2 definite: (sign*Q1, sign*Q2) is a symmetric-definite pencil with the same
        # eigenvalues in the same order.
        w = _extreme_eigh(sign * Q1rr, sign * Q2r, which, diagonal=True)
        return PencilSpectrum(np.sort(w), 0, sign, True)
    S, Q2r, n_inf, null_definite = _eliminate_null_space(Q1rr, Q1r0, Q100, Q2r,
                                                         np.linalg.norm(Q1))
    if S.shape[0] == 0:
        return PencilSpectrum(np.empty(0), n_inf, sign, null_definite)
    # range directions projected out: Q2r is no longer diagonal
    projected = n_inf > int(zero.sum())
    w = _extreme_eigh(sign * S, sign * Q2r, which, diagonal=not projected)
    return PencilSpectrum(np.sort(w), n_inf, sign, null_definite)


def _split_by_null_space(Q1, V, zero):
    """The blocks ``(Q1_rr, Q1_r0, Q1_00)`` of Q1 in the basis ``[range, null]`` of Q2 (the
    eigenvectors V, or the coordinate axes when Q2 is diagonal and V is None)."""
    if V is None:
        if not zero.any():
            return Q1, Q1[:, :0], Q1[:0, :0]   # nothing to deflate
        R_idx, Z_idx = np.flatnonzero(~zero), np.flatnonzero(zero)
        return Q1[np.ix_(R_idx, R_idx)], Q1[np.ix_(R_idx, Z_idx)], Q1[np.ix_(Z_idx, Z_idx)]
    R, Z = V[:, ~zero], V[:, zero]
    Q1R = Q1 @ R
    return R.T @ Q1R, Q1R.T @ Z, Z.T @ Q1 @ Z


def _eliminate_null_space(Q1rr, Q1r0, Q100, Q2r, q1scale):
    """Schur complement of the part of Q1 on null(Q2) where it is nonsingular; where it is
    singular, project out the coupled range directions (index-two infinite eigenvalues).

    Returns ``(S, Q2r, n_infinite, null_definite)``: the finite eigenvalues are those of the
    pencil ``(S, Q2r)``.
    """
    k = Q100.shape[0]
    Q100 = 0.5 * (Q100 + Q100.T)
    if is_diagonal(Q100):
        w0, W0 = np.diagonal(Q100).copy(), np.eye(k)
    else:
        w0, W0 = sla.eigh(Q100, check_finite=False)
    tol = RANK_RTOL * max(q1scale, TINY)
    nonsing = np.abs(w0) > tol
    null_definite = bool(np.all(nonsing) and np.all(w0 < 0))
    C0 = Q1r0 @ W0
    Cn, Cs = C0[:, nonsing], C0[:, ~nonsing]
    S = Q1rr - (Cn / w0[nonsing]) @ Cn.T
    S = 0.5 * (S + S.T)
    m = Cs.shape[1]
    if m == 0:
        return S, Q2r, k, null_definite
    # A rank-deficient coupling Cs leaves a common null vector of Q1 and Q2: a singular pencil.
    if Cs.shape[0] < m:
        raise PencilError(_singular_pencil(m, tol))
    U, sv, _ = sla.svd(Cs, full_matrices=True)
    if sv.min(initial=np.inf) <= tol:
        raise PencilError(_singular_pencil(m, tol))
    P = U[:, m:]
    return P.T @ S @ P, P.T @ Q2r @ P, k + m, null_definite


def _singular_pencil(m, tol):
    return (f"the pencil Q1 - s Q2 is singular: Q1 and Q2 share a null vector, so "
            f"det(Q1 - s Q2) is identically zero (numerically: Q1 on the null space of Q2 has "
            f"{m} eigenvalues within RANK_RTOL ||Q1||_F = {tol:.3g} of zero, and their coupling "
            f"to the range of Q2 has rank below {m})")


def _small_definite(Q1, Q2, which, q2_scale):
    """Small pencil whose Q2 is definite: ``Q2 = V diag(d) V'`` and the congruence with
    ``S = V |d|^-1/2`` turns ``(sign Q1, sign Q2)`` into the standard problem ``S' (sign Q1) S``,
    whose eigenvalues are those of the pencil (numpy's LAPACK wrapper: the paper's 8x8 pencils
    cost two small eigendecompositions). None when Q2 has a null space (the deflating path
    then decides)."""
    d, V = np.linalg.eigh(Q2)
    lo, hi = float(d[0]), float(d[-1])
    tol = RANK_RTOL * max(-lo, hi, float(q2_scale or 0.0))
    if lo > tol:
        sign = 1
    elif hi < -tol:
        sign = -1
    else:  # a null space or both signs: _q2_sign and the deflation decide
        return None
    S = V / np.sqrt(sign * d)
    w = np.linalg.eigvalsh(S.T @ (sign * Q1) @ S)  # reads one triangle: symmetric by construction
    if which == "threshold":
        which = "max" if sign > 0 else "min"
    if which is not None:
        w = w[-1:] if which == "max" else w[:1]
    return PencilSpectrum(w, 0, sign, True, "small-definite")


def _definite_extreme(Q1, Q2, which, q2_scale):
    """Pencil with a clearly definite, non-diagonal Q2: one extreme eigenvalue through
    the Cholesky factor ``sign Q2 = L L'`` and ``C = L^-1 (sign Q1) L^-T``, about a third
    of the cost of the eigendecomposition of Q2 that the exact path needs; None when Q2
    is not clearly definite (then the exact path decides).

    ``lambda_min(sign Q2)`` must exceed ``1.2 RANK_RTOL`` times ``||Q2||_F >= lambda_max``, so
    that no eigenvalue that the exact path would deflate as zero (``|d| <= RANK_RTOL max|d|``,
    d computed to about ``m u max|d|``, far inside the 20 % margin) takes this route. First by
    ``1 / ||L^-1||_F^2 = 1 / trace(Q2^-1)``, a lower bound that is free here but conservative
    by up to a factor m; failing that, by a second Cholesky factorization, of
    ``sign Q2 - sigma I`` with sigma a little above the floor, whose completion bounds
    ``lambda_min`` from below to within rounding (:func:`cholesky_upper_bound`).
    """
    d = np.diagonal(Q2)
    if np.all(d >= 0):
        sign = 1
    elif np.all(d <= 0):
        sign = -1
    else:
        raise PencilError("Q2 is indefinite (its diagonal has entries of both signs); "
                          "the pencil's definite side must be semidefinite of one sign")
    if which == "threshold":
        which = "max" if sign > 0 else "min"
    try:
        L = np.linalg.cholesky(sign * Q2)
    except np.linalg.LinAlgError:
        return None
    # numpy's LAPACK throughout, no scipy call in between (extreme_eigenvalue: two thread pools)
    Linv = tril_inverse(L)
    lmax_upper = max(frobenius(Q2), float(q2_scale or 0.0))
    floor = CHOLESKY_ROUTE_FLOOR * RANK_RTOL * lmax_upper
    if not 1.0 / frobenius(Linv) ** 2 > floor:
        # lambda_max(sigma I - sign Q2) = sigma - lambda_min(sign Q2) <= bound, if the
        # factorization completes. The bound is about 4 m u trace(Q2); when larger than
        # sigma - floor, exact path.
        sigma = CHOLESKY_ROUTE_SHIFT * floor
        bound = cholesky_upper_bound(sigma * np.eye(Q2.shape[0]) - sign * Q2, lmax_upper)
        if bound is None or not sigma - bound > floor:   # near-singular sides take the exact path
            return None
    if is_diagonal(Q1):
        C = (Linv * (sign * np.diagonal(Q1))) @ Linv.T
    else:
        C = Linv @ (sign * Q1) @ Linv.T
    C = 0.5 * (C + C.T)
    w = extreme_eigenvalue(C, which)
    return PencilSpectrum(np.array([w]), 0, sign, True, "cholesky")


def sigma(Q1, Q2):
    """All finite generalized eigenvalues of ``Q1 - s Q2``, ascending (docs/conventions.md §2)."""
    return pencil_spectrum(Q1, Q2).finite


def sigma_max(Q1, Q2):
    """Largest finite generalized eigenvalue of ``Q1 - s Q2`` (NaN if none is finite)."""
    w = pencil_spectrum(Q1, Q2, which="max").finite
    return float(w[-1]) if w.size else float("nan")


def sigma_min(Q1, Q2):
    """Smallest finite generalized eigenvalue of ``Q1 - s Q2`` (NaN if none is finite)."""
    w = pencil_spectrum(Q1, Q2, which="min").finite
    return float(w[0]) if w.size else float("nan")


def threshold(Q1, Q2, q2_scale=None, equilibrate=False):
    """Threshold of ``Q1 - s Q2 <= 0`` with its certificate.

    For ``Q2 >= 0`` the least such s (``sigma_max``), for ``Q2 <= 0`` the
    largest (``sigma_min``): the paper's Lemma (lemma-matrix), extended to a
    singular semidefinite ``Q2`` through the Schur complement.

    Parameters
    ----------
    Q1, Q2 : array_like
        Symmetric; ``Q2`` semidefinite of one sign.
    q2_scale : float, optional
        See :func:`pencil_spectrum`.
    equilibrate : bool
        See :func:`pencil_spectrum`. The residual is that of the given
        inequality either way.

    Returns
    -------
    PencilThreshold
        ``certified`` is False, with the reason, when ``Q1`` is not negative
        definite on the null space of ``Q2`` (then no finite s works), or when
        the rechecked residual (:func:`threshold_residual` of
        ``Q1 - value Q2 <= 0``) exceeds ``CERTIFICATE_RTOL``.
    """
    Q1a, Q2a = _check_pair(Q1, Q2)
    full = _spectrum(Q1a, Q2a, "threshold", q2_scale, equilibrate)
    sign = full.q2_sign
    w = full.finite
    if w.size == 0:
        return PencilThreshold(float("nan"), float("nan"), False, full.n_infinite,
                               "the pencil has no finite eigenvalue", full.route)
    value = float(w[-1] if sign > 0 else w[0])
    residual = float(threshold_residual(Q1a, -value * Q2a))
    return _certify(value, residual, full.n_infinite, full.null_definite, full.route)


# -- block-diagonal pencils (docs/conventions.md §6): split into their blocks ----------------

def _check_stack(Q, name, shape=None):
    Q = real_array(Q, name, PencilError, copy=False)
    if Q.ndim != 3 or Q.shape[1] != Q.shape[2]:
        raise PencilError(f"{name} must be a stack of square blocks, shape (m, k, k); "
                          f"got {Q.shape}")
    if shape is not None and Q.shape != shape:
        raise PencilError(f"{name} must have the shape of Q1 {shape}; got {Q.shape}")
    if not np.all(np.isfinite(Q)):
        raise PencilError(f"{name} contains NaN or inf")
    asym = np.linalg.norm(Q - Q.transpose(0, 2, 1), axis=(1, 2))
    size = np.linalg.norm(Q, axis=(1, 2))
    if np.any(asym > SYMMETRY_RTOL * np.maximum(size, TINY)):
        i = int(np.argmax(asym / np.maximum(size, TINY)))
        raise PencilError(f"{name} block {i} is not symmetric "
                          f"({asym[i]:.3g} against {size[i]:.3g})")
    return 0.5 * (Q + Q.transpose(0, 2, 1))


def block_threshold(Q1, Q2, counts=None, q2_scale=None):
    """Threshold of the block-diagonal pencil ``blockdiag(Q1_i) - s blockdiag(Q2_i) <= 0``.

    The threshold of a block-diagonal pencil is the extreme one over its
    blocks, and it exists iff it exists for every block. Blocks whose ``Q2_i``
    is clearly definite (smallest eigenvalue magnitude above ``CLEARLY_DEFINITE_FACTOR RANK_RTOL``
    times the largest) are solved together through batched Cholesky factors;
    the others one by one with the exact deflation of :func:`pencil_spectrum`.

    Parameters
    ----------
    Q1, Q2 : (m, k, k) array_like
        Stacks of symmetric blocks; every ``Q2_i`` semidefinite of one sign.
    counts : (m,) array_like, optional
        Multiplicity of each block (see :func:`block_inequality_residual`).
    q2_scale : float, optional
        See :func:`pencil_spectrum`.

    Returns
    -------
    PencilThreshold
        Its residual is :func:`block_inequality_residual` of ``Q1 - value Q2``,
        i.e. that of the assembled block-diagonal inequality.
    """
    Q1 = _check_stack(Q1, "Q1")
    Q2 = _check_stack(Q2, "Q2", Q1.shape)
    m, k, _ = Q1.shape
    counts = block_counts(counts, m)
    d = np.linalg.eigvalsh(Q2)
    dscale = np.abs(d).max(axis=1)
    if q2_scale is not None:
        dscale = np.maximum(dscale, float(q2_scale))
    zero, sign = _q2_sign(d, dscale[:, None], "block eigenvalues")
    clear = np.abs(d).min(axis=1) > CLEARLY_DEFINITE_FACTOR * RANK_RTOL * dscale
    values, n_inf, null_definite = [], 0, True
    if clear.any():
        L = np.linalg.cholesky(sign * Q2[clear])
        X = np.linalg.solve(L, sign * Q1[clear])
        C = np.linalg.solve(L, X.transpose(0, 2, 1))
        w = np.linalg.eigvalsh(0.5 * (C + C.transpose(0, 2, 1)))
        values.append(w[:, -1].max() if sign > 0 else w[:, 0].min())
    for i in np.flatnonzero(~clear):
        spec = pencil_spectrum(Q1[i], Q2[i], which="max" if sign > 0 else "min", q2_scale=q2_scale)
        n_inf += int(counts[i]) * spec.n_infinite
        null_definite = null_definite and spec.null_definite
        if spec.finite.size:
            values.append(spec.finite[-1] if sign > 0 else spec.finite[0])
    if not values:
        return PencilThreshold(float("nan"), float("nan"), False, n_inf,
                               "the pencil has no finite eigenvalue", "blocks")
    value = float(max(values) if sign > 0 else min(values))
    residual = block_inequality_residual(Q1, -value * Q2, counts=counts)
    return _certify(value, residual, n_inf, null_definite, "blocks")


