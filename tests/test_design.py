import numpy as np
import pytest

from lmi_ptc import (ConsensusProblem, ModelError, Network, NotCertifiedError, design_output_feedback,
                     design_practical, design_state_feedback)
from lmi_ptc.design import CERTIFICATES, initial_lyapunov_value
from lmi_ptc.model import he
from lmi_ptc.pencil import inequality_residual
from lmi_ptc.synthesis import lyapunov_equation_pair
from lmi_ptc.tolerances import CERTIFICATE_RTOL


def _scalar_problem(K=2.0, G=3.0, p=1.0, dth=0.1, rho=0.5, T=1.0):
    return ConsensusProblem(1, Network(np.zeros((1, 1)), [p]), [K], [G], dth, rho, T)


def test_theorem3_n1_closed_forms():
    """n = N = 1: every constant by hand."""
    K, G, p, dth, rho, c1, mu, ka = 2.0, 3.0, 1.0, 0.1, 0.5, 0.5, 0.2, 0.01
    pb = _scalar_problem(K, G, p, dth, rho, T=0.01)
    Pc = (2 + mu) / (2 * c1 * K * p)          # c1 He(Pc Ac) = -(2 + mu)
    P0 = (1 + mu) / (2 * G)                   # He(P0 A0) = -(1 + mu)
    d = design_output_feedback(pb, c1=c1, kappa_a=ka, Pc=[[Pc]], P0=[[P0]], strict=False)
    assert d.delta_Ac == pytest.approx(1.0) and d.delta_A0 == pytest.approx(1.0)
    Peps = Pc * G * (1 + dth)
    # [[-c (1-c1)(1+mu), Peps], [Peps, -(1-c1)(2+mu)/c1]] <= 0
    c = Peps ** 2 / ((1 - c1) ** 2 * (1 + mu) * (2 + mu) / c1)
    assert d.c == pytest.approx(c, rel=1e-12)
    b_eta = Pc * (2 + ka) / mu
    b_eps = P0 * (2 + ka) / (c1 * (1 + mu))
    assert d.b_pencil == pytest.approx(max(b_eta, b_eps), rel=1e-12)
    kbt = c * rho * (1 + np.sqrt(1 + P0 / Pc))
    assert d.kappa_b_tilde == pytest.approx(kbt, rel=1e-12)
    assert d.kappa_b == pytest.approx(kbt * max(1 / c, 1.0), rel=1e-12)
    assert d.delta_theta_bound == pytest.approx(1 / (Pc * G))
    assert d.delta_theta_scale_exact == pytest.approx(1 / (Pc * G * dth))
    assert d.certified == (Pc * G * dth <= 1)


def test_every_certificate_holds_on_paper_design(paper_design):
    d = paper_design
    assert d.certified and d.failed == ()
    for name in ("lyapunov_Pc", "lyapunov_P0", "delta_Ac", "delta_A0", "c", "b", "kappa_b_tilde",
                 "kappa_b", "allowable"):
        assert name in d.certificates
        strict = CERTIFICATES[name][2]
        assert d.certificates[name] < -CERTIFICATE_RTOL if strict else d.certificates[name] <= CERTIFICATE_RTOL


def _theorem3_matrices(d):
    pb, Pc, P0 = d.problem, d.Pc, d.P0
    nN, c1 = pb.nN, d.c1
    HcA, H0A = he(Pc @ pb.Ac), he(P0 @ pb.A0)
    Z = np.zeros((nN, nN))
    absPeps = np.abs(Pc @ pb.Ag * np.repeat(1 + pb.delta_theta, pb.n))
    Qc1 = np.block([[(1 - c1) * d.delta_A0 * np.diag(np.diag(H0A)), Z], [Z, Z]])
    Qc2 = np.block([[Z, absPeps.T], [absPeps, (1 - c1) * d.delta_Ac * np.diag(np.diag(HcA))]])
    Qb1 = np.block([[c1 * d.c * H0A, Z], [Z, c1 * HcA + 2 * np.eye(nN)]])
    Qb2 = np.block([[d.c * (he(P0 @ pb.D) + d.kappa_a * P0), Z], [Z, he(Pc @ pb.D) + d.kappa_a * Pc]])
    return HcA, Qc1, Qc2, Qb1, Qb2


def test_constants_are_tight_thresholds(paper_design):
    """Each value makes its inequality hold, and a slightly smaller (larger) one does not."""
    d = paper_design
    HcA, Qc1, Qc2, Qb1, Qb2 = _theorem3_matrices(d)
    assert inequality_residual(Qc2, d.c * Qc1) <= CERTIFICATE_RTOL
    assert inequality_residual(Qc2, 0.999 * d.c * Qc1) > CERTIFICATE_RTOL
    assert inequality_residual(d.b * Qb1, Qb2) <= CERTIFICATE_RTOL
    assert inequality_residual(0.999 * d.b * Qb1, Qb2) > CERTIFICATE_RTOL
    Abar = np.diag(np.diag(HcA))
    assert inequality_residual(HcA, -d.delta_Ac * Abar) <= CERTIFICATE_RTOL
    assert inequality_residual(HcA, -(d.delta_Ac + 1e-3) * Abar) > CERTIFICATE_RTOL
    # The pencil b is the full block pencil's largest finite eigenvalue.
    from lmi_ptc.pencil import sigma_max
    assert d.b_pencil == pytest.approx(sigma_max(Qb2, -Qb1), rel=1e-9)


def test_kappa_certificates_tight(paper_design):
    d = paper_design
    pb = d.problem
    nN = pb.nN
    Z = np.zeros((nN, nN))
    P0bar, Pcbar = np.diag(np.diag(d.P0)), np.diag(np.diag(d.Pc))
    Qka = -np.block([[P0bar, Z], [Z, Pcbar]])
    aP0 = np.abs(d.P0)
    Qkb = d.c * np.block([[aP0 @ pb.A_rho + pb.A_rho.T @ aP0, aP0 @ pb.A_rho], [pb.A_rho.T @ aP0, Z]])
    assert inequality_residual(Qkb, d.kappa_b_tilde * Qka) <= CERTIFICATE_RTOL
    assert inequality_residual(Qkb, 0.999 * d.kappa_b_tilde * Qka) > CERTIFICATE_RTOL
    Qkc = -np.block([[d.c * d.P0, Z], [Z, d.Pc]])
    Qkd = d.kappa_b_tilde * np.block([[P0bar, Z], [Z, Pcbar]])
    assert inequality_residual(Qkd, d.kappa_b * Qkc) <= CERTIFICATE_RTOL
    assert inequality_residual(Qkd, 0.999 * d.kappa_b * Qkc) > CERTIFICATE_RTOL


def test_b_is_T_when_pencil_is_smaller():
    pb = ConsensusProblem(2, Network.path(2), [8, 9], [2, 2], 0.01, 0.1, T=1000.0)
    d = design_output_feedback(pb, c1=0.9, kappa_a=0.01, margin=1.0)
    assert d.b == 1000.0 and d.b_pencil < 1000.0 and d.certified


def test_equality_58_b_not_certified(paper):
    Pc, P0 = lyapunov_equation_pair(paper, 2 / 0.9, 1.0)
    with pytest.raises(NotCertifiedError, match="lyapunov_Pc") as err:
        design_output_feedback(paper, c1=0.9, kappa_a=0.001, Pc=Pc, P0=P0)
    assert set(err.value.failed) >= {"lyapunov_Pc", "b"}
    d = err.value.design
    assert not d.certified and d.b_pencil == pytest.approx(4.4458, abs=1e-4)
    assert "margin" in d.notes["lyapunov_Pc"]


def test_strict_false_marks_failures(paper):
    Pc, P0 = lyapunov_equation_pair(paper, 2 / 0.9, 1.0)
    d = design_output_feedback(paper, c1=0.9, kappa_a=0.001, Pc=Pc, P0=P0, strict=False)
    assert not d.certified and "b" in d.failed and "c" not in d.failed


def test_sensitivity_beyond_allowable_raises(paper):
    big = paper.replace(delta_theta=0.3)
    with pytest.raises(NotCertifiedError, match="allowable") as err:
        design_output_feedback(big, c1=0.9, kappa_a=0.001)
    assert err.value.failed == ("allowable",)
    assert not err.value.design.allowable


def test_given_matrices_are_checked(paper):
    nN = paper.nN
    with pytest.raises(ModelError, match="give both"):
        design_output_feedback(paper, c1=0.9, kappa_a=0.001, Pc=np.eye(nN))
    with pytest.raises(ModelError, match="shape"):
        design_output_feedback(paper, c1=0.9, kappa_a=0.001, Pc=np.eye(3), P0=np.eye(3))
    A = np.eye(nN)
    A[0, 1] = 1.0
    with pytest.raises(ModelError, match="symmetric"):
        design_output_feedback(paper, c1=0.9, kappa_a=0.001, Pc=A, P0=np.eye(nN))
    with pytest.raises(ModelError, match="positive definite"):
        design_output_feedback(paper, c1=0.9, kappa_a=0.001, Pc=-np.eye(nN), P0=np.eye(nN))
    with pytest.raises(ModelError, match="NaN"):
        design_output_feedback(paper, c1=0.9, kappa_a=0.001, Pc=np.full((nN, nN), np.nan), P0=np.eye(nN))


def test_pc_violating_58_not_certified(paper):
    with pytest.raises(NotCertifiedError, match=r"\(58\)"):
        design_output_feedback(paper, c1=0.9, kappa_a=0.001, Pc=np.eye(paper.nN), P0=np.eye(paper.nN))


@pytest.mark.parametrize("kw,match", [({"c1": 0.0}, "c1"), ({"c1": 1.5}, "c1"),
                                      ({"kappa_a": 0.0}, "kappa_a"), ({"kappa_a": -1.0}, "kappa_a")])
def test_bad_design_parameters(paper, kw, match):
    args = {"c1": 0.9, "kappa_a": 0.001}
    args.update(kw)
    with pytest.raises(ModelError, match=match):
        design_output_feedback(paper, **args)


def test_n3_design_certified():
    pb = ConsensusProblem(3, Network.star(3), [6.0, 11.0, 6.0], [6.0, 11.0, 6.0], 0.005, 0.1, 1.0)
    d = design_output_feedback(pb, c1=0.8, kappa_a=0.1, method="full")
    assert d.certified
    d2 = design_output_feedback(pb, c1=0.8, kappa_a=0.1, method="decomposed")
    assert d2.delta_theta_bound == pytest.approx(d.delta_theta_bound, rel=1e-5)


def test_to_dict_is_plain(paper_design):
    import json
    d = paper_design.to_dict(matrices=False)
    json.dumps(d)
    assert d["c"] == paper_design.c and "Pc" not in d
    assert len(paper_design.to_dict()["Pc"]) == paper_design.problem.nN


# -- Theorem 2 ------------------------------------------------------------------

def test_theorem2_n1_closed_form():
    K, p, rho, k0 = 2.0, 1.0, 0.5, 0.3
    pb = _scalar_problem(K=K, p=p, rho=rho, T=0.01)
    Pc = 0.75
    # He(Pc Ac) = -2 Pc K p = -3 <= -1 and He(Pc D) = 2 Pc = 1.5 >= 1
    d = design_state_feedback(pb, kappa_0=k0, Pc=[[Pc]])
    assert d.b_pencil == pytest.approx((2 * Pc + k0 * Pc) / (2 * Pc * K * p))
    assert d.kappa_2 == pytest.approx(2 * rho * Pc / Pc)
    assert d.kappa_1 == pytest.approx(d.kappa_2)
    assert d.certified


def test_theorem2_certificates(paper):
    d = design_state_feedback(paper, kappa_0=1.0)
    assert d.certified and d.b >= paper.T
    HcA, HcD = he(d.Pc @ paper.Ac), he(d.Pc @ paper.D)
    Q1 = HcD + 1.0 * d.Pc
    assert inequality_residual(Q1, d.b_pencil * HcA) <= CERTIFICATE_RTOL
    assert inequality_residual(Q1, 0.999 * d.b_pencil * HcA) > CERTIFICATE_RTOL


def test_theorem2_given_pc_violating_17():
    pb = _scalar_problem(K=2.0)
    with pytest.raises(NotCertifiedError, match="lyapunov"):
        design_state_feedback(pb, kappa_0=1.0, Pc=[[0.1]])


# -- Theorem 4 ------------------------------------------------------------------

def test_theorem4_paper_kp_fails_and_names_least_kappa_a(paper):
    from lmi_ptc.examples import paper_initial_state
    with pytest.raises(NotCertifiedError, match=r"\(Kp\)") as err:
        design_practical(paper, c1=0.9, kappa_a=0.001, t_f=1.98, delta=0.02, x0=paper_initial_state())
    d = err.value.design
    assert err.value.failed == ("Kp",)
    assert d.kappa_a_min == pytest.approx(d.kappa_b * 2.0)
    assert d.gamma < 0 and d.omega_radius is None and d.V0 > 0


def test_theorem4_with_large_kappa_a(paper):
    from lmi_ptc.examples import paper_initial_state
    d0 = design_practical(paper, c1=0.9, kappa_a=0.001, t_f=1.98, delta=0.02, strict=False)
    ka = 1.01 * d0.kappa_a_min
    d = design_practical(paper, c1=0.9, kappa_a=ka, t_f=1.98, delta=0.02, x0=paper_initial_state())
    assert d.certified and d.gamma == pytest.approx(ka - d.kappa_b * 2.0)
    assert d.b >= max(d.b_before, d.b_star)
    lmin = min(np.linalg.eigvalsh(d.Pc)[0], d.c * np.linalg.eigvalsh(d.P0)[0])
    expected = 2 * 0.02 * np.sqrt(d.V0) * (0.02 / 2.0) ** (d.gamma / 2) / (d.b * np.sqrt(lmin))
    assert d.omega_radius == pytest.approx(expected)
    assert d.V0 == pytest.approx(initial_lyapunov_value(d, paper_initial_state()))


def test_theorem4_b_star_by_hand():
    K, G, c1, mu, ka = 2.0, 3.0, 0.5, 0.2, 50.0
    pb = _scalar_problem(K=K, G=G, dth=0.01, rho=0.0, T=0.05)
    Pc = (2 + mu) / (2 * c1 * K)
    P0 = (1 + mu) / (2 * G)
    d = design_practical(pb, c1=c1, kappa_a=ka, t_f=0.04, delta=0.01, Pc=[[Pc]], P0=[[P0]], strict=False)
    # (B): b (-mu) + ka Pc <= 0 and b c1 c (-(1+mu)) + c ka P0 <= 0
    assert d.b_star == pytest.approx(max(ka * Pc / mu, ka * P0 / (c1 * (1 + mu)), 0.05))
    assert d.kappa_b == 0.0 and d.gamma == pytest.approx(ka)


@pytest.mark.parametrize("kw,match", [({"t_f": 0.0}, "t_f"), ({"delta": -1.0}, "delta"),
                                      ({"t_f": 1.0}, "must equal t_f")])
def test_theorem4_bad_times(paper, kw, match):
    args = {"c1": 0.9, "kappa_a": 0.001, "t_f": 1.98, "delta": 0.02}
    args.update(kw)
    with pytest.raises(ModelError, match=match):
        design_practical(paper, **args)


def test_initial_lyapunov_value_shape_checked(paper_design):
    with pytest.raises(ModelError, match="x0 must have shape"):
        initial_lyapunov_value(paper_design, np.zeros((4, 2)))


_CONSTANTS = ("delta_Ac", "delta_A0", "c", "b", "b_pencil", "kappa_b_tilde", "kappa_b", "delta_theta_bound",
              "delta_theta_bound_spectral", "delta_theta_scale_exact")


def _structured_and_dense(problem, **kw):
    d = design_output_feedback(problem, c1=0.9, kappa_a=0.5, strict=False, **kw)
    e = design_output_feedback(problem, c1=0.9, kappa_a=0.5, Pc=d.Pc, P0=d.P0, strict=False)
    return d, e


@pytest.mark.parametrize("n, graph, N", [(1, "ring", 5), (2, "path", 6), (3, "star", 4), (2, "complete", 5)])
def test_eigenbasis_constants_equal_dense(n, graph, N):
    """The block-by-block certificates (docs/conventions.md §6) against every inequality as a full matrix."""
    K = [[2.0], [8.0, 9.0], [6.0, 11.0, 6.0]][n - 1]
    G = [[3.0], [2.0, 2.0], [6.0, 11.0, 6.0]][n - 1]
    pb = ConsensusProblem(n, getattr(Network, graph)(N, pinned=(0,)), K, G, 1e-4, [0.5] * n, 2.0)
    for method in ("decomposed", "lyapunov"):
        d, e = _structured_and_dense(pb, method=method)
        assert (d.structure, e.structure) == ("eigenbasis", "dense")
        assert d.certified and e.certified, (d.notes, e.notes)
        for name in _CONSTANTS:
            assert getattr(d, name) == pytest.approx(getattr(e, name), rel=1e-9), name
        assert set(d.certificates) == set(e.certificates)


def test_large_size_routes_agree_with_dense(monkeypatch):
    """The routes taken above DENSE_EIGEN_MAX_SIZE (Schur/Gram for (c), shift-invert Lanczos for
    kappa_b through the eigenbasis blocks or through a Cholesky factor, Lanczos extreme
    eigenvalues) and the Cholesky residual bounds above SMALL_EIGEN_SIZE, forced on a small problem."""
    import lmi_ptc.design.constants as constants
    import lmi_ptc.eigen as eigen
    import lmi_ptc.pencil as pencil
    pb = ConsensusProblem(2, Network.ring(12, pinned=(0, 5)), [8.0, 9.0], [2.0, 2.0], 0.01, [1.8, 0.19], 2.0)
    small = design_output_feedback(pb, c1=0.9, kappa_a=0.5, strict=False)
    monkeypatch.setattr(constants, "DENSE_EIGEN_MAX_SIZE", 8)
    monkeypatch.setattr(constants, "SMALL_EIGEN_SIZE", 4)
    monkeypatch.setattr(eigen, "DENSE_EIGEN_MAX_SIZE", 8)
    monkeypatch.setattr(eigen, "SMALL_EIGEN_SIZE", 4)
    monkeypatch.setattr(pencil, "SMALL_EIGEN_SIZE", 4)
    blocks = design_output_feedback(pb, c1=0.9, kappa_a=0.5, synthesis=small.synthesis, strict=False)
    dense = design_output_feedback(pb, c1=0.9, kappa_a=0.5, Pc=small.Pc, P0=small.P0, strict=False)
    assert (blocks.structure, dense.structure) == ("eigenbasis", "dense")
    for large in (blocks, dense):
        assert large.certified, large.notes
        for name in _CONSTANTS:
            assert getattr(large, name) == pytest.approx(getattr(small, name), rel=1e-9), name
        # kappa_b's eta block is rechecked by the Cholesky bound: never below the exact residual
        assert small.certificates["kappa_b"] - 1e-14 <= large.certificates["kappa_b"] <= 1e-12


def test_c_certificate_fails_below_the_value(paper_design):
    """The (Matrix-C) residual from the Schur form is the full matrix's, not a restatement of c."""
    from lmi_ptc.design.certificates import Ledger
    from lmi_ptc.design.constants import c_constant
    from lmi_ptc.pencil import threshold
    pb, d = paper_design.problem, paper_design
    HcA, H0A = he(d.Pc @ pb.Ac), he(d.P0 @ pb.A0)
    args = (pb, pb.times_Ag_columns(d.Pc), np.diagonal(H0A), np.diagonal(HcA), d.delta_A0, d.delta_Ac, d.c1)
    ledger = Ledger()
    c = c_constant(*args, ledger)
    assert c == pytest.approx(d.c, rel=1e-10) and ledger.failed == ()
    nN = pb.nN
    Z = np.zeros((nN, nN))
    absPeps = np.abs(d.Pc @ pb.Ag * np.repeat(1 + pb.delta_theta, pb.n)[None, :])
    Q_c1 = np.block([[(1 - d.c1) * d.delta_A0 * np.diag(np.diag(H0A)), Z], [Z, Z]])
    Q_c2 = np.block([[Z, absPeps.T], [absPeps, (1 - d.c1) * d.delta_Ac * np.diag(np.diag(HcA))]])
    assert abs(ledger.residuals["c"] - inequality_residual(Q_c2, c * Q_c1)) <= 1e-12
    assert inequality_residual(Q_c2, 0.99 * c * Q_c1) > CERTIFICATE_RTOL
    # the 2nN pencil with its singular side deflated by the general routine gives the same c
    assert threshold(Q_c2, -Q_c1).value == pytest.approx(c, rel=1e-10)


def test_synthesis_argument(paper_design, paper):
    again = design_output_feedback(paper, c1=0.9, kappa_a=0.001, synthesis=paper_design.synthesis)
    assert again.c == paper_design.c and again.structure == "eigenbasis"
    with pytest.raises(ModelError, match="not both"):
        design_output_feedback(paper, c1=0.9, kappa_a=0.001, synthesis=paper_design.synthesis,
                               Pc=paper_design.Pc, P0=paper_design.P0)
    with pytest.raises(ModelError, match="SynthesisResult of \\(58\\)"):
        design_output_feedback(paper, c1=0.9, kappa_a=0.001, synthesis="not a synthesis")


def test_theorem4_eigenbasis_equals_dense():
    pb = ConsensusProblem(2, Network.path(6, pinned=(0,)), [8.0, 9.0], [2.0, 2.0], 1e-4, [0.5, 0.1], 2.0)
    x0 = np.arange(14.0).reshape(7, 2)
    d = design_practical(pb, c1=0.9, kappa_a=1e7, t_f=1.98, delta=0.02, x0=x0, strict=False)
    e = design_practical(pb, c1=0.9, kappa_a=1e7, t_f=1.98, delta=0.02, x0=x0, Pc=d.Pc, P0=d.P0, strict=False)
    assert (d.structure, e.structure) == ("eigenbasis", "dense")
    assert d.certified and e.certified, (d.notes, e.notes)
    for name in ("b", "b_before", "b_star", "gamma", "omega_radius", "V0"):
        assert getattr(d, name) == pytest.approx(getattr(e, name), rel=1e-9), name


def test_synthesis_of_another_network_falls_back_to_dense():
    """Eigenbasis blocks are used only in the eigenbasis they belong to."""
    args = dict(K=[8.0, 9.0], G=[2.0, 2.0], delta_theta=1e-4, rho=[0.5, 0.1], T=2.0)
    path = ConsensusProblem(2, Network.path(5, pinned=(0,)), **args)
    ring = ConsensusProblem(2, Network.ring(5, pinned=(0,)), **args)
    from lmi_ptc import synthesize_output_feedback
    s_ring = synthesize_output_feedback(ring, c1=0.9)
    d = design_output_feedback(path, c1=0.9, kappa_a=0.5, synthesis=s_ring, strict=False)
    e = design_output_feedback(path, c1=0.9, kappa_a=0.5, Pc=s_ring.Pc, P0=s_ring.P0, strict=False)
    assert d.structure == "dense" and d.certificates == e.certificates
    own = design_output_feedback(ring, c1=0.9, kappa_a=0.5, synthesis=s_ring, strict=False)
    assert own.structure == "eigenbasis"


def test_results_share_one_base(paper_design):
    """Every result: a short repr without matrices, summary() text, to_dict(matrices=False) free
    of 2-d arrays at any depth (the problem, an input, stays in full)."""
    from lmi_ptc._results import Result
    from lmi_ptc.robust import constant_theta_limit
    d = paper_design
    assert isinstance(d, Result) and isinstance(d.synthesis, Result)
    assert len(repr(d)) < 300 and "Pc" not in repr(d) and "certified=True" in repr(d)
    text = d.summary()
    assert "certified: yes" in text and "(Matrix-C)" not in text and "(c)" in text
    assert "error system certified: paper" in text and d.model == "paper"

    def no_matrices(value, path):
        if isinstance(value, dict):
            for k, v in value.items():
                if k != "problem":
                    no_matrices(v, f"{path}.{k}")
        elif isinstance(value, list):
            assert not (value and isinstance(value[0], list)), path
            for i, v in enumerate(value):
                no_matrices(v, f"{path}[{i}]")

    plain = d.to_dict(matrices=False)
    no_matrices(plain, "design")
    assert "Pc" not in plain and plain["problem"]["n"] == 2 and "solves" in plain["synthesis"]
    ct = constant_theta_limit(d.problem)
    assert isinstance(ct, Result) and len(repr(ct)) < 300 and "max_delta_theta" in ct.summary()


def test_lmi_module_is_a_deprecated_alias_of_robust():
    import importlib
    import sys
    import warnings
    sys.modules.pop("lmi_ptc.lmi", None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        lmi = importlib.import_module("lmi_ptc.lmi")
    import lmi_ptc.robust as robust
    assert any(issubclass(w.category, DeprecationWarning) for w in caught)
    assert lmi.certified_delta_theta is robust.certified_delta_theta


def _weighted_pinned_path(N, seed=0):
    rng = np.random.default_rng(seed)
    w = rng.uniform(0.5, 2.0, N - 1)
    pinning = np.zeros(N)
    pinning[0] = 1.0
    return ConsensusProblem(n=2, network=Network(np.diag(w, 1) + np.diag(w, -1), pinning),
                            K=[8, 9], G=[2, 2], delta_theta=1e-6, rho=0.1, T=1.0)


@pytest.mark.slow
def test_b_is_certified_on_the_returned_matrices():
    # On this path of 120 the eigenbasis blocks certify b = 90577123.67 (residual 1e-17), but on
    # the assembled Pc the design returns, b Q_b1 + Q_b2 <= 0 failed by 1.4e-8; b is now the
    # returned matrices' own threshold, and both Theorem 3's and Theorem 4's b hold on them.
    from lmi_ptc import inequalities as ineq
    pb = _weighted_pinned_path(120)
    d = design_output_feedback(pb, c1=0.9, kappa_a=0.001, margin=0.01, strict=False)
    assert d.structure == "eigenbasis"
    returned = dict(Pc=d.Pc, P0=d.P0, HcA=he(pb.times_Ac(d.Pc)), H0A=he(d.P0 @ pb.A0))
    exact = ineq.matrix_b(pb, 0.9, 0.001, **returned).residual(d.b)
    assert exact <= CERTIFICATE_RTOL and "b" not in d.failed
    assert d.b >= d.b_pencil
    p = design_practical(pb, c1=0.9, kappa_a=0.001, t_f=0.98, delta=0.02, margin=0.01,
                         strict=False)
    assert ineq.matrix_b_star(pb, 0.9, 0.001, **returned).residual(p.b) <= CERTIFICATE_RTOL
    assert ineq.matrix_b(pb, 0.9, 0.001, **returned).residual(p.b) <= CERTIFICATE_RTOL


@pytest.mark.parametrize("excess, allowable", [(5e-10, False), (-5e-10, True)])
def test_allowable_is_the_exact_condition(paper, excess, allowable):
    # With Pc fixed, ||Pc Ag kron(I_dtheta, I_n)||_2 is linear in delta_theta: scaled to
    # 1 + excess it is allowable only when the norm is at most 1 (a 1e-9 slack once let
    # 1 + 5e-10 through).
    d = design_output_feedback(paper, c1=0.9, kappa_a=0.001)
    scaled = paper.replace(delta_theta=paper.delta_theta * d.delta_theta_scale_exact
                                * (1.0 + excess))
    e = design_output_feedback(scaled, c1=0.9, kappa_a=0.001, Pc=d.Pc, P0=d.P0, strict=False)
    assert abs(e.certificates["allowable"] - excess) < 1e-14
    assert e.allowable is allowable
    assert ("allowable" in e.failed) is not allowable
