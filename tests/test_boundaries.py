"""Tests at the boundaries of the formulas, certificates and caches (#17 item 10).

Each fails under a plausible one-line mutation of the code it names: a comparison's boundary
moved, a tolerance loosened at its point of use, a factor dropped, min for max, a cache key
without the problem. ``benchmarks/mutation_check.py`` applies such mutations automatically;
its results and the survivors are in ``benchmarks/results/mutation.md``.
"""

import numpy as np
import pytest
from scipy.sparse.csgraph import connected_components

from lmi_ptc import ConsensusProblem, Network
from lmi_ptc import inequalities as ineq
from lmi_ptc.design.certificates import CERTIFICATES, Ledger, holds, solve_threshold
from lmi_ptc.eigen import (block_inequality_residual, cholesky_upper_bound, frobenius,
                           inequality_residual, threshold_residual)
from lmi_ptc.exceptions import NotHurwitzError
from lmi_ptc.inequalities import PencilBlock, ThresholdInequality
from lmi_ptc.pencil import PencilThreshold, block_threshold, threshold
from lmi_ptc.tolerances import CERTIFICATE_RTOL, HURWITZ_ATOL, SDP_FEASIBILITY_RTOL

# a relative step far below every tolerance and far above rounding
STEP = 1e-6


# -- strict, non-strict and exact certificates: holds() at +-CERTIFICATE_RTOL -----------------

def test_non_strict_certificate_holds_up_to_the_tolerance_and_not_beyond():
    assert not CERTIFICATES["c"][2]
    assert holds("c", CERTIFICATE_RTOL)
    assert not holds("c", CERTIFICATE_RTOL * (1 + STEP))
    assert holds("c", -1.0)


def test_strict_certificate_needs_a_margin_beyond_the_tolerance():
    assert CERTIFICATES["lyapunov_Pc"][2]
    assert holds("lyapunov_Pc", -CERTIFICATE_RTOL * (1 + STEP))
    assert not holds("lyapunov_Pc", -CERTIFICATE_RTOL)
    assert not holds("lyapunov_Pc", 0.0)


def test_exact_certificate_has_no_slack():
    assert holds("allowable", 0.0)
    assert holds("allowable", -1e-300)
    assert not holds("allowable", 1e-300)


@pytest.mark.parametrize("residual", [np.nan, np.inf])
def test_a_residual_that_is_not_finite_never_holds(residual):
    for name in ("c", "lyapunov_Pc", "allowable"):
        assert not holds(name, residual)


def test_pencil_certifies_up_to_the_tolerance_and_not_beyond():
    # Q1 - s Q2 with Q2 = I: the threshold is lambda_max(Q1) = 1; the residual at a value v is
    # (1 - v) / ||terms||; pencil._certify decides on CERTIFICATE_RTOL
    from lmi_ptc.pencil import threshold as thr
    t = thr(np.diag([1.0, -1.0]), np.eye(2))
    assert t.certified and t.value == pytest.approx(1.0)
    from lmi_ptc import pencil
    at = pencil._certify(1.0, CERTIFICATE_RTOL, 0, True, "test")
    beyond = pencil._certify(1.0, CERTIFICATE_RTOL * (1 + STEP), 0, True, "test")
    assert at.certified and not beyond.certified and "exceeds" in beyond.reason
    assert not pencil._certify(1.0, -1.0, 2, False, "test").certified


# -- solve_threshold: lower bounds, several blocks, uncertified blocks ------------------------

def _block(diag_f0):
    """``diag(f0) - s I <= 0``: threshold max(f0)."""
    return PencilBlock(np.diag(diag_f0), -np.eye(len(diag_f0)))


def test_single_block_with_a_lower_bound_takes_the_bound():
    ledger = Ledger()
    inequality = ThresholdInequality("(b)", "test", "b", (_block([1.0, 2.0]),), lower=5.0)
    value, pencil_value = solve_threshold(ledger, inequality)
    assert (value, pencil_value) == (5.0, pytest.approx(2.0))
    assert ledger.residuals["b"] < 0 and not ledger.failed


def test_several_blocks_take_the_extreme_one():
    ledger = Ledger()
    inequality = ThresholdInequality("(b)", "test", "b", (_block([1.0]), _block([3.0, 0.5])))
    value, pencil_value = solve_threshold(ledger, inequality)
    assert value == pencil_value == pytest.approx(3.0)
    maximize = ThresholdInequality("(59-A)", "test", "delta_Ac",
                                   (PencilBlock(-np.eye(1), np.eye(1) * 0.5),
                                    PencilBlock(-np.eye(1), np.eye(1) * 0.25)), maximize=True)
    assert solve_threshold(Ledger(), maximize)[0] == pytest.approx(2.0)
    # the residual of the whole inequality is its worst block's
    at_two = [blk.residual(2.0) for blk in inequality.blocks]
    assert at_two[0] < 0 < at_two[1] and inequality.residual(2.0) == at_two[1]
    assert inequality.threshold_residual(3.0) == max(blk.threshold_residual(3.0)
                                                     for blk in inequality.blocks)


def test_pencil_block_residuals_of_a_matrix_and_of_a_stack():
    F0, F1 = np.array([[1.0, 0.5], [0.5, 2.0]]), -np.diag([1.0, 4.0])
    for s in (0.5, 3.0):
        expected = inequality_residual(s * F1, F0)
        assert PencilBlock(F0, F1).residual(s) == pytest.approx(expected, rel=1e-12)
        assert PencilBlock(F0, F1).threshold_residual(s) == pytest.approx(expected, rel=1e-12)
        stacked = PencilBlock(F0[None], F1[None], [3])
        assert stacked.residual(s) == pytest.approx(expected / np.sqrt(3), rel=1e-12)
        assert stacked.threshold_residual(s) == pytest.approx(expected / np.sqrt(3), rel=1e-12)


class _StubInequality:
    """Two block thresholds, one not certified, and a residual that holds: the ledger must
    still fail the constant."""
    variable, lower, maximize = "c", None, False

    def thresholds(self):
        return [PencilThreshold(2.0, 0.0, True, 0), PencilThreshold(1.0, 0.0, False, 0, "stub")]

    def combine(self, values):
        return max(values)

    def residual(self, s):
        return -1.0


def test_a_block_that_is_not_certified_fails_the_constant():
    ledger = Ledger()
    assert solve_threshold(ledger, _StubInequality()) == (2.0, 2.0)
    assert ledger.failed == ("c",) and "stub" in ledger.notes["c"]


# -- equilibration and scale of the residuals --------------------------------------------------

def test_equilibration_and_scale_of_the_residual():
    # d = max|diag| over the terms = (4, 1), E = diag(1/2, 1): E (T1 + T2) E = [[-1, .5], [.5, -1]]
    # (largest eigenvalue -1/2); the equilibrated terms have Frobenius norms 1 and sqrt(1.5)
    T1 = np.diag([-4.0, 0.0])
    T2 = np.array([[0.0, 1.0], [1.0, -1.0]])
    expected = -0.5 / np.sqrt(1.5)
    assert inequality_residual(T1, T2) == pytest.approx(expected, rel=1e-12)
    assert threshold_residual(T1, T2) == pytest.approx(expected, rel=1e-12)
    # rows in units twelve orders apart are measured where the diagonal is of order one
    assert inequality_residual(np.diag([-1e6, -1e-6])) == pytest.approx(-1 / np.sqrt(2))
    # a zero diagonal entry is left unscaled
    assert inequality_residual(np.diag([0.0, -2.0])) == 0.0


def test_block_residual_scale_adds_the_blocks_with_their_counts():
    # E = diag(1/2, 1, 1/3) takes block 1 to [[-1, .5, 0], [.5, -1, 0], [0, 0, -1]] (largest
    # eigenvalue -1/2, squared Frobenius norm 3.5) and block 2 = -9 I to -I (-1, 3); the terms
    # are the diagonal and the off-diagonal parts, so the larger scale is the diagonal's
    b1 = np.array([[-4.0, 1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 0.0, -9.0]])
    b2 = -9.0 * np.eye(3)
    stack = np.stack([b1, b2])
    diagonal = np.stack([np.diag(np.diag(b)) for b in stack])
    scale = np.sqrt(1 * 3.0 + 3 * 3.0)
    got = block_inequality_residual(diagonal, stack - diagonal, counts=[1, 3])
    assert got == pytest.approx(-0.5 / scale, rel=1e-12)
    full = np.zeros((12, 12))
    for k, blk in enumerate([b1, b2, b2, b2]):
        full[3 * k:3 * k + 3, 3 * k:3 * k + 3] = blk
    fdiag = np.diag(np.diag(full))
    assert inequality_residual(fdiag, full - fdiag) == pytest.approx(-0.5 / scale, rel=1e-12)
    assert block_inequality_residual(np.zeros((2, 3, 3))) == 0.0


def test_residual_of_terms_without_diagonal():
    # nothing to equilibrate by: E = I where every diagonal is zero, and a scale below one is kept
    off = np.array([[0.0, 0.1], [0.1, 0.0]])
    assert inequality_residual(off) == pytest.approx(0.1 / np.sqrt(0.02), rel=1e-12)
    assert block_inequality_residual(off[None]) == pytest.approx(0.1 / np.sqrt(0.02), rel=1e-12)
    assert inequality_residual(np.zeros((2, 2))) == 0.0
    # a zero diagonal entry is left unscaled beside a scaled one: E = diag(1, 1/2)
    mixed = np.array([[0.0, 1.0], [1.0, -4.0]])
    assert inequality_residual(mixed) == pytest.approx((np.sqrt(2) - 1) / 2 / np.sqrt(1.5),
                                                       rel=1e-12)


def test_threshold_residual_routes_at_their_sizes():
    from lmi_ptc.tolerances import SMALL_EIGEN_SIZE
    for m in (SMALL_EIGEN_SIZE, SMALL_EIGEN_SIZE + 1):
        G = np.random.default_rng(m).integers(-2, 3, size=(m, m // 3)).astype(float)
        F0 = -(G @ G.T)          # exactly singular: the exact residual is rounding
        exact, r = inequality_residual(F0), threshold_residual(F0)
        if m == SMALL_EIGEN_SIZE:   # up to SMALL_EIGEN_SIZE the eigenvalue itself
            assert r == exact
        else:                       # beyond, the Cholesky upper bound
            assert exact < r <= 1e-12


# -- the Cholesky upper bound where it matters: rank-deficient negative semidefinite ----------

@pytest.mark.parametrize("m, r", [(12, 1), (40, 7), (80, 79)])
def test_cholesky_bound_of_an_exactly_singular_semidefinite_matrix(m, r):
    # T = -G G' with small integer G is exact in floating point: lambda_max(T) = 0 exactly
    for seed in range(25):
        G = np.random.default_rng(seed).integers(-3, 4, size=(m, r)).astype(float)
        T = -(G @ G.T)
        scale = frobenius(T)
        bound = cholesky_upper_bound(T.copy(), scale)
        assert bound is not None
        assert 0.0 < bound <= 1e3 * m * np.finfo(float).eps * max(scale, -np.trace(T))


def test_cholesky_bound_is_an_upper_bound_of_a_definite_matrix_and_none_beyond():
    for seed in range(20):
        rng = np.random.default_rng(seed)
        Q, _ = np.linalg.qr(rng.standard_normal((30, 30)))
        w = -rng.uniform(1e-3, 1.0, 30)
        T = (Q * w) @ Q.T
        T = 0.5 * (T + T.T)
        top = np.linalg.eigvalsh(T)[-1]
        bound = cholesky_upper_bound(T.copy(), frobenius(T))
        assert bound is not None and top <= bound <= 1e-11   # a bound near 0, not on top
        # lambda_max(T) > 0: -T + eps I has no Cholesky factor, so no bound
        assert cholesky_upper_bound(T + (1e-6 - top) * np.eye(30), frobenius(T)) is None


def test_cholesky_bound_is_the_documented_one():
    # eps + gamma trace(A) / (1 - gamma) + u max|A_ii|, A = -T + eps I, gamma = gamma_{2(m+1)},
    # eps = gamma max(scale, sum|T_ii|): every constant of the headroom is in the value
    m = 10
    T = -np.diag(np.arange(1.0, m + 1))
    u = np.finfo(float).eps / 2
    gamma = 2 * (m + 1) * u / (1 - 2 * (m + 1) * u)
    for scale in (1.0, 1e3):
        eps = gamma * max(scale, 55.0)
        A = -T + eps * np.eye(m)
        expected = eps + gamma * np.trace(A) / (1 - gamma) + u * np.abs(np.diag(A)).max()
        assert cholesky_upper_bound(T.copy(), scale) == pytest.approx(expected, rel=1e-15,
                                                                     abs=0)


def test_threshold_residual_of_a_large_singular_threshold_is_a_tight_upper_bound():
    # m above SMALL_EIGEN_SIZE: the Cholesky route; the exact residual is 0
    G = np.random.default_rng(0).integers(-2, 3, size=(120, 30)).astype(float)
    F0 = -(G @ G.T)
    r = threshold_residual(F0, 0.0 * F0)
    assert 0.0 <= r <= 1e-11


# -- synthesis: the (58) margin recheck at its allowance ----------------------------------------

def test_margin_recheck_at_the_allowance():
    from lmi_ptc import synthesis
    from lmi_ptc.exceptions import SolverError
    mu, scale, roundoff = 0.1, 2.1, 1e-7
    allowance = SDP_FEASIBILITY_RTOL * scale + roundoff
    edge = mu - allowance
    synthesis._recheck({"Pc": edge}, mu, {"Pc": scale}, "(58)", [], "test", {"Pc": roundoff})
    with pytest.raises(SolverError, match="margin"):
        synthesis._recheck({"Pc": edge - STEP * allowance}, mu, {"Pc": scale}, "(58)", [],
                           "test", {"Pc": roundoff})
    with pytest.raises(SolverError):
        synthesis._recheck({"Pc": mu - 1.01 * SDP_FEASIBILITY_RTOL * scale}, mu, {"Pc": scale},
                           "(58)", [], "test", {})


def test_roundoff_bound_of_forming_weight_he_pa():
    from lmi_ptc import synthesis
    P, A = np.full((3, 3), 2.0), np.eye(3)
    eps = np.finfo(float).eps
    expected = 2 * 3 * eps * 0.5 * 6.0 * np.sqrt(3)   # 2 m eps weight ||P||_F ||A||_F
    assert synthesis._roundoff(P, A, 0.5) == pytest.approx(expected, rel=1e-12, abs=0)


# -- Hurwitz checks at an abscissa of exactly 0 and exactly -HURWITZ_ATOL ---------------------

def _first_order(K, G, weight=1.0):
    return ConsensusProblem(1, Network(np.zeros((1, 1)), [weight]), K=[K], G=[G])


def test_an_abscissa_of_exactly_zero_is_not_hurwitz():
    # n = 2 with K = (1, 0): A - lambda B K has eigenvalues +-i exactly on the axis
    net = Network(np.zeros((1, 1)), [1.0])
    with pytest.raises(NotHurwitzError, match="Ac is not Hurwitz"):
        ConsensusProblem(2, net, K=[1.0, 0.0], G=[2.0, 1.0])
    with pytest.raises(NotHurwitzError, match="A0 is not Hurwitz"):
        ConsensusProblem(2, net, K=[1.0, 2.0], G=[0.0, 1.0])


def test_hurwitz_check_at_the_tolerance():
    # n = 1: Ac = -lambda K, A0 = -G; an abscissa of -HURWITZ_ATOL is not Hurwitz, just below is
    _first_order(HURWITZ_ATOL * (1 + STEP), 1.0)
    _first_order(1.0, HURWITZ_ATOL * (1 + STEP))
    with pytest.raises(NotHurwitzError, match="Ac"):
        _first_order(HURWITZ_ATOL, 1.0)
    with pytest.raises(NotHurwitzError, match="A0"):
        _first_order(1.0, HURWITZ_ATOL)


def _hurwitz_limit_with(monkeypatch, s_star, d, lost=-HURWITZ_ATOL, kept=-1.0):
    """hurwitz_limit where the worst abscissa is ``lost`` from the scale s_star on."""
    from lmi_ptc.examples import paper_problem
    from lmi_ptc.robust import hurwitz
    pb = paper_problem()

    calls = []

    def worst(Ac, E, s):
        calls.append(s)   # the grid (HURWITZ_GRID points) and about 20 bisection steps
        assert len(calls) <= 200, "the scan and bisection do not end"
        return (lost if s >= s_star else kept), 1
    monkeypatch.setattr(hurwitz, "_worst_abscissa", worst)
    signs = np.array([[1.0] * pb.N, [-1.0] * pb.N])
    return hurwitz.hurwitz_limit(pb, np.asarray(d, dtype=float), signs, 1e-6)


def test_hurwitz_limit_counts_an_abscissa_at_the_tolerance_as_lost(monkeypatch):
    lo, hi, crit = _hurwitz_limit_with(monkeypatch, 0.3, np.ones(4))
    assert lo < 0.3 <= hi and hi - lo <= 1e-6 * hi
    assert np.allclose(crit, 1.0 - hi)
    # an abscissa of -2 HURWITZ_ATOL everywhere is Hurwitz: capped at 1 / max d
    lo, hi, crit = _hurwitz_limit_with(monkeypatch, 0.0, np.ones(4), lost=-2 * HURWITZ_ATOL)
    assert (lo, hi, crit) == (1.0, np.inf, None)


def test_hurwitz_limit_scans_exactly_up_to_one_over_max_d(monkeypatch):
    from lmi_ptc.tolerances import HURWITZ_GRID
    d = np.array([1.0, 0.5, 0.5, 0.25])           # the grid is (0, 1 / max d] = (0, 1]
    below_first = 0.1 / HURWITZ_GRID              # lost before the first grid point
    lo, hi, _ = _hurwitz_limit_with(monkeypatch, below_first, d)
    assert lo < below_first <= hi and hi - lo <= 1e-6 * hi
    before_last = 1.0 - 0.5 / HURWITZ_GRID        # lost between the last two grid points
    lo, hi, crit = _hurwitz_limit_with(monkeypatch, before_last, d)
    assert lo < before_last <= hi <= 1.0
    assert np.allclose(crit, 1.0 - hi * d)     # the vertex theta = 1 - s d (signs -1) is lost
    for beyond in (1.0 + 0.5 / HURWITZ_GRID, 1.5):   # lost beyond the range: capped
        assert _hurwitz_limit_with(monkeypatch, beyond, d)[:2] == (1.0, np.inf)


# -- (c): the residual's scale off the threshold ------------------------------------------------

def test_c_residual_equals_matrix_c_residual_off_the_threshold(paper_design, monkeypatch):
    from lmi_ptc.design import constants
    from lmi_ptc.model import he
    d = paper_design
    pb, Pc, P0, c1 = d.problem, d.Pc, d.P0, 0.9
    HcA, H0A = he(pb.times_Ac(Pc)), he(P0 @ pb.A0)
    args = (pb, pb.times_Ag_columns(Pc), np.diagonal(H0A), np.diagonal(HcA), d.delta_A0,
            d.delta_Ac, c1)
    at = Ledger()
    c = constants.c_constant(*args, at)
    assert c == pytest.approx(d.c, rel=1e-9) and holds("c", at.residuals["c"])
    real = constants.extreme_eigenvalue
    for factor in (1.05, 0.95):   # c moved off its threshold: the residual of (Matrix-C) there
        monkeypatch.setattr(constants, "extreme_eigenvalue",
                            lambda M, which, f=factor: f * real(M, which))
        ledger = Ledger()
        moved = constants.c_constant(*args, ledger)
        expected = ineq.matrix_c(ineq.matrix_c_parts(*args)).residual(moved)
        assert moved == pytest.approx(factor * c)
        assert ledger.residuals["c"] == pytest.approx(expected, rel=1e-6)
        assert (ledger.residuals["c"] < 0) == (factor > 1)


# -- the practical protocol after t_f: tau and the saturated gain ------------------------------

def test_practical_gain_and_tau_after_t_f():
    from lmi_ptc.simulation.closed_loop import GainSchedule
    T, t_f, delta = 2.0, 1.5, 0.5
    g = GainSchedule(3.0, T, t_f=t_f, delta=delta)
    assert g.tau_of(1.0) == pytest.approx(np.log(2.0))
    assert g.tau_of(2.5) == pytest.approx(np.log(4.0) + 2.0)
    assert np.allclose(g.tau_of(np.array([0.0, 1.5, 3.0])), [0.0, np.log(4.0), np.log(4.0) + 3.0])
    assert g.at(1.0) == pytest.approx((1.0, 1.0, 1.0, 1.0))
    assert g.at(2.5) == pytest.approx((2.5, 2.0, 0.0, 1.0))
    assert g.at(t_f) == (t_f, 2.0, 0.0, 1.0)   # (alpha0-t): saturated from t_f on
    tau = GainSchedule(3.0, T)
    assert tau.tau_of(1.0) == pytest.approx(np.log(2.0))
    t, alpha, dlog, dt = tau.at(np.log(2.0))
    assert (t, alpha, dlog, dt) == pytest.approx((1.0, 1.0, 1.0, 1.0))


# -- the sweep cache across problems -----------------------------------------------------------

def test_problem_cache_keeps_problems_and_measures_apart():
    from lmi_ptc.robust import constant_theta_limit
    from lmi_ptc.studies.measures import MEASURES, clear_problem_cache
    net = Network.path(2)
    problems = [ConsensusProblem(2, net, K=[1.0, 2.0], G=[2.0, 1.0], delta_theta=0.1),
                ConsensusProblem(2, net, K=[1.0, 3.0], G=[2.0, 1.0], delta_theta=0.1)]
    clear_problem_cache()
    try:
        got = [MEASURES["constant_theta_limit"]({"problem": pb, "options": {}}) for pb in problems]
        want = [constant_theta_limit(pb).max_delta_theta for pb in problems]
        assert got == pytest.approx(want) and got[0] != pytest.approx(got[1])
        real = MEASURES["constant_theta_limit_real"]({"problem": problems[0], "options": {}})
        assert real == pytest.approx(constant_theta_limit(problems[0],
                                                          model="real").max_delta_theta)
        assert real != pytest.approx(got[0])
    finally:
        clear_problem_cache()


# -- the random connected topology of a sweep --------------------------------------------------

def test_random_topology_is_connected_for_many_seeds_and_sizes():
    import importlib
    sweep = importlib.import_module("lmi_ptc.studies.rows")
    for N in (1, 2, 3, 7, 20):
        for seed in range(30):
            for p in (0.0, 0.3):
                adj = sweep._random_connected(N, seed, p)
                assert adj.shape == (N, N) and np.array_equal(adj, adj.T)
                assert set(np.unique(adj)) <= {0.0, 1.0} and not np.any(np.diag(adj))
                assert connected_components(adj, directed=False)[0] == 1
                if p == 0.0:   # a spanning tree: N - 1 edges
                    assert adj.sum() == 2 * (N - 1)
    dense = sweep._random_connected(12, 0, 1.0)
    assert dense.sum() == 12 * 11


# -- the empirical limit's contraction criterion ------------------------------------------------

def _trial_scale(theta):
    """The trial scale s of an adversarial model of half-widths ``s * profile``."""
    return float(np.max(theta.deviation(4, None)))


class _FakeRun:
    def __init__(self, ratio, stop_reason="prescribed_time", initial=0.5):
        self.metrics = {"tracking_error_initial": initial, "tracking_error_final": initial * ratio}
        self.stop_reason = stop_reason
        self.info = {"method": "a fake run"}


def test_empirical_limit_contraction_criterion(paper_design, monkeypatch):
    import lmi_ptc.simulation as simulation
    from lmi_ptc.studies.empirical import empirical_delta_theta_limit
    # the run's error ratio equals the trial scale: it converges iff scale <= contraction
    monkeypatch.setattr(simulation, "simulate",
                        lambda design, plant, theta, **kw: _FakeRun(_trial_scale(theta)))
    at_edge = empirical_delta_theta_limit(paper_design, contraction=0.5, upper_start=0.5)
    assert (at_edge.lower, at_edge.upper) == (0.5, np.inf)
    assert at_edge.log[0]["converged"] and at_edge.log[0]["error_ratio"] == 0.5
    bracket = empirical_delta_theta_limit(paper_design, contraction=0.3, upper_start=0.9,
                                          rtol=0.01)
    assert bracket.lower <= 0.3 < bracket.upper
    # bisection of [0, 0.9] to a relative width of rtol: 1 + 9 runs, not max_runs
    assert bracket.upper - bracket.lower <= 0.01 * bracket.upper and len(bracket.log) == 10
    assert "at most 0.3 times" in bracket.criterion
    monkeypatch.setattr(simulation, "simulate",
                        lambda design, plant, theta, **kw: _FakeRun(0.0, "diverged"))
    diverged = empirical_delta_theta_limit(paper_design, upper_start=0.5, max_runs=3)
    assert diverged.lower == 0.0 and len(diverged.log) == 3
    assert not any(entry["converged"] for entry in diverged.log)


# -- the Lyapunov check's bound rate with kappa_b > 0 -------------------------------------------

def test_lyapunov_bound_rate_with_kappa_b(paper_design):
    import dataclasses

    from lmi_ptc.examples import paper_problem
    from lmi_ptc.simulation import IntegratorChain, simulate
    d = paper_design
    assert d.kappa_b > 0
    pb = paper_problem()
    x0 = np.arange(pb.N + 1, dtype=float)[:, None] * np.ones((1, pb.n))
    r = simulate(d, IntegratorChain(pb.n, pb.N), x0=x0, t_end=0.5, n_points=11)
    rate = -(d.kappa_a - d.kappa_b / r.alpha)
    assert np.allclose(r.V_bound_rate, rate, rtol=1e-12, atol=0)
    assert not np.allclose(rate, -d.kappa_a, rtol=1e-3)
    # dV/dtau against the bound rate V_bound_rate V, relative to dV_scale + |bound|
    rtol, ones = 1e-6, np.ones(r.t.size)
    # (V = 1: the bound is the rate, the scale 0.5 |rate| + |rate|)
    within = dataclasses.replace(r, V=ones, dV_dtau=rate + 1.5 * rtol * (1 - 1e-3) * np.abs(rate),
                                 dV_scale=0.5 * np.abs(rate))
    assert within.check_lyapunov_decrease(rtol=rtol).ok
    beyond = dataclasses.replace(within, dV_dtau=rate + 1.5 * rtol * (1 + 1e-3) * np.abs(rate))
    check = beyond.check_lyapunov_decrease(rtol=rtol)
    assert not check.ok and check.n_failed == r.t.size
    assert check.worst_violation == pytest.approx(rtol * (1 + 1e-3), rel=1e-9, abs=0)
    # a sample exactly at the tolerance (V = 0, so the bound is 0 and the scale dV_scale) passes
    edge = dataclasses.replace(r, V=0 * ones, dV_dtau=rtol * ones, dV_scale=ones)
    assert edge.check_lyapunov_decrease(rtol=rtol).ok
    assert not dataclasses.replace(edge, dV_dtau=rtol * (1 + STEP) * ones
                                   ).check_lyapunov_decrease(rtol=rtol).ok


# -- the definite side's null space: RANK_RTOL at its boundary ------------------------------

def test_q2_sign_judges_zeros_at_rank_rtol_and_rejects_both_signs():
    from lmi_ptc import pencil
    from lmi_ptc.exceptions import PencilError
    from lmi_ptc.tolerances import RANK_RTOL
    d = np.array([2.0, 2.0 * RANK_RTOL, 2.0 * RANK_RTOL * (1 + STEP)])
    zero, sign = pencil._q2_sign(d, 2.0, "test")
    assert zero.tolist() == [False, True, False] and sign == 1
    zero, sign = pencil._q2_sign(-d, 2.0, "test")
    assert zero.tolist() == [False, True, False] and sign == -1
    assert pencil._q2_sign(np.array([-1.0, 0.0]), 1.0, "test")[1] == -1
    assert pencil._q2_sign(np.zeros(2), 0.0, "test")[0].all()
    with pytest.raises(PencilError, match="indefinite"):
        pencil._q2_sign(np.array([1.0, 0.0, -1.0]), 1.0, "test")


# -- Theorem 4's (Kp), (omega) and the allowable norms ------------------------------------------

def test_kp_residual_and_its_strict_boundary():
    assert ineq.kp_residual(2.0, 1.0, 1.5) == pytest.approx((-0.25, 0.5, 1.5))
    assert ineq.kp_residual(1.0, 2.0, 1.0) == pytest.approx((0.5, -1.0, 2.0))
    at_equality = ineq.kp_residual(1.5, 1.0, 1.5)[0]
    assert at_equality == 0.0 and not holds("Kp", at_equality)
    assert np.isnan(ineq.kp_residual(np.inf, np.inf, 1.0)[0])


def test_omega_radius_formula():
    # 2 delta sqrt(V0) (delta / T)^(gamma / 2) / (b sqrt(lambda_min))
    assert ineq.omega_radius(0.5, 2.0, 2.0, 4.0, 9.0, 0.25) == pytest.approx(0.375, rel=1e-14)
    assert ineq.omega_radius(0.5, 2.0, 4.0, 1.0, 1.0, 1.0) == pytest.approx(1.0 / 16, rel=1e-14)


def test_sensitivity_norms_against_numpy(paper_design):
    pb, Pc = paper_design.problem, paper_design.Pc
    dtheta = np.array([0.1, 0.4, 0.2, 0.05])
    PcAg = pb.times_Ag_columns(Pc)
    fro, spec, exact = ineq.sensitivity_norms(pb, Pc, dtheta)
    assert fro == pytest.approx(np.linalg.norm(PcAg), rel=1e-12)
    assert spec == pytest.approx(np.linalg.norm(PcAg, 2), rel=1e-9)
    assert exact == pytest.approx(np.linalg.norm(PcAg * dtheta[None, :], 2), rel=1e-9)


# -- builders: margins, strictness, statements, the eigenbasis form ----------------------------

def test_lambda_max_of_an_empty_matrix():
    from lmi_ptc.eigen import lambda_max
    assert lambda_max(np.zeros((0, 0))) == -np.inf


def test_lyapunov_58_with_a_margin_and_its_strict_side():
    # c1 He(Pc Ac) + (2 + mu) I and He(P0 A0) + (1 + mu) I at H = -3 I, c1 = 1, mu = 0.5: the
    # equilibrated sums are -(1/6) I and -(1/2) I (d = 3), the scales sqrt(3) (the -I term)
    H = -3.0 * np.eye(3)
    pc, p0 = ineq.lyapunov_58(H, H, 1.0, margin=0.5)
    assert pc.strict and not p0.strict
    assert pc.residual() == pytest.approx(-1 / 6 / np.sqrt(3), rel=1e-12)
    assert p0.residual() == pytest.approx(-0.5 / np.sqrt(3), rel=1e-12)
    a, d = ineq.lyapunov_17(H, -H, margin=0.5)
    assert a.residual() == pytest.approx(-0.5 / np.sqrt(3), rel=1e-12)
    assert d.residual() == pytest.approx(-0.5 / np.sqrt(3), rel=1e-12)


def test_delta_59a_names_its_matrix():
    H = -np.eye(2)
    assert "He(Pc Ac)" in ineq.delta_59A(H, "delta_Ac").statement
    assert "He(P0 A0)" in ineq.delta_59A(H, "delta_A0").statement


@pytest.mark.parametrize("kappa_a", [0.001, 0.5])
def test_matrix_b_in_the_eigenbasis_equals_the_dense_form(paper_design, kappa_a):
    from lmi_ptc.eigenbasis import Eigenbasis
    from lmi_ptc.model import he
    d = paper_design
    pb = d.problem
    basis = Eigenbasis.of(pb, d.synthesis)
    HcA, H0A = he(pb.times_Ac(d.Pc)), he(d.P0 @ pb.A0)
    for build in (ineq.matrix_b, ineq.matrix_b_star):
        dense = build(pb, 0.9, kappa_a, Pc=d.Pc, P0=d.P0, HcA=HcA, H0A=H0A).thresholds()
        blocks = build(pb, 0.9, kappa_a, Pc=d.Pc, P0=d.P0, HcA=HcA, H0A=H0A,
                       basis=basis).thresholds()
        assert [t.value for t in blocks] == pytest.approx([t.value for t in dense], rel=1e-7)


@pytest.mark.slow
def test_threshold_residual_by_lanczos_beyond_the_dense_size():
    from lmi_ptc.tolerances import DENSE_EIGEN_MAX_SIZE
    m = DENSE_EIGEN_MAX_SIZE + 1
    rng = np.random.default_rng(0)
    Q, _ = np.linalg.qr(rng.standard_normal((m, m)))
    w = np.concatenate([[-0.2], -np.ones(m - 1)])   # a well separated top eigenvalue
    T = (Q * w) @ Q.T
    T = 0.5 * (T + T.T)
    r = threshold_residual(T)
    E = 1.0 / np.sqrt(np.abs(np.diag(T)))
    S = T * E[:, None] * E[None, :]
    exact = np.linalg.eigvalsh(S)[-1] / frobenius(S)
    assert r == pytest.approx(exact, rel=1e-9) and r < -1e-3


# -- pencils: no finite eigenvalue, a singular definite side of either sign, q2_scale ----------

def test_pencil_without_finite_eigenvalue_is_not_certified():
    t = threshold(-np.eye(2), np.zeros((2, 2)))
    assert np.isnan(t.value) and not t.certified and "no finite eigenvalue" in t.reason


def test_block_threshold_of_singular_negative_semidefinite_side():
    # Q1 - s Q2 <= 0, Q2 = diag(-1, -2, 0) <= 0: diag(1 + s, 1 + 2 s, -1) <= 0 iff s <= -1
    Q1, Q2 = np.diag([1.0, 1.0, -1.0]), np.diag([-1.0, -2.0, 0.0])
    t = block_threshold(Q1[None], Q2[None])
    assert t.value == pytest.approx(-1.0) and t.certified and t.n_infinite == 1
    assert threshold(Q1, Q2).value == pytest.approx(-1.0)


def test_block_threshold_judges_its_null_space_against_q2_scale():
    # -5e-10 is a zero against q2_scale = 10 (RANK_RTOL 1e-10 x 10), not against max|d| = 1
    Q1, Q2 = np.diag([-1.0, -1.0]), np.diag([1.0, -5e-10])
    t = block_threshold(Q1[None], Q2[None], q2_scale=10.0)
    assert t.value == pytest.approx(threshold(Q1, Q2, q2_scale=10.0).value)
    from lmi_ptc.exceptions import PencilError
    with pytest.raises(PencilError, match="indefinite"):
        block_threshold(Q1[None], Q2[None])


# -- Theorem 3's constants: thresholds met with equality, and their other routes ---------------

def test_threshold_constants_are_met_with_equality(paper_design):
    # a constant at its threshold has a residual within rounding of 0 (the binding block's), not
    # the margin of another block
    for name in ("delta_Ac", "delta_A0", "c", "b", "kappa_b_tilde", "kappa_b"):
        assert abs(paper_design.certificates[name]) <= 1e-9, name


def _c_args(design, **change):
    from lmi_ptc.model import he
    pb, Pc, P0 = design.problem, design.Pc, design.P0
    HcA, H0A = he(pb.times_Ac(Pc)), he(P0 @ pb.A0)
    args = dict(problem=pb, PcAg=pb.times_Ag_columns(Pc), diag_H0A=np.diagonal(H0A),
                diag_HcA=np.diagonal(HcA), delta_A0=design.delta_A0, delta_Ac=design.delta_Ac,
                c1=0.9)
    args.update(change)
    return args


def test_c_constant_routes_off_the_fast_path(paper_design):
    from lmi_ptc.design.constants import c_constant
    for missing in ({"delta_Ac": np.nan}, {"delta_A0": np.nan}):
        ledger = Ledger()
        assert np.isnan(c_constant(**_c_args(paper_design, **missing), ledger=ledger))
        assert "delta_Ac or delta_A0 is not defined" in ledger.notes["c"]
    # delta_Ac = 0: the etahat block of Q_c2 is zero, not negative definite, so no finite c
    for zero in ({"delta_Ac": 0.0}, {"delta_A0": 0.0}):
        ledger = Ledger()
        c_constant(**_c_args(paper_design, **zero), ledger=ledger)
        assert ledger.failed == ("c",)
    # one diagonal entry of He(Pc Ac) or He(P0 A0) zero: no finite c, and the pencil says why
    for name in ("diag_HcA", "diag_H0A"):
        diag = _c_args(paper_design)[name].copy()
        diag[0] = 0.0
        ledger = Ledger()
        c_constant(**_c_args(paper_design, **{name: diag}), ledger=ledger)
        assert ledger.failed == ("c",) and "null space" in ledger.notes["c"], name
    # Pc Ag = 0: c = 0 from the general pencil, certified
    ledger = Ledger()
    pcag = np.zeros_like(_c_args(paper_design)["PcAg"])
    assert c_constant(**_c_args(paper_design, PcAg=pcag), ledger=ledger) == 0.0
    assert not ledger.failed


def test_sensitivity_bounds_of_a_zero_profile(paper_design):
    import dataclasses

    from lmi_ptc.design.constants import sensitivity_bounds
    pb = dataclasses.replace(paper_design.problem, delta_theta=0.0)
    ledger = Ledger()
    fro, spec, scale, allowable = sensitivity_bounds(pb, paper_design.Pc, ledger)
    assert scale == np.inf and allowable and ledger.residuals["allowable"] == -1.0
    assert fro == pytest.approx(paper_design.delta_theta_bound, rel=1e-12)


def test_kappa_b_eta_of_a_pc_without_positive_diagonal():
    from lmi_ptc.design import constants
    from lmi_ptc.exceptions import PencilError
    # diag{Pc} not positive: the pencil kbt diag{Pc} - k Pc itself says why there is no kappa_b
    for Pc, why in ((np.diag([1.0, 0.0]), "singular"),
                    (np.array([[1.0, 0.5], [0.5, 0.0]]), "indefinite"),
                    (np.diag([2.0, -1.0]), "indefinite")):
        with pytest.raises(PencilError, match=why):
            constants._kappa_b_eta(Pc, np.diagonal(Pc).copy(), 3.0)


def test_vertex_signs_exhaustive_up_to_the_limit_then_sampled():
    from lmi_ptc.exceptions import ModelError
    from lmi_ptc.robust import hurwitz
    from lmi_ptc.tolerances import VERTEX_N_LIMIT
    m = VERTEX_N_LIMIT
    signs, exhaustive = hurwitz._vertex_signs(m, None, 0)
    assert exhaustive and signs.shape == (2 ** m, m)
    with pytest.raises(ModelError, match="n_samples"):
        hurwitz._vertex_signs(m + 1, None, 0)
    signs, exhaustive = hurwitz._vertex_signs(m + 1, 40, 0)
    assert not exhaustive and signs.shape == (42, m + 1)
    assert np.all(signs[0] == 1.0) and np.all(signs[1] == -1.0)
    assert set(np.unique(signs[2:])) == {-1.0, 1.0}


@pytest.mark.parametrize("profile, normalized", [((2.0, 1.0, 1.0, 0.0), (1.0, 0.5, 0.5, 0.0)),
                                                 ((0.0, 0.0, 0.0, 0.0), (1.0, 1.0, 1.0, 1.0))])
def test_empirical_limit_profile_is_normalized(paper_design, monkeypatch, profile, normalized):
    import lmi_ptc.simulation as simulation
    from lmi_ptc.studies.empirical import empirical_delta_theta_limit
    boxes = []

    def simulate(design, plant, theta, **kw):
        if kw["t_end"] == design.problem.T:      # not the probe of whether dopri covers it
            boxes.append(theta.deviation(4, None)[1:])
        return _FakeRun(0.0)
    monkeypatch.setattr(simulation, "simulate", simulate)
    result = empirical_delta_theta_limit(paper_design, profile=profile, upper_start=0.5)
    assert result.profile.tolist() == list(normalized)
    assert boxes[0] == pytest.approx(0.5 * np.array(normalized))   # half-widths s * profile


def test_a_guess_still_running_at_the_end_warns_nobody(paper_design, monkeypatch):
    """workers=2 and an upper_start that converges: the guess beside it (0.475) is still
    running when the bisection ends; the pool waits for it before the limit's warning filter
    goes, so its SimulationWarning (a trial box beyond the design's, on purpose) stays silent."""
    import time
    import warnings
    import lmi_ptc.simulation as simulation
    from lmi_ptc.exceptions import SimulationWarning
    from lmi_ptc.studies.empirical import empirical_delta_theta_limit

    def simulate(design, plant, theta, **kw):
        if kw["t_end"] == design.problem.T and _trial_scale(theta) < 0.9:
            time.sleep(0.3)                                   # the guess ends last
            warnings.warn("theta beyond the design's box", SimulationWarning)
        return _FakeRun(0.0)
    monkeypatch.setattr(simulation, "simulate", simulate)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        limit = empirical_delta_theta_limit(paper_design, upper_start=0.95, workers=2)
    assert (limit.lower, limit.upper) == (0.95, np.inf) and len(limit.log) == 1
    assert not [w for w in caught if issubclass(w.category, SimulationWarning)]


@pytest.mark.parametrize("dopri_covers", [True, False])
def test_only_dopri_runs_go_side_by_side(paper_design, monkeypatch, dopri_covers):
    """workers=2: the runs leave the calling thread only when the probe says dopri runs them
    (LSODA's callbacks hold the GIL, and ODEPACK is not thread-safe)."""
    import threading
    import lmi_ptc.simulation as simulation
    from lmi_ptc.simulation.dopri import DopriUnsupported
    from lmi_ptc.studies.empirical import empirical_delta_theta_limit
    threads = []

    def simulate(design, plant, theta, **kw):
        if kw["t_end"] < design.problem.T:                  # the probe
            if not dopri_covers:
                raise DopriUnsupported("not covered")
        else:
            threads.append(threading.current_thread() is threading.main_thread())
        return _FakeRun(0.0 if _trial_scale(theta) < 0.6 else 1.0)
    monkeypatch.setattr(simulation, "simulate", simulate)
    limit = empirical_delta_theta_limit(paper_design, upper_start=0.95, workers=2)
    assert len(limit.log) > 2
    assert all(threads) is not dopri_covers


def test_empirical_limit_logs_the_error_ratio(paper_design, monkeypatch):
    import lmi_ptc.simulation as simulation
    from lmi_ptc.studies.empirical import empirical_delta_theta_limit
    for initial, ratio in ((0.5, 0.5), (0.0, np.nan)):   # no ratio of a run that starts agreed
        monkeypatch.setattr(simulation, "simulate",
                            lambda design, plant, theta, i=initial, **kw: _FakeRun(0.5, initial=i))
        log = empirical_delta_theta_limit(paper_design, upper_start=0.5).log
        np.testing.assert_equal(log[0]["error_ratio"], ratio)


@pytest.mark.parametrize("profile", [(-1.0, 1.0, 1.0, 1.0), (np.nan, 1.0, 1.0, 1.0),
                                     (np.inf, 1.0, 1.0, 1.0), (1.0, 1.0, 1.0)])
def test_empirical_limit_rejects_a_bad_profile(paper_design, profile):
    from lmi_ptc.exceptions import ModelError
    from lmi_ptc.studies.empirical import empirical_delta_theta_limit
    with pytest.raises(ModelError, match="profile"):
        empirical_delta_theta_limit(paper_design, profile=profile)


def test_block_threshold_of_mixed_stacks_of_either_sign():
    # two clearly definite blocks and one with a singular side (counted 3 times); the threshold
    # is the extreme over the blocks, whichever route each takes
    I3 = np.eye(3)
    clear_q1 = [np.diag([3.0, 1.0, 0.0]), np.diag([1.0, 1.0, 1.0])]
    for singular_q1, expected in ((np.diag([1.0, 1.0, -1.0]), 3.0),
                                  (np.diag([5.0, 1.0, -1.0]), 5.0)):
        Q1 = np.stack(clear_q1 + [singular_q1])
        Q2 = np.stack([I3, I3, np.diag([1.0, 2.0, 0.0])])
        t = block_threshold(Q1, Q2, counts=[1, 1, 3])
        assert t.value == pytest.approx(expected) and t.certified and t.n_infinite == 3
        t = block_threshold(Q1, -Q2, counts=[1, 1, 3])   # Q2 <= 0: the least of -max eig
        assert t.value == pytest.approx(-expected) and t.certified and t.n_infinite == 3
    # a side with a two-dimensional null space, counted 3 times: 6 infinite eigenvalues
    t = block_threshold(np.stack([np.diag([1.0, -1.0, -1.0]), clear_q1[1]]),
                        np.stack([np.diag([1.0, 0.0, 0.0]), I3]), counts=[3, 1])
    assert t.value == pytest.approx(1.0) and t.n_infinite == 6
    none = block_threshold(-I3[None], np.zeros((1, 3, 3)))
    assert np.isnan(none.value) and not none.certified


def test_lyapunov_check_selection_and_scales(paper_design):
    import dataclasses

    from lmi_ptc.examples import paper_problem
    from lmi_ptc.simulation import IntegratorChain, simulate
    pb = paper_problem()
    x0 = np.arange(pb.N + 1, dtype=float)[:, None] * np.ones((1, pb.n))
    r = simulate(paper_design, IntegratorChain(pb.n, pb.N), x0=x0, t_end=0.5, n_points=11)
    size, rtol = r.t.size, 1e-6
    zeros = np.zeros(size)
    # V = 0 (bound 0): rel = dV / dV_scale; scales below one are kept
    base = dataclasses.replace(r, V=zeros, dV_scale=np.full(size, 0.5), dV_dtau=zeros)
    edge = dataclasses.replace(base, dV_dtau=np.full(size, 0.5 * rtol))
    assert edge.check_lyapunov_decrease(rtol=rtol).ok
    assert not dataclasses.replace(edge, dV_dtau=np.full(size, 0.5 * rtol * (1 + STEP))
                                   ).check_lyapunov_decrease(rtol=rtol).ok
    # the window [t_min, t_max] is closed; its worst sample is reported
    dV = np.arange(size) * 0.1 * rtol
    window = dataclasses.replace(base, dV_dtau=dV)
    check = window.check_lyapunov_decrease(rtol=rtol, t_min=r.t[2], t_max=r.t[4])
    assert check.n_checked == 3 and check.worst_time == r.t[4]
    assert check.worst_violation == pytest.approx(0.4 * rtol / 0.5, rel=1e-12, abs=0)
    # samples with no scale (V = 0 and dV_scale = 0) or no V are not checked
    scale = np.full(size, 0.5)
    scale[1] = 0.0
    V = zeros.copy()
    V[2] = np.nan
    sparse = dataclasses.replace(base, dV_scale=scale, V=V)
    check = sparse.check_lyapunov_decrease(rtol=rtol)
    assert check.ok and check.n_checked == size - 2


class _Tracking:
    def __init__(self, *errors):
        self.tracking = np.array(errors)


@pytest.mark.parametrize("errors, reached", [
    ((2.0, 1.0, 0.5, 2e-3), True),           # final = CONSENSUS_RTOL x initial: reached
    ((2.0, 1.0, 0.5, 2e-3 * (1 + STEP)), False),
    ((0.5, 8e-4), False),                    # tolerance relative to an initial error below one
    ((0.0, 1e-3), True),                     # starts agreed: the tolerance is CONSENSUS_RTOL
    ((0.0, 1.5e-3), False),
    ((2.0, np.nan), False)])
def test_consensus_tolerance_at_its_boundary(errors, reached):
    from lmi_ptc.simulation.metrics import consensus
    from lmi_ptc.tolerances import CONSENSUS_RTOL
    got, tol = consensus(_Tracking(*errors))
    assert got == reached
    assert tol == CONSENSUS_RTOL * (errors[0] if errors[0] > 0 else 1.0)


@pytest.mark.parametrize("s_star, capped", [(1.0 - 1e-9, True), (1.0 - 0.5e-3, False),
                                            (1.5, True)])
def test_constant_theta_limit_is_capped_only_at_the_end_of_the_range(monkeypatch, s_star,
                                                                     capped):
    """A first loss within rtol (1e-6 here) of delta_theta = 1, where theta_k -> 0, or none: the
    limit is the end of the range (capped); a loss before it is a limit."""
    from lmi_ptc.examples import paper_problem
    from lmi_ptc.robust import constant_theta_limit
    from lmi_ptc.robust import hurwitz
    from lmi_ptc.tolerances import HURWITZ_ATOL

    def worst(Ac, E, s):
        return (1.0 if 0.5 * s >= s_star else -2 * HURWITZ_ATOL), 0   # s: the scale of d
    monkeypatch.setattr(hurwitz, "_worst_abscissa", worst)
    pb = paper_problem().replace(delta_theta=0.5)      # uniform: 1 / max d = 2, s_star / 2
    result = constant_theta_limit(pb, rtol=1e-6, model="real")
    assert result.capped is capped
    assert result.max_delta_theta == pytest.approx(min(s_star, 1.0), rel=2e-6)
