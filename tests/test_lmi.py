"""Tests of lmi_ptc.robust: docs/conventions.md §5.1 (pencil = LMI) and §5.2 (the direct robust LMI)."""

import json
import math
import warnings

import numpy as np
import pytest
import scipy.linalg as sla

from lmi_ptc import (ConsensusProblem, Network, design_output_feedback, design_practical,
                     design_state_feedback)
from lmi_ptc.examples import paper_problem
from lmi_ptc.exceptions import ModelError, NotCertifiedError
from lmi_ptc.robust import (LMI_AGREEMENT_RTOL, PUBLISHED_BOUND, VERTEX_N_LIMIT, CertifiedSensitivity,
                         ConservatismRow, ConstantThetaLimit, PencilLmiRow, RobustDesign,
                         certified_delta_theta, compare_pencil_lmi, conservatism_table,
                         constant_theta_limit, min_b_gevp)
from lmi_ptc.model import he
from lmi_ptc.pencil import inequality_residual
from lmi_ptc.synthesis import lyapunov_equation_pair
from lmi_ptc.tolerances import CERTIFICATE_RTOL

GRAPHS = ("path", "ring", "star", "complete")


# -- helpers ------------------------------------------------------------------------

def random_problem(seed):
    """A well-posed random problem: K Hurwitz for every eigenvalue of Lbar, G from negative real roots."""
    rng = np.random.default_rng(seed)
    kind = GRAPHS[seed % len(GRAPHS)]
    N = int(rng.integers(2, 5))
    n = 1 + seed % 3
    pinned = tuple(sorted(set(int(k) for k in rng.choice(N, size=int(rng.integers(1, N + 1)), replace=False))))
    network = getattr(Network, kind)(N, pinned=pinned, weight=float(rng.uniform(0.5, 2.0)),
                                     pin_weight=float(rng.uniform(0.5, 2.0)))
    lam_min = network.eigenvalues[0]
    if n == 1:
        K = [rng.uniform(0.5, 3.0)]
    elif n == 2:
        K = list(rng.uniform(0.5, 5.0, size=2))
    else:
        k2, k3 = rng.uniform(1.0, 5.0, size=2)
        # s^3 + lam k3 s^2 + lam k2 s + lam k1 is Hurwitz iff lam k2 k3 > k1 (Routh), for every lam >= lam_min
        K = [rng.uniform(0.2, 0.8) * lam_min * k2 * k3, k2, k3]
    G = np.poly(-rng.uniform(0.5, 3.0, size=n))[1:]
    return ConsensusProblem(n=n, network=network, K=K, G=G, delta_theta=rng.uniform(0.0, 0.1, size=N),
                            rho=rng.uniform(0.0, 1.0, size=n), T=0.05)


def vertex_thetas(delta_theta):
    """Every vertex theta of the box |theta_k - 1| <= delta_theta_k (shape (2^m, N))."""
    active = np.flatnonzero(delta_theta > 0)
    out = []
    for signs in np.array(np.meshgrid(*[[-1.0, 1.0]] * len(active))).reshape(len(active), -1).T:
        th = np.ones_like(delta_theta)
        th[active] += signs * delta_theta[active]
        out.append(th)
    return np.array(out)


def eta_block(problem, theta):
    """``Ac + Ag kron(Theta - I, I_n)``, written out independently of lmi_ptc.robust."""
    return problem.Ac + problem.Ag @ np.kron(np.diag(theta - 1.0), np.eye(problem.n))


def full_closed_loop(problem, theta):
    """``Acl(Theta) = [[Ac + Ag kron(Theta - I, I_n), Ag kron(Theta, I_n)], [0, A0]]`` of (33)."""
    nN, n = problem.nN, problem.n
    top = np.hstack([eta_block(problem, theta), problem.Ag @ np.kron(np.diag(theta), np.eye(n))])
    return np.vstack([top, np.hstack([np.zeros((nN, nN)), problem.A0])])


def robust_decay_residual(problem, delta_theta, b, P, kappa_a):
    """max over the vertices of inequality_residual(b He(P Acl), He(P D2) + kappa_a P)."""
    D2 = sla.block_diag(problem.D, problem.D)
    known = he(P @ D2) + kappa_a * P
    return max(inequality_residual(b * he(P @ full_closed_loop(problem, th)), known)
               for th in vertex_thetas(delta_theta))


def first_crossing(problem, profile):
    """Exact first loss of stability along s for every vertex: det(M(s) (+) M(s)) = 0, Kronecker sums.

    Before the first crossing every lambda_i + lambda_j has negative real part, so the smallest
    positive real s making the Kronecker sum singular is exactly the first crossing.
    """
    nN = problem.nN
    I = np.eye(nN)
    K0 = np.kron(problem.Ac, I) + np.kron(I, problem.Ac)
    best = np.inf
    for th in vertex_thetas(profile):
        E = problem.Ag @ np.kron(np.diag(th - 1.0), np.eye(problem.n))
        K1 = np.kron(E, I) + np.kron(I, E)
        w = sla.eig(K0, -K1, right=False)
        w = w[np.isfinite(w)]
        real = w[(np.abs(w.imag) <= 1e-8 * np.abs(w)) & (w.real > 0)].real
        if real.size:
            best = min(best, real.min())
    return best


@pytest.fixture(scope="module")
def paper():
    return paper_problem()


@pytest.fixture(scope="module")
def paper_equality_design(paper):
    Pc, P0 = lyapunov_equation_pair(paper, 2 / 0.9, 1.0)
    return design_output_feedback(paper, c1=0.9, kappa_a=0.001, Pc=Pc, P0=P0, strict=False)


@pytest.fixture(scope="module")
def paper_uniform_table(paper):
    return {row.quantity: row for row in conservatism_table(paper, profile="uniform")}


# -- docs/conventions.md §5.1: pencil = LMI -------------------------------------------------------------

@pytest.mark.parametrize("seed", range(8))
def test_pencil_equals_lmi_theorem3_random(seed):
    problem = random_problem(seed)
    rng = np.random.default_rng(100 + seed)
    design = design_output_feedback(problem, c1=float(rng.uniform(0.5, 0.95)),
                                    kappa_a=float(rng.uniform(1e-3, 1.0)), strict=False)
    rows = compare_pencil_lmi(design)
    assert [r.constant for r in rows] == ["delta_Ac", "delta_A0", "c", "b", "kappa_b_tilde", "kappa_b"]
    for row in rows:
        assert row.pencil_certified, (row.constant, design.notes)
        assert row.lmi_status == "Solved"
        assert row.certified, row
        assert row.relative_difference <= LMI_AGREEMENT_RTOL, row
        assert abs(row.lmi_value - row.pencil_value) <= LMI_AGREEMENT_RTOL * abs(row.pencil_value) + 1e-12
    b_row = rows[3]
    assert b_row.pencil_value > problem.T  # the b >= T floor is not what is being compared


@pytest.mark.parametrize("seed", range(8))
def test_pencil_equals_lmi_theorem2_random(seed):
    problem = random_problem(seed)
    design = design_state_feedback(problem, kappa_0=0.1 + 0.2 * seed)
    rows = compare_pencil_lmi(design)
    assert [r.constant for r in rows] == ["b_state", "kappa_2", "kappa_1"]
    for row in rows:
        assert row.certified and row.relative_difference <= LMI_AGREEMENT_RTOL, row
    assert rows[0].pencil_value > problem.T


@pytest.mark.parametrize("seed", (1, 6))
def test_pencil_equals_lmi_lyapunov_equation_pair(seed):
    """Pc, P0 from Lyapunov equations with a margin: He(P A) diagonal, delta_Ac = delta_A0 = 1."""
    problem = random_problem(seed)
    Pc, P0 = lyapunov_equation_pair(problem, 2.1 / 0.8, 1.1)
    design = design_output_feedback(problem, c1=0.8, kappa_a=0.01, Pc=Pc, P0=P0, strict=False)
    rows = {r.constant: r for r in compare_pencil_lmi(design)}
    assert all(r.certified and r.relative_difference <= LMI_AGREEMENT_RTOL for r in rows.values())
    assert rows["delta_Ac"].lmi_value == pytest.approx(1.0, rel=1e-6)


def test_paper_b_with_equality_is_flagged(paper_equality_design):
    design = paper_equality_design
    assert design.b_pencil == pytest.approx(4.4458, abs=1e-4)
    assert not design.certified
    rows = {r.constant: r for r in compare_pencil_lmi(design)}
    b = rows["b"]
    assert b.pencil_value == pytest.approx(4.4458, abs=1e-4)
    assert b.lmi_status == "PrimalInfeasible"
    assert math.isinf(b.lmi_value) and b.lmi_value > 0
    assert not b.certified and not b.pencil_certified
    assert "infeasible" in b.note
    # the flag is specific: the other constants of the same design are certified by their LMIs
    for name in ("delta_Ac", "delta_A0", "c", "kappa_b_tilde", "kappa_b"):
        assert rows[name].certified, rows[name]
    json.dumps([r.to_dict() for r in rows.values()])


def test_paper_margin_design_all_rows_certified(paper):
    design = design_output_feedback(paper, c1=0.9, kappa_a=0.001)
    rows = compare_pencil_lmi(design)
    assert all(isinstance(r, PencilLmiRow) for r in rows)
    assert all(r.certified for r in rows), [r for r in rows if not r.certified]
    assert {r.constant: r.lmi_value for r in rows}["b"] == pytest.approx(design.b, rel=1e-6)


def test_practical_design_rows(paper):
    design = design_practical(paper, c1=0.9, kappa_a=0.001, t_f=1.98, delta=0.02, strict=False)
    rows = {r.constant: r for r in compare_pencil_lmi(design)}
    assert set(rows) == {"delta_Ac", "delta_A0", "c", "b", "b_star", "kappa_b_tilde", "kappa_b"}
    assert rows["b"].pencil_value == design.b_before
    assert rows["b_star"].pencil_value == design.b_star
    assert all(r.certified for r in rows.values())


def test_compare_rejects_other_objects(paper):
    with pytest.raises(ModelError):
        compare_pencil_lmi(paper)


# -- docs/conventions.md §5.2: constant-theta limit -------------------------------------------------

@pytest.mark.parametrize("case", ("paper-uniform", "paper-profile", "random"))
def test_constant_theta_limit_is_the_exact_first_crossing(case, paper):
    if case == "random":
        problem = random_problem(5)
        profile = problem.delta_theta
        ct = constant_theta_limit(problem)
    else:
        problem = paper
        profile = np.ones(4) if case == "paper-uniform" else paper.delta_theta
        ct = constant_theta_limit(problem, profile="uniform" if case == "paper-uniform" else None)
    assert isinstance(ct, ConstantThetaLimit) and ct.exhaustive
    exact = first_crossing(problem, profile)
    assert np.isfinite(exact)
    # the bisection's bracket holds the exact crossing (to the Hurwitz tolerance and eig's accuracy)
    assert ct.scale * (1 - 1e-7) <= exact <= ct.scale_upper * (1 + 1e-7)
    assert ct.scale == pytest.approx(exact, rel=1e-7)
    # at the critical vertex, just beyond the limit, an eigenvalue has crossed
    th = ct.critical_theta
    assert np.linalg.eigvals(eta_block(problem, th)).real.max() >= -1e-6


def test_constant_theta_limit_vertex_count_limit():
    big = ConsensusProblem(n=1, network=Network.path(VERTEX_N_LIMIT + 1), K=[1.0], G=[1.0], delta_theta=0.1)
    with pytest.raises(ModelError, match="n_samples"):
        constant_theta_limit(big)
    sampled = constant_theta_limit(big, n_samples=50)
    assert not sampled.exhaustive and sampled.n_vertices == 52
    with pytest.raises(ModelError, match="s-procedure"):
        certified_delta_theta(big, method="vertices")
    with pytest.raises(ModelError, match="s-procedure"):
        min_b_gevp(big, method="vertices")


# -- docs/conventions.md §5.2: the certified sensitivity on the paper example ---------------------------------

@pytest.mark.slow
def test_conservatism_table_paper_uniform(paper_uniform_table):
    t = paper_uniform_table
    assert all(isinstance(r, ConservatismRow) for r in t.values())
    vertices = t["direct LMI of (33) (vertices)"].max_delta_theta
    sproc = t["direct LMI of (33) (s-procedure)"].max_delta_theta
    limit = t["constant-theta vertex limit of (33)"].max_delta_theta
    frob = t["paper Pc: Frobenius 1/|Pc Ag|_F"].max_delta_theta
    spec = t["paper Pc: spectral 1/||Pc Ag||_2"].max_delta_theta
    exact = t["paper Pc: exact ||Pc Ag kron(I_dtheta, I_n)||_2 <= 1"].max_delta_theta
    # docs/conventions.md §7: the paper's Frobenius bound with (58) met with equality is 0.0728
    assert frob == pytest.approx(0.0728, abs=5e-5)
    # ordering: Frobenius <= spectral <= exact <= direct LMI <= constant-theta limit
    assert frob <= spec <= exact * (1 + 1e-12)
    assert exact < sproc
    # the S-procedure is sufficient for the vertex condition (brackets of relative width 1e-4)
    assert sproc <= vertices * (1 + 1e-4)
    assert vertices <= limit
    # the targets: at least twice the published 0.1015, about 0.2035; the limit about 0.2313
    assert vertices >= 2 * PUBLISHED_BOUND
    assert sproc >= 2 * PUBLISHED_BOUND
    assert vertices == pytest.approx(0.2035, abs=2e-4)
    assert limit == pytest.approx(0.2313, abs=2e-4)
    assert t["direct LMI of (33) (vertices)"].ratio_to_published == pytest.approx(vertices / 0.1015)
    assert t["published 1/|Pc Ag|"].ratio_to_published == 1.0
    # the real loop's rows: every row names its model; the loop that runs is certified further
    real = t["direct LMI of the real loop (s-procedure)"]
    real_limit = t["constant-theta vertex limit of the real loop"]
    assert real.model == real_limit.model == "real" and t["published 1/|Pc Ag|"].model == "published"
    assert all(r.model == "paper" for q, r in t.items() if "real loop" not in q and "published" not in q)
    assert vertices < 0.48 <= real.max_delta_theta <= real_limit.max_delta_theta
    json.dumps([r.to_dict() for r in t.values()])


@pytest.mark.parametrize("seed", (0, 1, 4, 7))
def test_ordering_of_bounds_random(seed):
    """exact-norm pencil bound <= S-procedure <= vertices <= constant-theta limit, along the profile."""
    problem = random_problem(seed)
    pencil = design_output_feedback(problem, c1=0.8, kappa_a=0.01, strict=False)
    v = certified_delta_theta(problem, method="vertices", design=False, rtol=1e-3)
    s = certified_delta_theta(problem, method="s-procedure", design=False, rtol=1e-3)
    ct = constant_theta_limit(problem)
    # c1 He(Pc Ac) <= -(2 + mu) I with ||Pc Ag kron(I_dtheta, I_n)||_2 <= 1 makes He(Pc (Ac + ...)) < 0,
    # so the direct LMI certifies the exact-norm scale (up to delta_theta < 1)
    s_cap = 1.0 / problem.delta_theta.max()
    exact = min(pencil.delta_theta_scale_exact, s_cap)
    assert exact <= s.scale_upper
    assert s.capped == (s.scale_upper == s_cap)
    assert (pencil.delta_theta_scale_exact * problem.delta_theta.max()
            >= pencil.delta_theta_bound_spectral * (1 - 1e-12))
    assert s.scale <= v.scale_upper
    assert v.scale <= ct.scale_upper
    assert 0 < s.scale and 0 < v.scale


def test_certified_never_exceeds_constant_theta_limit_paper_profile(paper):
    """The example's own profile (0.08, 0.09, 0.08, 0.09), where the critical vertex is not uniform."""
    cert = certified_delta_theta(paper, method="vertices", design=False)
    ct = constant_theta_limit(paper)
    assert not np.allclose(ct.critical_theta, ct.critical_theta[0])
    assert cert.converged and cert.profile_note == "problem.delta_theta"
    assert cert.scale <= ct.scale_upper
    assert cert.max_delta_theta >= 2 * PUBLISHED_BOUND
    # the certificate is real: rechecked here, independently, at every vertex of the certified box
    Pc = cert.Pc_stability
    assert np.linalg.eigvalsh(Pc)[0] > 0
    for th in vertex_thetas(cert.delta_theta):
        M = eta_block(paper, th)
        assert np.linalg.eigvalsh(he(Pc @ M))[-1] < 0
        assert np.linalg.eigvals(M).real.max() < 0


def test_s_procedure_design_at_certified_scale(paper):
    cert = certified_delta_theta(paper, method="s-procedure", profile="uniform")
    assert isinstance(cert, CertifiedSensitivity)
    d = cert.design
    assert isinstance(d, RobustDesign) and d.construction == "schur" and d.certified, d.notes
    assert cert.scale * (1 - 1e-2) <= cert.design_scale <= cert.scale
    assert np.allclose(d.delta_theta, cert.design_scale * np.ones(4))
    assert cert.b == d.b >= paper.T and np.isfinite(cert.kappa_b) and cert.kappa_b > 0
    P = sla.block_diag(d.Pc, d.P0t)
    # independent recheck of b He(P Acl) + He(P D2) + kappa_a P <= 0 at every vertex of the design's box
    assert robust_decay_residual(paper, d.delta_theta, d.b, P, d.kappa_a) <= CERTIFICATE_RTOL
    json.dumps(cert.to_dict(matrices=False))


def test_solver_failures_inside_the_bisection_are_answers(paper):
    """With no time to solve, every SDP step fails (MaxTime): not certified, no crash."""
    cert = certified_delta_theta(paper, method="s-procedure", profile="uniform", time_limit=1e-9, max_iter=4)
    sdp_steps = [s for s in cert.log if s.status != "analytic"]
    assert len(sdp_steps) == 4
    assert all(not s.certified and s.outcome != "accepted" for s in sdp_steps)
    assert {s.status for s in cert.statuses} <= {"MaxTime", "Unsolved", "InsufficientProgress"}
    # only the SDP-free Lyapunov certificate remains
    assert cert.log[0].status == "analytic" and cert.scale == cert.log[0].value
    design = min_b_gevp(paper, method="s-procedure", time_limit=1e-9, b_max=10.0, strict=False)
    assert not design.certified and math.isnan(design.b) and design.Pc is None
    assert "robust_decay" in design.notes
    with pytest.raises(NotCertifiedError) as info:
        min_b_gevp(paper, method="s-procedure", time_limit=1e-9, b_max=10.0)
    assert info.value.design is not None


# -- docs/conventions.md §5.2: the GEVP for b ---------------------------------------------------------

@pytest.fixture(scope="module")
def small():
    return ConsensusProblem(n=2, network=Network.path(2), K=[8.0, 9.0], G=[2.0, 2.0],
                            delta_theta=[0.05, 0.1], rho=[1.8, 0.19], T=0.5)


def test_min_b_gevp_small_vertices_and_s_procedure(small):
    v = min_b_gevp(small, method="vertices")
    s = min_b_gevp(small, method="s-procedure")
    for d in (v, s):
        assert d.certified and d.construction == "gevp", d.notes
        assert d.b >= small.T
        assert robust_decay_residual(small, small.delta_theta, d.b, sla.block_diag(d.Pc, d.P0t),
                                     d.kappa_a) < 0
        assert not np.isfinite(d.b_lower) or d.b_lower < d.b <= d.b_lower * (1 + 1e-3) + 1e-12
    assert v.n_vertices == 4 and s.n_vertices == 0 and s.multipliers.shape == (2,)
    # the S-procedure implies the vertex condition, so its least b is not smaller
    assert v.b <= s.b * (1 + 1e-3)
    # b grows with the sensitivity; exact sensors (theta = 1): a single LMI whichever the form
    larger = min_b_gevp(small, method="vertices", delta_theta=2 * small.delta_theta)
    assert larger.b >= v.b * (1 - 1e-3)
    exact = min_b_gevp(small, method="s-procedure", delta_theta=0.0)
    assert exact.certified and exact.method == "vertices" and exact.n_vertices == 1
    assert exact.b <= v.b * (1 + 1e-3)
    json.dumps(v.to_dict(matrices=False))


@pytest.mark.slow
def test_theorem3_design_satisfies_the_direct_lmi(paper):
    """The pencil design's P = blockdiag(Pc, c P0) at its b certifies the direct condition, so the GEVP's
    least b can only be smaller (docs/conventions.md §5.2 against §3)."""
    pencil = design_output_feedback(paper, c1=0.9, kappa_a=0.001)
    assert pencil.certified and pencil.allowable
    P = sla.block_diag(pencil.Pc, pencil.c * pencil.P0)
    assert robust_decay_residual(paper, paper.delta_theta, pencil.b, P, 0.001) <= CERTIFICATE_RTOL
    gevp = min_b_gevp(paper, method="s-procedure")
    assert gevp.certified and gevp.certificates["robust_decay_vertices"] <= CERTIFICATE_RTOL
    assert paper.T <= gevp.b < pencil.b
    assert gevp.kappa_b < pencil.kappa_b


# -- argument checks --------------------------------------------------------------------

def test_bad_arguments(paper, small):
    with pytest.raises(ModelError, match="method"):
        certified_delta_theta(paper, method="lmi-lab")
    with pytest.raises(ModelError, match="profile"):
        certified_delta_theta(paper, profile=[1.0, 2.0])
    with pytest.raises(ModelError, match="profile"):
        constant_theta_limit(paper, profile=[1.0, -1.0, 1.0, 1.0])
    with pytest.raises(ModelError, match="profile"):
        constant_theta_limit(paper, profile=np.zeros(4))
    with pytest.raises(ModelError, match="delta_theta"):
        min_b_gevp(small, delta_theta=[0.5, 1.0])
    with pytest.raises(ModelError, match="rtol"):
        certified_delta_theta(paper, rtol=0.0)
    with pytest.raises(ModelError, match="problem"):
        constant_theta_limit("paper")


def test_zero_profile_uses_ones_and_says_so(small):
    exact = small.replace(delta_theta=0.0)
    with pytest.warns(UserWarning, match="uniform profile of ones"):
        cert = certified_delta_theta(exact, method="s-procedure", design=False, rtol=1e-2)
    assert np.array_equal(cert.profile, np.ones(2)) and "uniform" in cert.profile_note
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ones = certified_delta_theta(small, method="s-procedure", profile="uniform", design=False, rtol=1e-2)
    assert cert.scale == pytest.approx(ones.scale, rel=1e-2)
