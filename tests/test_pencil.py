"""Pencil routines against the roots of det(Q1 - s Q2), including singular Q2."""

import numpy as np
import pytest

from lmi_ptc import PencilError
from lmi_ptc.pencil import (inequality_residual, lambda_max, pencil_spectrum, sigma, sigma_max,
                            sigma_min, threshold)
from lmi_ptc.tolerances import CERTIFICATE_RTOL


def det_roots(Q1, Q2):
    """Real roots and degree of the polynomial det(Q1 - s Q2), by exact interpolation.

    det(Q1 - s Q2) has degree <= m; it is sampled at m + 1 Chebyshev nodes and
    the interpolating polynomial's roots are returned.
    """
    m = Q1.shape[0]
    nodes = 3.0 * np.cos(np.pi * (np.arange(m + 1) + 0.5) / (m + 1))
    vals = [np.linalg.det(Q1 - s * Q2) for s in nodes]
    coef = np.polynomial.chebyshev.chebfit(nodes / 3.0, vals, m)
    poly = np.polynomial.Chebyshev(coef, domain=[-3, 3], window=[-1, 1]).convert(kind=np.polynomial.Polynomial)
    c = poly.coef
    scale = np.abs(c).max()
    deg = max(k for k in range(len(c)) if abs(c[k]) > 1e-9 * scale)
    roots = np.polynomial.Polynomial(c[:deg + 1]).roots()
    return np.sort(roots.real), deg


def _sym(rng, m):
    X = rng.standard_normal((m, m))
    return X + X.T


@pytest.mark.parametrize("seed", range(4))
def test_definite_pencils_match_det_roots(seed):
    rng = np.random.default_rng(seed)
    Q1 = _sym(rng, 4)
    Y = rng.standard_normal((4, 4))
    Q2 = Y @ Y.T + np.eye(4)
    roots, deg = det_roots(Q1, Q2)
    assert deg == 4
    np.testing.assert_allclose(sigma(Q1, Q2), roots, rtol=1e-6, atol=1e-8)
    # Negative definite side: same eigenvalues of s with -Q2 and -s.
    np.testing.assert_allclose(sigma(Q1, -Q2), np.sort(-roots), rtol=1e-6, atol=1e-8)
    assert sigma_max(Q1, Q2) == pytest.approx(roots[-1], rel=1e-9)
    assert sigma_min(Q1, Q2) == pytest.approx(roots[0], rel=1e-9)


def test_diagonal_semidefinite_q2_deflates_exactly():
    Q1 = np.array([[1.0, 2, 0], [2, 3, 1], [0, 1, -2]])
    Q2 = np.diag([1.0, 2, 0])
    spec = pencil_spectrum(Q1, Q2)
    roots, deg = det_roots(Q1, Q2)
    assert deg == 2 and spec.n_infinite == 1
    np.testing.assert_allclose(spec.finite, roots, rtol=1e-9)
    assert spec.null_definite


@pytest.mark.parametrize("seed", range(3))
def test_rotated_semidefinite_q2(seed):
    rng = np.random.default_rng(10 + seed)
    Y = rng.standard_normal((5, 3))
    Q2 = Y @ Y.T  # rank 3, not diagonal
    Q1 = _sym(rng, 5)
    spec = pencil_spectrum(Q1, Q2)
    roots, deg = det_roots(Q1, Q2)
    assert spec.n_infinite == 5 - deg == 2
    np.testing.assert_allclose(spec.finite, roots, rtol=1e-6, atol=1e-8)


def test_index_two_infinite_eigenvalues():
    # Q1 is singular on null(Q2): one finite eigenvalue and two infinite ones.
    Q1 = np.array([[1.0, 0, 1], [0, 2, 0], [1, 0, 0]])
    Q2 = np.diag([1.0, 1, 0])
    spec = pencil_spectrum(Q1, Q2)
    roots, deg = det_roots(Q1, Q2)
    assert deg == 1 and spec.n_infinite == 2
    np.testing.assert_allclose(spec.finite, roots)
    assert not spec.null_definite


def test_zero_q2_all_infinite():
    spec = pencil_spectrum(np.diag([1.0, 2.0]), np.zeros((2, 2)))
    assert spec.finite.size == 0 and spec.n_infinite == 2


def test_singular_pencil_raises():
    with pytest.raises(PencilError, match="singular"):
        pencil_spectrum(np.diag([1.0, 0.0]), np.diag([1.0, 0.0]))
    with pytest.raises(PencilError, match="singular"):
        pencil_spectrum(np.zeros((2, 2)), np.zeros((2, 2)))


def test_indefinite_q2_raises():
    with pytest.raises(PencilError, match="indefinite"):
        sigma(np.eye(2), np.diag([1.0, -1.0]))


def test_bad_input_raises():
    with pytest.raises(PencilError, match="symmetric"):
        sigma(np.array([[0.0, 1.0], [0.0, 0.0]]), np.eye(2))
    with pytest.raises(PencilError, match="shape"):
        sigma(np.eye(2), np.eye(3))
    with pytest.raises(PencilError, match="NaN"):
        sigma(np.array([[np.nan, 0], [0, 1.0]]), np.eye(2))


def test_threshold_positive_side_is_least_value():
    rng = np.random.default_rng(3)
    Q1 = _sym(rng, 4)
    Q2 = np.diag([1.0, 2.0, 3.0, 4.0])
    t = threshold(Q1, Q2)
    assert t.certified and abs(t.residual) <= CERTIFICATE_RTOL
    # a little below the threshold the inequality fails: the value is the least one
    assert inequality_residual(Q1, -(t.value - 1e-3) * Q2) > CERTIFICATE_RTOL


def test_threshold_negative_side_is_largest_value():
    rng = np.random.default_rng(4)
    Y = rng.standard_normal((3, 3))
    H = -(Y @ Y.T + np.eye(3))
    Hbar = np.diag(np.diag(H))
    t = threshold(H, Hbar)   # (59-A): largest delta with H - delta Hbar <= 0
    assert t.certified and 0 < t.value <= 1
    assert inequality_residual(H, -(t.value + 1e-3) * Hbar) > CERTIFICATE_RTOL


def test_threshold_singular_side_schur_complement():
    # the (c) pencil shape: Q2 = blockdiag(M, 0), Q1 = [[0, X'], [X, N]] with N < 0
    X = np.array([[1.0, 2.0], [0.5, -1.0]])
    M = np.diag([2.0, 3.0])
    Nn = -np.diag([1.0, 4.0])
    Q1 = np.block([[np.zeros((2, 2)), X.T], [X, Nn]])
    Q2 = np.block([[M, np.zeros((2, 2))], [np.zeros((2, 2)), np.zeros((2, 2))]])
    t = threshold(Q1, Q2)
    expected = np.linalg.eigvalsh(np.diag(M.diagonal() ** -0.5) @ (X.T @ np.linalg.solve(-Nn, X))
                                  @ np.diag(M.diagonal() ** -0.5)).max()
    assert t.certified and t.n_infinite == 2
    assert t.value == pytest.approx(expected, rel=1e-12)


def test_threshold_without_finite_certificate_is_flagged():
    Q1 = np.array([[1.0, 2, 0], [2, 3, 1], [0, 1, 2]])  # Q1 > 0 on null(Q2)
    t = threshold(Q1, np.diag([1.0, 2, 0]))
    assert not t.certified and "null space" in t.reason
    assert np.isfinite(t.value)  # the number a generic routine would give, marked


def test_q2_scale_treats_cancellation_noise_as_zero():
    Q1 = np.diag([1.0, 2.0])
    noise = np.diag([3e-15, -1e-15])
    with pytest.raises(PencilError):
        pencil_spectrum(Q1, noise)  # judged against itself, noise is indefinite
    spec = pencil_spectrum(Q1, noise, q2_scale=2.0)
    assert spec.n_infinite == 2 and spec.finite.size == 0


def test_lambda_max_and_residual():
    M = np.array([[2.0, 1.0], [1.0, 2.0]])
    assert lambda_max(M) == pytest.approx(3.0)
    assert inequality_residual(-np.eye(2), 0.5 * np.eye(2)) == pytest.approx(-0.5 / np.sqrt(2))


def test_large_size_paths_agree_with_dense(monkeypatch):
    """Lanczos extreme eigenvalues and the Cholesky-reduced pencil path, forced on a small case."""
    import lmi_ptc.eigen as eigen
    import lmi_ptc.pencil as pencil
    rng = np.random.default_rng(7)
    Q1 = _sym(rng, 60)
    Y = rng.standard_normal((60, 60))
    Q2 = Y @ Y.T + 0.5 * np.eye(60)
    dense_max, dense_min = sigma_max(Q1, Q2), sigma_min(Q1, -Q2)
    dense_res = inequality_residual(Q1, -dense_max * Q2)
    monkeypatch.setattr(eigen, "DENSE_EIGEN_MAX_SIZE", 10)
    assert pencil.extreme_eigenvalue(Q1, "max") == pytest.approx(np.linalg.eigvalsh(Q1)[-1], rel=1e-10)
    assert pencil.extreme_eigenvalue(Q1, "min") == pytest.approx(np.linalg.eigvalsh(Q1)[0], rel=1e-10)
    assert sigma_max(Q1, Q2) == pytest.approx(dense_max, rel=1e-9)
    assert sigma_min(Q1, -Q2) == pytest.approx(dense_min, rel=1e-9)
    t = threshold(Q1, Q2)
    assert t.certified and t.value == pytest.approx(dense_max, rel=1e-9)
    assert abs(inequality_residual(Q1, -dense_max * Q2) - dense_res) <= 1e-10
    with pytest.raises(PencilError, match="indefinite"):
        sigma_max(Q1, Q2 - np.diag(np.r_[np.zeros(59), 1e3]))


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_cholesky_route_above_small_size_equals_the_full_spectrum(sign, monkeypatch):
    """Above SMALL_EIGEN_SIZE one extreme eigenvalue of a pencil with a clearly definite,
    non-diagonal Q2 comes from the Cholesky reduction; the full spectrum (which=None) still
    comes from the eigendecomposition of Q2. A nearly singular Q2 is left to the deflation."""
    rng = np.random.default_rng(11)
    m = 80
    Q1 = _sym(rng, m)
    Y = rng.standard_normal((m, m))
    Q2 = sign * (Y @ Y.T + 0.1 * np.eye(m))
    full = pencil_spectrum(Q1, Q2).finite
    expected = full[-1] if sign > 0 else full[0]
    spec = pencil_spectrum(Q1, Q2, which="threshold")
    assert spec.finite[0] == pytest.approx(expected, rel=1e-9) and spec.route == "cholesky"
    t = threshold(Q1, Q2)
    assert t.certified and t.value == pytest.approx(expected, rel=1e-9) and t.route == "cholesky"
    assert pencil_spectrum(Q1, Q2).route == "deflation"
    V = np.linalg.qr(Y)[0]
    d = np.r_[1e-15, rng.uniform(1.0, 2.0, m - 1)]   # one (rotated) null direction of Q2
    spec = pencil_spectrum(Q1, sign * (V * d) @ V.T, which="threshold")
    assert spec.n_infinite == 1 and spec.route == "deflation"


def test_tril_inverse_by_blocks_equals_triangular_solve():
    """The blocked inverse (recursing above 128) against LAPACK's triangular solve."""
    import scipy.linalg as sla
    from lmi_ptc.eigen import tril_inverse
    rng = np.random.default_rng(17)
    m = 300
    Y = rng.standard_normal((m, m))
    L = np.linalg.cholesky(Y @ Y.T / m + 0.5 * np.eye(m))
    inv = tril_inverse(L)
    ref = sla.solve_triangular(L, np.eye(m), lower=True)
    assert np.abs(inv - ref).max() <= 1e-12 * np.abs(ref).max()
    assert np.all(np.triu(inv, 1) == 0.0)


@pytest.mark.parametrize("small, route", [(1e-9, True), (8e-10, False)])
def test_cholesky_route_tight_definiteness_test(small, route, monkeypatch):
    """Half of Q2's eigenvalues at ``small``: the free trace bound cannot tell Q2 from singular, a
    shifted Cholesky factorization can when lambda_min clears 1.25 x 1.2 RANK_RTOL ||Q2||_F
    (9.5e-10 here); otherwise the exact path decides (it deflates nothing: small > RANK_RTOL)."""
    rng = np.random.default_rng(13)
    m = 80
    V = np.linalg.qr(rng.standard_normal((m, m)))[0]
    Q2 = (V * np.r_[np.full(40, small), np.ones(40)]) @ V.T
    Q2 = 0.5 * (Q2 + Q2.T)
    Q1 = _sym(rng, m)
    expected = pencil_spectrum(Q1, Q2).finite[-1]
    t = threshold(Q1, Q2)
    assert (t.route == "cholesky") == route
    assert t.certified and t.n_infinite == 0 and t.value == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize("m", [6, 120])
def test_equilibrate_undoes_badly_scaled_rows(m):
    """A congruence by a diagonal keeps every eigenvalue: with rows scaled over fourteen decades
    the given Q2's small eigenvalues count as zeros (the pencil is refused as singular), while
    equilibrate=True recovers the spectrum and the certified threshold of the unscaled pencil."""
    rng = np.random.default_rng(3)
    Y = rng.standard_normal((m, m))
    M2 = Y @ Y.T / m + 0.5 * np.eye(m)
    M1 = _sym(rng, m)
    E = np.logspace(-7, 7, m)
    Q1, Q2 = E[:, None] * M1 * E[None, :], E[:, None] * M2 * E[None, :]
    with pytest.raises(PencilError, match="singular"):
        threshold(Q1, Q2)
    ref = threshold(M1, M2)
    t = threshold(Q1, Q2, equilibrate=True)
    assert t.certified and t.n_infinite == 0 and t.value == pytest.approx(ref.value, rel=1e-9)
    spec = pencil_spectrum(Q1, Q2, equilibrate=True)
    np.testing.assert_allclose(spec.finite, pencil_spectrum(M1, M2).finite, rtol=1e-8, atol=1e-10)


def test_equilibrate_keeps_exact_null_spaces_and_q2_scale():
    """A singular side keeps its exact null space (rows with Q2_ii = 0 are scaled by Q1_ii), and
    q2_scale still turns cancellation noise into zeros after the scaling."""
    rng = np.random.default_rng(5)
    k = 5
    F = rng.uniform(0.5, 2.0, (k, k))
    Q1 = np.block([[np.zeros((k, k)), F.T], [F, -np.diag(rng.uniform(1.0, 2.0, k))]])
    Q2 = np.block([[np.diag(rng.uniform(1.0, 3.0, k)), np.zeros((k, k))], [np.zeros((k, k)), np.zeros((k, k))]])
    plain, scaled = threshold(Q1, Q2), threshold(Q1, Q2, equilibrate=True)
    assert plain.certified and scaled.certified and scaled.n_infinite == plain.n_infinite == k
    assert scaled.value == pytest.approx(plain.value, rel=1e-10)
    np.testing.assert_allclose(pencil_spectrum(Q1, Q2, equilibrate=True).finite, pencil_spectrum(Q1, Q2).finite,
                               rtol=1e-10)
    noise = np.diag([3e-15, -1e-15])
    spec = pencil_spectrum(np.diag([1.0, 2.0]), noise, q2_scale=2.0, equilibrate=True)
    assert spec.n_infinite == 2 and spec.finite.size == 0


@pytest.mark.parametrize("seed", range(3))
def test_small_definite_path_equals_general_path(seed, monkeypatch):
    """Below SMALL_EIGEN_SIZE a definite Q2 goes through one eigendecomposition of Q2 and a
    congruence; with that path switched off the deflating path must give the same spectrum."""
    import lmi_ptc.pencil as pencil
    rng = np.random.default_rng(seed)
    Q1 = _sym(rng, 12)
    Y = rng.standard_normal((12, 12))
    cases = [Y @ Y.T + 0.1 * np.eye(12), -(Y @ Y.T + 0.1 * np.eye(12)), np.diag(rng.uniform(0.5, 2.0, 12))]
    fast = [(pencil_spectrum(Q1, Q2), pencil_spectrum(Q1, Q2, which="threshold")) for Q2 in cases]
    monkeypatch.setattr(pencil, "SMALL_EIGEN_SIZE", 0)
    for (all_fast, thr_fast), Q2 in zip(fast, cases):
        ref = pencil_spectrum(Q1, Q2)
        assert all_fast.q2_sign == ref.q2_sign and all_fast.n_infinite == 0 and all_fast.null_definite
        np.testing.assert_allclose(all_fast.finite, ref.finite, rtol=1e-9, atol=1e-12)
        expected = ref.finite[-1] if ref.q2_sign > 0 else ref.finite[0]
        assert thr_fast.finite.size == 1 and thr_fast.finite[0] == pytest.approx(expected, rel=1e-9)


def test_small_path_leaves_singular_and_indefinite_sides_to_the_deflation():
    Q1 = np.diag([-1.0, 2.0, -3.0])
    spec = pencil_spectrum(Q1, np.diag([1.0, 1e-14, 2.0]))  # a null direction: deflated, not inverted
    assert spec.n_infinite == 1 and spec.null_definite is False
    np.testing.assert_allclose(spec.finite, [-1.5, -1.0])
    with pytest.raises(PencilError, match="indefinite"):
        pencil_spectrum(Q1, np.diag([1.0, -1.0, 2.0]))


@pytest.mark.parametrize("seed", range(3))
def test_threshold_residual_bound_covers_the_exact_residual(seed, monkeypatch):
    """Above SMALL_EIGEN_SIZE a threshold's residual may be the Cholesky bound: never below the
    exact residual, of the order of rounding at the threshold, and the exact positive value
    (the factorization fails) when the inequality is violated."""
    import lmi_ptc.eigen as eigen
    import lmi_ptc.pencil as pencil
    from lmi_ptc.pencil import threshold_residual
    rng = np.random.default_rng(seed)
    m = 40
    Q1 = _sym(rng, m)
    Y = rng.standard_normal((m, m))
    Q2 = Y @ Y.T + 0.1 * np.eye(m)
    value = sigma_max(Q1, Q2)
    exact = inequality_residual(Q1, -value * Q2)
    monkeypatch.setattr(pencil, "SMALL_EIGEN_SIZE", 4)
    monkeypatch.setattr(eigen, "SMALL_EIGEN_SIZE", 4)
    bound = threshold_residual(Q1, -value * Q2)
    assert exact <= bound <= 1e-12
    assert threshold(Q1, Q2).certified and threshold(Q1, Q2).residual == pytest.approx(bound)
    low = 0.999 * value if value > 0 else 1.001 * value
    violated = threshold_residual(Q1, -low * Q2)
    assert violated == pytest.approx(inequality_residual(Q1, -low * Q2), rel=1e-9)
    assert violated > CERTIFICATE_RTOL


def _blockdiag(stack, counts=None):
    import scipy.linalg as sla
    counts = [1] * len(stack) if counts is None else counts
    return sla.block_diag(*[b for b, k in zip(stack, counts) for _ in range(k)])


@pytest.mark.parametrize("seed", range(3))
def test_block_threshold_equals_assembled_pencil(seed):
    from lmi_ptc.pencil import block_inequality_residual, block_threshold
    rng = np.random.default_rng(seed)
    k, m = 3, 5
    Q1 = np.array([_sym(rng, k) for _ in range(m)])
    Y = rng.standard_normal((m, k, k))
    Q2 = Y @ Y.transpose(0, 2, 1) + 0.1 * np.eye(k)
    counts = [1, 3, 1, 2, 1]
    t = block_threshold(Q1, Q2, counts=counts)
    full = threshold(_blockdiag(Q1, counts), _blockdiag(Q2, counts))
    assert t.certified and full.certified
    assert t.value == pytest.approx(full.value, rel=1e-10)
    # the block residual is that of the assembled block-diagonal inequality
    assert block_inequality_residual(Q1, -t.value * Q2, counts=counts) == pytest.approx(
        inequality_residual(_blockdiag(Q1, counts), -t.value * _blockdiag(Q2, counts)), abs=1e-13)
    below = block_inequality_residual(Q1, -0.9 * t.value * Q2, counts=counts)
    assert below > CERTIFICATE_RTOL   # a value below the threshold does not satisfy the inequality


def test_block_threshold_deflates_singular_blocks_and_flags():
    from lmi_ptc.pencil import block_threshold
    # block 0 definite, block 1 has a singular Q2 with Q1 negative on its null space
    Q1 = np.array([[[1.0, 0.0], [0.0, 2.0]], [[1.0, 1.0], [1.0, -1.0]]])
    Q2 = np.array([np.eye(2), np.diag([1.0, 0.0])])
    t = block_threshold(Q1, Q2)
    full = threshold(_blockdiag(Q1), _blockdiag(Q2))
    assert t.certified and t.n_infinite == full.n_infinite == 1
    assert t.value == pytest.approx(full.value, rel=1e-12)
    # Q1 positive on the null space of Q2: no finite threshold, flagged
    bad = block_threshold(np.array([np.eye(2)]), np.array([np.diag([1.0, 0.0])]))
    assert not bad.certified and "null space" in bad.reason
    with pytest.raises(PencilError, match="indefinite"):
        block_threshold(Q1, np.array([np.eye(2), -np.eye(2)]))
    with pytest.raises(PencilError, match="not symmetric"):
        block_threshold(np.array([[[0.0, 1.0], [0.0, 0.0]]]), np.array([np.eye(2)]))
    with pytest.raises(PencilError, match="counts"):
        block_threshold(Q1, Q2, counts=[1, 0])


def test_largest_eigenvalue_operator():
    from lmi_ptc.pencil import largest_eigenvalue_operator
    rng = np.random.default_rng(3)
    X = rng.standard_normal((80, 30))
    lam = largest_eigenvalue_operator(lambda v: X.T @ (X @ v), 30)
    assert lam == pytest.approx(np.linalg.eigvalsh(X.T @ X)[-1], rel=1e-11)
    assert largest_eigenvalue_operator(lambda v: v, 2) is None   # too small for Lanczos: caller goes dense
