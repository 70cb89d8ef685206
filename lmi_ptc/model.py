"""Problem model: the graph, the agents and the closed-loop matrices (docs/conventions.md §1–2).

The agents, the graph and the matrices are the paper's [1]_. Stacking is agent-major
throughout: ``eta = [eta_1; ...; eta_N]`` with blocks of length n, so a per-agent diagonal
factor X enters as ``kron(X, I_n)``.

References
----------
.. [1] H. Ye, C. Wen, Y. Song, "Distributed matrix pencil formulations for
   prescribed-time leader-following consensus of MASs with unknown sensor
   sensitivity", equations (model), (growth), (Ag), (Arhok), (33).
"""

from dataclasses import dataclass, field, replace
from functools import cached_property
import numbers

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, reverse_cuthill_mckee

from ._validation import (check_symmetric, dense_memory, finite_array, follower_indices,
                          magnitude, memory_budget, positive_int, positive_real, readonly,
                          real_number, sensitivity_errors)
from .exceptions import GraphError, ModelError, NotHurwitzError
from .tolerances import (BANDED_EIGEN_MAX_BANDWIDTH, DENSE_MEMORY_MAX_BYTES, HURWITZ_ATOL,
                         MAGNITUDE_MAX, NETWORK_DICT_DENSE_MAX, SMALL_NETWORK_MAX,
                         SPARSE_NETWORK_MAX_FOLLOWERS, SYMMETRY_RTOL)

__all__ = [
    "he",
    "chain_of_integrators",
    "Network",
    "ConsensusProblem",
]


def he(X):
    """``He(X) = X + X'`` (docs/conventions.md §2)."""
    return X + X.T


def chain_of_integrators(n):
    """Matrices ``A`` (shift), ``B = e_n`` and ``C = e_1'`` of one agent, (model).

    Parameters
    ----------
    n : int
        Order of the chain, n >= 1.

    Returns
    -------
    A : (n, n) ndarray
    B : (n, 1) ndarray
    C : (1, n) ndarray
    """
    A = np.eye(n, k=1)
    B = np.zeros((n, 1))
    B[-1, 0] = 1.0
    C = np.zeros((1, n))
    C[0, 0] = 1.0
    return A, B, C


#: Dense (N x N) matrices of the up-front rule for a network beyond
#: ``SPARSE_NETWORK_MAX_FOLLOWERS``: adjacency, Laplacian, Lbar, its eigenvectors, workspace.
_NETWORK_MATRICES = 5
#: Dense (nN x nN) matrices of a problem and its design: Ac, A0, D, Ag, A_rho, Pc, P0 and a
#: product of two of them (checked up front on a small network, docs/conventions.md §6).
_DESIGN_MATRICES = 8
#: Dense (N x N) matrices of the eigendecomposition of Lbar: Lbar, LAPACK's copy of it, the
#: eigenvectors and the workspace of the divide-and-conquer solver (two).
_EIGH_MATRICES = 5
#: ... and of the eigenvalues alone: Lbar and LAPACK's copy.
_EIGVALSH_MATRICES = 2
#: Dense (N x N) matrices a complete graph takes to build: the array, its checked and symmetrized
#: copies, and the sparse adjacency and Lbar (about two each: values and column indices).
_COMPLETE_MATRICES = 7
#: Dense (n x n) matrices a problem on a large network builds at once: A, B K, a block
#: A - lambda B K and LAPACK's copy of it.
_AGENT_MATRICES = 4


def _network_memory(N):
    """Beyond ``SPARSE_NETWORK_MAX_FOLLOWERS`` followers, refuse N whose five dense matrices do
    not fit the memory budget (the rule for every network before the sparse route)."""
    if N > SPARSE_NETWORK_MAX_FOLLOWERS:
        dense_memory(_NETWORK_MATRICES, N,
                     f"N = {N} followers (beyond the {SPARSE_NETWORK_MAX_FOLLOWERS} of a sparse "
                     "network, lmi_ptc.tolerances.SPARSE_NETWORK_MAX_FOLLOWERS)",
                     "adjacency, Laplacian, Lbar, its eigenvectors, workspace")


def _fits(count, N):
    """Whether ``count`` dense (N x N) matrices fit the memory budget."""
    return 8.0 * count * float(N) ** 2 <= DENSE_MEMORY_MAX_BYTES


def _canonical(M, name):
    """A scipy sparse matrix as a float CSR array with sorted indices and no stored zeros; its
    entries checked as :func:`finite_array` checks an array (same messages)."""
    M = sp.csr_array(M)
    M.sum_duplicates()
    finite_array(M.data, name)
    M = M.astype(float)
    M.eliminate_zeros()
    M.sort_indices()
    return M


def _readonly_sparse(M):
    """``M`` (CSR) with its arrays read-only: what a network hands out cannot be changed."""
    for a in (M.data, M.indices, M.indptr):
        a.setflags(write=False)
    return M


def _first_entry(M, mask):
    """(row, column) of the first stored entry of CSR ``M`` where ``mask`` (over ``M.data``) holds,
    in row-major order."""
    k = int(np.flatnonzero(mask)[0])
    return int(np.searchsorted(M.indptr, k, side="right") - 1), int(M.indices[k])


def _adjacency_input(adjacency):
    """``adjacency`` as ``(canonical CSR, dense array or None)``: a dense input stays dense too;
    a networkx graph is refused with the constructor that takes it."""
    if type(adjacency).__module__.split(".")[0] == "networkx":
        raise GraphError("adjacency is a networkx graph; build the network with "
                         "Network.from_networkx(graph, pinning=...)")
    if sp.issparse(adjacency):
        if adjacency.ndim != 2 or adjacency.shape[0] != adjacency.shape[1]:
            raise GraphError(f"adjacency must be square; got shape {adjacency.shape}")
        _network_memory(adjacency.shape[0])
        return _canonical(adjacency, "adjacency"), None
    dense = finite_array(adjacency, "adjacency", ndim=2)
    N = dense.shape[0]
    if dense.shape != (N, N):
        raise GraphError(f"adjacency must be square; got shape {dense.shape}")
    return _canonical(sp.csr_array(dense), "adjacency"), dense


def _check_weights(adjacency):
    """The weight checks of :class:`Network` on the CSR adjacency, in this order: zero diagonal,
    weights >= 0 and not too large, symmetric."""
    diagonal = adjacency.diagonal()
    if np.any(diagonal != 0):
        k = int(np.flatnonzero(diagonal)[0])
        raise GraphError(f"adjacency must have a zero diagonal (no self-loops); "
                         f"adjacency[{k}, {k}] = {diagonal[k]:g}")
    if np.any(adjacency.data < 0):
        i, j = _first_entry(adjacency, adjacency.data < 0)
        raise GraphError(f"adjacency weights must be >= 0; "
                         f"adjacency[{i}, {j}] = {adjacency[i, j]:g}")
    magnitude(adjacency.data, "adjacency", GraphError)
    check_symmetric(adjacency, "adjacency (an undirected graph)", GraphError)


def _check_connected(adjacency, N):
    """The follower graph connected, else a GraphError listing the components (1-based)."""
    n_comp, labels = connected_components(adjacency, directed=False)
    if n_comp > 1:
        comps = "; ".join(
            "{" + ", ".join(str(k + 1) for k in np.flatnonzero(labels == c)) + "}"
            for c in range(n_comp))
        raise GraphError(
            f"the follower graph (adjacency) must be connected; it has {n_comp} "
            f"components (followers numbered 1..{N}): {comps}")


def _pinning_input(pinning, N):
    pinning = finite_array(pinning, "pinning")
    if pinning.ndim == 0:
        pinning = np.full(N, float(pinning))
        pinning.setflags(write=False)
    if pinning.shape != (N,):
        raise GraphError(f"pinning must have shape ({N},) to match adjacency; "
                         f"got {pinning.shape}")
    return pinning


def _check_pinning(pinning):
    if np.any(pinning < 0):
        k = int(np.flatnonzero(pinning < 0)[0])
        raise GraphError(f"pinning weights must be >= 0; pinning[{k}] = {pinning[k]:g}")
    magnitude(pinning, "pinning", GraphError)


def _symmetrized(adjacency, dense):
    """``(a + a') / 2`` as canonical CSR, its dense form (a dense input's, else None) and the
    degrees ``a 1``, summed over the sorted rows of the CSR form whatever the input (so that
    equal networks have the same Lbar to the last bit)."""
    if dense is None:
        sym = _canonical(0.5 * (adjacency + adjacency.T), "adjacency")
    else:
        dense = readonly(0.5 * (dense + dense.T))
        sym = _canonical(sp.csr_array(dense), "adjacency")
    return sym, dense, np.asarray(sym.sum(axis=1)).ravel()


def _graph_adjacency(graph, weight):
    """The sparse adjacency of an undirected networkx graph, in the order of ``graph.nodes``
    (networkx's scipy export, after checking the graph and every weight)."""
    import networkx as nx
    if not isinstance(graph, nx.Graph):
        raise GraphError(f"graph must be a networkx Graph; got {type(graph).__name__}")
    if graph.is_directed() or graph.is_multigraph():
        raise GraphError(f"graph must be an undirected simple graph (networkx.Graph); got a "
                         f"{type(graph).__name__}, whose edges lmi_ptc would have to merge")
    nodes = list(graph.nodes)
    if not nodes:
        raise GraphError("graph must have at least one node (follower); it is empty")
    _network_memory(len(nodes))
    for u, _ in nx.selfloop_edges(graph):
        raise GraphError(f"graph has a self-loop at node {u!r}; followers have none")
    if weight is not None:
        _check_graph_weights(graph, weight)
    adjacency = nx.to_scipy_sparse_array(graph, nodelist=nodes, weight=weight, dtype=float,
                                         format="csr")
    return adjacency, nodes


def _check_graph_weights(graph, weight):
    """Every edge weight a finite real number (no bool, text or complex: no coercion)."""
    edges = list(graph.edges(data=weight, default=1.0))
    ok = all(type(w) in (int, float) for _, _, w in edges)
    if ok and np.all(np.isfinite(np.array([w for _, _, w in edges], dtype=float))):
        return
    for u, v, w in edges:   # the slow path, for the message naming the edge
        real_number(w, f"the weight {weight!r} of edge ({u!r}, {v!r})", error=GraphError)


def _graph_pinning(pinning, nodes):
    """Pinning weights in node order from a mapping ``{node: weight}`` (others 0) or a sequence
    or scalar (as for :class:`Network`)."""
    if not isinstance(pinning, dict):
        return pinning
    index = {node: k for k, node in enumerate(nodes)}
    unknown = [node for node in pinning if node not in index]
    if unknown:
        raise GraphError(f"pinning names nodes that are not in the graph: {unknown[:5]!r}")
    p = np.zeros(len(nodes))
    for node, w in pinning.items():
        p[index[node]] = real_number(w, f"pinning[{node!r}]", error=GraphError)
    return p


def _edge_list_adjacency(N, edges):
    """The CSR adjacency of ``N`` followers from ``[[i, j, w], ...]`` (0-based, each pair once)."""
    N = positive_int(N, "N")
    _network_memory(N)
    rows = np.empty((0, 3), dtype=object) if len(edges) == 0 else np.array(edges, dtype=object)
    if rows.ndim != 2 or rows.shape[1] != 3:
        raise GraphError("edges must be a list of [i, j, weight] triples (follower indices from "
                         f"0); got an array of shape {rows.shape}")
    if not all(isinstance(k, numbers.Integral) and not isinstance(k, (bool, np.bool_))
               for k in rows[:, :2].flat):
        raise GraphError("edges: the follower indices i, j of [i, j, weight] must be integers")
    ij = rows[:, :2].astype(np.int64)
    w = finite_array(rows[:, 2].tolist(), "edges: the weights")
    bad = np.flatnonzero((ij < 0).any(axis=1) | (ij >= N).any(axis=1) | (ij[:, 0] == ij[:, 1]))
    if bad.size:
        k = int(bad[0])
        raise GraphError(f"edges[{k}] = {rows[k].tolist()}: the followers i, j must be two "
                         f"different indices in 0..{N - 1}")
    pairs = np.sort(ij, axis=1)
    _, first, counts = np.unique(pairs, axis=0, return_index=True, return_counts=True)
    if np.any(counts > 1):
        k = int(np.setdiff1d(np.arange(len(pairs)), first)[0])
        raise GraphError(f"edges[{k}] = {rows[k].tolist()} repeats an edge between followers "
                         f"{pairs[k, 0]} and {pairs[k, 1]} (indices from 0); list each once")
    coo = sp.coo_array((np.r_[w, w], (np.r_[ij[:, 0], ij[:, 1]], np.r_[ij[:, 1], ij[:, 0]])),
                       shape=(N, N))
    return coo.tocsr()


class Network:
    """Weighted undirected graph of N followers with pinning to the leader.

    ``Lbar = L_G + diag(pinning)`` must be symmetric positive definite: the
    follower graph is connected and at least one follower is pinned (docs/conventions.md §1).

    The network is kept in sparse form (``adjacency_sparse``, ``lbar_sparse``, scipy CSR
    arrays): a path, a ring or a geometric graph of 10^5 followers is stated in a fraction of a
    second, and its dense matrices (``adjacency``, ``laplacian``, ``lbar``, the eigenvectors) are
    built only when asked for, each refused before allocation (ModelError naming its size) when
    it does not fit the memory budget (:data:`~lmi_ptc.tolerances.DENSE_MEMORY_MAX_BYTES`).

    Parameters
    ----------
    adjacency : (N, N) array_like or scipy sparse matrix
        Symmetric non-negative weights ``a[k, j]`` with zero diagonal, dense or sparse (checked
        without densifying). A networkx graph goes through :meth:`from_networkx`. Up to
        :data:`~lmi_ptc.tolerances.SPARSE_NETWORK_MAX_FOLLOWERS` followers.
    pinning : (N,) array_like
        Pinning weights ``p[k] >= 0``; ``p[k] > 0`` when follower k hears the leader.

    Attributes
    ----------
    N : int
        Number of followers.
    adjacency_sparse, lbar_sparse : (N, N) scipy.sparse.csr_array (read-only)
        The adjacency (symmetrized) and ``Lbar``, always available.
    adjacency, pinning : ndarray (read-only)
        ``adjacency`` dense, built on first use (a dense input is kept as given).
    laplacian : (N, N) ndarray
        ``L_G = diag(adjacency @ 1) - adjacency``, dense, built on first use.
    lbar : (N, N) ndarray
        ``L_G + diag(pinning)``, dense, built on first use.
    eigenvalues : (N,) ndarray
        Eigenvalues of Lbar, ascending (all > 0), computed on first use: from the dense
        eigendecomposition when it fits the memory budget (then with ``eigenvectors``), else from
        the banded LAPACK solver when Lbar is banded after reverse Cuthill-McKee reordering
        (paths, rings: :data:`~lmi_ptc.tolerances.BANDED_EIGEN_MAX_BANDWIDTH`), else from the
        dense eigenvalue-only solver when that fits; otherwise a ModelError naming the memory.
    eigenvectors : (N, N) ndarray
        Orthogonal U with ``Lbar = U diag(eigenvalues) U'`` (docs/conventions.md §6), from the
        dense eigendecomposition, refused (ModelError) when it does not fit the memory budget.

    Notes
    -----
    Followers are indexed from 0 in this API (Python indices: ``adjacency[k]``, ``pinned=(0,)``);
    every message, legend and table numbers them 1..N as the paper does, the leader being agent
    0 (docs/conventions.md §1). :func:`lmi_ptc.spectrum.eigenvalue_enclosure` bounds the
    eigenvalues without computing them.
    """

    def __init__(self, adjacency, pinning):
        adjacency, dense = _adjacency_input(adjacency)
        N = adjacency.shape[0]
        if N < 1:
            raise GraphError("adjacency must describe at least one follower; got an empty matrix")
        _network_memory(N)
        pinning = _pinning_input(pinning, N)
        _check_weights(adjacency)
        _check_pinning(pinning)
        _check_connected(adjacency, N)
        if not np.any(pinning > 0):
            raise GraphError("pinning must pin at least one follower to the leader; "
                             "all pinning weights are 0")
        self._N = N
        self._pinning = pinning
        adjacency, self._dense_adjacency, degree = _symmetrized(adjacency, dense)
        self._adjacency_sparse = _readonly_sparse(adjacency)
        lbar = (sp.diags_array(degree + pinning) - adjacency).tocsr()
        lbar.sort_indices()
        self._lbar_sparse = _readonly_sparse(lbar)
        self._degree = degree

    # -- constructors -------------------------------------------------------
    @classmethod
    def from_lbar(cls, lbar):
        """Recover adjacency and pinning from ``Lbar = L_G + diag(p)`` (dense or scipy sparse).

        The off-diagonal entries give ``-a[k, j]`` and the diagonal minus the degree
        ``sum_j a[k, j]`` gives ``p`` (summed as :class:`Network` sums degrees, so that
        ``from_lbar(net.lbar) == net`` whenever no pinning weight exceeds its follower's degree).
        """
        if sp.issparse(lbar):
            if lbar.ndim != 2 or lbar.shape[0] != lbar.shape[1]:
                raise GraphError(f"lbar must be square; got shape {lbar.shape}")
            _network_memory(lbar.shape[0])
            csr = _canonical(lbar, "lbar")
        else:
            lbar = finite_array(lbar, "lbar", ndim=2)
            if lbar.shape[0] != lbar.shape[1]:
                raise GraphError(f"lbar must be square; got shape {lbar.shape}")
            csr = _canonical(sp.csr_array(lbar), "lbar")
        if csr.shape[0] == 0:
            raise GraphError("lbar must describe at least one follower; got an empty matrix")
        magnitude(csr.data, "lbar", GraphError)
        check_symmetric(csr, "lbar (an undirected graph)", GraphError)
        diagonal = csr.diagonal()
        off = _canonical(csr - sp.diags_array(diagonal), "lbar")
        if np.any(off.data > 0):
            i, j = _first_entry(off, off.data > 0)
            raise GraphError(f"lbar off-diagonal entries must be <= 0 (weights >= 0); "
                             f"lbar[{i}, {j}] = {csr[i, j]:g}")
        scale = max(float(np.abs(csr.data).max(initial=0.0)), 1.0)
        degree = np.asarray((-off).sum(axis=1)).ravel()
        return cls(-off, _lbar_pinning(diagonal - degree, scale))

    @classmethod
    def from_dict(cls, data):
        """The network of a :meth:`to_dict` dict, either form.

        Parameters
        ----------
        data : dict
            ``{"adjacency": N x N list, "pinning": ...}`` or ``{"N": int, "edges": [[i, j, w],
            ...], "pinning": ...}`` (follower indices from 0, each edge once, ``i != j``).

        Returns
        -------
        Network

        Raises
        ------
        GraphError
            Other keys, a malformed edge list (naming the edge); then as :class:`Network`.
        """
        keys = sorted(data) if isinstance(data, dict) else None
        if keys == ["adjacency", "pinning"]:
            return cls(data["adjacency"], data["pinning"])
        if keys == ["N", "edges", "pinning"]:
            return cls(_edge_list_adjacency(data["N"], data["edges"]), data["pinning"])
        raise GraphError("a network dict has the keys adjacency and pinning, or N, edges and "
                         f"pinning (Network.to_dict); got {keys if keys is not None else data!r}")

    @classmethod
    def from_networkx(cls, graph, pinning, weight="weight"):
        """The network of an undirected networkx graph (networkx is an optional extra).

        Follower k (0-based, follower k + 1 in messages) is the k-th node of ``graph.nodes``
        (insertion order): ``list(graph.nodes)`` maps followers back to the graph's nodes. The
        adjacency comes from networkx's scipy sparse export (no dense matrix).

        Parameters
        ----------
        graph : networkx.Graph
            Undirected, without parallel edges or self-loops, connected.
        pinning : dict, (N,) array_like or float
            ``{node: weight}`` (nodes left out are not pinned), or the weights in node order,
            or one weight for every node.
        weight : str or None
            The edge attribute holding the weight (an edge without it weighs 1, as in
            networkx); None gives every edge weight 1.

        Returns
        -------
        Network

        Raises
        ------
        GraphError
            A directed graph or multigraph, a self-loop, an empty graph, a weight that is not a
            real number, pinning naming nodes not in the graph; then as :class:`Network`.
        ImportError
            networkx is not installed.

        Examples
        --------
        >>> import networkx as nx                                  # doctest: +SKIP
        >>> net = Network.from_networkx(nx.cycle_graph(5), pinning={0: 1.0})  # doctest: +SKIP
        """
        try:
            import networkx  # noqa: F401  (the graph's package, for the clear error)
        except ImportError:
            raise ImportError("Network.from_networkx needs networkx: pip install networkx "
                              "(or lmi_ptc[networkx])") from None
        adjacency, nodes = _graph_adjacency(graph, weight)
        return cls(adjacency, _graph_pinning(pinning, nodes))

    @staticmethod
    def _pinning_vector(N, pinned, pin_weight):
        pinned = follower_indices(pinned, "pinned", N, error=GraphError)
        p = np.zeros(N)
        p[pinned] = real_number(pin_weight, "pin_weight", error=GraphError)
        return p

    @staticmethod
    def _size_and_weight(N, weight):
        """N (checked, within ``SPARSE_NETWORK_MAX_FOLLOWERS``) and the edge weight."""
        N = positive_int(N, "N")
        _network_memory(N)
        return N, real_number(weight, "weight", error=GraphError)

    @staticmethod
    def _sparse_edges(N, rows, cols, weight):
        """The symmetric CSR adjacency with ``weight`` on the edges ``(rows[e], cols[e])``."""
        w = np.full(len(rows), weight)
        return sp.coo_array((np.r_[w, w], (np.r_[rows, cols], np.r_[cols, rows])),
                            shape=(N, N)).tocsr()

    @classmethod
    def path(cls, N, pinned=(0,), weight=1.0, pin_weight=1.0):
        """Path of followers 1 - 2 - ... - N; the followers of Python indices ``pinned``
        (0-based: ``(0,)`` is follower 1) hear the leader. Sparse (10^5 followers in ~0.1 s)."""
        N, weight = cls._size_and_weight(N, weight)
        k = np.arange(N - 1)
        return cls(cls._sparse_edges(N, k, k + 1, weight),
                   cls._pinning_vector(N, pinned, pin_weight))

    @classmethod
    def ring(cls, N, pinned=(0,), weight=1.0, pin_weight=1.0):
        """Cycle on N followers (a path for N <= 2). Sparse."""
        N, weight = cls._size_and_weight(N, weight)
        k = np.arange(N - 1)
        rows, cols = (np.r_[k, 0], np.r_[k + 1, N - 1]) if N > 2 else (k, k + 1)
        return cls(cls._sparse_edges(N, rows, cols, weight),
                   cls._pinning_vector(N, pinned, pin_weight))

    @classmethod
    def star(cls, N, pinned=(0,), weight=1.0, pin_weight=1.0):
        """Star with follower 1 (index 0) at the centre. Sparse."""
        N, weight = cls._size_and_weight(N, weight)
        leaves = np.arange(1, N)
        return cls(cls._sparse_edges(N, np.zeros(N - 1, dtype=int), leaves, weight),
                   cls._pinning_vector(N, pinned, pin_weight))

    @classmethod
    def complete(cls, N, pinned=(0,), weight=1.0, pin_weight=1.0):
        """Complete graph on N followers (dense by nature: its matrices are checked first)."""
        N, weight = cls._size_and_weight(N, weight)
        dense_memory(_COMPLETE_MATRICES, N, f"N = {N} followers",
                     "the complete graph's adjacency, its copies, sparse adjacency and Lbar")
        adj = weight * (np.ones((N, N)) - np.eye(N))
        return cls(adj, cls._pinning_vector(N, pinned, pin_weight))

    # -- attributes ---------------------------------------------------------
    @property
    def N(self):
        return self._N

    @property
    def pinning(self):
        return self._pinning

    @property
    def adjacency_sparse(self):
        return self._adjacency_sparse

    @property
    def lbar_sparse(self):
        return self._lbar_sparse

    def _dense(self, what):
        """Refuse one more dense (N x N) matrix ``what`` before it is built, if it does not fit."""
        dense_memory(1, self.N, f"N = {self.N} followers", what)

    @cached_property
    def adjacency(self):
        if self._dense_adjacency is not None:
            return self._dense_adjacency
        self._dense("the dense adjacency")
        return readonly(self._adjacency_sparse.toarray())

    @cached_property
    def laplacian(self):
        self._dense("the dense Laplacian L_G")
        return readonly((sp.diags_array(self._degree) - self._adjacency_sparse).toarray())

    @cached_property
    def lbar(self):
        self._dense("the dense Lbar")
        return readonly(self._lbar_sparse.toarray())

    @cached_property
    def _eig(self):
        dense_memory(_EIGH_MATRICES, self.N, f"N = {self.N} followers",
                     "the eigenvectors of Lbar: Lbar, LAPACK's copy, the eigenvectors, the "
                     "workspace")
        lam, U = np.linalg.eigh(self.lbar)
        return readonly(lam), readonly(U)

    def _eigenvalue_route(self):
        """How :attr:`eigenvalues` are (or were) computed: ``"dense"`` (with the eigenvectors),
        ``"banded"`` or ``"dense values"``; a ModelError when none fits the memory budget."""
        if "_eig" in self.__dict__ or _fits(_EIGH_MATRICES, self.N):
            return "dense"
        if self._band is not None:
            return "banded"
        dense_memory(_EIGVALSH_MATRICES, self.N, f"N = {self.N} followers",
                     "the eigenvalues of Lbar (not banded in reverse Cuthill-McKee order: "
                     f"bandwidth above BANDED_EIGEN_MAX_BANDWIDTH = {BANDED_EIGEN_MAX_BANDWIDTH})"
                     ": Lbar and LAPACK's copy")
        return "dense values"

    @cached_property
    def _band(self):
        """Lbar in LAPACK's upper band storage after reverse Cuthill-McKee reordering (same
        eigenvalues), or None when its bandwidth exceeds ``BANDED_EIGEN_MAX_BANDWIDTH``."""
        order = reverse_cuthill_mckee(self._lbar_sparse, symmetric_mode=True)
        P = self._lbar_sparse[order][:, order].tocoo()
        width = int(np.max(P.col - P.row))
        if width > BANDED_EIGEN_MAX_BANDWIDTH:
            return None
        memory_budget(8.0 * self.N * 3 * (width + 1),
                      f"N = {self.N} followers: Lbar in band storage and LAPACK's copies")
        band = np.zeros((width + 1, self.N))
        upper = P.row <= P.col
        band[width + P.row[upper] - P.col[upper], P.col[upper]] = P.data[upper]
        return band

    @cached_property
    def _eigenvalues(self):
        route = self._eigenvalue_route()
        if route == "dense":
            return self._eig[0]
        if route == "banded":
            return readonly(sla.eigvals_banded(self._band, lower=False))
        lbar = self.lbar if "lbar" in self.__dict__ else self._lbar_sparse.toarray()
        return readonly(np.linalg.eigvalsh(lbar))

    def banded_eigenvalues(self):
        """The eigenvalues of Lbar, ascending, by LAPACK's banded solver when Lbar is banded after
        reverse Cuthill-McKee reordering (bandwidth at most ``BANDED_EIGEN_MAX_BANDWIDTH``: paths,
        rings), without any N x N matrix (about a second at 10^4 followers, where the dense route
        takes minutes); None when it is not banded. The eigenvalues already computed are returned
        as they are."""
        if self._has_eigenvalues():
            return self.eigenvalues
        if self._band is None:
            return None
        return readonly(sla.eigvals_banded(self._band, lower=False))

    def _has_eigenvalues(self):
        """Whether the eigenvalues are already computed (then free to use)."""
        return "_eigenvalues" in self.__dict__ or "_eig" in self.__dict__

    @property
    def eigenvalues(self):
        return self._eigenvalues

    @property
    def eigenvectors(self):
        return self._eig[1]

    @cached_property
    def _enclosure(self):
        from .spectrum import eigenvalue_enclosure
        return eigenvalue_enclosure(self)

    @property
    def enclosure(self):
        """A rigorous enclosure ``[lower, upper]`` of the eigenvalues of Lbar from its sparse form
        (:func:`lmi_ptc.spectrum.eigenvalue_enclosure`; computed once)."""
        return self._enclosure

    def permuted(self, order):
        """The same network with followers relabelled: new follower k is old ``order[k]``
        (``order`` a permutation of 0..N-1)."""
        order = follower_indices(order, "order", self.N, permutation=True, error=GraphError)
        if self._dense_adjacency is not None:
            return Network(self._dense_adjacency[np.ix_(order, order)], self._pinning[order])
        return Network(self._adjacency_sparse[order][:, order], self._pinning[order])

    def to_dict(self):
        """``{"adjacency": N x N list, "pinning": list}`` up to
        :data:`~lmi_ptc.tolerances.NETWORK_DICT_DENSE_MAX` followers, else
        ``{"N": N, "edges": [[i, j, weight], ...], "pinning": list}`` (each edge once, ``i < j``,
        indices from 0); :meth:`from_dict` reads either."""
        pinning = self._pinning.tolist()
        if self.N <= NETWORK_DICT_DENSE_MAX:
            return {"adjacency": self.adjacency.tolist(), "pinning": pinning}
        upper = sp.triu(self._adjacency_sparse, k=1).tocoo()
        edges = [list(e) for e in zip(upper.row.tolist(), upper.col.tolist(), upper.data.tolist())]
        return {"N": self.N, "edges": edges, "pinning": pinning}

    def __eq__(self, other):
        if not isinstance(other, Network) or self.N != other.N:
            return False
        a, b = self._adjacency_sparse, other._adjacency_sparse
        return (np.array_equal(self._pinning, other._pinning) and a.nnz == b.nnz
                and np.array_equal(a.indptr, b.indptr) and np.array_equal(a.indices, b.indices)
                and np.array_equal(a.data, b.data))

    def __hash__(self):
        a = self._adjacency_sparse
        return hash((self.N, a.indptr.astype(np.int64).tobytes(),
                     a.indices.astype(np.int64).tobytes(), a.data.tobytes(),
                     (self._pinning + 0.0).tobytes()))   # + 0.0: -0.0 == 0.0 hashes alike

    def __repr__(self):
        return (f"Network(N={self.N}, edges={self._adjacency_sparse.nnz // 2}, "
                f"pinned={np.flatnonzero(self._pinning).tolist()})")


def _lbar_pinning(row_sums, scale):
    """The pinning weights of Lbar's row sums (its diagonal minus the degrees): those within
    ``SYMMETRY_RTOL`` of zero (relative to the largest entry, at least 1) are 0; a negative one
    is an error."""
    pinning = np.where(np.abs(row_sums) <= SYMMETRY_RTOL * scale, 0.0, row_sums)
    if np.any(pinning < 0):
        k = int(np.flatnonzero(pinning < 0)[0])
        raise GraphError(f"lbar row sums are the pinning weights and must be >= 0; "
                         f"row {k} sums to {pinning[k]:g}")
    return pinning


def _as_gain_row(value, n, name):
    arr = finite_array(value, name)
    if arr.size != n or arr.ndim > 2 or (arr.ndim == 2 and arr.shape[0] != 1):
        raise ModelError(f"{name} must be a row of length n = {n} (shape ({n},) or (1, {n})); "
                         f"got shape {arr.shape}")
    row = arr.reshape(1, n).copy()
    row.setflags(write=False)
    return row


@dataclass(frozen=True, eq=False, repr=False)
class ConsensusProblem:
    """Leader-following consensus problem of docs/conventions.md §1–2.

    Parameters
    ----------
    n : int
        Order of each agent's chain of integrators, n >= 1.
    network : Network
        Follower graph with pinning.
    K : array_like, (n,) or (1, n)
        Consensus gain row; ``Ac = kron(I_N, A) - kron(Lbar, B K)`` must be Hurwitz.
    G : array_like, (n,) or (1, n)
        Observer gain row; ``A0 = kron(I_N, A - G' C)`` must be Hurwitz.
    delta_theta : float or (N,) array_like
        Sensor-sensitivity error bounds ``dtheta_k`` in [0, 1) (Assumption 2).
    rho : float, (n,) or (N, n) array_like
        Growth rates ``rho[k, j] >= 0`` of Assumption 1, (growth).
    T : float
        Prescribed time, T > 0.

    Attributes
    ----------
    N : int
    A, B, C : agent matrices (model).
    Ac, A0 : (nN, nN) closed-loop matrices (docs/conventions.md §2).
    D : ``kron(I_N, diag(n, ..., 1))``.
    Ag : ``kron(I_N, G' e_1')``, (Ag).
    A_rho : block diagonal with lower-triangular blocks, (Arhok).
    I_dtheta : ``diag(delta_theta)``.

    Raises
    ------
    ModelError, SensitivityError, NotHurwitzError
        On wrong shapes, NaN/inf, ``delta_theta`` outside [0, 1), negative
        ``rho``, ``T <= 0`` or a non-Hurwitz closed loop (the failing block is named).
        On a small network (:data:`~lmi_ptc.tolerances.SMALL_NETWORK_MAX` followers at most) a
        ModelError also when the eight dense (nN x nN) matrices of a design would not fit the
        memory budget.

    Notes
    -----
    The stacked matrices are dense and built on first use; each is refused before allocation
    (ModelError naming its size) when it does not fit
    :data:`~lmi_ptc.tolerances.DENSE_MEMORY_MAX_BYTES`. :meth:`times_Ac`, :meth:`times_A0` and
    :meth:`times_Ag_columns` use the sparse Lbar and work at any size. On a large network Ac is
    proven Hurwitz from the enclosure of the spectrum of Lbar (:mod:`lmi_ptc.spectrum`), so a
    problem of 10^5 followers is stated in seconds.
    """

    n: int
    network: Network
    K: np.ndarray
    G: np.ndarray
    delta_theta: np.ndarray = field(default=0.0)
    rho: np.ndarray = field(default=0.0)
    T: float = 1.0

    def __post_init__(self):
        n = positive_int(self.n, "n")
        if not isinstance(self.network, Network):
            raise ModelError(f"network must be a lmi_ptc.Network; "
                             f"got {type(self.network).__name__}")
        N = self.network.N
        if N <= SMALL_NETWORK_MAX:   # refused at once, as its designs build all of them
            dense_memory(_DESIGN_MATRICES, n * N, f"N = {N} followers, n = {n}",
                         "Ac, A0, D, Ag, A_rho, a design's Pc and P0, a product")
        else:                        # each stacked matrix is checked when it is built
            dense_memory(_AGENT_MATRICES, n, f"n = {n}",
                         "the agent's A, B K, a block A - lambda B K and LAPACK's copy")
        K = _as_gain_row(self.K, n, "K")
        G = _as_gain_row(self.G, n, "G")
        dth = sensitivity_errors(self.delta_theta, "delta_theta", N)
        rho = finite_array(self.rho, "rho")
        if rho.ndim == 0:
            rho = np.full((N, n), float(rho))
        elif rho.shape == (n,):
            rho = np.tile(rho, (N, 1))
        if rho.shape != (N, n):
            raise ModelError(f"rho must be a scalar, shape ({n},) or ({N}, {n}); got {rho.shape}")
        if np.any(rho < 0):
            k, j = np.argwhere(rho < 0)[0]
            raise ModelError(f"rho (growth rates) must be >= 0; rho[{k}, {j}] = {rho[k, j]:g}")
        T = positive_real(self.T, "T (prescribed time)")
        if not 1.0 / MAGNITUDE_MAX <= T <= MAGNITUDE_MAX:   # b >= T enters every certificate
            raise ModelError(f"T (prescribed time) must lie in [1/MAGNITUDE_MAX, MAGNITUDE_MAX] = "
                             f"[{1.0 / MAGNITUDE_MAX:g}, {MAGNITUDE_MAX:g}]; got {T:g}")
        for arr in (dth, rho):
            arr.setflags(write=False)
        object.__setattr__(self, "n", n)
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "G", G)
        object.__setattr__(self, "delta_theta", dth)
        object.__setattr__(self, "rho", rho)
        object.__setattr__(self, "T", T)
        self._check_hurwitz()

    # -- checks -------------------------------------------------------------
    def _check_hurwitz(self):
        """Ac and A0 Hurwitz (eigenvalues with real part below ``-HURWITZ_ATOL``). Ac through
        the exact eigenvalues of Lbar on a small network (or when they are already computed),
        else through :func:`lmi_ptc.spectrum.eigenvalue_enclosure` inside the exact Hurwitz set
        of :func:`lmi_ptc.spectrum.hurwitz_gains`, the eigenvalues computed only when that
        fails and they fit the memory budget."""
        net = self.network
        if net.N <= SMALL_NETWORK_MAX or net._has_eigenvalues():
            self._check_blocks(net.eigenvalues)
        else:
            self._prove_blocks()
        A, _, C = self.agent_matrices
        abscissa = np.linalg.eigvals(A - self.G.T @ C).real.max()
        if abscissa >= -HURWITZ_ATOL:
            raise NotHurwitzError(
                f"A0 is not Hurwitz: A - G' C has an eigenvalue with real part {abscissa:.3g}; "
                f"choose G = {self.G.ravel().tolist()} differently")

    def _check_blocks(self, eigenvalues):
        """Every block ``A - lambda_i B K`` Hurwitz, the first that is not named."""
        A, B, _ = self.agent_matrices
        for i, lam in enumerate(eigenvalues):
            abscissa = np.linalg.eigvals(A - lam * B @ self.K).real.max()
            if abscissa >= -HURWITZ_ATOL:
                raise NotHurwitzError(
                    f"Ac is not Hurwitz: its block A - lambda_{i + 1} B K with lambda_{i + 1} = "
                    f"{lam:.6g} (eigenvalue {i + 1} of the {self.N} of Lbar, ascending) has an "
                    f"eigenvalue with real part {abscissa:.3g}; choose "
                    f"K = {self.K.ravel().tolist()} differently")

    def _prove_blocks(self):
        """Ac Hurwitz from the enclosure of the spectrum of Lbar (:meth:`_check_hurwitz`)."""
        from .spectrum import hurwitz_gains
        A, B, _ = self.agent_matrices
        box = self.network._enclosure
        gains = hurwitz_gains(A, B, self.K, margin=HURWITZ_ATOL)
        if gains.interval_containing(box.lower, box.upper) is not None:
            return
        where = (f"every eigenvalue of Lbar lies in [{box.lower:.6g}, {box.upper:.6g}] "
                 "(lmi_ptc.spectrum.eigenvalue_enclosure)")
        hurwitz = ("; ".join(f"({lo:.6g}, {hi:.6g})" for lo, hi in gains.intervals)
                   or "no mu >= 0")
        K = self.K.ravel().tolist()
        if not gains.meets(box.lower, box.upper):
            raise NotHurwitzError(f"Ac is not Hurwitz: {where}, and A - mu B K is Hurwitz only "
                                  f"for mu in {hurwitz}; choose K = {K} differently")
        try:
            eigenvalues = self.network.eigenvalues
        except ModelError as exc:
            raise NotHurwitzError(
                f"Ac could not be proven Hurwitz: {where}, an interval not inside one where "
                f"A - mu B K is Hurwitz (mu in {hurwitz}), and the exact eigenvalues cannot be "
                f"computed ({exc})") from None
        self._check_blocks(eigenvalues)

    # -- sizes and agent matrices ----------------------------------------
    @property
    def N(self):
        return self.network.N

    @property
    def nN(self):
        return self.n * self.network.N

    @cached_property
    def agent_matrices(self):
        return chain_of_integrators(self.n)

    @property
    def A(self):
        return self.agent_matrices[0]

    @property
    def B(self):
        return self.agent_matrices[1]

    @property
    def C(self):
        return self.agent_matrices[2]

    @property
    def Dc(self):
        """``diag(n, n-1, ..., 1)``."""
        return np.diag(np.arange(self.n, 0, -1, dtype=float))

    def block_closed_loops(self):
        """The blocks ``A - lambda_i B K`` of Ac in the eigenbasis of Lbar, shape (N, n, n).

        See docs/conventions.md §6. Needs ``network.eigenvalues`` (computed on first use by the
        route :attr:`Network.eigenvalues` describes).
        """
        A, B, _ = self.agent_matrices
        return A[None] - self.network.eigenvalues[:, None, None] * (B @ self.K)[None]

    @property
    def observer_block(self):
        """``A - G' C``, the diagonal block of A0."""
        A, _, C = self.agent_matrices
        return A - self.G.T @ C

    # -- stacked matrices (docs/conventions.md §2) ---------------------------------------
    def _dense(self, name):
        """Refuse the dense (nN x nN) matrix ``name`` before it is built, if it does not fit."""
        dense_memory(1, self.nN, f"N = {self.N} followers, n = {self.n}", name)

    @cached_property
    def Ac(self):
        self._dense("Ac")
        A, B, _ = self.agent_matrices
        Ac = sp.kron(sp.eye_array(self.N), A) - sp.kron(self._lbar_sparse, B @ self.K)
        return Ac.toarray()

    def times_Ac(self, P):
        """``P @ Ac`` without the dense product: ``Ac = kron(I, A) - kron(Lbar, B K)``.

        See docs/conventions.md §2.

        ``A`` is the shift and ``B K = e_n K`` has rank one, so the product costs
        one sparse ``(nN x N) @ Lbar`` product instead of an ``(nN)^3`` one.
        """
        n, N = self.n, self.N
        P = np.asarray(P, dtype=float)
        P3 = P.reshape(P.shape[0], N, n)
        out = np.zeros_like(P3)
        out[:, :, 1:] = P3[:, :, :-1]                       # P kron(I, A): A shifts columns right
        lastcol = self._lbar_sparse.T @ P3[:, :, n - 1].T    # (P kron(Lbar, e_n K))[:, (l, c)]
        out -= lastcol.T[:, :, None] * self.K.ravel()[None, None, :]
        return out.reshape(P.shape)

    def times_A0(self, P):
        """``P @ A0`` without the dense product: ``A0 = kron(I_N, A - G'C)`` is block diagonal,
        so block column k is ``P[:, block k] (A - G'C)`` (an ``(nN)^2 n`` product instead of
        ``(nN)^3``)."""
        P = np.asarray(P, dtype=float)
        return (P.reshape(P.shape[0], self.N, self.n) @ self.observer_block).reshape(P.shape)

    @property
    def _lbar_sparse(self):
        return self.network.lbar_sparse

    @cached_property
    def A0(self):
        self._dense("A0")
        return np.kron(np.eye(self.N), self.observer_block)

    @cached_property
    def D(self):
        self._dense("D")
        return np.kron(np.eye(self.N), self.Dc)

    def times_Ag_columns(self, P):
        """The N nonzero columns of ``P @ Ag``: column k is ``P[:, block k] G'``
        (``Ag = kron(I_N, G' e_1')``, docs/conventions.md §2), without the dense product."""
        P = np.asarray(P, dtype=float)
        return P.reshape(P.shape[0], self.N, self.n) @ self.G.ravel()

    @cached_property
    def Ag(self):
        self._dense("Ag")
        block = np.zeros((self.n, self.n))
        block[:, 0] = self.G.ravel()
        return np.kron(np.eye(self.N), block)

    @cached_property
    def A_rho(self):
        self._dense("A_rho")
        blocks = [np.tril(np.tile(self.rho[k], (self.n, 1))) for k in range(self.N)]
        return sla.block_diag(*blocks)

    @property
    def I_dtheta(self):
        dense_memory(1, self.N, f"N = {self.N} followers", "I_dtheta")
        return np.diag(self.delta_theta)

    # -- convenience --------------------------------------------------------
    def __repr__(self):
        return (f"ConsensusProblem(n={self.n}, N={self.N}, T={self.T:g}, "
                f"max delta_theta={float(self.delta_theta.max()):.6g}, network={self.network!r})")

    def replace(self, **changes):
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    @classmethod
    def from_dict(cls, data):
        """The problem of a :meth:`to_dict` dict (validated as any problem).

        Raises
        ------
        ModelError
            Keys other than :meth:`to_dict`'s, or a value the problem refuses.
        """
        keys = sorted(data) if isinstance(data, dict) else None
        expected = ["G", "K", "T", "delta_theta", "n", "network", "rho"]
        if keys != expected:
            raise ModelError(f"a problem dict has the keys {expected} (ConsensusProblem.to_dict); "
                             f"got {keys if keys is not None else data!r}")
        return cls(**{**data, "network": Network.from_dict(data["network"])})

    def to_dict(self):
        return {
            "n": self.n,
            "network": self.network.to_dict(),
            "K": self.K.ravel().tolist(),
            "G": self.G.ravel().tolist(),
            "delta_theta": self.delta_theta.tolist(),
            "rho": self.rho.tolist(),
            "T": self.T,
        }
