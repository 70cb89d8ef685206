"""The eigenbasis method of the robust LMIs (docs/conventions.md §9), checked the way a reviewer
would: the splitting itself on dense matrices, each block's limit against an independent
formulation (the small-gain / KYP limit ``1 / ||f (sI - M(mu))^-1 e||_inf`` by a frequency
sweep), the network against today's full S-procedure, and every design rechecked on its
assembled P by eigenvalues written here, at every vertex. Every SDP is small (at most a few
followers, n = 2).
"""

import numpy as np
import pytest
import scipy.linalg as sla

from lmi_ptc import ConsensusProblem, ModelError, Network, design_real_loop
from lmi_ptc.eigenbasis import EigenbasisMatrix
from lmi_ptc.error_systems import EigenvalueBlock, RealErrorSystem, error_system
from lmi_ptc.examples import paper_problem
from lmi_ptc.model import he
from lmi_ptc.robust import certified_delta_theta, min_b_gevp
from lmi_ptc.robust.common import resolve_method
from lmi_ptc.simulation import (AdversarialSensitivity, ConstantSensitivity, IntegratorChain,
                                simulate)
from lmi_ptc.tolerances import CERTIFICATE_RTOL

from independent_checks import block_limit, vertex_residuals

PB = paper_problem()


def _problem(network, delta_theta=0.1, rho=(1.8, 0.19)):
    return ConsensusProblem(2, network, K=[8, 9], G=[2, 2], delta_theta=delta_theta, rho=rho, T=2)


def _eigen_transform(problem, q):
    """The orthogonal map from q stacked agent-major state vectors to the eigen-coordinates,
    grouped by eigenvalue (block i: the q n-vectors of eigenvalue i), built entry by entry."""
    U, N, n = problem.network.eigenvectors, problem.N, problem.n
    W = np.kron(U, np.eye(n))
    T = np.zeros((q * n * N, q * n * N))
    for i in range(N):
        for j in range(q):
            for a in range(n):
                T[i * q * n + j * n + a, j * n * N:(j + 1) * n * N] = W[:, i * n + a]
    return T


@pytest.mark.parametrize("model", ["real", "paper"])
def test_the_robust_lmi_splits_exactly_in_the_eigenbasis(model):
    """kron(U, I) on etahat and on eps, U on the uncertainty channel: M(I), E, Fb and D2 of the
    dense error system become the blocks of EigenvalueBlock, one per eigenvalue."""
    pb = _problem(Network.ring(5, pinned=(0, 2)))
    system = error_system(pb, np.full(pb.N, 0.1), model)
    T = _eigen_transform(pb, 2)
    U = pb.network.eigenvectors
    s = 2 * pb.n
    nominal, E = T @ system.nominal @ T.T, T @ system.E @ U
    Fb, D2 = U.T @ system.Fb @ T.T, T @ system.D2 @ T.T
    for i, mu in enumerate(pb.network.eigenvalues):
        block = EigenvalueBlock(pb, model, 0.1, mu)
        rows = slice(i * s, (i + 1) * s)
        np.testing.assert_allclose(nominal[rows, rows], block.nominal, atol=1e-12)
        np.testing.assert_allclose(E[rows, i:i + 1], block.E, atol=1e-12)
        np.testing.assert_allclose(Fb[i:i + 1, rows], block.Fb, atol=1e-12)
        np.testing.assert_allclose(D2[rows, rows], block.D2, atol=1e-12)
    # nothing outside the blocks
    mask = np.kron(np.eye(pb.N), np.ones((s, s))) == 0
    assert np.abs(nominal[mask]).max() < 1e-12 and np.abs(D2[mask]).max() < 1e-12


def test_a_block_is_the_error_system_of_one_follower_pinned_with_weight_mu():
    mu = 0.37
    single = _problem(Network(np.zeros((1, 1)), [mu]))
    dense = RealErrorSystem(single, np.array([0.1]))
    block = EigenvalueBlock(PB, "real", 0.1, mu)
    np.testing.assert_allclose(block.nominal, dense.nominal, atol=1e-15)
    np.testing.assert_allclose(block.E, dense.E, atol=1e-15)
    np.testing.assert_allclose(block.Fb, dense.Fb, atol=1e-15)


@pytest.mark.parametrize("model", ["real", "paper"])
def test_certified_box_is_the_leastblock_limit(model):
    """The network's certified box equals the least of its eigenvalues' small-gain limits (an
    independent computation, frequency domain), within the bisection's tolerance."""
    pb = _problem(Network.path(6))
    r = certified_delta_theta(pb, model=model, design=False, rtol=1e-5)
    exact = min(block_limit(pb, model, mu) for mu in pb.network.eigenvalues)
    assert r.method == "eigenbasis" and r.spectrum.mode == "eigenvalues"
    assert r.max_delta_theta <= exact * (1 + 1e-9)
    assert r.max_delta_theta == pytest.approx(exact, rel=1e-3)


@pytest.mark.parametrize("mu", [1.0, 0.1206, 1e-4, 1e-6, 1e-8])
def test_block_limit_down_to_small_eigenvalues(mu):
    """Long paths have eigenvalues down to ~1e-8 (10^4 followers): each block's certified limit,
    solved in its modal coordinates, is the small-gain limit to 1e-3."""
    pb = _problem(Network(np.zeros((1, 1)), [mu]))
    r = certified_delta_theta(pb, model="real", profile="uniform", design=False, rtol=1e-5)
    exact = block_limit(PB, "real", mu)
    assert r.max_delta_theta <= exact * (1 + 1e-9)
    assert r.max_delta_theta == pytest.approx(exact, rel=1e-3)


@pytest.fixture(scope="module")
def ring4():
    return _problem(Network.ring(4))


@pytest.fixture(scope="module")
def eig_design(ring4):
    return design_real_loop(ring4, kappa_a=0.001, method="eigenbasis")


@pytest.fixture(scope="module")
def full_design(ring4):
    return design_real_loop(ring4, kappa_a=0.001, method="s-procedure")


@pytest.mark.slow
def test_least_b_equals_the_full_s_procedure(eig_design, full_design):
    """The least b at the box, eigenbasis against today's full S-procedure (per-follower
    multipliers): equal within the GEVP's b_rtol (1e-3), never above it."""
    assert eig_design.certified and full_design.certified
    assert eig_design.b <= full_design.b * (1 + 1e-3)
    assert eig_design.b == pytest.approx(full_design.b, rel=1e-3)


@pytest.mark.slow
def test_eigenbasis_design_rechecked_on_its_assembled_P(ring4, eig_design):
    """The design's P assembled to a dense matrix: positive definite, the robust decay LMI at
    every vertex (eigenvalues here), failing at half its b; kappa_b bounds Young's term."""
    d = eig_design
    assert d.method == "eigenbasis" and isinstance(d.P, EigenbasisMatrix)
    assert {"robust_decay", "robust_decay_assembled", "robust_decay_vertices"} <= set(
        d.certificates)
    P = d.P.toarray()
    assert np.linalg.eigvalsh(P)[0] > 0
    assert np.linalg.eigvalsh(P)[0] == pytest.approx(d.P.lambda_min(), rel=1e-9)
    assert np.all(vertex_residuals(ring4, P, d.b, d.kappa_a, d.delta_theta)
                  <= CERTIFICATE_RTOL)
    assert np.max(vertex_residuals(ring4, P, 0.5 * d.b, d.kappa_a, d.delta_theta)) > 0
    w, nN = d.phi_weight, ring4.nN
    E = np.vstack([np.zeros((nN, nN)), np.eye(nN)])
    J = np.kron(np.ones((2, 2)), np.eye(nN))
    Q = w * P @ E @ E.T @ P + np.linalg.norm(ring4.A_rho, 2) ** 2 / w * J
    assert sla.eigh(Q, P, eigvals_only=True)[-1] <= d.kappa_b * (1 + 1e-9)


def test_eigenbasis_matrix_applies_as_its_dense_form():
    """P @ x through the eigenvectors (several pieces) and per agent (one piece) against the
    dense P built here entry by entry."""
    net = Network.path(5)
    pb = _problem(net)
    lam = net.eigenvalues
    rng = np.random.default_rng(0)
    blocks = np.array([(lambda X: X @ X.T + 4 * np.eye(4))(rng.standard_normal((4, 4)))
                       for _ in range(2)])
    T = _eigen_transform(pb, 2)
    for pieces, owner in (([[lam[0], lam[2]], [lam[3], lam[4]]], [0, 0, 0, 1, 1]),
                          ([[lam[0], lam[4]]], [0] * 5)):
        P = EigenbasisMatrix(net, 2, pieces, blocks[:len(pieces)])
        dense = T.T @ sla.block_diag(*blocks[owner]) @ T
        x = rng.standard_normal((3, 20))
        np.testing.assert_allclose(P.toarray(), dense, atol=1e-12)
        np.testing.assert_allclose(P @ x[0], dense @ x[0], atol=1e-12)
        np.testing.assert_allclose(P @ x, x @ dense, atol=1e-12)


def test_affine_eigenbasis_matrix_applies_as_its_dense_form():
    """Affine pieces (blocks at both ends, docs/conventions.md §9): P @ x and toarray() against
    the dense P built here from each eigenvalue's interpolated block, for several pieces
    (through the eigenvectors) and for one piece (``kron(I_N, C0) + kron(Lbar, C1)``, through
    the sparse Lbar); the eigenvalue bounds over the ends bracket the dense P's."""
    net = Network.path(5)
    pb = _problem(net)
    lam = net.eigenvalues
    rng = np.random.default_rng(1)
    spd = [(lambda X: X @ X.T + 4 * np.eye(4))(rng.standard_normal((4, 4))) for _ in range(4)]
    lo, hi = np.array(spd[:2]), np.array(spd[2:])
    T = _eigen_transform(pb, 2)
    for pieces, owner in (([[lam[0], lam[2]], [lam[3], lam[4]]], [0, 0, 0, 1, 1]),
                          ([[lam[0] / 2, lam[4] * 2]], [0] * 5)):
        k = len(pieces)
        P = EigenbasisMatrix(net, 2, pieces, lo[:k], blocks_hi=hi[:k])
        per_eigenvalue = []
        for i, j in enumerate(owner):
            a, b = pieces[j]
            t = (lam[i] - a) / (b - a)
            per_eigenvalue.append((1 - t) * lo[j] + t * hi[j])
        dense = T.T @ sla.block_diag(*per_eigenvalue) @ T
        x = rng.standard_normal((3, 20))
        assert P.affine and P.single == (k == 1)
        np.testing.assert_allclose(P.toarray(), dense, atol=1e-12)
        np.testing.assert_allclose(P @ x[0], dense @ x[0], atol=1e-12)
        np.testing.assert_allclose(P @ x, x @ dense, atol=1e-12)
        w = np.linalg.eigvalsh(dense)
        assert P.lambda_min() <= w[0] + 1e-12 and P.lambda_max() >= w[-1] - 1e-12


def test_a_pair_that_is_not_affine_along_its_piece_certifies_nothing():
    """A piece's two blocks must differ only off the slope's input ([B; 0]): a change on it makes
    the LMI quadratic in mu, and its two ends say nothing of its inside. The stability residual
    and the design's pencils refuse such a pair; the projection makes it affine exactly."""
    from lmi_ptc.robust.spectral import (SpectralForm, affine_pair, is_affine_pair,
                                         spectral_set, stability_residual)
    pb = _problem(Network.path(4))
    cert = certified_delta_theta(pb, model="real", design=False, spectrum="interval")
    P = cert.Pc_stability
    assert P.affine and np.isfinite(stability_residual(pb, "real", cert.scale, P))
    block = EigenvalueBlock(pb, "real", 1.0, 0.0)
    bent = P.blocks_hi.copy()
    bent[0][1, 3] += 1e-9          # the 2nd coordinate is the chain's input (n = 2)
    bent[0][3, 1] += 1e-9
    assert not is_affine_pair(np.stack([P.blocks[0], bent[0]]), block.slope)
    Q = EigenbasisMatrix(pb.network, 2, P.pieces, P.blocks, blocks_hi=bent)
    assert stability_residual(pb, "real", cert.scale, Q) == np.inf
    form = SpectralForm(pb, cert.max_delta_theta / 2, 0.001, "real",
                        spectral_set(pb.network, "interval"))
    assert form.threshold_b("eigenbasis", Q, np.ones(len(Q.pieces))) == np.inf
    fixed = affine_pair(P.blocks[0], bent[0], block.slope_range)
    assert is_affine_pair(fixed, block.slope)
    np.testing.assert_allclose(fixed[1], P.blocks_hi[0], atol=1e-8)


@pytest.mark.slow
def test_interval_cover_of_a_long_path_reaches_the_small_gain_limit_of_its_lowest_blocks():
    """A path of 800 pinned at one end (interval cover, lambda_min about 3.8e-6): the affine
    pieces certify within 1e-3 of the small-gain limit of its three lowest eigenvalues' blocks
    (frequency sweeps, computed here), never above it, in a few pieces (constant pieces needed
    about 2 / sqrt(lambda_min), a thousand)."""
    pb = _problem(Network.path(800))
    cert = certified_delta_theta(pb, model="real", design=False, spectrum="interval")
    limit = min(block_limit(pb, "real", mu) for mu in pb.network.eigenvalues[:3])
    assert cert.spectrum.mode == "interval" and cert.Pc_stability.affine
    assert cert.max_delta_theta <= limit * (1 + 1e-6)
    assert cert.max_delta_theta >= limit * (1 - 1e-3)
    assert len(cert.Pc_stability.pieces) <= 40


def test_auto_takes_the_eigenbasis_for_a_uniform_box():
    pb = _problem(Network.path(4))
    assert resolve_method("auto", pb, np.full(4, 0.1), "real") == "eigenbasis"
    assert resolve_method("auto", pb, PB.delta_theta, "real") == "s-procedure"
    big = _problem(Network.path(30))
    assert resolve_method("auto", big, np.linspace(0.05, 0.1, 30), "real") == "eigenbasis"
    assert resolve_method("auto") == "auto"


def test_a_box_that_is_not_uniform_is_certified_through_its_largest_entry():
    """Sufficient, and said: the certified box is the uniform one of the largest entry."""
    d = min_b_gevp(PB, model="real", method="eigenbasis", strict=False)
    assert d.certified and "largest entry" in d.box_note
    np.testing.assert_array_equal(d.delta_theta, np.full(PB.N, PB.delta_theta.max()))
    r = certified_delta_theta(PB, model="real", method="eigenbasis", design=False)
    assert "largest entry" in r.profile_note
    np.testing.assert_allclose(r.delta_theta, np.full(PB.N, r.max_delta_theta))


def test_practical_eigenbasis_design_meets_both_stages(ring4):
    """Theorem 4 for the real loop with the eigenbasis method: b meets the decay LMI before t_f
    and the constant-gain one after it, both rechecked on the assembled P at every vertex."""
    x0 = np.vstack([np.zeros((1, 2)), np.arange(1, 5)[:, None] * np.ones((1, 2))])
    d = design_real_loop(ring4, kappa_a=100.0, t_f=1.98, delta=0.02, x0=x0,
                         method="eigenbasis")
    assert d.certified and d.gamma > 0 and d.b >= d.b_star and d.omega_radius > 0
    P = d.P.toarray()
    assert np.all(vertex_residuals(ring4, P, d.b, d.kappa_a, d.delta_theta) <= CERTIFICATE_RTOL)
    assert np.all(vertex_residuals(ring4, P, d.b, d.kappa_a, d.delta_theta, D2_factor=0.0)
                  <= CERTIFICATE_RTOL)


@pytest.mark.parametrize("theta", ["corner+", "corner-", "adversarial"])
def test_eigenbasis_design_runs_converge_and_pass_the_lyapunov_check(theta):
    """A ring of 6, linear chains, rho = 0: the real loop under the box's corners and the
    adversary against the design's own V (applied through the eigenvectors)."""
    pb = _problem(Network.ring(6), delta_theta=0.05, rho=0.0)
    d = design_real_loop(pb, kappa_a=0.5)
    assert d.method == "eigenbasis" and len(d.P.pieces) >= 1
    dev = np.concatenate([[0.0], d.delta_theta])
    model = {"corner+": ConstantSensitivity(1 + dev), "corner-": ConstantSensitivity(1 - dev),
             "adversarial": AdversarialSensitivity()}[theta]
    x0 = np.vstack([np.zeros((1, 2)), np.c_[np.linspace(-1, 1, 6), np.cos(np.arange(6))]])
    r = simulate(d, IntegratorChain(2, 6), x0=x0, theta=model, t_end=pb.T, n_points=201)
    check = r.check_lyapunov_decrease()
    assert r.success and r.consensus and check.ok and check.design_certified


def test_bad_inputs_of_the_eigenbasis_method():
    with pytest.raises(ModelError, match="spectrum"):
        certified_delta_theta(PB, model="real", method="eigenbasis", spectrum="nope")
    with pytest.raises(ModelError, match="spectrum"):
        design_real_loop(PB, spectrum=3)
    with pytest.raises(ModelError, match="method"):
        min_b_gevp(PB, method="eigen")


@pytest.mark.slow
def test_design_chart_points_are_the_blocks_limits_and_read_the_network():
    """Each chart point is its block's certified limit (the small-gain limit, computed here);
    charted at the example's own eigenvalues, the chart reads the network's certified box and
    b (the least and greatest over them), as the network's own certificates give them."""
    from lmi_ptc.robust import design_chart
    lam = PB.network.eigenvalues
    chart = design_chart(PB, mu=lam, box=0.1)
    exact = np.array([block_limit(PB, "real", m) for m in lam])
    np.testing.assert_allclose(chart.delta_star, exact, rtol=1e-3)
    assert np.all(chart.delta_star <= exact * (1 + 1e-9)) and np.all(chart.delta_residual < 0)
    assert np.all(chart.b_residual <= CERTIFICATE_RTOL)
    delta, b = chart.read()
    network = certified_delta_theta(PB, model="real", profile="uniform", design=False)
    assert delta == pytest.approx(network.max_delta_theta, rel=1e-3)
    least = min_b_gevp(PB, model="real", delta_theta=0.1, method="eigenbasis", strict=False)
    assert b == pytest.approx(least.b, rel=2e-3)
    fig = chart.plot()
    assert len(fig.axes) == 2 and "eigenvalues of Lbar" in [
        t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "read off the chart (not a certificate)" in chart.summary()


def test_design_chart_bad_inputs():
    from lmi_ptc.robust import design_chart
    with pytest.raises(ModelError, match="mu"):
        design_chart(PB, mu=[-1.0, 1.0])
    with pytest.raises(ModelError, match="box"):
        design_chart(PB, mu=[1.0], box=1.5)
    chart = design_chart(PB, mu=[0.5, 1.0], box=0.0)
    assert np.all(np.isnan(chart.b_star)) and chart.plot() is not None
    with pytest.raises(ModelError, match="within the chart's range"):
        chart.read([0.1])


def test_an_eigenbasis_piece_beyond_the_memory_budget_is_refused():
    """Every SDP is checked against the budget, the eigenbasis pieces too (only an absurd order
    n reaches it)."""
    from lmi_ptc import MemoryBudgetError
    from lmi_ptc.robust.memory import check_piece_memory
    check_piece_memory("stability", 2, "real")
    with pytest.raises(MemoryBudgetError, match="eigenbasis piece's decay LMI"):
        check_piece_memory("decay", 400, "real")


@pytest.mark.slow
def test_interval_cover_certifies_every_mu_of_the_enclosure():
    """spectrum="interval": the pieces cover the rigorous enclosure of the spectrum, and each
    piece's block, interpolated here between its two ends (affine pieces), holds on a grid of mu
    inside it (eigenvalues computed here); its box is at most the per-eigenvalue one
    (sufficient) and close to it here."""
    from lmi_ptc.spectrum import eigenvalue_enclosure
    pb = _problem(Network.path(30))
    exact = certified_delta_theta(pb, model="real", design=False)
    cover = certified_delta_theta(pb, model="real", design=False, spectrum="interval")
    box = eigenvalue_enclosure(pb.network)
    assert exact.spectrum.mode == "eigenvalues" and cover.spectrum.mode == "interval"
    assert cover.max_delta_theta <= exact.max_delta_theta * (1 + 1e-4)
    assert cover.max_delta_theta >= 0.9 * exact.max_delta_theta
    P = cover.Pc_stability
    assert P.pieces[0, 0] <= box.lower and P.pieces[-1, 1] >= box.upper
    assert np.all(P.pieces[1:, 0] <= P.pieces[:-1, 1])          # no gap between pieces
    s = cover.max_delta_theta
    for (B_lo, B_hi), (lo, hi) in zip(P.end_blocks(), P.pieces):
        for t in np.linspace(0.0, 1.0, 7):
            mu, B = lo + t * (hi - lo), (1 - t) * B_lo + t * B_hi
            block = EigenvalueBlock(pb, "real", 1.0, mu)
            M, e, f = block.nominal, block.E, block.Fb
            L = np.block([[he(B @ M) + s * s * (f.T @ f), B @ e], [e.T @ B, -np.eye(1)]])
            assert np.linalg.eigvalsh(L)[-1] < 0


@pytest.mark.slow
def test_interval_cover_design_rechecked_on_its_assembled_P():
    pb = _problem(Network.ring(8), delta_theta=0.05)
    d = design_real_loop(pb, kappa_a=0.001, spectrum="interval")
    assert d.certified and d.spectrum.mode == "interval"
    assert "robust_decay_assembled" in d.certificates and "enclosure" in d.summary()
    P = d.P.toarray()
    assert np.all(vertex_residuals(pb, P, d.b, d.kappa_a, d.delta_theta) <= CERTIFICATE_RTOL)


@pytest.mark.slow
def test_interval_cover_design_holds_inside_its_affine_pieces():
    """The least-b design of a path of 60 over an enclosure of its spectrum: its pieces are
    affine, and at 9 points of every piece the block interpolated here between the piece's two
    ends satisfies the decay LMI (9.2), rebuilt here from the block's matrices with the
    multiplier b (the design's, after the rescaling of docs/conventions.md §9)."""
    pb = _problem(Network.path(60), delta_theta=0.02)
    d = design_real_loop(pb, kappa_a=0.001, spectrum="interval")
    assert d.certified and d.P.affine
    b, Dc = d.b, pb.Dc
    D2 = sla.block_diag(Dc, Dc)
    for (B_lo, B_hi), (lo, hi) in zip(d.P.end_blocks(), d.P.pieces):
        for t in np.linspace(0.0, 1.0, 9):
            mu, B = lo + t * (hi - lo), (1 - t) * B_lo + t * B_hi
            block = EigenvalueBlock(pb, "real", 1.0, mu)
            M, e, f = block.nominal, block.E, block.Fb
            top = b * he(B @ M) + he(B @ D2) + 0.001 * B + b * 0.02 ** 2 * (f.T @ f)
            L = np.block([[top, b * (B @ e)], [b * (e.T @ B), -b * np.eye(1)]])
            assert np.linalg.eigvalsh(L)[-1] < 0


@pytest.mark.slow
def test_ten_thousand_followers_from_their_sparse_laplacian():
    """A path of 10^4 followers, every one pinned, is stated from its sparse Laplacian and
    certified through an enclosure of its spectrum (in [1, 5]) with no dense N x N matrix: the
    certified box lies between the least and the greatest block limit over the enclosure."""
    net = Network.path(10_000, pinned=np.arange(10_000))
    pb = _problem(net, delta_theta=0.05)
    r = certified_delta_theta(pb, model="real", design=False)
    box = net.enclosure
    assert r.method == "eigenbasis" and r.spectrum.mode == "interval"
    assert r.spectrum.lower == box.lower and 1.0 - 1e-9 <= box.lower
    limits = [block_limit(pb, "real", mu) for mu in np.linspace(box.lower, box.upper, 9)]
    assert 0.99 * min(limits) <= r.max_delta_theta <= min(limits) * (1 + 1e-9)
    assert "lbar" not in net.__dict__ and "_eig" not in net.__dict__   # nothing dense built
