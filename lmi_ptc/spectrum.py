"""The spectrum of Lbar: exact eigenvalues or a rigorous enclosure (docs/conventions.md §1, §6).

``Ac = kron(I_N, A) - kron(Lbar, B K)`` is Hurwitz iff every block ``A - lambda_i B K`` is,
``lambda_i`` the eigenvalues of ``Lbar``. For a large network the eigenvalues are not needed one
by one: this module gives the two small pieces that prove the property from the spectrum's
extent alone.

* :func:`eigenvalue_enclosure` -- an interval ``[lower, upper]`` that contains every eigenvalue
  of ``network.lbar_sparse``, rigorously: the Collatz-Wielandt bounds of a positive vector,
  their floating-point rounding bounded explicitly. It costs one sparse LU factorization of Lbar
  and a few sparse products, never a dense N x N matrix.
* :func:`hurwitz_gains` -- the exact set of gains ``mu >= 0`` for which ``A - mu B K`` (the
  chain of integrators, (model)) is Hurwitz, a finite union of open intervals.

``ConsensusProblem`` proves Ac Hurwitz on a large network by ``enclosure ⊂ Hurwitz set``.

**The bounds.** ``Lbar`` is a symmetric Z-matrix, ``Lbar = s I - M`` with ``M >= 0``, and for any
``x > 0`` (Collatz-Wielandt)

* ``lambda_min(Lbar) >= min_k (Lbar x)_k / x_k`` (``rho(M) <= max_k (M x)_k / x_k``), tight for
  x the Perron vector of ``Lbar^-1``, which inverse iteration from ``x = 1`` approaches;
* ``lambda_max(Lbar) <= rho(|Lbar|) <= max_k (|Lbar| x)_k / x_k``, tight for x the Perron vector
  of ``|Lbar|``; ``x = 1`` gives Gershgorin's bound (the largest row sum of ``|Lbar|``).

**Rounding.** A computed row ``r_k = fl((Lbar x)_k)`` of ``m_k`` stored entries is within
``gamma(m_k) (|Lbar| |x|)_k`` of the exact one (``gamma(m) = m u / (1 - m u)``, u the unit
roundoff, Higham, *Accuracy and Stability of Numerical Algorithms*, §3.1), and the computed
``s_k = fl((|Lbar| x)_k)`` is at least ``(1 - gamma(m_k))`` times the exact one; so
``g_k = (m_k + 3) eps s_k + 4 m_k eta`` (eps = 2u, eta the smallest subnormal, for underflow)
bounds the error with room for its own rounding. The lower end is
``min_k (r_k - g_k) / x_k`` and the upper ``max_k (s_k + g_k) / x_k``, each quotient moved
outwards by ``2 eps`` relative and ``2 eta`` absolute for the rounding of the subtraction and the
division. The enclosure is thus of the matrix as stored, whatever the weights.
"""

from dataclasses import dataclass

import numpy as np
import scipy.sparse.linalg as spla

from ._results import Result
from ._validation import dense_memory, finite_array, nonnegative_real
from .exceptions import ModelError
from .tolerances import (DENSE_EIGEN_MAX_SIZE, HURWITZ_ROOT_RTOL, SPECTRUM_INVERSE_STEPS,
                         SPECTRUM_LANCZOS_MAXITER, SPECTRUM_LANCZOS_TOL, SPECTRUM_POLISH_STEPS,
                         SPECTRUM_POWER_STEPS, SPECTRUM_RTOL)

__all__ = ["EigenvalueEnclosure", "eigenvalue_enclosure", "HurwitzGains", "hurwitz_gains"]

_EPS = float(np.finfo(float).eps)
_ETA = float(np.finfo(float).smallest_subnormal)


# -- the enclosure --------------------------------------------------------------------------

@dataclass(frozen=True, repr=False)
class EigenvalueEnclosure(Result):
    """Every eigenvalue of ``Lbar`` lies in ``[lower, upper]`` (module docstring: how).

    Attributes
    ----------
    N : int
        Number of followers (the size of Lbar).
    lower, upper : float
        The bounds, rounding included.
    lower_method, upper_method : str
        The vector each bound comes from: ``"Collatz-Wielandt, x = 1"`` (for the upper end this
        is Gershgorin's bound), ``"Collatz-Wielandt, inverse iteration"``,
        ``"Collatz-Wielandt, Lanczos"``, ``"Collatz-Wielandt, power iteration"`` or
        ``"Collatz-Wielandt, dense eigenvector"``.
    """

    N: int
    lower: float
    upper: float
    lower_method: str
    upper_method: str

    _repr_fields = ("N", "lower", "upper", "lower_method", "upper_method")

    def contains(self, values):
        """Whether each of ``values`` lies in ``[lower, upper]`` (a bool array)."""
        values = np.asarray(values, dtype=float)
        return (values >= self.lower) & (values <= self.upper)


def eigenvalue_enclosure(network):
    """An interval that contains every eigenvalue of ``network.lbar_sparse``, rigorously.

    Parameters
    ----------
    network : Network

    Returns
    -------
    EigenvalueEnclosure
        ``lower <= lambda_1 <= ... <= lambda_N <= upper`` for the eigenvalues of Lbar as
        stored, floating-point rounding included (module docstring). The lower end comes from
        the best of ``x = 1``, inverse iteration with one sparse LU factorization of Lbar (at
        most ``SPECTRUM_INVERSE_STEPS`` steps) and, when that has not converged, Lanczos in
        shift-invert mode; the upper end from the better of Gershgorin and the Perron vector of
        ``|Lbar|`` (dense LAPACK up to ``DENSE_EIGEN_MAX_SIZE`` followers, above it
        ``SPECTRUM_POWER_STEPS`` steps of power iteration from ``x = 1``). The vectors up to
        ``DENSE_EIGEN_MAX_SIZE`` followers are dense LAPACK's; above it nothing dense is built.
        The factorization's cost is the fill of a sparse Cholesky of Lbar: small for paths,
        rings and geometric graphs, up to N^2 for graphs with many long-range edges.

    Raises
    ------
    ModelError
        ``network`` is not a :class:`~lmi_ptc.model.Network`.

    Examples
    --------
    >>> from lmi_ptc import Network
    >>> net = Network.path(5)
    >>> bool(eigenvalue_enclosure(net).contains(net.eigenvalues).all())
    True
    """
    from .model import Network
    if not isinstance(network, Network):
        raise ModelError(f"network must be a lmi_ptc.Network; got {type(network).__name__}")
    lbar = network.lbar_sparse
    lower, lower_method = max(_lower_candidates(lbar), key=lambda c: c[0])
    upper, upper_method = min(_upper_candidates(lbar), key=lambda c: c[0])
    return EigenvalueEnclosure(N=network.N, lower=lower, upper=upper, lower_method=lower_method,
                               upper_method=upper_method)


def _rounding(abs_lbar, x):
    """``(s, g)``: the computed ``s = |Lbar| x`` and the bound ``g`` of the rounding of a row of
    ``Lbar x`` or ``|Lbar| x`` (module docstring)."""
    s = abs_lbar @ x
    m = np.diff(abs_lbar.indptr).astype(float)
    return s, (m + 3.0) * _EPS * s + 4.0 * m * _ETA


def _outward(q, up):
    """``q`` moved outwards (up or down) by the rounding of the quotient that computed it."""
    if up:
        return np.where(q > 0, q * (1 + 2 * _EPS), q * (1 - 2 * _EPS)) + 2 * _ETA
    return np.where(q > 0, q * (1 - 2 * _EPS), q * (1 + 2 * _EPS)) - 2 * _ETA


def _lower_bound(lbar, x):
    """``min_k (Lbar x)_k / x_k`` rounded down: a lower bound of lambda_min(Lbar) (x > 0)."""
    _, g = _rounding(abs(lbar), x)
    return float(_outward((lbar @ x - g) / x, up=False).min())


def _upper_bound(abs_lbar, x):
    """``max_k (|Lbar| x)_k / x_k`` rounded up: an upper bound of rho(|Lbar|) (x > 0)."""
    s, g = _rounding(abs_lbar, x)
    return float(_outward((s + g) / x, up=True).max())


def _positive(x):
    """``x / max(x)`` when every entry of ``x`` is finite and > 0, else None."""
    if x is None or not np.all(np.isfinite(x)) or not np.all(x > 0):
        return None
    return x / x.max()


def _lower_candidates(lbar):
    """(bound, method) pairs for the lower end, each rigorous; the caller keeps the largest."""
    N = lbar.shape[0]
    out = [(_lower_bound(lbar, np.ones(N)), "Collatz-Wielandt, x = 1")]
    lu = spla.splu(lbar.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                   options={"SymmetricMode": True})
    x, converged = _inverse_iteration(lu, N)
    if x is not None:
        out.append((_lower_bound(lbar, x), "Collatz-Wielandt, inverse iteration"))
    if not converged:
        v, how = _lowest_eigenvector(lbar, lu)
        v = _polished(v, lu.solve)
        if v is not None:
            out.append((_lower_bound(lbar, v), f"Collatz-Wielandt, {how}"))
    return out


def _inverse_iteration(lu, N):
    """The last positive iterate of ``x <- Lbar^-1 x`` from ``x = 1`` (None if the first is not)
    and whether its ratios ``x_k / (Lbar^-1 x)_k`` agreed to ``SPECTRUM_RTOL``."""
    x, last = np.ones(N), None
    for _ in range(SPECTRUM_INVERSE_STEPS):
        y = _positive(lu.solve(x))
        if y is None:
            return last, False
        ratio, last, x = x / y, y, y   # the ratios up to the normalization of y
        if _agree(ratio):
            return last, True
    return last, False


def _agree(ratio):
    return (ratio.max() - ratio.min()) <= SPECTRUM_RTOL * ratio.min()


def _polished(v, step):
    """``v`` (its absolute value) after ``SPECTRUM_POLISH_STEPS`` steps ``v <- step(v)``,
    normalized, or None when it is not positive."""
    if v is None:
        return None
    v = np.abs(v)
    for _ in range(SPECTRUM_POLISH_STEPS):
        v = step(v)
        v = v / np.max(np.abs(v)) if np.all(np.isfinite(v)) and np.any(v) else v
    return _positive(v)


def _lowest_eigenvector(lbar, lu):
    """An eigenvector of lambda_min(Lbar) and how it was computed (None if Lanczos fails)."""
    N = lbar.shape[0]
    if N <= DENSE_EIGEN_MAX_SIZE:
        return _dense_eigenvector(lbar, 0), "dense eigenvector"
    op = spla.LinearOperator(lbar.shape, matvec=lu.solve, dtype=float)
    try:
        _, v = spla.eigsh(lbar, k=1, sigma=0.0, which="LM", OPinv=op, v0=np.ones(N),
                          tol=SPECTRUM_LANCZOS_TOL, maxiter=SPECTRUM_LANCZOS_MAXITER)
    except spla.ArpackNoConvergence as exc:
        v = exc.eigenvectors if exc.eigenvectors.size else None
    return (None if v is None else v[:, 0]), "Lanczos"


def _dense_eigenvector(M, which):
    """Column ``which`` of the eigenvectors of the small sparse ``M``, by dense LAPACK."""
    N = M.shape[0]
    dense_memory(4, N, f"N = {N} followers", "the enclosure's dense eigenvectors")
    return np.linalg.eigh(M.toarray())[1][:, which]


def _upper_candidates(lbar):
    """(bound, method) pairs for the upper end, each rigorous; the caller keeps the smallest."""
    abs_lbar = abs(lbar)
    N = lbar.shape[0]
    out = [(_upper_bound(abs_lbar, np.ones(N)), "Collatz-Wielandt, x = 1")]
    if N <= DENSE_EIGEN_MAX_SIZE:
        v = _dense_eigenvector(abs_lbar, -1)
        v, how = _polished(v, lambda w: abs_lbar @ w), "dense eigenvector"
    else:
        v, how = _power_iteration(abs_lbar, N), "power iteration"
    if v is not None:
        out.append((_upper_bound(abs_lbar, v), f"Collatz-Wielandt, {how}"))
    return out


def _power_iteration(abs_lbar, N):
    """``x <- |Lbar| x`` from ``x = 1``, ``SPECTRUM_POWER_STEPS`` times (each step can only
    lower the Collatz-Wielandt bound), normalized; None if it stops being positive."""
    x = np.ones(N)
    for _ in range(SPECTRUM_POWER_STEPS):
        x = _positive(abs_lbar @ x)
        if x is None:
            return None
    return x


# -- the Hurwitz gains ----------------------------------------------------------------------

@dataclass(frozen=True, repr=False)
class HurwitzGains(Result):
    """The gains ``mu >= 0`` for which ``A - mu B K`` has every eigenvalue in ``Re s < -margin``.

    Attributes
    ----------
    K : tuple of float
        The gain row.
    margin : float
        The half-plane is ``Re s < -margin`` (0: Hurwitz).
    boundaries : tuple of float
        The gains ``mu >= 0`` at which a root of ``s^n + mu q(s)`` lies on ``Re s = -margin``
        (``mu = 0`` always: ``s^n`` has its roots at 0), ascending.
    intervals : tuple of (float, float)
        The set, as disjoint open intervals ``(low, high)``, ascending; ``high`` may be inf.
    """

    K: tuple
    margin: float
    boundaries: tuple
    intervals: tuple

    _repr_fields = ("K", "margin", "intervals")

    def contains(self, mu):
        """Whether each gain of ``mu`` lies in the set (a bool array)."""
        mu = np.asarray(mu, dtype=float)
        inside = np.zeros(mu.shape, dtype=bool)
        for low, high in self.intervals:
            inside |= (mu > low) & (mu < high)
        return inside

    def meets(self, lower, upper):
        """Whether the set has a gain in ``[lower, upper]``."""
        return any(low < upper and lower < high for low, high in self.intervals)

    def interval_containing(self, lower, upper):
        """The interval of the set that contains all of ``[lower, upper]``, or None."""
        for low, high in self.intervals:
            if low < lower and upper < high:
                return (low, high)
        return None

    def summary_rows(self):
        rows = [("K", list(self.K)), ("margin", self.margin)]
        return rows + [("intervals", "; ".join(f"({lo:.6g}, {hi:.6g})"
                                                for lo, hi in self.intervals) or "none")]


def hurwitz_gains(A, B, K, *, margin=0.0):
    """The exact set of ``mu >= 0`` for which ``A - mu B K`` is Hurwitz, as open intervals.

    For the chain of integrators (``A`` the shift, ``B = e_n``, (model)) the characteristic
    polynomial is ``s^n + mu q(s)`` with ``q(s) = k_1 + k_2 s + ... + k_n s^(n-1)``. A root lies
    on the line ``s = -margin + j w`` iff ``mu = -(s^n) / q(s)`` is real there, a real polynomial
    equation in ``w`` (even in w, so solved in ``w^2``); those ``mu >= 0`` and ``mu = 0`` split
    ``[0, inf)`` into pieces on which the number of roots in ``Re s < -margin`` is constant, and
    one eigenvalue test inside each piece decides it. Nothing is sampled: the set is exact up to
    the floating-point accuracy of those polynomial roots (a root counts as real within
    ``HURWITZ_ROOT_RTOL``; a spurious boundary only splits an interval, and neighbours that are
    both Hurwitz across a boundary that is Hurwitz too are joined again).

    Parameters
    ----------
    A : (n, n) array_like
        The shift (ones on the superdiagonal), as :func:`~lmi_ptc.model.chain_of_integrators`.
    B : (n, 1) array_like
        ``e_n``.
    K : (n,) or (1, n) array_like
        The gain row.
    margin : float, optional
        Ask every eigenvalue to have real part below ``-margin`` (>= 0; default 0, Hurwitz).
        ``ConsensusProblem`` passes ``HURWITZ_ATOL``, its own definition of Hurwitz.

    Returns
    -------
    HurwitzGains

    Raises
    ------
    ModelError
        ``A`` is not the shift, ``B`` not ``e_n``, ``K`` not a finite row of length n, a bad
        margin.

    Examples
    --------
    >>> from lmi_ptc.model import chain_of_integrators
    >>> n = 2
    >>> A, B, _ = chain_of_integrators(n)
    >>> hurwitz_gains(A, B, [8.0, 9.0]).intervals
    ((0.0, inf),)
    """
    k = _chain_gain(A, B, K)
    margin = nonnegative_real(margin, "margin")
    a, q = _shifted_polynomials(k, margin)
    boundaries = _crossing_gains(a, q)
    intervals = _stable_pieces(boundaries, lambda mu: _is_hurwitz(k, mu, margin))
    return HurwitzGains(K=tuple(k.tolist()), margin=margin, boundaries=tuple(boundaries),
                        intervals=tuple(intervals))


def _chain_gain(A, B, K):
    """K as a flat array, after checking that (A, B) is the chain of integrators."""
    from .model import chain_of_integrators
    A = finite_array(A, "A", ndim=2)
    n = A.shape[0]
    if n < 1 or A.shape != (n, n):
        raise ModelError(f"A must be a square n x n matrix, n >= 1; got shape {A.shape}")
    shift, e_n, _ = chain_of_integrators(n)
    if not np.array_equal(A, shift):
        raise ModelError("A must be the n x n shift of the chain of integrators (ones on the "
                         "superdiagonal, lmi_ptc.model.chain_of_integrators)")
    B = finite_array(B, "B")
    if B.size != n or not np.array_equal(B.reshape(n, 1), e_n):
        raise ModelError(f"B must be e_{n} (shape ({n}, 1)), as chain_of_integrators({n}) gives")
    k = finite_array(K, "K")
    if k.size != n or k.ndim > 2 or (k.ndim == 2 and k.shape[0] != 1):
        raise ModelError(f"K must be a row of length n = {n}; got shape {k.shape}")
    return k.ravel().copy()


def _shifted_polynomials(k, margin):
    """``a(z) = (z - margin)^n`` and ``q(z - margin)``, so that ``Re s < -margin`` is
    ``Re z < 0``."""
    P = np.polynomial.Polynomial
    shift = P([-margin, 1.0])
    q = sum((kj * shift ** j for j, kj in enumerate(k)), P([0.0]))
    return shift ** len(k), q


def _on_axis(c):
    """Real and imaginary parts of ``c(j w)`` as polynomials in w."""
    P = np.polynomial.Polynomial
    powers = np.arange(c.coef.size) % 4
    return (P(c.coef * np.array([1, 0, -1, 0])[powers]),
            P(c.coef * np.array([0, 1, 0, -1])[powers]))


def _crossing_gains(a, q):
    """The gains ``mu >= 0`` at which ``a + mu q`` has a root on the imaginary axis, and 0."""
    (ar, ai), (qr, qi) = _on_axis(a), _on_axis(q)
    f = (ai * qr - ar * qi).coef     # Im(a(jw) conj(q(jw))): odd in w, f(w) = w g(w^2)
    g = np.polynomial.Polynomial(f[1::2])
    nus = g.roots() if np.any(g.coef) else np.array([])
    real = np.abs(nus.imag) <= HURWITZ_ROOT_RTOL * (1 + np.abs(nus))
    nus = nus.real[real & (nus.real >= -HURWITZ_ROOT_RTOL * (1 + np.abs(nus)))]
    gains = {0.0}
    for w in np.r_[0.0, np.sqrt(np.maximum(nus, 0.0))]:
        qv = q(1j * w)
        if qv != 0:
            mu = float((-a(1j * w) / qv).real)
            if np.isfinite(mu) and mu > 0:
                gains.add(mu)
    return sorted(gains)


def _stable_pieces(boundaries, hurwitz):
    """The open intervals between consecutive boundaries (the last one to inf) on which
    ``hurwitz`` holds at an interior point, neighbours joined across a boundary that passes."""
    edges = list(boundaries) + [np.inf]
    pieces = []
    for low, high in zip(edges[:-1], edges[1:]):
        if not hurwitz(2 * low + 1 if np.isinf(high) else 0.5 * (low + high)):
            continue
        if pieces and pieces[-1][1] == low and hurwitz(low):
            pieces[-1] = (pieces[-1][0], high)
        else:
            pieces.append((low, high))
    return [(float(lo), float(hi)) for lo, hi in pieces]


def _is_hurwitz(k, mu, margin):
    """Every eigenvalue of the companion ``A - mu e_n K`` has real part below ``-margin``."""
    n = k.size
    companion = np.eye(n, k=1)
    companion[-1] -= mu * k
    return bool(np.linalg.eigvals(companion).real.max() < -margin)
