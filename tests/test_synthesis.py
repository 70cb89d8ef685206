import cvxpy as cp
import numpy as np
import pytest

from lmi_ptc import (ConsensusProblem, InfeasibleError, ModelError, Network, SolverError,
                     synthesize_output_feedback, synthesize_state_feedback)
from lmi_ptc.model import he
from lmi_ptc.solver import OUTCOME, solve_sdp
from lmi_ptc.tolerances import SDP_FEASIBILITY_RTOL


def _small(net=None, n=2):
    K = {1: [1.0], 2: [8.0, 9.0], 3: [6.0, 11.0, 6.0]}[n]
    G = {1: [2.0], 2: [2.0, 2.0], 3: [6.0, 11.0, 6.0]}[n]
    return ConsensusProblem(n, net or Network.ring(4, pinned=(0, 2)), K, G, 0.05, 0.2, 1.0)


@pytest.mark.parametrize("method", ["decomposed", "full", "lyapunov"])
def test_58_margin_rechecked_by_eigenvalues(method):
    pb = _small()
    mu, c1 = 0.1, 0.8
    r = synthesize_output_feedback(pb, c1=c1, margin=mu, method=method)
    lam_c = np.linalg.eigvalsh(c1 * he(r.Pc @ pb.Ac)).max()
    lam_0 = np.linalg.eigvalsh(he(r.P0 @ pb.A0)).max()
    assert lam_c <= -(2 + mu) + SDP_FEASIBILITY_RTOL * (2 + mu)
    assert lam_0 <= -(1 + mu) + SDP_FEASIBILITY_RTOL * (1 + mu)
    assert r.margins["Pc"] == pytest.approx(-lam_c - 2, abs=1e-9)
    assert np.linalg.eigvalsh(r.Pc).min() > 0 and np.linalg.eigvalsh(r.P0).min() > 0
    if method != "lyapunov":
        assert r.status == "Solved" and all(s.status == "Solved" for s in r.solves)


@pytest.mark.parametrize("objective", ["allowable", "trace"])
@pytest.mark.parametrize("net", [Network.path(3), Network.star(4, pinned=(1,)), Network.complete(3)])
def test_decomposed_equals_full_objective(objective, net):
    pb = _small(net)
    full = synthesize_output_feedback(pb, c1=0.9, method="full", objective=objective)
    dec = synthesize_output_feedback(pb, c1=0.9, method="decomposed", objective=objective)
    assert dec.objective_value == pytest.approx(full.objective_value, rel=1e-6)
    assert dec.objective_value_P0 == pytest.approx(full.objective_value_P0, rel=1e-6)


def test_decomposed_solves_one_sdp_per_distinct_eigenvalue():
    pb = _small(Network.ring(6, pinned=(0, 1, 2, 3, 4, 5)))  # Lbar = L_ring + I: repeated eigenvalues
    r = synthesize_output_feedback(pb, c1=0.9)
    distinct = len(np.unique(np.round(pb.network.eigenvalues, 10)))
    assert len(r.solves) == distinct + 1 < pb.N + 1
    assert "block" in r.solves[0].problem


def test_lyapunov_path_is_an_equation():
    pb = _small(n=3)
    r = synthesize_output_feedback(pb, c1=0.5, margin=0.2, method="lyapunov")
    np.testing.assert_allclose(0.5 * he(r.Pc @ pb.Ac), -0.5 * (2.2 / 0.5) * np.eye(pb.nN), atol=1e-9)
    np.testing.assert_allclose(he(r.P0 @ pb.A0), -1.2 * np.eye(pb.nN), atol=1e-9)


def test_lyapunov_matches_sdp_allowable_on_paper(paper):
    # docs/conventions.md §7: the Lyapunov equation with c1 He(Pc Ac) = -2 I is the SDP optimum of max 1/|Pc Ag|.
    lyap = synthesize_output_feedback(paper, c1=0.9, margin=1e-6, method="lyapunov")
    sdp = synthesize_output_feedback(paper, c1=0.9, margin=1e-6, method="full")
    assert sdp.objective_value == pytest.approx(lyap.objective_value, rel=1e-5)


def test_n1_lyapunov_closed_form():
    pb = ConsensusProblem(1, Network.path(1), [2.0], [3.0], 0.1, 0.5, 1.0)
    r = synthesize_output_feedback(pb, c1=0.5, margin=0.0, method="lyapunov")
    # c1 * 2 * Pc * (-K p) = -2  ->  Pc = 1 / (c1 K p);  2 P0 (-G) = -1  ->  P0 = 1 / (2 G)
    assert r.Pc[0, 0] == pytest.approx(1 / (0.5 * 2.0 * 1.0))
    assert r.P0[0, 0] == pytest.approx(1 / 6.0)


@pytest.mark.parametrize("method", ["decomposed", "full", "lyapunov"])
def test_state_feedback_17_two_sided(method):
    pb = _small()
    r = synthesize_state_feedback(pb, margin=0.1, method=method)
    assert np.linalg.eigvalsh(he(r.Pc @ pb.Ac)).max() <= -1.1 + 1e-5
    assert np.linalg.eigvalsh(he(r.Pc @ pb.D)).min() >= 1.1 - 1e-5
    assert r.P0 is None and r.inequality == "(17)"


def test_state_feedback_decomposed_equals_full():
    pb = _small(Network.path(3))
    full = synthesize_state_feedback(pb, method="full")
    dec = synthesize_state_feedback(pb, method="decomposed")
    assert dec.objective_value == pytest.approx(full.objective_value, rel=1e-6)


def test_bad_arguments():
    pb = _small()
    with pytest.raises(ModelError, match="c1"):
        synthesize_output_feedback(pb, c1=1.0)
    with pytest.raises(ModelError, match="margin"):
        synthesize_output_feedback(pb, c1=0.5, margin=0.0)
    with pytest.raises(ModelError, match="margin"):
        synthesize_output_feedback(pb, c1=0.5, margin=np.nan)
    with pytest.raises(ModelError, match="objective"):
        synthesize_output_feedback(pb, c1=0.5, objective="nope")
    with pytest.raises(ModelError, match="method"):
        synthesize_output_feedback(pb, c1=0.5, method="nope")


def test_infeasible_sdp_carries_clarabel_status():
    P = cp.Variable((2, 2), symmetric=True)
    prob = cp.Problem(cp.Minimize(0), [P >> np.eye(2), P << -np.eye(2)])
    with pytest.raises(InfeasibleError) as err:
        solve_sdp(prob, "toy")
    assert err.value.status == "PrimalInfeasible" and err.value.problem == "toy"
    info = solve_sdp(prob, "toy", raise_on_failure=False)
    assert info.outcome == OUTCOME["PrimalInfeasible"] == "infeasible"


def test_solver_time_limit_is_a_solver_error():
    pb = ConsensusProblem(2, Network.path(8), [8, 9], [2, 2], 0.05, 0.2, 1.0)
    with pytest.raises(SolverError) as err:
        synthesize_output_feedback(pb, c1=0.9, method="full", time_limit=1e-6)
    assert err.value.status == "MaxTime"


def test_nearly_marginal_block_is_solved():
    """lambda(Lbar) = 2.5e-6 (the smallest eigenvalue of a pinned path of 1000): without the time
    scaling of the block SDP Clarabel reports this feasible block PrimalInfeasible."""
    pb = ConsensusProblem(2, Network.from_lbar([[2.46494e-6]]), [8.0, 9.0], [2.0, 2.0], 1e-3, [1.8, 0.19], 2.0)
    s = synthesize_output_feedback(pb, c1=0.9)
    assert s.status == "Solved"
    assert s.margins["Pc"] >= 0.1 * (1 - 1e-6)
    lyap = synthesize_output_feedback(pb, c1=0.9, method="lyapunov")
    # for this block the optimum of min ||P g|| is the Lyapunov solution itself
    assert s.objective_value == pytest.approx(lyap.objective_value, rel=1e-5)
    assert s.Pc_blocks.shape == (1, 2, 2) and s.P0_block.shape == (2, 2)


def _path_problem(N):
    return ConsensusProblem(n=2, network=Network.path(N), K=[8, 9], G=[2, 2],
                            delta_theta=0.001, rho=0.1, T=1.0)


@pytest.mark.slow
def test_designs_from_threads_equal_the_serial_ones():
    # One compiled block SDP is shared by every design: without its lock, eight threads fail
    # with Clarabel's "Already mutably borrowed" or read each other's parameters.
    import concurrent.futures as cf
    from lmi_ptc import design_output_feedback
    problems = [_path_problem(N) for N in range(3, 19)]

    def design(p):
        return design_output_feedback(p, c1=0.9, kappa_a=0.001, strict=False)

    serial = [design(p) for p in problems]
    with cf.ThreadPoolExecutor(8) as pool:
        threaded = list(pool.map(design, problems))
    for s, t in zip(serial, threaded):
        assert t.b == s.b
        np.testing.assert_array_equal(t.Pc, s.Pc)
        np.testing.assert_array_equal(t.P0, s.P0)


def test_a_design_does_not_depend_on_what_was_solved_before():
    # CVXPY's warm start would reuse the previous Clarabel solver and its equilibration:
    # the path of 30 then gave b = 47145.91519210 before and 47145.91519194 after another
    # problem. Every solve now starts a new solver.
    from lmi_ptc import design_output_feedback
    from lmi_ptc.synthesis import clear_cache
    clear_cache()  # as in a fresh process
    first = design_output_feedback(_path_problem(30), c1=0.9, kappa_a=0.001, strict=False)
    design_output_feedback(_path_problem(5), c1=0.9, kappa_a=0.001, strict=False)
    again = design_output_feedback(_path_problem(30), c1=0.9, kappa_a=0.001, strict=False)
    assert again.b == first.b
    np.testing.assert_array_equal(again.Pc, first.Pc)
