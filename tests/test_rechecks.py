"""The rechecks that matter only when a solver's answer is bad, and the numbers they report.

Issue #26's weak area: the worst vertex of a vertex recheck, the GEVP's positivity condition,
``real_loop_check``'s outputs (worst vertex, residual) and the measures' cache key. Every number
here is recomputed in the test, independently of the code under test: the vertices enumerated by
``itertools.product`` (theta_k = 1 +- delta_theta_k), the vertex matrices rebuilt as
``M(I) + E diag(theta - 1) Fb`` from the problem's own blocks (the library builds them by column
scaling), the residuals by numpy eigenvalues of the equilibrated sum (:func:`_residual`, the
definition of :func:`lmi_ptc.eigen.inequality_residual` written out again) and the pencil
thresholds by scipy's generalized eigenvalues. The solver's answers are replaced by chosen
matrices (a fake ``solve_sdp``) where a recheck must refuse them: a P that fails at exactly one
known vertex, a negative definite P that satisfies the decay inequality strictly. Every SDP is
small (the paper example, N = 4, n = 2); the vertex-limit tests (N = 12, 13) solve none.
"""

import itertools
from types import SimpleNamespace

import cvxpy as cp
import numpy as np
import pytest
import scipy.linalg as sla

from lmi_ptc.design.certificates import Ledger
from lmi_ptc.design.real_loop import real_loop_check
from lmi_ptc.examples import paper_problem
from lmi_ptc.exceptions import ModelError
from lmi_ptc.lyapunov import QuadraticLyapunov
from lmi_ptc.model import ConsensusProblem, Network
from lmi_ptc.robust import common, forms, sensitivity
from lmi_ptc.robust.forms import GevpLmi, QuadraticStabilityLmi, RobustDecayForm
from lmi_ptc.solver import ACCEPTED, FAILED, SolveInfo
from lmi_ptc.tolerances import (CERTIFICATE_RTOL, DEFINITENESS_RTOL, DESIGN_ATTEMPTS,
                                VERTEX_N_LIMIT)

PB = paper_problem()
KAPPA_A = 0.001


# -- independent computations ------------------------------------------------------------------

def _he(X):
    return X + X.T


def _residual(*terms):
    """``lambda_max(E sum(terms) E) / max_T ||E T E||_F``, ``E = diag(max_T |T_ii|)^(-1/2)`` (1
    where every diagonal entry is zero): the residual's definition, by numpy."""
    d = np.max([np.abs(np.diag(t)) for t in terms], axis=0)
    e = np.ones_like(d)
    e[d > 0] = 1.0 / np.sqrt(d[d > 0])
    scaled = [t * np.outer(e, e) for t in terms]
    scale = max(np.linalg.norm(t, "fro") for t in scaled)
    return np.linalg.eigvalsh(sum(scaled))[-1] / (scale if scale > 0 else 1.0)


def _factors(pb, box):
    """``H = kron(I_N, G')`` and ``F = kron(I_N, e_1')`` on the uncertain followers."""
    active = np.asarray(box) > 0
    H = np.kron(np.eye(pb.N), pb.G.reshape(-1, 1))[:, active]
    F = np.kron(np.eye(pb.N), np.eye(1, pb.n))[active, :]
    return H, F


def _real_loop(pb, box):
    """The real loop's ``(M(I), E, Fb, D2)``: ``M(Theta) = M(I) + E diag(theta - 1) Fb``,
    ``E = [H; -H]``, ``Fb = [F, F]``, ``D2 = blockdiag(D, D)``, ``D = kron(I_N, diag(n..1))``."""
    H, F = _factors(pb, box)
    nN = pb.nN
    nominal = np.block([[pb.Ac, pb.Ag], [np.zeros((nN, nN)), pb.A0]])
    D = np.kron(np.eye(pb.N), np.diag(np.arange(pb.n, 0, -1.0)))
    return nominal, np.vstack([H, -H]), np.hstack([F, F]), sla.block_diag(D, D)


def _vertices(box):
    """Every vertex ``theta`` of the box (theta_k = 1 for an exact follower), in no particular
    order but that of itertools."""
    box = np.asarray(box, dtype=float)
    active = np.flatnonzero(box > 0)
    out = []
    for signs in itertools.product((-1.0, 1.0), repeat=active.size):
        theta = np.ones(box.size)
        theta[active] += np.array(signs) * box[active]
        out.append(theta)
    return out


def _decay_terms(pb, box, P, D2_zero=False):
    """``(theta, He(P M(theta)), He(P D2) + kappa_a P)`` at every vertex of the real loop."""
    nominal, E, Fb, D2 = _real_loop(pb, box)
    active = np.asarray(box) > 0
    D2 = 0 * D2 if D2_zero else D2
    return [(theta, _he(P @ (nominal + E @ np.diag(theta[active] - 1.0) @ Fb)),
             _he(P @ D2) + KAPPA_A * P) for theta in _vertices(box)]


def _sprocedure(pb, box, P, lam, D2_zero=False):
    """``(U, K_decay, K_lam)`` of the real loop's S-procedure form, rebuilt."""
    nominal, E, Fb, D2 = _real_loop(pb, box)
    D2 = 0 * D2 if D2_zero else D2
    r2 = np.asarray(box)[np.asarray(box) > 0] ** 2
    m, size = E.shape[1], E.shape[0]
    Z, Zm = np.zeros((size, m)), np.zeros((m, m))
    U = np.block([[_he(P @ nominal), P @ E], [E.T @ P, Zm]])
    K_decay = np.block([[_he(P @ D2) + KAPPA_A * P, Z], [Z.T, Zm]])
    K_lam = np.block([[Fb.T @ np.diag(lam * r2) @ Fb, Z], [Z.T, -np.diag(lam)]])
    return U, K_decay, K_lam


def _nominal_lyapunov(pb):
    """P with ``He(P M(I)) = -I`` for the real loop (no SDP)."""
    nominal = _real_loop(pb, pb.delta_theta)[0]
    X = sla.solve_continuous_lyapunov(nominal.T, -np.eye(nominal.shape[0]))
    return 0.5 * (X + X.T)


def _thresholds(terms):
    """The least b of each vertex, ``lambda_max(t1, -t0)`` (scipy), for a P with every
    ``t0 = He(P M_v)`` negative definite (asserted)."""
    out = []
    for _, t0, t1 in terms:
        assert np.linalg.eigvalsh(t0)[-1] < 0
        out.append(sla.eigh(t1, -t0, eigvals_only=True)[-1])
    return np.array(out)


def _fake_design(pb, P, b):
    """What real_loop_check reads of a design."""
    return SimpleNamespace(problem=pb, lyapunov=QuadraticLyapunov(P=P), kappa_a=KAPPA_A, b=b)


def _path_problem(N, box):
    return ConsensusProblem(n=2, network=Network.path(N), K=[8.0, 9.0], G=[2.0, 2.0],
                            delta_theta=box, T=2.0)


# -- real_loop_check ---------------------------------------------------------------------------

def test_real_loop_check_of_the_paper_design_at_every_vertex(paper_design):
    """The Theorem 3 design's V (35) = blockdiag(Pc, c P0) and its b at the 16 vertices: the
    residual is the largest recomputed one, worst_theta its vertex (unique), and it fails."""
    d = paper_design
    P = sla.block_diag(d.Pc, d.c * d.P0)
    terms = _decay_terms(PB, PB.delta_theta, P)
    res = np.array([_residual(d.b * t0, t1) for _, t0, t1 in terms])
    k = int(np.argmax(res))
    assert np.sort(res)[-1] - np.sort(res)[-2] > 1e-6      # one worst vertex
    check = real_loop_check(d)
    assert check.residual == pytest.approx(res[k], rel=1e-9, abs=1e-13)
    np.testing.assert_allclose(check.worst_theta, terms[k][0], rtol=0, atol=1e-15)
    assert check.n_vertices == 16 and check.model == "real"
    assert check.holds is False and res[k] > CERTIFICATE_RTOL


@pytest.mark.parametrize("box", [PB.delta_theta, np.array([0.09, 0.02, 0.06, 0.0])])
def test_real_loop_check_reports_the_one_vertex_that_fails(box):
    """A P (He(P M(I)) = -I) and a b between the two largest vertex thresholds: exactly one
    vertex fails, and the check reports that vertex and its residual; just above the largest
    threshold every vertex holds and the residual is the largest, negative one."""
    pb = PB.replace(delta_theta=box)
    P = _nominal_lyapunov(pb)
    terms = _decay_terms(pb, box, P)
    b_v = _thresholds(terms)
    order = np.argsort(b_v)
    top, second = b_v[order[-1]], b_v[order[-2]]
    assert top > 1.01 * second
    b = 0.5 * (top + second)
    res = np.array([_residual(b * t0, t1) for _, t0, t1 in terms])
    assert np.flatnonzero(res > CERTIFICATE_RTOL).tolist() == [order[-1]]
    check = real_loop_check(_fake_design(pb, P, b))
    assert check.holds is False and check.n_vertices == len(terms) == 2 ** int((box > 0).sum())
    assert check.residual == pytest.approx(res[order[-1]], rel=1e-9)
    np.testing.assert_allclose(check.worst_theta, terms[order[-1]][0], rtol=0, atol=1e-15)
    assert np.all(check.worst_theta[box == 0] == 1.0)
    # above every threshold: holds, the largest residual and its vertex
    b = 1.05 * top
    res = np.array([_residual(b * t0, t1) for _, t0, t1 in terms])
    k = int(np.argmax(res))
    assert np.all(res < -CERTIFICATE_RTOL) and np.sort(res)[-1] - np.sort(res)[-2] > 1e-9
    check = real_loop_check(_fake_design(pb, P, b))
    assert check.holds is True and check.residual == pytest.approx(res[k], rel=1e-9)
    np.testing.assert_allclose(check.worst_theta, terms[k][0], rtol=0, atol=1e-15)


@pytest.mark.parametrize("at, holds", [(1.0, True), (2.0, False)])
def test_real_loop_check_holds_up_to_the_tolerance(monkeypatch, at, holds):
    """The vertex residuals replaced by -1 but at one vertex, found by its matrix (rebuilt
    here), where it is ``at * CERTIFICATE_RTOL``: holds up to the tolerance, not beyond, and
    reports that vertex whatever the order of the vertices."""
    from lmi_ptc import inequalities
    pb = PB
    nominal, E, Fb, _ = _real_loop(pb, pb.delta_theta)
    target = np.array([1.08, 0.91, 0.92, 1.09])   # theta of one vertex, 1 +- delta_theta
    M_target = nominal + E @ np.diag(target - 1.0) @ Fb

    def residuals(P, matrices, D2, kappa_a, b):
        return [at * CERTIFICATE_RTOL if np.allclose(M, M_target, rtol=0, atol=1e-12) else -1.0
                for M in matrices]
    monkeypatch.setattr(inequalities, "robust_decay_residuals", residuals)
    check = real_loop_check(_fake_design(pb, np.eye(2 * pb.nN), 10.0))
    assert check.holds is holds and check.residual == at * CERTIFICATE_RTOL
    np.testing.assert_allclose(check.worst_theta, target, rtol=0, atol=1e-15)


def test_real_loop_check_vertex_limit_counts_the_uncertain_followers():
    """VERTEX_N_LIMIT uncertain followers are checked (2^12 vertices), also with a 13th exact
    one; 13 uncertain followers are refused. (No SDP: P from He(P M(I)) = -I.)"""
    assert VERTEX_N_LIMIT == 12
    for box in (np.full(12, 0.01), np.r_[np.full(12, 0.01), 0.0]):
        pb = _path_problem(box.size, box)
        check = real_loop_check(_fake_design(pb, _nominal_lyapunov(pb), 50.0))
        assert check.n_vertices == 4096 and np.isfinite(check.residual)
        assert check.worst_theta[12:].tolist() == [1.0] * (box.size - 12)
        assert np.all(np.abs(np.abs(check.worst_theta[:12] - 1.0) - 0.01) < 1e-15)
    pb = _path_problem(13, np.full(13, 0.01))
    with pytest.raises(ModelError, match="13 uncertain followers"):
        real_loop_check(_fake_design(pb, np.eye(2 * pb.nN), 50.0))


# -- the helpers of every recheck --------------------------------------------------------------

def test_is_strict_needs_a_margin_beyond_the_tolerance():
    for r, strict in [(-2.0 * CERTIFICATE_RTOL, True), (-1.0, True),
                      (-CERTIFICATE_RTOL, False), (0.0, False), (0.5 * CERTIFICATE_RTOL, False),
                      (1.0, False), (-np.inf, False), (np.nan, False), (np.inf, False)]:
        assert common.is_strict(r) is strict, r


def _rotated(eigenvalues, seed=0):
    """A symmetric matrix with these eigenvalues, in a random orthonormal basis."""
    Q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((len(eigenvalues),) * 2))
    M = Q @ np.diag(eigenvalues) @ Q.T
    return 0.5 * (M + M.T)


@pytest.mark.parametrize("s", [1e-3, 1.0, 1e4])
def test_positive_definite_relative_to_the_largest_eigenvalue(s):
    """Definite when lambda_min exceeds DEFINITENESS_RTOL lambda_max (not the middle one): at 1.5
    and 0.7 times the tolerance, at any scale; diagonal ones exactly at it are singular."""
    rtol = DEFINITENESS_RTOL
    assert common.positive_definite(_rotated([1.5 * rtol * s, 0.5 * s, s]))
    assert not common.positive_definite(_rotated([0.7 * rtol * s, 0.5 * s, s]))
    assert not common.positive_definite(_rotated([-0.1 * s, 0.5 * s, s]))
    assert not common.positive_definite(np.diag([rtol, 0.5, 1.0]) * s)
    assert common.positive_definite(np.diag([1.0001 * rtol, 0.5, 1.0]) * s)


def test_positive_definite_refuses_no_matrix_and_non_finite_ones():
    assert common.positive_definite(None) is False
    assert not common.positive_definite(np.zeros((3, 3)))
    for value in (np.nan, np.inf):
        for i, j in [(1, 1), (0, 2), (0, 1)]:
            M = 2.0 * np.eye(3)
            M[i, j] = M[j, i] = value
            assert common.positive_definite(M) is False


def test_positive_definite_reads_the_symmetric_part():
    """``x' M x > 0`` reads the symmetric part only: a skew part changes nothing (a numpy
    eigensolver given M itself would read one triangle)."""
    S = _rotated([1.0, 2.0, 3.0])
    K = np.array([[0.0, 5.0, -1.0], [-5.0, 0.0, 2.0], [1.0, -2.0, 0.0]])
    assert common.positive_definite(S + K) and common.positive_definite(S - K)
    assert not common.positive_definite(_rotated([-1.0, 2.0, 3.0]) + 10.0 * K)


def test_symmetric_value_and_largest_eigenvalue():
    X = cp.Variable((3, 3))
    assert common.symmetric_value(X) is None
    A = np.array([[1.0, 2.0, 0.0], [4.0, 3.0, -1.0], [0.5, 1.0, -2.0]])
    X.value = A
    np.testing.assert_array_equal(common.symmetric_value(X), 0.5 * (A + A.T))
    S = cp.Variable((3, 3), symmetric=True)
    S.value = _rotated([1.0, 2.0, 3.0])
    np.testing.assert_allclose(common.symmetric_value(S), S.value, rtol=0, atol=1e-15)
    M = _rotated([-4.0, 0.5, 2.5])
    assert common.largest_eigenvalue_or_nan(M) == pytest.approx(
        max(np.linalg.eigvals(M).real), rel=1e-12)
    assert np.isnan(common.largest_eigenvalue_or_nan(None))


# -- RobustDecayForm: residual, threshold and the vertex recheck of the S-procedure ------------

def _sprocedure_multipliers(pb, box, P):
    """A scalar multiplier lam (the same for every follower) with ``U + K_lam`` negative
    definite, found on a grid (asserted)."""
    for lam in np.geomspace(1e-2, 1e3, 61):
        U, _, K_lam = _sprocedure(pb, box, P, np.full(int((box > 0).sum()), lam))
        if np.linalg.eigvalsh(U + K_lam)[-1] < 0:
            return np.full(int((box > 0).sum()), lam)
    raise AssertionError("no multiplier on the grid")


@pytest.mark.parametrize("D2_zero", [False, True])
def test_robust_decay_form_residuals_and_thresholds(D2_zero):
    """The real loop's vertex and S-procedure forms on a chosen P: residuals at b (the largest
    over the vertices) and the least b of each form (the largest vertex threshold; the
    S-procedure pencil), with the system's D2 and with D2 = 0 (after t_f)."""
    pb = PB
    box = pb.delta_theta
    form = RobustDecayForm(pb, box, KAPPA_A, model="real")
    D2 = form.constant_gain_D2() if D2_zero else None
    P = _nominal_lyapunov(pb)
    terms = _decay_terms(pb, box, P, D2_zero)
    b_v = _thresholds(terms)
    for b in (0.5 * b_v.max(), 2.0 * b_v.max()):
        res = max(_residual(b * t0, t1) for _, t0, t1 in terms)
        assert form.residual("vertices", b, P, None, D2=D2) == pytest.approx(res, rel=1e-9)
    assert form.threshold_b("vertices", P, None, D2=D2) == pytest.approx(b_v.max(), rel=1e-9)
    lam = _sprocedure_multipliers(pb, box, P)
    U, K_decay, K_lam = _sprocedure(pb, box, P, lam, D2_zero)
    b_s = sla.eigh(K_decay, -(U + K_lam), eigvals_only=True)[-1]
    assert b_s >= b_v.max() * (1 - 1e-9)          # the S-procedure implies every vertex
    assert form.threshold_b("s-procedure", P, lam, D2=D2) == pytest.approx(b_s, rel=1e-9)
    for b in (0.5 * b_s, 2.0 * b_s):
        res = _residual(b * U, K_decay + b * K_lam)      # K_lam is linear in the multipliers
        assert form.residual("s-procedure", b, P, b * lam, D2=D2) == pytest.approx(res, rel=1e-9)


def test_robust_decay_threshold_is_inf_without_a_definite_side():
    """A P that does not make -He(P M_v) definite at every vertex has no least b: -I, and a P
    (He(P M(I)) = -I) whose box is widened until one vertex loses it."""
    pb = PB
    form = RobustDecayForm(pb, pb.delta_theta, KAPPA_A, model="real")
    assert form.threshold_b("vertices", -np.eye(2 * pb.nN), None) == np.inf
    P = _nominal_lyapunov(pb)
    for scale in np.linspace(1.0, 10.0, 181):
        box = np.minimum(scale * pb.delta_theta, 0.95)
        tops = [np.linalg.eigvalsh(t0)[-1] for _, t0, _ in _decay_terms(pb, box, P)]
        if max(tops) > 0:
            break
    assert max(tops) > 0 and min(tops) < 0         # lost at some vertices, not all
    wide = RobustDecayForm(pb, box, KAPPA_A, model="real")
    assert wide.threshold_b("vertices", P, None) == np.inf


def test_the_sprocedure_recheck_records_the_vertices_up_to_the_limit():
    """An S-procedure design is rechecked at every vertex (the largest recomputed residual) up
    to VERTEX_N_LIMIT uncertain followers, not beyond; a vertex design records nothing more."""
    pb = PB
    form = RobustDecayForm(pb, pb.delta_theta, KAPPA_A, model="real")
    P = _nominal_lyapunov(pb)
    b = 20.0
    ledger = Ledger()
    form.recheck(ledger, "s-procedure", b, P, None)
    res = max(_residual(b * t0, t1) for _, t0, t1 in _decay_terms(pb, pb.delta_theta, P))
    assert list(ledger.residuals) == ["robust_decay_vertices"]
    assert ledger.residuals["robust_decay_vertices"] == pytest.approx(res, rel=1e-9)
    ledger = Ledger()
    form.recheck(ledger, "vertices", b, P, None)
    assert ledger.residuals == {}
    for N, recorded in [(12, True), (13, False)]:
        big = _path_problem(N, np.full(N, 0.01))
        ledger = Ledger()
        RobustDecayForm(big, big.delta_theta, KAPPA_A, model="real").recheck(
            ledger, "s-procedure", 50.0, np.eye(2 * big.nN), None)
        assert ("robust_decay_vertices" in ledger.residuals) is recorded


# -- the SDP steps, their answers replaced ------------------------------------------------------

class _FakeSolver:
    """``solve_sdp`` answering with chosen values: records what it was given."""

    def __init__(self, values, outcome=ACCEPTED):
        self.values, self.outcome, self.calls = values, outcome, []

    def __call__(self, problem, name, *, time_limit=None, raise_on_failure=True):
        self.calls.append((name, raise_on_failure,
                           {p.name(): p.value for p in problem.parameters()}))
        for var, value in self.values:
            var.value = value
        return SolveInfo(name, "Solved" if self.outcome == ACCEPTED else "AlmostSolved",
                         self.outcome, 0.0, 0)


def _gevp_step(monkeypatch, lmi, b, values, outcome=ACCEPTED):
    fake = _FakeSolver(values, outcome)
    monkeypatch.setattr(forms, "solve_sdp", fake)
    step, infos, P, lam_hat = lmi.step(b, None)
    assert len(fake.calls) == 1 and fake.calls[0][1] is False   # a failed step must not raise
    assert list(fake.calls[0][2].values()) == [pytest.approx(1.0 / b, rel=1e-15)]
    assert infos[0].problem == fake.calls[0][0] and step.value == b
    return step, P, lam_hat


def test_gevp_step_refuses_a_negative_definite_P_that_meets_the_inequality(monkeypatch):
    """Exact sensors (one vertex, M(I)) and b = 0.01, where b M(I) + D2 + kappa_a / 2 I is
    anti-stable: P from He(P (b M + D2 + kappa_a / 2 I)) = -I satisfies the decay LMI strictly
    but is negative definite; the GEVP's positivity (P > 0) refuses it."""
    pb = PB.replace(delta_theta=0.0)
    box = np.zeros(pb.N)
    lmi = GevpLmi(RobustDecayForm(pb, box, KAPPA_A, model="real"), "vertices")
    nominal, _, _, D2 = _real_loop(pb, box)
    b = 0.01
    A_b = b * nominal + D2 + 0.5 * KAPPA_A * np.eye(2 * pb.nN)
    X = sla.solve_continuous_lyapunov(A_b.T, -np.eye(2 * pb.nN))
    P = 0.5 * (X + X.T)
    assert np.linalg.eigvalsh(P)[-1] < 0
    (_, t0, t1), = _decay_terms(pb, box, P)
    res = _residual(b * t0, t1)
    assert res < -0.01
    step, P_out, lam_hat = _gevp_step(monkeypatch, lmi, b, [(lmi.Pc, P)])
    assert step.certified is False and lam_hat is None
    assert step.residual == pytest.approx(res, rel=1e-9)
    assert step.norm_P == pytest.approx(np.linalg.eigvalsh(P)[-1], rel=1e-9)
    np.testing.assert_allclose(P_out, P, rtol=0, atol=1e-12 * np.abs(P).max())
    # the same P, its sign flipped, is positive definite but fails: refused too
    step, _, _ = _gevp_step(monkeypatch, lmi, b, [(lmi.Pc, -P)])
    assert step.certified is False and step.residual == pytest.approx(
        _residual(-b * t0, -t1), rel=1e-9) and step.residual > 0


def test_gevp_step_vertices_certifies_only_where_every_vertex_holds(monkeypatch):
    """The vertex GEVP step answered with P (He(P M(I)) = -I): between the two largest vertex
    thresholds it fails, at the one vertex's residual; above them it is certified."""
    pb = PB
    lmi = GevpLmi(RobustDecayForm(pb, pb.delta_theta, KAPPA_A, model="real"), "vertices")
    P = _nominal_lyapunov(pb)
    terms = _decay_terms(pb, pb.delta_theta, P)
    b_v = np.sort(_thresholds(terms))
    for b, certified in [(0.5 * (b_v[-1] + b_v[-2]), False), (1.05 * b_v[-1], True)]:
        res = max(_residual(b * t0, t1) for _, t0, t1 in terms)
        step, P_out, _ = _gevp_step(monkeypatch, lmi, b, [(lmi.Pc, P)])
        assert step.certified is certified and step.residual == pytest.approx(res, rel=1e-9)
        assert step.norm_P == pytest.approx(np.linalg.eigvalsh(P)[-1], rel=1e-12)
        assert bool(res < -CERTIFICATE_RTOL) is certified


def test_gevp_step_sprocedure_multipliers_scaled_with_b(monkeypatch):
    """The S-procedure step's multipliers of the LMI not divided by b are b lam, and its residual
    is the recomputed one with them."""
    pb = PB
    box = pb.delta_theta
    lmi = GevpLmi(RobustDecayForm(pb, box, KAPPA_A, model="real"), "s-procedure")
    P = _nominal_lyapunov(pb)
    lam = _sprocedure_multipliers(pb, box, P)
    U, K_decay, K_lam = _sprocedure(pb, box, P, lam)
    b_s = sla.eigh(K_decay, -(U + K_lam), eigvals_only=True)[-1]
    for b, certified in [(0.9 * b_s, False), (1.1 * b_s, True)]:
        step, P_out, lam_hat = _gevp_step(monkeypatch, lmi, b, [(lmi.Pc, P), (lmi.lam, lam)])
        np.testing.assert_allclose(lam_hat, b * lam, rtol=1e-15)
        res = _residual(b * U, K_decay + b * K_lam)
        assert step.certified is certified and step.residual == pytest.approx(res, rel=1e-9)


def test_gevp_step_of_the_paper_model_and_without_an_answer(monkeypatch):
    """(33)'s P is blockdiag(Pc, P0t) of the two variables; a step without an accepted answer
    has no P, a NaN residual and is not certified."""
    pb = PB
    lmi = GevpLmi(RobustDecayForm(pb, pb.delta_theta, KAPPA_A, model="paper"), "vertices")
    Pc, P0t = _rotated(np.linspace(1, 8, 8), 1), _rotated(np.linspace(2, 3, 8), 2)
    step, P_out, _ = _gevp_step(monkeypatch, lmi, 10.0, [(lmi.Pc, Pc), (lmi.P0t, P0t)])
    np.testing.assert_allclose(P_out, sla.block_diag(Pc, P0t), rtol=0, atol=1e-14)
    assert step.norm_P == pytest.approx(8.0, rel=1e-12)
    step, P_out, lam_hat = _gevp_step(monkeypatch, lmi, 10.0, [(lmi.Pc, Pc), (lmi.P0t, P0t)],
                                      outcome=FAILED)
    assert P_out is None and lam_hat is None and step.certified is False
    assert np.isnan(step.residual) and np.isnan(step.norm_P)


def test_gevp_lmi_sizes():
    """The LMI sizes and vertex counts a design reports: 2nN per vertex (16 of them), 2nN + m
    for the S-procedure; (33)'s P has two nN-sized blocks, the real loop's is full."""
    pb = PB
    nN, m = pb.nN, int((pb.delta_theta > 0).sum())
    for model in ("paper", "real"):
        form = RobustDecayForm(pb, pb.delta_theta, KAPPA_A, model=model)
        v, s = GevpLmi(form, "vertices"), GevpLmi(form, "s-procedure")
        assert (v.size, v.n_vertices, s.size, s.n_vertices) == (2 * nN, 16, 2 * nN + m, 0)
        assert (form.n_vertices("vertices"), form.n_vertices("s-procedure")) == (16, 0)
        assert v.Pc.shape == ((nN, nN) if model == "paper" else (2 * nN, 2 * nN))
        assert (v.P0t is None) is (model == "real")


def test_gevp_steps_of_clarabel_below_and_above_the_least_b():
    """Real SDPs (the real loop's S-procedure, 20-sized): at b = T, below the least b, the step
    is not certified and does not raise; at 3 T it is, and Clarabel's P passes the GEVP's
    positivity condition at every vertex (He(P M_v) < 0, so the P certified at b certifies every
    larger b), by numpy on the returned matrix."""
    pb = PB
    lmi = GevpLmi(RobustDecayForm(pb, pb.delta_theta, KAPPA_A, model="real"), "s-procedure")
    step, _, P, lam_hat = lmi.step(pb.T, None)
    assert step.certified is False
    step, _, P, lam_hat = lmi.step(3.0 * pb.T, None)
    assert step.certified is True and np.linalg.eigvalsh(P)[0] > 0.99   # P >= I
    U, K_decay, K_lam = _sprocedure(pb, pb.delta_theta, P, lam_hat / (3.0 * pb.T))
    assert step.residual == pytest.approx(
        _residual(3.0 * pb.T * U, K_decay + 3.0 * pb.T * K_lam), rel=1e-9)
    assert np.linalg.eigvalsh(U + K_lam)[-1] <= 1e-9 * np.abs(U).max()
    terms = _decay_terms(pb, pb.delta_theta, P)
    assert max(np.linalg.eigvalsh(t0)[-1] for _, t0, _ in terms) < 0
    for b in (3.0 * pb.T, 30.0 * pb.T):
        assert max(_residual(b * t0, t1) for _, t0, t1 in terms) < 0


# -- QuadraticStabilityLmi: residual and step ---------------------------------------------------

def _stability_terms(pb, d, P, model):
    """``(He(P A), He(P E_v))`` at every vertex of the profile d (box s d), rebuilt."""
    H, F = _factors(pb, d)
    if model == "paper":
        A, E, Fb = pb.Ac, H, F
    else:
        A, E, Fb, _ = _real_loop(pb, d)
    active = d > 0
    return [(_he(P @ A), _he(P @ (E @ np.diag(theta[active] - 1.0) @ Fb)))
            for theta in _vertices(d)], (A, E, Fb)


@pytest.mark.parametrize("model", ["paper", "real"])
def test_quadratic_stability_residuals_and_step(monkeypatch, model):
    """The scale search's test on a chosen P (He(P A) = -I): its vertex residual (the largest)
    and S-procedure residual at scale s, and the step's answer refused when the LMI fails
    (P > 0 there) and accepted when it holds strictly; max_delta_theta = s max(d)."""
    pb = PB
    d = pb.delta_theta
    size = pb.nN if model == "paper" else 2 * pb.nN
    lmi_v = QuadraticStabilityLmi(pb, d, "vertices", model)
    lmi_s = QuadraticStabilityLmi(pb, d, "s-procedure", model)
    P0, _ = lmi_v.analytic_start()
    terms, (A, E, Fb) = _stability_terms(pb, d, P0, model)
    np.testing.assert_allclose(_he(P0 @ A), -np.eye(size), atol=1e-9)
    lam = np.full(E.shape[1], 2.0 * np.linalg.norm(P0 @ E, 2) ** 2)
    M0 = np.block([[_he(P0 @ A), P0 @ E], [E.T @ P0, -np.diag(lam)]])
    N0 = sla.block_diag(Fb.T @ np.diag(lam * d[d > 0] ** 2) @ Fb, np.zeros((E.shape[1],) * 2))

    def recomputed(method, s):
        if method == "vertices":
            return max(_residual(t0, s * t1) for t0, t1 in terms)
        return _residual(M0, s * s * N0)
    for s in (0.5, 2.0, 8.0):
        assert lmi_v.residual(s, P0, None) == pytest.approx(recomputed("vertices", s), rel=1e-9)
        assert lmi_s.residual(s, P0, lam) == pytest.approx(recomputed("s-procedure", s),
                                                           rel=1e-9)
    s_ok = 0.5 * lmi_s.extend(P0, lam)
    s_bad = 2.0 * lmi_v.extend(P0, None)
    for lmi, values in [(lmi_v, [(lmi_v.P, P0)]), (lmi_s, [(lmi_s.P, P0), (lmi_s.lam, lam)])]:
        for s, certified in [(s_ok, True), (s_bad, False)]:
            fake = _FakeSolver(values)
            monkeypatch.setattr(forms, "solve_sdp", fake)
            step, infos, P_out, lam_out = lmi.step(s, None)
            name, raises, params = fake.calls[0]
            assert raises is False and name.startswith(
                "etahat-block" if model == "paper" else "real-loop")
            assert list(params.values()) == [s * s if lmi.method == "s-procedure" else s]
            expected = recomputed(lmi.method, s)
            assert step.certified is certified
            assert step.residual == pytest.approx(expected, rel=1e-9)
            assert bool(expected < -CERTIFICATE_RTOL) is certified
            assert step.max_delta_theta == pytest.approx(s * 0.09, rel=1e-15)
            assert step.norm_P == pytest.approx(np.linalg.eigvalsh(P0)[-1], rel=1e-12)
            if lmi.method == "s-procedure":
                np.testing.assert_array_equal(lam_out, lam)
            else:
                assert lam_out is None
    fake = _FakeSolver([(lmi_v.P, P0)], outcome=FAILED)
    monkeypatch.setattr(forms, "solve_sdp", fake)
    step, _, P_out, _ = lmi_v.step(s_ok, None)
    assert P_out is None and step.certified is False and np.isnan(step.residual)


# -- the design near the limit: the first certified trial whose design passes its recheck ------

def test_design_near_limit_takes_the_largest_point_whose_design_rechecks():
    """Real-loop points (scale, P, None), the largest first: a P (-I) whose design fails is
    skipped for the next one; only the last DESIGN_ATTEMPTS points are tried."""
    pb = PB
    d = pb.delta_theta
    good = _nominal_lyapunov(pb)
    bad = -np.eye(2 * pb.nN)

    def form_at(scale):
        return RobustDecayForm(pb, scale * d, KAPPA_A, model="real")
    points = [(0.5, good, None), (0.8, bad, None), (0.9, bad, None)]
    rd, scale = sensitivity._design_near_limit(form_at, points, "vertices", "real", "")
    assert scale == 0.5 and rd.certified and rd.construction == "direct"
    b = max(_thresholds(_decay_terms(pb, 0.5 * d, good)))
    assert rd.b == pytest.approx(max(b, pb.T), rel=1e-9)
    np.testing.assert_array_equal(rd.P, good)
    points = [(0.1, good, None)] + [(0.2 + 0.01 * k, bad, None) for k in range(DESIGN_ATTEMPTS)]
    rd, scale = sensitivity._design_near_limit(form_at, points, "vertices", "real", "")
    assert not rd.certified and rd.P is None and scale == 0.2


# -- the measures' cache key: a sweep over each field it reads ---------------------------------

@pytest.mark.parametrize("first, config", [
    ({}, {"G": [3.0, 3.0]}), ({}, {"K": [9.0, 10.0]}),
    ({}, {"delta_theta": [0.09, 0.08, 0.09, 0.08]}),
    ({"topology": "path"}, {"topology": "star"})])   # both rebuilt: the same uniform profile
def test_cached_constant_theta_limit_follows_each_key_field(paper, first, config):
    """Two rows that differ in one field the key reads (G, K, the profile, the network): each
    row's cached value is its own problem's, computed here without the cache (and they
    differ)."""
    from lmi_ptc.robust import constant_theta_limit
    from lmi_ptc.studies import run_configuration
    from lmi_ptc.studies.measures import clear_problem_cache
    from lmi_ptc.studies.rows import build_problem
    names = ("constant_theta_limit", "constant_theta_limit_real")
    clear_problem_cache()
    try:
        rows = [run_configuration(paper, c, names) for c in (first, config)]
    finally:
        clear_problem_cache()
    a, b = (build_problem(paper, c).to_dict() for c in (first, config))
    assert [k for k in a if a[k] != b[k]] == [next(iter(config)).replace("topology", "network")]
    for c, row in zip((first, config), rows):
        pb = build_problem(paper, c)
        assert row["error"] is None
        for name, model in zip(names, ("paper", "real")):
            assert row[name] == constant_theta_limit(pb, model=model).max_delta_theta
    assert rows[0]["constant_theta_limit"] != rows[1]["constant_theta_limit"]


def test_sweep_over_the_observer_gain_recomputes_the_robust_measures(paper):
    """A sweep over G (one process, the cache shared): every row's direct-LMI-free measures are
    its own G's, computed here without the cache, and they differ from row to row."""
    from lmi_ptc.robust import constant_theta_limit
    from lmi_ptc.studies import sweep
    from lmi_ptc.studies.measures import clear_problem_cache
    gains = [[2.0, 2.0], [3.0, 2.0], [2.0, 4.0]]
    clear_problem_cache()
    try:
        table = sweep(paper, {"G": gains}, ("constant_theta_limit", "constant_theta_limit_real"),
                      executor="serial", progress=False)
    finally:
        clear_problem_cache()
    values = []
    for G, row in zip(gains, table.rows):
        pb = paper.replace(G=G)
        assert row["constant_theta_limit"] == constant_theta_limit(pb).max_delta_theta
        assert row["constant_theta_limit_real"] == constant_theta_limit(
            pb, model="real").max_delta_theta
        values.append(row["constant_theta_limit"])
    assert len(set(values)) == len(gains)


def test_empirical_real_key_reads_T_kappa_a_and_the_problem(monkeypatch, paper):
    """The real-loop design's empirical limit is cached on T, kappa_a and the problem's robust
    fields: rows that differ in one of them get their own value (the design and its limit faked,
    the value naming what it was computed from), rows that differ in rho share one."""
    import lmi_ptc.robust as robust
    from lmi_ptc.studies import measures, run_configuration
    computed = []

    def fake_design(problem, kappa_a, strict):
        return SimpleNamespace(problem=problem, kappa_a=kappa_a)

    def fake_limit(design):
        computed.append(design)
        pb = design.problem
        return SimpleNamespace(upper=float(pb.T + 10 * design.kappa_a + 100 * pb.G.sum()))
    monkeypatch.setattr(robust, "design_real_loop", fake_design)
    monkeypatch.setattr(measures, "empirical_delta_theta_limit", fake_limit)
    configs = [{}, {"T": 3.0}, {"kappa_a": 0.5}, {"G": [3.0, 2.0]}, {"rho": 0.5}]
    measures.clear_problem_cache()
    try:
        rows = [run_configuration(paper, c, ("empirical_limit_real",)) for c in configs]
    finally:
        measures.clear_problem_cache()
    expected = [paper.T + 10 * 0.001 + 100 * 4.0, 3.0 + 0.01 + 400.0, paper.T + 5.0 + 400.0,
                paper.T + 0.01 + 500.0, paper.T + 0.01 + 400.0]
    assert [r["error"] for r in rows] == [None] * 5
    assert [r["empirical_limit_real"] for r in rows] == pytest.approx(expected, rel=1e-15)
    assert len(computed) == 4          # the row with another rho shares the first's
