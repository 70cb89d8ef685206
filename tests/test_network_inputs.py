"""Networks from scipy sparse adjacency and from networkx graphs."""

import numpy as np
import pytest
import scipy.sparse as sp

from lmi_ptc import GraphError, ModelError, Network


PATH4 = Network.path(4, pinned=(0,))


@pytest.mark.parametrize("convert", [sp.csr_matrix, sp.coo_matrix, sp.csc_array, sp.lil_matrix],
                         ids=["csr_matrix", "coo_matrix", "csc_array", "lil_matrix"])
def test_sparse_adjacency_equals_dense(convert):
    net = Network(convert(PATH4.adjacency), PATH4.pinning)
    assert net == PATH4 and isinstance(net.adjacency, np.ndarray)


@pytest.mark.parametrize(("adjacency", "error", "fragment"), [
    (sp.csr_matrix(np.ones((2, 3))), GraphError, "adjacency must be square"),
    (sp.csr_matrix(np.array([[0, 1j], [1j, 0]])), ModelError, "adjacency must be real"),
    (sp.csr_matrix(np.array([[False, True], [True, False]])), ModelError, "got a bool"),
    (sp.csr_matrix(np.array([[0, np.nan], [np.nan, 0]])), ModelError, "must be finite"),
    (sp.csr_matrix(np.array([[0, 1.0], [2.0, 0]])), GraphError, "symmetric"),
], ids=["not square", "complex", "bool", "nan", "asymmetric"])
def test_sparse_adjacency_refused_like_dense(adjacency, error, fragment):
    with pytest.raises(error, match=fragment):
        Network(adjacency, [1.0, 0.0])


def test_huge_sparse_adjacency_refused_before_densifying():
    N = 10**6
    ring = sp.diags([np.ones(N - 1), np.ones(N - 1)], [1, -1], format="csr")
    with pytest.raises(ModelError, match="N = 1000000 followers.*budget"):
        Network(ring, 1.0)


def test_networkx_graph_passed_as_adjacency_names_the_constructor():
    nx = pytest.importorskip("networkx")
    with pytest.raises(GraphError, match="Network.from_networkx"):
        Network(nx.path_graph(3), [1, 0, 0])


def test_from_networkx_weights_pinning_and_node_order():
    nx = pytest.importorskip("networkx")
    g = nx.Graph()
    g.add_edge("b", "a", weight=2.0)
    g.add_edge("a", "c")              # no weight: 1, as in networkx
    net = Network.from_networkx(g, pinning={"c": 0.5})
    assert list(g.nodes) == ["b", "a", "c"]
    np.testing.assert_array_equal(net.adjacency, [[0, 2, 0], [2, 0, 1], [0, 1, 0]])
    np.testing.assert_array_equal(net.pinning, [0, 0, 0.5])
    unweighted = Network.from_networkx(g, pinning=[1, 0, 0], weight=None)
    np.testing.assert_array_equal(unweighted.adjacency, [[0, 1, 0], [1, 0, 1], [0, 1, 0]])
    assert Network.from_networkx(nx.path_graph(4), pinning={0: 1.0}) == PATH4
    assert Network.from_networkx(nx.path_graph(4), pinning=1.0) == Network(PATH4.adjacency, 1.0)


def _bad_graphs(nx):
    loop = nx.path_graph(3)
    loop.add_edge(1, 1)
    text = nx.path_graph(3)
    text.edges[0, 1]["weight"] = "2"
    return [
        (nx.path_graph(3, create_using=nx.DiGraph), {0: 1}, "undirected simple graph"),
        (nx.MultiGraph([(0, 1), (0, 1)]), {0: 1}, "undirected simple graph"),
        (nx.Graph(), {}, "at least one node"),
        (loop, {0: 1}, "self-loop at node 1"),
        (text, {0: 1}, r"the weight 'weight' of edge \(0, 1\) must be a real number"),
        (nx.path_graph(3), {7: 1.0}, r"pinning names nodes that are not in the graph: \[7\]"),
        (nx.path_graph(3), {0: True}, r"pinning\[0\] must be a real number"),
        (nx.Graph([(0, 1), (2, 3)]), {0: 1}, "must be connected"),
        ([[0, 1], [1, 0]], {0: 1}, "graph must be a networkx Graph"),
    ]


def test_from_networkx_bad_graphs():
    nx = pytest.importorskip("networkx")
    for graph, pinning, fragment in _bad_graphs(nx):
        with pytest.raises(GraphError, match=fragment):
            Network.from_networkx(graph, pinning=pinning)


def test_from_networkx_without_networkx(monkeypatch):
    import sys
    monkeypatch.setitem(sys.modules, "networkx", None)
    with pytest.raises(ImportError, match="pip install networkx"):
        Network.from_networkx(object(), pinning=1.0)
