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

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from ._validation import (check_symmetric, dense_memory, finite_array, follower_indices,
                          magnitude, positive_int, positive_real, real_number, sensitivity_errors)
from .exceptions import GraphError, ModelError, NotHurwitzError
from .tolerances import HURWITZ_ATOL, SYMMETRY_RTOL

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


#: Dense (N x N) matrices a Network keeps: adjacency, Laplacian, Lbar, its eigenvectors, and the
#: workspace of the eigendecomposition.
_NETWORK_MATRICES = 5
#: Dense (nN x nN) matrices of a problem and its design: Ac, A0, D, Ag, A_rho, Pc, P0 and a
#: product of two of them.
_DESIGN_MATRICES = 8


def _network_memory(N):
    dense_memory(_NETWORK_MATRICES, N, f"N = {N} followers",
                 "adjacency, Laplacian, Lbar, its eigenvectors, workspace")


def _adjacency_array(adjacency):
    """``adjacency`` as a float array: a scipy sparse matrix made dense once its dense matrices
    are known to fit; a networkx graph refused with the constructor that takes it."""
    if type(adjacency).__module__.split(".")[0] == "networkx":
        raise GraphError("adjacency is a networkx graph; build the network with "
                         "Network.from_networkx(graph, pinning=...)")
    if sp.issparse(adjacency):
        if adjacency.ndim != 2 or adjacency.shape[0] != adjacency.shape[1]:
            raise GraphError(f"adjacency must be square; got shape {adjacency.shape}")
        _network_memory(adjacency.shape[0])
        adjacency = adjacency.toarray()
    return finite_array(adjacency, "adjacency", ndim=2)


def _graph_adjacency(graph, weight):
    """The dense adjacency of an undirected networkx graph, in the order of ``graph.nodes``."""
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
    index = {node: k for k, node in enumerate(nodes)}
    adjacency = np.zeros((len(nodes), len(nodes)))
    edges = (((u, v, 1.0) for u, v in graph.edges) if weight is None
             else graph.edges(data=weight, default=1.0))
    for u, v, w in edges:
        if u == v:
            raise GraphError(f"graph has a self-loop at node {u!r}; followers have none")
        w = real_number(w, f"the weight {weight!r} of edge ({u!r}, {v!r})", error=GraphError)
        adjacency[index[u], index[v]] = adjacency[index[v], index[u]] = w
    return adjacency, nodes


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


class Network:
    """Weighted undirected graph of N followers with pinning to the leader.

    ``Lbar = L_G + diag(pinning)`` must be symmetric positive definite: the
    follower graph is connected and at least one follower is pinned (docs/conventions.md §1).

    Parameters
    ----------
    adjacency : (N, N) array_like or scipy sparse matrix
        Symmetric non-negative weights ``a[k, j]`` with zero diagonal. A sparse matrix is made
        dense (the toolbox's matrices are dense) after checking that the network's dense
        matrices fit the memory budget (:data:`~lmi_ptc.tolerances.DENSE_MEMORY_MAX_BYTES`).
        A networkx graph goes through :meth:`from_networkx`.
    pinning : (N,) array_like
        Pinning weights ``p[k] >= 0``; ``p[k] > 0`` when follower k hears the leader.

    Attributes
    ----------
    N : int
        Number of followers.
    adjacency, pinning : ndarray (read-only)
    laplacian : (N, N) ndarray
        ``L_G = diag(adjacency @ 1) - adjacency``.
    lbar : (N, N) ndarray
        ``L_G + diag(pinning)``.
    eigenvalues : (N,) ndarray
        Eigenvalues of Lbar, ascending (all > 0).
    eigenvectors : (N, N) ndarray
        Orthogonal U with ``Lbar = U diag(eigenvalues) U'`` (docs/conventions.md §6).

    Notes
    -----
    Followers are indexed from 0 in this API (Python indices: ``adjacency[k]``, ``pinned=(0,)``);
    every message, legend and table numbers them 1..N as the paper does, the leader being agent
    0 (docs/conventions.md §1).
    """

    def __init__(self, adjacency, pinning):
        adjacency = _adjacency_array(adjacency)
        N = adjacency.shape[0]
        if adjacency.shape != (N, N):
            raise GraphError(f"adjacency must be square; got shape {adjacency.shape}")
        if N < 1:
            raise GraphError("adjacency must describe at least one follower; got an empty matrix")
        _network_memory(N)
        pinning = finite_array(pinning, "pinning")
        if pinning.ndim == 0:
            pinning = np.full(N, float(pinning))
            pinning.setflags(write=False)
        if pinning.shape != (N,):
            raise GraphError(f"pinning must have shape ({N},) to match adjacency; "
                             f"got {pinning.shape}")
        if np.any(np.diag(adjacency) != 0):
            k = int(np.flatnonzero(np.diag(adjacency))[0])
            raise GraphError(f"adjacency must have a zero diagonal (no self-loops); "
                             f"adjacency[{k}, {k}] = {adjacency[k, k]:g}")
        if np.any(adjacency < 0):
            i, j = np.argwhere(adjacency < 0)[0]
            raise GraphError(f"adjacency weights must be >= 0; "
                             f"adjacency[{i}, {j}] = {adjacency[i, j]:g}")
        magnitude(adjacency, "adjacency", GraphError)
        check_symmetric(adjacency, "adjacency (an undirected graph)", GraphError)
        if np.any(pinning < 0):
            k = int(np.flatnonzero(pinning < 0)[0])
            raise GraphError(f"pinning weights must be >= 0; pinning[{k}] = {pinning[k]:g}")
        magnitude(pinning, "pinning", GraphError)
        n_comp, labels = connected_components(adjacency > 0, directed=False)
        if n_comp > 1:
            comps = "; ".join(
                "{" + ", ".join(str(k + 1) for k in np.flatnonzero(labels == c)) + "}"
                for c in range(n_comp))
            raise GraphError(
                f"the follower graph (adjacency) must be connected; it has {n_comp} "
                f"components (followers numbered 1..{N}): {comps}")
        if not np.any(pinning > 0):
            raise GraphError("pinning must pin at least one follower to the leader; "
                             "all pinning weights are 0")
        self._adjacency = 0.5 * (adjacency + adjacency.T)
        self._adjacency.setflags(write=False)
        self._pinning = pinning

    # -- constructors -------------------------------------------------------
    @classmethod
    def from_lbar(cls, lbar):
        """Recover adjacency and pinning from ``Lbar = L_G + diag(p)``.

        The off-diagonal entries give ``-a[k, j]`` and the row sums give ``p``.
        """
        lbar = finite_array(lbar, "lbar", ndim=2)
        if lbar.shape[0] != lbar.shape[1]:
            raise GraphError(f"lbar must be square; got shape {lbar.shape}")
        if lbar.size == 0:
            raise GraphError("lbar must describe at least one follower; got an empty matrix")
        magnitude(lbar, "lbar", GraphError)
        check_symmetric(lbar, "lbar (an undirected graph)", GraphError)
        adjacency = -(lbar - np.diag(np.diag(lbar)))
        if np.any(adjacency < 0):
            i, j = np.argwhere(adjacency < 0)[0]
            raise GraphError(f"lbar off-diagonal entries must be <= 0 (weights >= 0); "
                             f"lbar[{i}, {j}] = {lbar[i, j]:g}")
        pinning = lbar.sum(axis=1)
        scale = max(np.abs(lbar).max(), 1.0)
        pinning = np.where(np.abs(pinning) <= SYMMETRY_RTOL * scale, 0.0, pinning)
        if np.any(pinning < 0):
            k = int(np.flatnonzero(pinning < 0)[0])
            raise GraphError(f"lbar row sums are the pinning weights and must be >= 0; "
                             f"row {k} sums to {pinning[k]:g}")
        return cls(adjacency, pinning)

    @classmethod
    def from_networkx(cls, graph, pinning, weight="weight"):
        """The network of an undirected networkx graph (networkx is an optional extra).

        Follower k (0-based, follower k + 1 in messages) is the k-th node of ``graph.nodes``
        (insertion order): ``list(graph.nodes)`` maps followers back to the graph's nodes.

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
        """N (checked, and its dense matrices within the memory budget) and the edge weight."""
        N = positive_int(N, "N")
        _network_memory(N)
        return N, real_number(weight, "weight", error=GraphError)

    @classmethod
    def path(cls, N, pinned=(0,), weight=1.0, pin_weight=1.0):
        """Path of followers 1 - 2 - ... - N; the followers of Python indices ``pinned``
        (0-based: ``(0,)`` is follower 1) hear the leader."""
        N, weight = cls._size_and_weight(N, weight)
        adj = weight * (np.eye(N, k=1) + np.eye(N, k=-1))
        return cls(adj, cls._pinning_vector(N, pinned, pin_weight))

    @classmethod
    def ring(cls, N, pinned=(0,), weight=1.0, pin_weight=1.0):
        """Cycle on N followers (a path for N <= 2)."""
        N, weight = cls._size_and_weight(N, weight)
        adj = np.eye(N, k=1) + np.eye(N, k=-1)
        if N > 2:
            adj[0, -1] = adj[-1, 0] = 1.0
        return cls(weight * adj, cls._pinning_vector(N, pinned, pin_weight))

    @classmethod
    def star(cls, N, pinned=(0,), weight=1.0, pin_weight=1.0):
        """Star with follower 1 (index 0) at the centre."""
        N, weight = cls._size_and_weight(N, weight)
        adj = np.zeros((N, N))
        adj[0, 1:] = adj[1:, 0] = weight
        return cls(adj, cls._pinning_vector(N, pinned, pin_weight))

    @classmethod
    def complete(cls, N, pinned=(0,), weight=1.0, pin_weight=1.0):
        """Complete graph on N followers."""
        N, weight = cls._size_and_weight(N, weight)
        adj = weight * (np.ones((N, N)) - np.eye(N))
        return cls(adj, cls._pinning_vector(N, pinned, pin_weight))

    # -- attributes ---------------------------------------------------------
    @property
    def N(self):
        return self._adjacency.shape[0]

    @property
    def adjacency(self):
        return self._adjacency

    @property
    def pinning(self):
        return self._pinning

    @cached_property
    def laplacian(self):
        L = np.diag(self._adjacency.sum(axis=1)) - self._adjacency
        L.setflags(write=False)
        return L

    @cached_property
    def lbar(self):
        Lb = self.laplacian + np.diag(self._pinning)
        Lb.setflags(write=False)
        return Lb

    @cached_property
    def _eig(self):
        lam, U = np.linalg.eigh(self.lbar)
        lam.setflags(write=False)
        U.setflags(write=False)
        return lam, U

    @property
    def eigenvalues(self):
        return self._eig[0]

    @property
    def eigenvectors(self):
        return self._eig[1]

    def permuted(self, order):
        """The same network with followers relabelled: new follower k is old ``order[k]``
        (``order`` a permutation of 0..N-1)."""
        order = follower_indices(order, "order", self.N, permutation=True, error=GraphError)
        return Network(self._adjacency[np.ix_(order, order)], self._pinning[order])

    def to_dict(self):
        return {"adjacency": self._adjacency.tolist(), "pinning": self._pinning.tolist()}

    def __eq__(self, other):
        return (isinstance(other, Network) and self.N == other.N
                and np.array_equal(self._adjacency, other._adjacency)
                and np.array_equal(self._pinning, other._pinning))

    def __hash__(self):
        return hash((self.N, self._adjacency.tobytes(), self._pinning.tobytes()))

    def __repr__(self):
        return (f"Network(N={self.N}, edges={int(np.count_nonzero(self._adjacency) // 2)}, "
                f"pinned={np.flatnonzero(self._pinning).tolist()})")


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
        dense_memory(_DESIGN_MATRICES, n * N, f"N = {N} followers, n = {n}",
                     "Ac, A0, D, Ag, A_rho, a design's Pc and P0, a product")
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
        A, B, C = self.agent_matrices
        for i, lam in enumerate(self.network.eigenvalues):
            abscissa = np.linalg.eigvals(A - lam * B @ self.K).real.max()
            if abscissa >= -HURWITZ_ATOL:
                raise NotHurwitzError(
                    f"Ac is not Hurwitz: its block A - lambda_{i + 1} B K with lambda_{i + 1} = "
                    f"{lam:.6g} (eigenvalue {i + 1} of the {self.N} of Lbar, ascending) has an "
                    f"eigenvalue with real part {abscissa:.3g}; choose "
                    f"K = {self.K.ravel().tolist()} differently")
        abscissa = np.linalg.eigvals(A - self.G.T @ C).real.max()
        if abscissa >= -HURWITZ_ATOL:
            raise NotHurwitzError(
                f"A0 is not Hurwitz: A - G' C has an eigenvalue with real part {abscissa:.3g}; "
                f"choose G = {self.G.ravel().tolist()} differently")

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

        See docs/conventions.md §6.
        """
        A, B, _ = self.agent_matrices
        return A[None] - self.network.eigenvalues[:, None, None] * (B @ self.K)[None]

    @property
    def observer_block(self):
        """``A - G' C``, the diagonal block of A0."""
        A, _, C = self.agent_matrices
        return A - self.G.T @ C

    # -- stacked matrices (docs/conventions.md §2) ---------------------------------------
    @cached_property
    def Ac(self):
        A, B, _ = self.agent_matrices
        return np.kron(np.eye(self.N), A) - np.kron(self.network.lbar, B @ self.K)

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

    @cached_property
    def _lbar_sparse(self):
        return sp.csr_matrix(self.network.lbar)

    @cached_property
    def A0(self):
        return np.kron(np.eye(self.N), self.observer_block)

    @cached_property
    def D(self):
        return np.kron(np.eye(self.N), self.Dc)

    def times_Ag_columns(self, P):
        """The N nonzero columns of ``P @ Ag``: column k is ``P[:, block k] G'``
        (``Ag = kron(I_N, G' e_1')``, docs/conventions.md §2), without the dense product."""
        P = np.asarray(P, dtype=float)
        return P.reshape(P.shape[0], self.N, self.n) @ self.G.ravel()

    @cached_property
    def Ag(self):
        block = np.zeros((self.n, self.n))
        block[:, 0] = self.G.ravel()
        return np.kron(np.eye(self.N), block)

    @cached_property
    def A_rho(self):
        blocks = [np.tril(np.tile(self.rho[k], (self.n, 1))) for k in range(self.N)]
        return sla.block_diag(*blocks)

    @property
    def I_dtheta(self):
        return np.diag(self.delta_theta)

    # -- convenience --------------------------------------------------------
    def __repr__(self):
        return (f"ConsensusProblem(n={self.n}, N={self.N}, T={self.T:g}, "
                f"max delta_theta={float(self.delta_theta.max()):.6g}, network={self.network!r})")

    def replace(self, **changes):
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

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
