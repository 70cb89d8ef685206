import numpy as np
import pytest

from lmi_ptc import ConsensusProblem, GraphError, ModelError, Network, NotHurwitzError, SensitivityError
from lmi_ptc.model import chain_of_integrators, he


def test_chain_of_integrators_n3():
    A, B, C = chain_of_integrators(3)
    np.testing.assert_array_equal(A, [[0, 1, 0], [0, 0, 1], [0, 0, 0]])
    np.testing.assert_array_equal(B.ravel(), [0, 0, 1])
    np.testing.assert_array_equal(C.ravel(), [1, 0, 0])


def test_chain_of_integrators_n1():
    A, B, C = chain_of_integrators(1)
    assert A.shape == (1, 1) and A[0, 0] == 0 and B[0, 0] == 1 and C[0, 0] == 1


def test_network_lbar_path_pinned_first():
    net = Network.path(4, pinned=(0,))
    np.testing.assert_array_equal(net.lbar, [[2, -1, 0, 0], [-1, 2, -1, 0], [0, -1, 2, -1], [0, 0, -1, 1]])
    np.testing.assert_array_equal(net.laplacian.sum(axis=1), 0)
    lam, U = net.eigenvalues, net.eigenvectors
    np.testing.assert_allclose(U @ np.diag(lam) @ U.T, net.lbar, atol=1e-12)
    assert np.all(np.diff(lam) >= 0) and lam[0] > 0


def test_from_lbar_roundtrip():
    net = Network(np.array([[0, 2.0, 0.5], [2.0, 0, 0], [0.5, 0, 0]]), [0, 1.5, 0])
    back = Network.from_lbar(net.lbar)
    np.testing.assert_allclose(back.adjacency, net.adjacency)
    np.testing.assert_allclose(back.pinning, net.pinning)


@pytest.mark.parametrize("ctor", [Network.path, Network.ring, Network.star, Network.complete])
def test_constructors_give_positive_definite_lbar(ctor):
    net = ctor(6, pinned=(0, 3))
    assert net.eigenvalues[0] > 0
    assert net.pinning[0] == 1 and net.pinning[3] == 1 and net.pinning.sum() == 2


def test_ring_degrees():
    assert np.all(Network.ring(5).adjacency.sum(axis=1) == 2)
    assert Network.star(5).adjacency[0].sum() == 4


def _problem(n=2, N=3, K=None, G=None, **kw):
    K = K if K is not None else ([1.0] if n == 1 else [8.0, 9.0] if n == 2 else [6.0, 11.0, 6.0])
    G = G if G is not None else ([2.0] if n == 1 else [2.0, 2.0] if n == 2 else [6.0, 11.0, 6.0])
    kw.setdefault("delta_theta", 0.05)
    kw.setdefault("rho", 0.1)
    kw.setdefault("T", 1.0)
    return ConsensusProblem(n, Network.path(N), K, G, **kw)


def test_stacked_matrices_match_spec_n2():
    pb = _problem(n=2, N=3, delta_theta=[0.1, 0.2, 0.3], rho=[[1, 2], [3, 4], [5, 6]])
    A, B, C = chain_of_integrators(2)
    Lb = pb.network.lbar
    np.testing.assert_allclose(pb.Ac, np.kron(np.eye(3), A) - np.kron(Lb, B @ pb.K))
    np.testing.assert_allclose(pb.A0, np.kron(np.eye(3), A - pb.G.T @ C))
    np.testing.assert_allclose(pb.D, np.kron(np.eye(3), np.diag([2.0, 1.0])))
    # Ag: each block has G' as first column.
    np.testing.assert_allclose(pb.Ag[0:2, 0:2], [[2, 0], [2, 0]])
    np.testing.assert_allclose(pb.Ag[0:2, 2:4], 0)
    # A_rho: (A_rho_k)[i, j] = rho[k, j] for j <= i
    np.testing.assert_allclose(pb.A_rho[2:4, 2:4], [[3, 0], [3, 4]])
    np.testing.assert_allclose(pb.I_dtheta, np.diag([0.1, 0.2, 0.3]))


def test_stacked_matrices_n3_and_blocks():
    pb = _problem(n=3, N=2)
    np.testing.assert_allclose(pb.D[:3, :3], np.diag([3.0, 2.0, 1.0]))
    W = np.kron(pb.network.eigenvectors, np.eye(3))
    blocks = pb.block_closed_loops()
    M = W.T @ pb.Ac @ W
    for i in range(2):
        np.testing.assert_allclose(M[3 * i:3 * i + 3, 3 * i:3 * i + 3], blocks[i], atol=1e-12)
    np.testing.assert_allclose(M[0:3, 3:6], 0, atol=1e-12)
    np.testing.assert_allclose(pb.A_rho[:3, :3], [[0.1, 0, 0], [0.1, 0.1, 0], [0.1, 0.1, 0.1]])


def test_n1_problem_is_scalar_feedback():
    pb = _problem(n=1, N=2, K=[1.5], G=[3.0])
    np.testing.assert_allclose(pb.Ac, -1.5 * pb.network.lbar)
    np.testing.assert_allclose(pb.A0, -3.0 * np.eye(2))
    np.testing.assert_allclose(pb.D, np.eye(2))
    np.testing.assert_allclose(pb.Ag, 3.0 * np.eye(2))


def test_he():
    X = np.array([[1.0, 2.0], [3.0, 4.0]])
    np.testing.assert_array_equal(he(X), [[2, 5], [5, 8]])


def test_rho_shapes_broadcast():
    assert _problem(rho=0.3).rho.shape == (3, 2)
    np.testing.assert_array_equal(_problem(rho=[1.8, 0.19]).rho[2], [1.8, 0.19])


# -- bad input ----------------------------------------------------------------

def test_asymmetric_adjacency():
    with pytest.raises(GraphError, match="symmetric"):
        Network([[0, 1], [0, 0]], [1, 0])


def test_negative_weight():
    with pytest.raises(GraphError, match=">= 0"):
        Network([[0, -1], [-1, 0]], [1, 0])


def test_disconnected_graph_names_components():
    adj = np.zeros((4, 4))
    adj[0, 1] = adj[1, 0] = 1
    adj[2, 3] = adj[3, 2] = 1
    with pytest.raises(GraphError,
                       match=r"2 components \(followers numbered 1..4\): \{1, 2\}; \{3, 4\}"):
        Network(adj, [1, 0, 0, 0])


def test_no_pinned_follower():
    with pytest.raises(GraphError, match="pin at least one"):
        Network.path(3, pinned=())


def test_self_loop_and_shapes():
    with pytest.raises(GraphError, match="zero diagonal"):
        Network([[1, 1], [1, 0]], [1, 0])
    with pytest.raises(GraphError, match="square"):
        Network(np.zeros((2, 3)), [1, 0])
    with pytest.raises(GraphError, match="pinning must have shape"):
        Network(np.zeros((1, 1)), [1, 0])
    with pytest.raises(GraphError, match="at least one follower"):
        Network(np.zeros((0, 0)), [])


def test_nan_and_inf():
    with pytest.raises(ModelError, match="finite"):
        Network([[0, np.nan], [np.nan, 0]], [1, 0])
    with pytest.raises(ModelError, match="finite"):
        _problem(K=[np.inf, 1.0])
    with pytest.raises(ModelError, match="finite"):
        _problem(delta_theta=[0.1, np.nan, 0.1])


def test_from_lbar_positive_offdiagonal():
    with pytest.raises(GraphError, match="off-diagonal"):
        Network.from_lbar([[1, 1], [1, 1]])


@pytest.mark.parametrize("bad", [1.0, -0.1, [0.1, 0.2, 1.5]])
def test_delta_theta_out_of_range(bad):
    with pytest.raises(SensitivityError, match="delta_theta"):
        _problem(delta_theta=bad)


def test_wrong_shapes():
    with pytest.raises(ModelError, match="K must be a row of length n = 2"):
        _problem(K=[1.0, 2.0, 3.0])
    with pytest.raises(ModelError, match=r"delta_theta must be a scalar or have shape \(3,\)"):
        _problem(delta_theta=[0.1, 0.1])
    with pytest.raises(ModelError, match="rho must be"):
        _problem(rho=np.ones((2, 2)))
    with pytest.raises(ModelError, match="rho"):
        _problem(rho=-1.0)
    with pytest.raises(ModelError, match="n must be"):
        ConsensusProblem(0, Network.path(2), [1.0], [1.0])


@pytest.mark.parametrize("T", [0.0, -1.0, np.nan, np.inf])
def test_bad_T(T):
    with pytest.raises(ModelError, match="T"):
        _problem(T=T)


def test_non_hurwitz_Ac_names_block():
    with pytest.raises(NotHurwitzError, match=r"Ac is not Hurwitz: its block A - lambda_1 B K"):
        _problem(K=[-1.0, 1.0])


def test_non_hurwitz_A0():
    with pytest.raises(NotHurwitzError, match="A0 is not Hurwitz"):
        _problem(G=[2.0, -1.0])


def test_network_type_checked():
    with pytest.raises(ModelError, match="network must be"):
        ConsensusProblem(2, np.eye(2), [8, 9], [2, 2])


def test_replace_validates_again():
    pb = _problem()
    assert pb.replace(T=3.0).T == 3.0
    with pytest.raises(SensitivityError):
        pb.replace(delta_theta=2.0)


@pytest.mark.parametrize("n", [1, 2, 3])
def test_times_ac_and_a0_are_the_products(n):
    pb = ConsensusProblem(n, Network.ring(7, pinned=(0, 2)), np.arange(2.0, n + 2), [2.0] * n, 1e-3,
                          [1.0] * n, 2.0)
    P = np.random.default_rng(n).standard_normal((pb.nN, pb.nN))
    assert np.allclose(pb.times_Ac(P), P @ pb.Ac, rtol=0, atol=1e-12)
    assert np.allclose(pb.times_A0(P), P @ pb.A0, rtol=0, atol=1e-12)


@pytest.mark.parametrize("n", [1, 2, 3])
def test_times_ag_columns_are_the_nonzero_columns_of_the_product(n):
    pb = ConsensusProblem(n, Network.ring(7, pinned=(0, 2)), np.arange(2.0, n + 2), [2.0, 1.5, 1.2][:n], 1e-3,
                          [1.0] * n, 2.0)
    P = np.random.default_rng(n).standard_normal((pb.nN, pb.nN))
    full = P @ pb.Ag
    np.testing.assert_allclose(pb.times_Ag_columns(P), full[:, ::n], rtol=0, atol=1e-12)
    assert not np.any(np.delete(full, np.s_[::n], axis=1))


def test_real_array_copies_only_when_asked():
    from lmi_ptc._validation import real_array
    a = np.arange(6.0).reshape(3, 2)
    assert real_array(a, "a", copy=False) is a          # the simulation's hot path
    assert not np.shares_memory(real_array(a, "a"), a)  # finite_array freezes its own copy
    with pytest.raises(ModelError, match="bool"):
        real_array(np.array([True, False]), "a", copy=False)
