"""Networks kept sparse: 10^5 followers stated cheaply, dense matrices only on request (each
memory-checked), the spectrum's enclosure and the exact Hurwitz gains (lmi_ptc.spectrum)."""

import json
import time
import tracemalloc

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from lmi_ptc import ConsensusProblem, GraphError, ModelError, Network, NotHurwitzError
from lmi_ptc import from_json, to_json
from lmi_ptc.model import chain_of_integrators
from lmi_ptc.spectrum import eigenvalue_enclosure, hurwitz_gains
from lmi_ptc.tolerances import (DENSE_EIGEN_MAX_SIZE, HURWITZ_ATOL, NETWORK_DICT_DENSE_MAX,
                                SMALL_NETWORK_MAX)

BIG = 10 ** 5
K2, G2 = [8.0, 9.0], [2.0, 2.0]
EPS = np.finfo(float).eps


def geometric_graph(N, seed=0, c=1.5):
    """A random geometric graph on the unit square, radius ``sqrt(c log N / (pi N))`` grown by
    10 % until the graph is connected (unit weights, CSR)."""
    points = np.random.default_rng(seed).random((N, 2))
    tree = cKDTree(points)
    radius = np.sqrt(c * np.log(N) / (np.pi * N))
    while True:
        pairs = tree.query_pairs(radius, output_type="ndarray")
        a = sp.coo_array((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(N, N)).tocsr()
        a = a + a.T
        if connected_components(a, directed=False)[0] == 1:
            return a
        radius *= 1.1


def pinned_first(N):
    p = np.zeros(N)
    p[0] = 1.0
    return p


def lbar_of(adjacency, pinning):
    """L_G + diag(p), computed here from the adjacency (independently of lmi_ptc)."""
    a = sp.csr_array(adjacency)
    return sp.diags_array(np.asarray(a.sum(axis=1)).ravel() + pinning) - a


def path_eigenvalues(N):
    """The eigenvalues of a unit path pinned at its first follower with weight 1, in closed
    form: Lbar = tridiag(-1, 2, -1) with a last diagonal entry 1."""
    k = np.arange(1, N + 1)
    return 4 * np.sin((2 * k - 1) * np.pi / (2 * (2 * N + 1))) ** 2


def lapack_slack(eigenvalues):
    """An allowance for LAPACK's own eigenvalue error (backward stable: p(N) eps ||Lbar||_2)."""
    return 10 * eigenvalues.size * EPS * np.abs(eigenvalues).max()


def small_networks():
    rng = np.random.default_rng(7)
    weights = np.triu(rng.uniform(0.1, 3.0, (9, 9)) * (rng.random((9, 9)) < 0.5), 1)
    weights[np.arange(8), np.arange(1, 9)] = rng.uniform(0.1, 3.0, 8)   # a connected backbone
    return [Network.path(7), Network.ring(8, pinned=(2, 5)), Network.star(6, pinned=(3,)),
            Network.complete(5, pin_weight=0.3), Network.path(1, pin_weight=2.5),
            Network(weights + weights.T, rng.uniform(0, 2, 9) * (rng.random(9) < 0.5) + 0.01),
            Network(geometric_graph(60, seed=3), pinned_first(60))]


# -- the sparse form and the dense matrices on request -------------------------------------

@pytest.mark.parametrize("net", small_networks(), ids=lambda net: repr(net)[:40])
def test_lbar_sparse_is_lbar(net):
    expected = lbar_of(net.adjacency, net.pinning).toarray()   # degrees summed in another order
    np.testing.assert_allclose(net.lbar_sparse.toarray(), expected, rtol=4 * net.N * EPS, atol=0)
    np.testing.assert_array_equal(net.lbar, net.lbar_sparse.toarray())
    np.testing.assert_array_equal(net.adjacency_sparse.toarray(), net.adjacency)
    for frozen in (net.lbar_sparse.data, net.adjacency_sparse.data, net.lbar):
        with pytest.raises(ValueError):
            frozen[0] = 1.0


def test_dense_and_sparse_inputs_make_the_same_network():
    for net in small_networks():
        for convert in (sp.csr_array, sp.coo_matrix, sp.csc_array):
            twin = Network(convert(net.adjacency), net.pinning)
            assert twin == net and hash(twin) == hash(net) and repr(twin) == repr(net)
            np.testing.assert_array_equal(twin.lbar, net.lbar)
            np.testing.assert_array_equal(twin.eigenvalues, net.eigenvalues)
    assert Network.path(4) != Network.path(4, weight=2.0)
    assert Network.path(4) != Network.path(4, pinned=(1,))
    assert Network.path(4) != Network.ring(4)


def test_permuted_works_on_sparse_and_dense_networks():
    rng = np.random.default_rng(0)
    for net in small_networks():
        order = rng.permutation(net.N)
        sparse_twin = Network(sp.csr_array(net.adjacency), net.pinning)
        moved = net.permuted(order)
        assert moved == sparse_twin.permuted(order)
        np.testing.assert_array_equal(moved.adjacency, net.adjacency[np.ix_(order, order)])
        np.testing.assert_array_equal(moved.pinning, net.pinning[order])
        assert moved.permuted(np.argsort(order)) == net
        np.testing.assert_allclose(moved.eigenvalues, net.eigenvalues, rtol=0,
                                   atol=lapack_slack(net.eigenvalues))


def test_to_dict_round_trips_both_forms(strict_json):
    small = Network(geometric_graph(40, seed=1), pinned_first(40))
    large = Network.ring(NETWORK_DICT_DENSE_MAX + 1, pinned=(0, 7), pin_weight=0.5)
    d_small, d_large = small.to_dict(), large.to_dict()
    assert set(d_small) == {"adjacency", "pinning"} and len(d_small["adjacency"]) == small.N
    assert set(d_large) == {"N", "edges", "pinning"} and d_large["N"] == large.N
    assert len(d_large["edges"]) == large.adjacency_sparse.nnz // 2
    assert all(i < j for i, j, _ in d_large["edges"])
    for net, d in ((small, d_small), (large, d_large)):
        again = Network.from_dict(strict_json(to_json(d)))
        assert again == net and from_json(to_json(net)) == net   # a saved network loads as one


def test_from_dict_refuses_bad_edge_lists():
    cases = [
        ({"adjacency": [[0]]}, "keys adjacency and pinning, or N, edges and pinning"),
        ({"N": 3, "edges": [[0, 1]], "pinning": 1.0}, r"\[i, j, weight\] triples"),
        ({"N": 3, "edges": [[0, 1.0, 1.0]], "pinning": 1.0}, "must be integers"),
        ({"N": 3, "edges": [[0, True, 1.0]], "pinning": 1.0}, "must be integers"),
        ({"N": 3, "edges": [[0, 3, 1.0]], "pinning": 1.0}, r"edges\[0\] = \[0, 3, 1.0\]"),
        ({"N": 3, "edges": [[0, 1, 1.0], [2, 2, 1.0]], "pinning": 1.0}, r"edges\[1\]"),
        ({"N": 3, "edges": [[0, 1, 1.0], [1, 0, 2.0]], "pinning": 1.0},
         r"edges\[1\] = \[1, 0, 2.0\] repeats an edge between followers 0 and 1"),
        ({"N": 3, "edges": [[0, 1, -1.0], [1, 2, 1.0]], "pinning": 1.0}, ">= 0"),
        ({"N": 3, "edges": [[0, 1, 1.0]], "pinning": 1.0}, "must be connected"),
        ({"N": 0, "edges": [], "pinning": []}, "N must be an integer >= 1"),
    ]
    for data, fragment in cases:
        with pytest.raises(ModelError, match=fragment):
            Network.from_dict(data)
    with pytest.raises(ModelError, match="edges: the weights must be numeric"):
        Network.from_dict({"N": 2, "edges": [[0, 1, "2"]], "pinning": 1.0})


def test_from_lbar_takes_a_sparse_lbar():
    for net in small_networks():
        assert Network.from_lbar(net.lbar_sparse) == Network.from_lbar(net.lbar)
        back = Network.from_lbar(net.lbar_sparse)
        np.testing.assert_array_equal(back.adjacency, net.adjacency)
        np.testing.assert_allclose(back.pinning, net.pinning, rtol=0,
                                   atol=4 * EPS * np.abs(net.lbar).max())
    bad = [np.array([[1.0, 1.0], [1.0, 1.0]]), np.array([[1.0, -1.0], [-2.0, 2.0]]),
           np.array([[1.0, -2.0], [-2.0, 1.0]]), np.zeros((0, 0)), np.ones((2, 3))]
    for lbar in bad:
        with pytest.raises(GraphError) as dense:
            Network.from_lbar(lbar)
        with pytest.raises(GraphError) as sparse:
            Network.from_lbar(sp.csr_array(lbar))
        assert str(sparse.value) == str(dense.value)


BAD_ADJACENCIES = [
    np.array([[0, 1.0, 0], [1.0, 1.0, 0], [0, 0, 0]]),           # a self-loop
    np.array([[0, -1.0], [-1.0, 0]]),                             # a negative weight
    np.array([[0, 1.0, 2.0], [1.0, 0, 0], [3.0, 0, 0]]),          # asymmetric
    np.array([[0, 1e101], [1e101, 0]]),                           # too large
    np.zeros((4, 4)),                                             # disconnected
]


@pytest.mark.parametrize("adjacency", BAD_ADJACENCIES, ids=["loop", "negative", "asymmetric",
                                                            "magnitude", "disconnected"])
def test_sparse_input_refused_with_the_dense_message(adjacency):
    with pytest.raises(GraphError) as dense:
        Network(adjacency, 1.0)
    with pytest.raises(GraphError) as sparse:
        Network(sp.csr_array(adjacency), 1.0)
    assert str(sparse.value) == str(dense.value)


@pytest.mark.slow
def test_graph_checks_run_on_sparse_data_at_scale():
    """Each check of 10^5 followers answers as for a small graph, without densifying (a dense
    10^5 x 10^5 adjacency would be refused by the memory budget)."""
    path = Network.path(BIG).adjacency_sparse.tolil()
    loop, negative, asymmetric = path.copy(), path.copy(), path.copy()
    loop[5, 5] = 1.0
    negative[7, 8] = negative[8, 7] = -1.0
    asymmetric[3, 4] = 2.0
    for adjacency, fragment in ((loop, r"zero diagonal.*adjacency\[5, 5\] = 1"),
                                (negative, r"adjacency\[7, 8\] = -1"),
                                (asymmetric, r"entry \[3, 4\] = 2 but \[4, 3\] = 1")):
        with pytest.raises(GraphError, match=fragment):
            Network(adjacency.tocsr(), pinned_first(BIG))
    with pytest.raises(GraphError, match="pin at least one"):
        Network(path.tocsr(), 0.0)


def test_the_dense_matrices_are_refused_before_allocation_at_scale():
    net = Network.path(BIG)
    lbar_gib = f"{8 * BIG ** 2 / 2 ** 30:.3g} GiB"
    tracemalloc.start()
    try:
        for name in ("adjacency", "laplacian", "lbar"):
            with pytest.raises(ModelError, match=rf"N = {BIG} followers: .*{lbar_gib}"):
                getattr(net, name)
        eig_gib = f"{5 * 8 * BIG ** 2 / 2 ** 30:.3g} GiB"
        with pytest.raises(ModelError, match=rf"the 5 dense .*eigenvectors.* need ~{eig_gib}"):
            net.eigenvectors
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 50 * 2 ** 20
    assert not net._has_eigenvalues() and "lbar" not in net.__dict__


# -- problems of 10^5 followers ----------------------------------------------------------

def _big_problem(net):
    start = time.perf_counter()
    pb = ConsensusProblem(2, net, K2, G2)
    return pb, time.perf_counter() - start


def _check_big_problem(pb, lbar_expected):
    net = pb.network
    assert abs(net.lbar_sparse - lbar_expected).max() == 0
    assert pb._lbar_sparse is net.lbar_sparse
    assert not net._has_eigenvalues() and "lbar" not in net.__dict__   # proven from the box
    nN = 2 * net.N
    gib = f"{8 * nN ** 2 / 2 ** 30:.3g} GiB"
    tracemalloc.start()
    try:
        for name in ("Ac", "A0", "D", "Ag", "A_rho"):
            with pytest.raises(ModelError, match=rf"N = {net.N} followers, n = 2: {name}, a "
                                                 rf"dense \({nN} x {nN}\) matrix, would need "
                                                 rf"~{gib}"):
                getattr(pb, name)
        with pytest.raises(ModelError, match="I_dtheta"):
            pb.I_dtheta
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 50 * 2 ** 20          # refused before anything was allocated
    # the sparse products work at this size: against the sparse Ac built here
    A, B, _ = chain_of_integrators(2)
    Ac = sp.kron(sp.eye_array(net.N), A) - sp.kron(lbar_expected, B @ np.atleast_2d(K2))
    P = np.random.default_rng(0).standard_normal((3, nN))
    np.testing.assert_allclose(pb.times_Ac(P), (Ac.T @ P.T).T, rtol=0, atol=1e-12)
    np.testing.assert_allclose(pb.times_Ag_columns(P), P.reshape(3, net.N, 2) @ G2, atol=1e-12)
    A0 = sp.kron(sp.eye_array(net.N), A - np.atleast_2d(G2).T @ np.array([[1.0, 0.0]]))
    np.testing.assert_allclose(pb.times_A0(P), (A0.T @ P.T).T, rtol=0, atol=1e-12)


def test_path_of_1e5_followers_is_stated_cheaply():
    start = time.perf_counter()
    net = Network.path(BIG)
    built = time.perf_counter() - start
    pb, stated = _big_problem(net)
    _check_big_problem(pb, lbar_of(sp.diags_array([np.ones(BIG - 1)] * 2, offsets=[1, -1]),
                                   pinned_first(BIG)))
    print(f"path of 1e5: network {built:.2f} s, problem {stated:.2f} s")


def test_ring_of_1e5_followers_is_stated_cheaply():
    net = Network.ring(BIG)
    pb, stated = _big_problem(net)
    k = np.arange(BIG)
    ring = sp.coo_array((np.ones(BIG), (k, (k + 1) % BIG)), shape=(BIG, BIG))
    _check_big_problem(pb, lbar_of(ring + ring.T, pinned_first(BIG)))
    print(f"ring of 1e5: problem {stated:.2f} s")


@pytest.mark.slow
def test_random_geometric_graph_of_1e5_followers_is_stated_cheaply():
    adjacency = geometric_graph(BIG)
    net = Network(adjacency, pinned_first(BIG))
    pb, stated = _big_problem(net)
    _check_big_problem(pb, lbar_of(adjacency, pinned_first(BIG)))
    with pytest.raises(ModelError, match=r"the eigenvalues of Lbar \(not banded"):
        net.eigenvalues
    print(f"geometric graph of 1e5: problem {stated:.2f} s")


def test_the_enclosure_of_the_path_of_1e5_is_positive_and_tight():
    exact = path_eigenvalues(60)
    np.testing.assert_allclose(exact, np.linalg.eigvalsh(Network.path(60).lbar), atol=1e-14)
    box = eigenvalue_enclosure(Network.path(BIG))
    exact = path_eigenvalues(BIG)
    lam_min, lam_max = exact[0], exact[-1]
    assert 0 < box.lower <= lam_min and lam_max <= box.upper
    assert (lam_min - box.lower) / lam_min < 1e-4       # the rounding floor is ~2e-5
    assert (box.upper - lam_max) / lam_max < 1e-8
    # the closed form at this size against LAPACK's bisection (accurate to ~eps ||Lbar||)
    lapack = sla.eigvalsh_tridiagonal(np.r_[np.full(BIG - 1, 2.0), 1.0], -np.ones(BIG - 1),
                                      select="i", select_range=(0, 0))[0]
    assert abs(lapack - lam_min) <= 16 * EPS and box.lower <= lapack + 16 * EPS
    print(f"path of 1e5: lambda_min = {lam_min:.10g}, enclosure lower = {box.lower:.10g} "
          f"(relative gap {(lam_min - box.lower) / lam_min:.2e})")


def test_hurwitz_checks_at_scale():
    with pytest.raises(NotHurwitzError, match=r"Ac is not Hurwitz: every eigenvalue of Lbar lies "
                                              r"in \[.*\].* Hurwitz only for mu in no mu >= 0"):
        ConsensusProblem(2, Network.path(BIG), [-1.0, 1.0], G2)
    with pytest.raises(NotHurwitzError, match="A0 is not Hurwitz"):
        ConsensusProblem(2, Network.ring(BIG), K2, [2.0, -1.0])


# -- the enclosure -----------------------------------------------------------------------

# beyond DENSE_EIGEN_MAX_SIZE the vectors come from power iteration and Lanczos (slow: the
# reference eigenvalues are dense LAPACK's)
@pytest.mark.parametrize("net", small_networks() + [pytest.param(net, marks=pytest.mark.slow) for net in (
    Network(geometric_graph(DENSE_EIGEN_MAX_SIZE + 100, seed=5),
            pinned_first(DENSE_EIGEN_MAX_SIZE + 100)),
    Network.ring(DENSE_EIGEN_MAX_SIZE + 101, pinned=(0, 300), weight=0.7),
    Network.star(DENSE_EIGEN_MAX_SIZE + 1, pinned=(4,), weight=0.3))],
    ids=lambda net: repr(net)[:40])
def test_enclosure_contains_the_eigenvalues(net):
    box = eigenvalue_enclosure(net)
    lam = np.linalg.eigvalsh(net.lbar)
    slack = lapack_slack(lam)
    assert box.lower <= lam[0] + slack and lam[-1] - slack <= box.upper
    assert box.contains(lam[1:-1]).all()
    assert (lam[0] - box.lower) <= 1e-6 * lam[0] + slack           # tight at the bottom
    gershgorin = np.abs(net.lbar).sum(axis=1).max()
    assert box.upper <= gershgorin * (1 + 1e-12)
    assert box.lower > 0 and box.N == net.N
    assert set(box.to_dict()) == {"N", "lower", "upper", "lower_method", "upper_method"}


def test_enclosure_is_refused_for_anything_but_a_network():
    with pytest.raises(ModelError, match="network must be a lmi_ptc.Network"):
        eigenvalue_enclosure(np.eye(3))


# -- the Hurwitz gains -------------------------------------------------------------------

def _roots(K, mu):
    A, B, _ = chain_of_integrators(len(K))
    return np.linalg.eigvals(A - mu * B @ np.atleast_2d(K))


def _abscissa(K, mu):
    return _roots(K, mu).real.max()


GAIN_CASES = [([1.0], 0.0), ([2.5], 0.5), ([8.0, 9.0], 0.0), ([1.0, 2.0], 1.0),
              ([6.447, 7.715], 1.0), ([-1.0, 1.0], 0.0), ([2.0, -1.0], 0.0), ([0.0, 3.0], 0.0),
              ([6.0, 11.0, 6.0], 0.0), ([1.0, 1.0, 1.0], 0.0), ([4.105, 6.68, 4.164], 1.0),
              ([1.0, 3.0, 3.0], 0.3), ([1.0, -2.0, 1.0], 0.0), ([3.032, 8.204, 1.753, 0.073], 0.0),
              ([1.0, 4.0, 6.0, 4.0], 0.0), ([1.864, 5.152, 0.445, 2.889], 0.0),
              ([1.0, 4.0, 6.0, 4.0], 0.4), ([9.771, 8.076, 7.307, 5.576, 0.395], 0.0),
              ([4.302, 5.965, 6.227, 7.51, 1.402], 0.0)]


@pytest.mark.parametrize(("K", "margin"), GAIN_CASES)
def test_hurwitz_gains_match_a_brute_force_scan(K, margin):
    A, B, _ = chain_of_integrators(len(K))
    gains = hurwitz_gains(A, B, K, margin=margin)
    mus = np.r_[0.0, np.logspace(-4, 4, 1500), np.random.default_rng(0).uniform(0, 20, 300)]
    brute = np.array([_abscissa(K, mu) < -margin for mu in mus])
    near = np.zeros(mus.shape, dtype=bool)
    for b in gains.boundaries:
        near |= np.abs(mus - b) <= 1e-6 * max(1.0, b)
    np.testing.assert_array_equal(gains.contains(mus)[~near], brute[~near])
    for b in gains.boundaries[1:]:      # a root on the line Re s = -margin at each crossing
        assert np.min(np.abs(_roots(K, b).real + margin)) <= 1e-6 * max(1.0, b)
    for low, high in gains.intervals:
        assert 0 <= low < high and (np.isinf(high) or high in gains.boundaries)


def test_hurwitz_gains_cover_bounded_sets():
    """The scan of the cases holds bounded sets (n = 5, and smaller n with a margin), found by the
    brute-force scan too: stable for some gain, unstable for every large one."""
    bounded = []
    for K, margin in GAIN_CASES:
        A, B, _ = chain_of_integrators(len(K))
        gains = hurwitz_gains(A, B, K, margin=margin)
        if gains.intervals and np.isfinite(gains.intervals[-1][1]):
            top = gains.intervals[-1][1]
            assert all(_abscissa(K, mu) >= -margin for mu in top * np.logspace(0.01, 4, 50))
            bounded.append((len(K), margin))
    assert {n for n, _ in bounded} >= {2, 3, 5}


def test_hurwitz_gains_refuse_other_systems():
    A, B, _ = chain_of_integrators(3)
    for args, fragment in (((A.T, B, [1, 2, 3]), "shift"), ((A, B[::-1], [1, 2, 3]), "B must"),
                           ((A, B, [1, 2]), "row of length n = 3"),
                           ((np.ones((2, 3)), B, [1, 2, 3]), "square")):
        with pytest.raises(ModelError, match=fragment):
            hurwitz_gains(*args)
    with pytest.raises(ModelError, match="margin"):
        hurwitz_gains(A, B, [1, 2, 3], margin=-1.0)


# -- the Hurwitz check of a problem on a large network ------------------------------------

@pytest.fixture
def exact_route(monkeypatch):
    """Make every network 'small', so that the Hurwitz check takes the exact eigenvalues."""
    def use():
        monkeypatch.setattr("lmi_ptc.model.SMALL_NETWORK_MAX", 10 ** 9)
    return use


def _verdict(n, net, K, G):
    try:
        ConsensusProblem(n, net, K, G)
    except NotHurwitzError as exc:
        return str(exc)
    return None


@pytest.mark.slow
def test_enclosure_route_agrees_with_the_exact_route(exact_route):
    N = SMALL_NETWORK_MAX + 1
    ring, path = Network.ring(N), Network.path(N, pinned=(0, N - 1))
    light, heavy = Network.ring(N, weight=0.01), Network.ring(N, weight=5.0, pin_weight=3.0)
    cases = [(2, ring, K2), (2, ring, [-1.0, 1.0]), (3, path, [6.0, 11.0, 6.0]),
             (3, ring, [1.0, 1.0, 1.0]),                     # a boundary inside the box
             (3, light, [1.0, 1.0, 1.0]), (3, heavy, [1.0, 1.0, 1.0])]
    G = {2: G2, 3: [6.0, 11.0, 6.0]}
    enclosed = [_verdict(n, net, K, G[n]) for n, net, K in cases]
    exact_route()                   # the same networks: eigenvalues computed once, then cached
    exact = [_verdict(n, net, K, G[n]) for n, net, K in cases]
    for a, b in zip(enclosed, exact):
        assert (a is None) == (b is None)
        if a is not None and "its block" in a:
            assert a == b           # the fallback to the exact eigenvalues names the same block
    assert enclosed[0] is None and "Hurwitz only for mu in no mu >= 0" in enclosed[1]
    assert "its block A - lambda_1 B K" in enclosed[3]          # the fallback ran


def test_hurwitz_not_provable_without_the_eigenvalues(monkeypatch):
    N = SMALL_NETWORK_MAX + 200
    net = Network(geometric_graph(N, seed=2), pinned_first(N))
    budget = 1.5 * 8 * N ** 2    # one dense N x N matrix, not the two of the eigenvalues
    monkeypatch.setattr("lmi_ptc.model.DENSE_MEMORY_MAX_BYTES", budget)
    monkeypatch.setattr("lmi_ptc._validation.DENSE_MEMORY_MAX_BYTES", budget)
    box = eigenvalue_enclosure(net)
    K = [1.0, 1.0, 1.0]
    A, B, _ = chain_of_integrators(3)
    low = hurwitz_gains(A, B, K, margin=HURWITZ_ATOL).intervals[0][0]
    assert box.lower < low < box.upper
    with pytest.raises(NotHurwitzError, match=r"Ac could not be proven Hurwitz: every eigenvalue "
                                              rf"of Lbar lies in \[{box.lower:.6g}, "
                                              rf"{box.upper:.6g}\].*eigenvalues of Lbar"):
        ConsensusProblem(3, net, K, [6.0, 11.0, 6.0])


def test_small_problems_keep_the_up_front_check():
    n = 20000     # eight dense (nN x nN) matrices: 23.8 GiB, beyond the budget
    with pytest.raises(ModelError, match=rf"the 8 dense \({n} x {n}\) matrices"):
        ConsensusProblem(n, Network.path(1), np.ones(n), np.ones(n))


# -- the eigenvalue routes -----------------------------------------------------------------

def _budget(monkeypatch, nbytes):
    monkeypatch.setattr("lmi_ptc.model.DENSE_MEMORY_MAX_BYTES", nbytes)
    monkeypatch.setattr("lmi_ptc._validation.DENSE_MEMORY_MAX_BYTES", nbytes)


@pytest.mark.parametrize("make", [lambda: Network.path(400, pinned=(0, 9)),
                                  lambda: Network.ring(401, pinned=(5,), weight=0.3)],
                         ids=["path", "ring"])
def test_banded_eigenvalues_when_the_dense_ones_do_not_fit(monkeypatch, make):
    net = make()
    exact = np.linalg.eigvalsh(lbar_of(net.adjacency_sparse, net.pinning).toarray())
    _budget(monkeypatch, 3 * 8 * net.N ** 2)       # eigenvalues alone fit, vectors do not
    twin = make()
    assert twin._eigenvalue_route() == "banded"
    np.testing.assert_allclose(twin.eigenvalues, exact, rtol=0, atol=1e-12)
    with pytest.raises(ModelError, match="eigenvectors"):
        twin.eigenvectors


def test_dense_eigenvalues_alone_and_their_refusal(monkeypatch):
    net = Network.star(300, pinned=(1,))                # not banded in any order
    exact = np.linalg.eigvalsh(net.lbar)
    _budget(monkeypatch, 3 * 8 * 300 ** 2)
    twin = Network.star(300, pinned=(1,))
    assert twin._eigenvalue_route() == "dense values"
    np.testing.assert_allclose(twin.eigenvalues, exact, rtol=0, atol=1e-12)
    _budget(monkeypatch, 1 * 8 * 300 ** 2)
    with pytest.raises(ModelError, match=r"N = 300 followers: the 2 dense .*eigenvalues of Lbar"):
        Network.star(300, pinned=(1,)).eigenvalues


# -- the other constructors ----------------------------------------------------------------

def test_constructors_are_sparse_and_fast():
    start = time.perf_counter()
    Network.path(BIG)
    assert time.perf_counter() - start < 5.0       # ~0.1 s; generous for a loaded machine
    for make in (Network.path, Network.ring, Network.star):
        net = make(BIG)
        edges = BIG if make == Network.ring else BIG - 1
        assert net.adjacency_sparse.nnz == 2 * edges and repr(net).startswith(
            f"Network(N={BIG}, edges={edges}, ")


def test_from_networkx_goes_through_the_sparse_export():
    nx = pytest.importorskip("networkx")
    assert Network.from_networkx(nx.path_graph(3000), pinning={0: 1.0}) == Network.path(3000)
    g = nx.cycle_graph(500)
    for u, v in g.edges:
        g.edges[u, v]["weight"] = 0.5 + (u % 3)
    net = Network.from_networkx(g, pinning={7: 2.0})
    np.testing.assert_array_equal(net.adjacency,
                                  nx.to_numpy_array(g, nodelist=list(g.nodes)))


def test_a_configuration_states_a_sparse_network(tmp_path):
    from lmi_ptc.config import load_config, problem_from_config
    net = Network.ring(NETWORK_DICT_DENSE_MAX + 5, pinned=(0, 3))
    edges = net.to_dict()["edges"]
    text = ("[problem]\nn = 2\nK = [8.0, 9.0]\nG = [2.0, 2.0]\n"
            f"N = {net.N}\npinning = {json.dumps(net.pinning.tolist())}\n"
            f"edges = {json.dumps(edges)}\n")
    path = tmp_path / "sparse.toml"
    path.write_text(text)
    assert problem_from_config(load_config(path)).network == net
    from lmi_ptc.exceptions import ConfigError
    with pytest.raises(ConfigError, match="edges, N and pinning go together"):
        problem_from_config({"problem": {"n": 2, "K": K2, "G": G2, "edges": edges}})
    with pytest.raises(ConfigError, match="adjacency, not both"):
        problem_from_config({"problem": {"n": 2, "K": K2, "G": G2, "edges": edges,
                                         "N": net.N, "pinning": 1.0, "adjacency": [[0]]}})
