"""The real closed loop in original coordinates (internal; its names may change; tests and
benchmarks may use it).

:class:`GainSchedule` is the gain ``r = b alpha`` of (alpha-t) or (alpha0-t) and the
independent variable of the integration (tau of (time-transformation), or t);
:class:`ClosedLoop` the right-hand side and analytic Jacobian of the agents
(model), the observers (observer) and the protocols (u_k_1) and (32), in x and
xhat, in the agent-major or the banded :class:`StateLayout`;
:func:`lyapunov_rates` V of (35) or (12) and its true derivative along the loop.
The paper's transformed error system (30)/(33) is not integrated: the real loop
has two terms it omits (``docs/findings.md``).
"""

import time

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import reverse_cuthill_mckee

from ..exceptions import ModelError
from ..tolerances import DENSE_LAPLACIAN_MAX, GENERATOR_CACHE_MAX
from .compiled import CompiledRHS

__all__ = ["GainSchedule", "StateLayout", "ClosedLoop", "lyapunov_rates"]


class GainSchedule:
    """The gain schedule and the independent variable s of the integration.

    ``axis == "tau"``: s = tau, t = T (1 - e^-s); gain (alpha-t), axis
    (time-transformation). ``axis == "t"``: s = t; saturated gain (alpha0-t).

    Parameters
    ----------
    b, T : float
        Gain factor ``r = b alpha`` and prescribed time.
    t_f, delta : float, optional
        Theorem 4: ``alpha_0 = 1/(t_f + delta - t)`` before t_f, ``1/delta`` after.
    """

    def __init__(self, b, T, t_f=None, delta=None):
        self.b, self.T = float(b), float(T)
        self.practical = t_f is not None
        self.t_f, self.delta = t_f, delta
        self.axis = "t" if self.practical else "tau"

    def t_of(self, s):
        return -self.T * np.expm1(-s) if self.axis == "tau" else s

    def s_of(self, t):
        if self.axis == "t":
            return t
        if np.ndim(t) == 0:
            return np.log(self.T / (self.T - t))
        return -np.log1p(-np.asarray(t) / self.T)

    def at(self, s):
        """(t, alpha, dlog r/dt, dt/ds) at s."""
        if self.axis == "tau":
            alpha = np.exp(s) / self.T
            return -self.T * np.expm1(-s), alpha, alpha, 1.0 / alpha
        t = s
        if t < self.t_f:
            alpha = 1.0 / (self.T - t)
            return t, alpha, alpha, 1.0
        return t, 1.0 / self.delta, 0.0, 1.0

    def t_of_tau(self, tau):
        """The inverse of :meth:`tau_of`: ``t = T (1 - e^-tau)`` before t_f, then
        ``t_f + delta (tau - tau(t_f))``."""
        tau = np.asarray(tau, dtype=float)
        before = -self.T * np.expm1(-tau)
        if not self.practical:
            return before
        tau_f = float(self.tau_of(self.t_f))
        return np.where(tau < tau_f, before, self.t_f + self.delta * (tau - tau_f))

    def tau_of(self, t):
        """``integral_0^t alpha_0``: tau of (time-transformation) before t_f,
        then ``+ (t - t_f)/delta``."""
        t = np.asarray(t, dtype=float)
        if not self.practical:
            return -np.log1p(-t / self.T)
        before = -np.log1p(-np.minimum(t, self.t_f) / self.T)
        return before + np.maximum(t - self.t_f, 0.0) / self.delta


class StateLayout:
    """Views of a closed-loop state vector as (N + 1, n) arrays of x and xhat.

    ``order is None``: z = [x; xhat], agent-major, leader first. Otherwise
    agent ``order[p]`` sits at position p and each agent's x_k, xhat_k are
    together (:meth:`ClosedLoop.banded_ordering`); ``lfull`` is then the
    leader-extended Laplacian in that order.
    """

    def __init__(self, na, n, observer, order, lfull):
        self.na, self.n, self.observer, self.order, self.lfull = na, n, observer, order, lfull
        if order is not None:
            self.inverse = np.empty_like(order)
            self.inverse[order] = np.arange(order.size)

    def views(self, z):
        na, n = self.na, self.n
        if self.order is None:
            X = z[:na * n].reshape(na, n)
            return X, (z[na * n:].reshape(na, n) if self.observer else X)
        V = z.reshape(na, 2 if self.observer else 1, n)
        return V[:, 0], (V[:, 1] if self.observer else V[:, 0])

    def to_agents(self, A):
        """Rows in this layout's agent order -> agents 0..N (leader first)."""
        return A if self.order is None else A[self.inverse]

    def from_agents(self, A):
        return A if self.order is None else A[self.order]


class ClosedLoop:
    """Right-hand side and sparse Jacobian of the real closed loop in (x, xhat).

    The agents (model) with the protocol (u_k_1) (``kind == "state"``), or with
    the observers (observer) and the protocol (32) (``"output_feedback"``,
    ``"practical"``), under the gain of ``gain``.

    Parameters
    ----------
    design : StateFeedbackDesign, OutputFeedbackDesign or PracticalDesign
    plant : IntegratorChain
    model : SensitivityModel
    kind : {"state", "output_feedback", "practical"}
    gain : GainSchedule
    dev : (N + 1,) ndarray or None
        ``|theta_k - 1|`` the adversarial model may use (None otherwise).

    Attributes
    ----------
    size : int
        Number of states, ``(2 if observer else 1) (N + 1) n``.
    jac_rows, jac_cols, jac_indices, jac_indptr : ndarray
        Row and column of each stored Jacobian entry (CSC order), and the CSC index arrays.
    band : tuple or None
        After :meth:`banded_ordering`: ``(lband, uband, band_row, band_col)`` of each entry.
    nfev, njev : int
        Right-hand side and Jacobian evaluations.
    model_time : float
        Wall seconds inside :meth:`rhs_into` and :meth:`jac_data`.
    watch : callable or None
        Called with s by every :meth:`rhs_into` (a run's progress report; None: nothing).
    """

    def __init__(self, design, plant, model, kind, gain, dev):
        pb = design.problem
        self.n, self.N = n, N = pb.n, pb.N
        self.na = N + 1
        self.kind = kind
        self.observer = kind != "state"
        self.plant, self.model, self.gain = plant, model, gain
        self.K = pb.K.ravel().astype(float)
        self.G = pb.G.ravel().astype(float)
        self.pw = np.arange(n, 0, -1, dtype=float)      # Lambda_r = diag(r^pw)
        self.pw_obs = np.arange(1, n + 1, dtype=float)   # r^{n+1} Lambda_r^{-1} = diag(r^pw_obs)
        lbar = np.asarray(pb.network.lbar, dtype=float)
        self.lbar = sp.csr_matrix(lbar)
        self._lbar_dense = lbar if N <= DENSE_LAPLACIAN_MAX else None
        self._mK = -self.K
        self.pinning = np.asarray(pb.network.pinning, dtype=float)
        # u_all = Lfull @ w over agents 0..N: row 0 (the leader, u_0 = 0) is zero, rows 1..N are
        # Lext = [-p | Lbar]
        lfull = np.zeros((N + 1, N + 1))
        lfull[1:, 0] = -self.pinning
        lfull[1:, 1:] = lbar
        self._lfull = lfull if N <= DENSE_LAPLACIAN_MAX else sp.csr_matrix(lfull)
        self._layouts = {}
        self.dev = dev
        self.adversarial = bool(getattr(model, "state_dependent", False)) and self.observer
        if self.adversarial:
            self.lyapunov = design.lyapunov   # the adversary plays against the design's own V
        # the sampled adversary: theta chosen at each restart (hold) and kept until the next
        self.sampled = self.adversarial and getattr(model, "piecewise_constant", False)
        self._held_t, self._held = [], []
        self._generators = {}
        self.size = (2 if self.observer else 1) * self.na * n
        self.nfev = 0
        self.njev = 0
        self.model_time = 0.0
        self.watch = None
        self.band = None
        self._build_template()
        self._compiled = CompiledRHS.for_loop(self)

    # -- pieces ---------------------------------------------------------
    def split(self, z):
        m = self.na * self.n
        X = z[:m].reshape(self.na, self.n)
        Xh = z[m:].reshape(self.na, self.n) if self.observer else X
        return X, Xh

    def _lbar_apply(self, Dh):
        """``Lbar`` applied agent-wise to (M, N, n)."""
        if self._lbar_dense is not None:
            return np.matmul(self._lbar_dense, Dh)
        M = Dh.shape[0]
        out = self.lbar @ Dh.transpose(1, 0, 2).reshape(self.N, M * self.n)
        return out.reshape(self.N, M, self.n).transpose(1, 0, 2)

    def theta_batch(self, t, lam, X, Xh):
        """theta (M, N + 1) at times t (M,), states (M, N + 1, n)."""
        if not self.adversarial:
            return self.model.values_batch(t, self.N)
        if self.sampled:
            return self.held_theta(t)
        return self._adversary(lam, X, Xh)

    def hold(self, s, z):
        """The sampled adversary's theta from s on: chosen at the state z (agent-major) and
        recorded (a segment repeated from s replaces what was recorded from s on)."""
        t, alpha = self.gain.at(s)[:2]
        X, Xh = self.split(z)
        lam = (self.gain.b * alpha) ** self.pw
        theta = self._adversary(lam[None], X[None], Xh[None])[0]
        keep = int(np.searchsorted(self._held_t, t, side="left"))
        self._held_t, self._held = self._held_t[:keep] + [t], self._held[:keep] + [theta]
        return theta

    def held_theta(self, t):
        """The sampled adversary's theta (M, N + 1) at times t: that of the last hold at or
        before each (the first hold's before it)."""
        i = np.searchsorted(self._held_t, np.asarray(t, dtype=float), side="right") - 1
        return np.asarray(self._held)[np.maximum(i, 0)]

    def theta_at(self, t):
        """theta (N + 1,) at time t, for a theta that does not depend on the state between
        restarts (the sampled adversary's as held)."""
        return self.held_theta([t])[0] if self.sampled else self.model.values(t, self.N)

    def _adversary(self, lam, X, Xh):
        """The adversary's theta (M, N + 1): the maximizer of dV/dtau at each state."""
        M = X.shape[0]
        etahat = (Xh[:, 1:] - Xh[:, :1]) * lam[:, None, :]
        eps = (X[:, 1:] - X[:, :1]) * lam[:, None, :] - etahat
        w, q = self.lyapunov.weights((etahat.reshape(M, -1), eps.reshape(M, -1)))
        w, q = w.reshape(M, self.N, self.n), q.reshape(M, self.N, self.n)
        g = np.zeros((M, self.na))
        sc = np.zeros((M, self.na))
        g[:, 1:] = X[:, 1:, 0] * ((w - q) @ self.G)
        sc[:, 1:] = np.abs(X[:, 1:, 0]) * ((np.abs(w) + np.abs(q)) @ np.abs(self.G))
        return self.model.choose(g, sc, self.dev)

    def evaluate(self, t, alpha, X, Xh):
        """dx/dt, dxhat/dt of the closed loop, batched over M samples.

        Parameters: t, alpha (M,); X, Xh (M, N + 1, n). Returns Xd, Xhd (None
        for state feedback), u (M, N) and theta (M, N + 1) (None for state feedback).
        """
        M = X.shape[0]
        r = self.gain.b * alpha
        lam = r[:, None] ** self.pw
        # (u_k_1) / (32): u = -K Lambda_r (Lbar (xhat_f - xhat_0)); state feedback uses x
        S = self._lbar_apply(Xh[:, 1:] - Xh[:, :1])
        u = (S * lam[:, None, :]) @ self._mK
        if self.plant.F is None:
            Xd = np.zeros_like(X)
        elif M == 1:
            Xd = self.plant.nonlinearity(t[0], X[0])[None].copy()
        else:
            Xd = np.stack([self.plant.nonlinearity(t[i], X[i]) for i in range(M)])
        Xd[:, :, :-1] += X[:, :, 1:]
        Xd[:, 1:, -1] += u
        if not self.observer:
            return Xd, None, u, None
        th = self.theta_batch(t, lam, X, Xh)
        ellG = (r[:, None] ** self.pw_obs) * self.G
        Xhd = (th * X[:, :, 0] - Xh[:, :, 0])[:, :, None] * ellG[:, None, :]
        Xhd[:, :, :-1] += Xh[:, :, 1:]
        Xhd[:, 1:, -1] += u
        return Xd, Xhd, u, th

    def rhs(self, s, z):
        """``dz/ds`` for the integrators (z = [x; xhat], agent-major, leader first)."""
        out = np.empty(self.size)
        self.rhs_into(s, z, out)
        return out

    def rhs_into(self, s, z, out, layout="agents"):
        """``dz/ds`` written into ``out``: a single-sample fast path of :meth:`evaluate`.

        ``layout`` says how z is ordered: ``"agents"`` (z = [x; xhat], each
        agent-major, leader first) or ``"banded"`` (the permutation of
        :meth:`banded_ordering`: agents in reverse Cuthill-McKee order, each
        agent's ``x_k, xhat_k`` together). The arithmetic goes state component
        by component over all agents (vectors of length N + 1, not N + 1 rows of
        length n, which numpy runs slowly).
        """
        self.nfev += 1
        if self.watch is not None:
            self.watch(s)
        started = time.perf_counter()
        t, alpha, _, sigma = self.gain.at(s)
        r = self.gain.b * alpha
        if self._compiled is not None and layout == "agents":
            self._compiled(t, r, sigma, z, out)
            self.model_time += time.perf_counter() - started
            return out
        lay = self._layout(layout)
        X, Xh = lay.views(z)
        O, Oh = lay.views(out)
        # (u_k_1) / (32): u_k = -K Lambda_r (sum_j a_kj (xhat_k - xhat_j) + p_k (xhat_k - xhat_0))
        #               = (Lfull @ (Xh @ (-K Lambda_r)))_k,  u_0 = 0
        u = lay.lfull @ (Xh @ (self._mK * r ** self.pw))
        if self.plant.F is None:
            O[:, :-1] = X[:, 1:]
            O[:, -1] = u
        else:
            O[...] = lay.from_agents(self.plant.nonlinearity(t, lay.to_agents(X)))
            O[:, :-1] += X[:, 1:]
            O[:, -1] += u
        if self.observer:
            self._observer_into(t, r, lay, X, Xh, Oh, u)
        if sigma != 1.0:
            out *= sigma
        self.model_time += time.perf_counter() - started
        return out

    def _observer_into(self, t, r, lay, X, Xh, Oh, u):
        """The observers' (observer) dxhat/dt written into ``Oh`` (layout ``lay``)."""
        if self.adversarial and not self.sampled:
            th = self.theta_batch(np.array([t]), (r ** self.pw)[None], lay.to_agents(X)[None],
                                  lay.to_agents(Xh)[None])[0]
        else:
            th = self.theta_at(t)
        th = lay.from_agents(th)
        # (observer): r^{n+1} Lambda_r^{-1} G' (theta_k x_{k,1} - xhat_{k,1})
        innovation = th * X[:, 0] - Xh[:, 0]
        ell = (r ** self.pw_obs) * self.G
        for j in range(self.n - 1):
            np.multiply(innovation, ell[j], out=Oh[:, j])
            Oh[:, j] += Xh[:, j + 1]
        np.multiply(innovation, ell[-1], out=Oh[:, -1])
        Oh[:, -1] += u

    def _layout(self, name):
        lay = self._layouts.get(name)
        if lay is None:
            if name == "agents":
                lay = StateLayout(self.na, self.n, self.observer, None, self._lfull)
            elif name == "banded":
                if not hasattr(self, "_perm"):
                    self.banded_ordering()
                order = self._perm[:: (2 if self.observer else 1) * self.n] // self.n
                L = self._lfull[order][:, order]
                lay = StateLayout(self.na, self.n, self.observer, order, L)
            else:
                raise ValueError(f"unknown layout {name!r}")
            self._layouts[name] = lay
        return lay

    # -- Jacobian -------------------------------------------------------
    def _build_template(self):
        """The fixed sparsity pattern of the Jacobian and where each block's values go."""
        n, na, N = self.n, self.na, self.N
        off = na * n
        rows, cols, self._slices = [], [], {}

        def add(name, r, c):
            start = sum(len(x) for x in rows)
            rows.append(np.asarray(r, dtype=np.int64).ravel())
            cols.append(np.asarray(c, dtype=np.int64).ravel())
            self._slices[name] = slice(start, start + rows[-1].size)

        a = np.arange(na)
        if n > 1:
            m = np.arange(n - 1)
            base = (a[:, None] * n + m[None, :]).ravel()
            add("shift_x", base, base + 1)
            if self.observer:
                add("shift_xh", off + base, off + base + 1)
        pat = np.argwhere(self.plant.jacobian_pattern)
        self._fpat = pat
        if pat.size:
            add("dF", a[:, None] * n + pat[None, :, 0], a[:, None] * n + pat[None, :, 1])
        # u_i = -sum_j Lext[i, j] K Lambda_r xhat_j, Lext = [-p | Lbar] (N x (N+1))
        L = sp.coo_matrix(self.lbar)
        li = np.concatenate([L.row, np.arange(N)])
        lj = np.concatenate([L.col + 1, np.zeros(N, dtype=np.int64)])
        lv = np.concatenate([L.data, -self.pinning])
        keep = lv != 0
        li, lj, self._lv = li[keep], lj[keep], lv[keep]
        src = off if self.observer else 0
        m2 = np.arange(n)
        ucols = src + lj[:, None] * n + m2[None, :]
        urow = (li[:, None] + 1) * n + (n - 1) + 0 * m2[None, :]
        add("u_x", urow, ucols)
        if self.observer:
            add("u_xh", off + urow, ucols)
            obs_rows = off + (a[:, None] * n + m2[None, :])
            add("obs_x", obs_rows, np.repeat(a * n, n).reshape(na, n))
            add("obs_xh", obs_rows, off + np.repeat(a * n, n).reshape(na, n))
        self._compress(np.concatenate(rows), np.concatenate(cols))

    def _compress(self, rows, cols):
        """Sum duplicate (row, col) entries into the CSC pattern ``jac_indices``, ``jac_indptr``."""
        nrows = self.size
        key = cols * nrows + rows
        uniq, inv = np.unique(key, return_inverse=True)
        self._inv, self._nuniq = inv, uniq.size
        self.jac_indices = (uniq % nrows).astype(np.int32)
        self.jac_cols = (uniq // nrows).astype(np.int64)
        self.jac_rows = self.jac_indices.astype(np.int64)
        counts = np.bincount(uniq // nrows, minlength=nrows)
        self.jac_indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        self._nvals = rows.size

    def sparsity_pattern(self):
        """The Jacobian's nonzero pattern, a CSC matrix of ones."""
        return sp.csc_matrix((np.ones(self.jac_indices.size), self.jac_indices, self.jac_indptr),
                             shape=(self.size, self.size))

    def jac(self, s, z):
        """Analytic Jacobian of ``rhs`` (theta frozen for the adversarial model), CSC."""
        return sp.csc_matrix((self.jac_data(s, z), self.jac_indices, self.jac_indptr),
                             shape=(self.size, self.size))

    def jac_data(self, s, z):
        """Values of the Jacobian's nonzeros (in CSC order of the fixed pattern)."""
        self.njev += 1
        started = time.perf_counter()
        t, alpha, _, sigma = self.gain.at(s)
        r = self.gain.b * alpha
        X, Xh = self.split(z)
        th = None
        if self.observer and self._compiled is not None and self._compiled.adversarial:
            th = self._compiled.adversary_theta(r, z)
        elif self.observer:
            th = self.theta_batch(np.array([t]), (r ** self.pw)[None], X[None], Xh[None])[0]
        values = self._jacobian_values(t, r, X, th) * sigma
        self.model_time += time.perf_counter() - started
        return values

    def _jacobian_values(self, t, r, X, th):
        """``d(dz/dt)/dz`` at gain r and sensitivities th (agents 0..N), in CSC order."""
        lam = r ** self.pw
        v = np.empty(self._nvals)
        sl = self._slices
        if "shift_x" in sl:
            v[sl["shift_x"]] = 1.0
            if self.observer:
                v[sl["shift_xh"]] = 1.0
        if "dF" in sl:
            Jf = self.plant.nonlinearity_jacobian(t, X)
            v[sl["dF"]] = Jf[:, self._fpat[:, 0], self._fpat[:, 1]].ravel()
        uv = (-self._lv[:, None] * (self.K * lam)[None, :]).ravel()
        v[sl["u_x"]] = uv
        if self.observer:
            v[sl["u_xh"]] = uv
            ellG = (r ** self.pw_obs) * self.G
            v[sl["obs_x"]] = (th[:, None] * ellG[None, :]).ravel()
            v[sl["obs_xh"]] = np.tile(-ellG, self.na)
        return np.bincount(self._inv, weights=v, minlength=self._nuniq)

    def state_powers(self):
        """The power of r in each state's scaling ``zeta = r^p z`` (``Lambda_r`` of (29) on every
        agent's x and xhat), (size,)."""
        return np.tile(self.pw, (2 if self.observer else 1) * self.na)

    def generator(self, theta, growing, dense=False):
        """The loop's matrix in the scaled states ``zeta = r^p z`` (:meth:`state_powers`) and tau.

        Without F and with theta frozen the loop is linear, and in ``zeta`` and tau (the integral
        of alpha) it is time-invariant: ``d zeta/d tau = (b J_1 + D) zeta``, ``J_1`` the Jacobian
        ``d(dz/dt)/dz`` at ``r = 1`` (every entry of the Jacobian at gain r is ``r^k`` times its
        value at 1, and ``Lambda_r`` carries the ``r^k`` away) and ``D = diag(p)`` while the gain
        grows (``d log r / d tau = 1``), 0 where it is saturated (Theorem 4 after t_f).

        Parameters
        ----------
        theta : (N + 1,) ndarray
            Sensitivities of agents 0..N (unused for state feedback).
        growing : bool
        dense : bool
            A dense ndarray instead.

        Returns
        -------
        scipy.sparse.csc_matrix or ndarray
            Kept for the next call with the same arguments (the sampled adversary returns to a
            few sign patterns); not to be modified.
        """
        if self.plant.F is not None:
            raise ModelError("the loop is linear only without the plant's F")
        th = np.asarray(theta, dtype=float) if self.observer else None
        key = (None if th is None else th.tobytes(), bool(growing), bool(dense))
        if key not in self._generators:
            if len(self._generators) >= GENERATOR_CACHE_MAX:
                self._generators.clear()
            values = self._jacobian_values(0.0, 1.0, None, th) * self.gain.b
            J = sp.csc_matrix((values, self.jac_indices, self.jac_indptr),
                              shape=(self.size, self.size))
            Z = (J + sp.diags(self.state_powers())).tocsc() if growing else J
            self._generators[key] = Z.toarray() if dense else Z
        return self._generators[key]

    def jac_dense(self, s, z):
        out = np.zeros((self.size, self.size))
        out[self.jac_rows, self.jac_cols] = self.jac_data(s, z)
        return out

    # -- banded form for LSODA and CVODE --------------------------------
    def banded_ordering(self):
        """Agent ordering by reverse Cuthill-McKee on the graph with the leader, states of an
        agent (x_k then xhat_k) kept together; returns (perm, lband, uband)."""
        na, n = self.na, self.n
        adj = np.zeros((na, na), dtype=bool)
        adj[1:, 1:] = self.lbar.toarray() != 0
        adj[0, 1:] = adj[1:, 0] = self.pinning > 0
        order = reverse_cuthill_mckee(sp.csr_matrix(adj), symmetric_mode=True)
        blocks = [order[:, None] * n + np.arange(n)[None, :]]
        if self.observer:
            blocks.append(na * n + order[:, None] * n + np.arange(n)[None, :])
        perm = np.concatenate(blocks, axis=1).ravel()
        pos = np.empty_like(perm)
        pos[perm] = np.arange(perm.size)
        prow, pcol = pos[self.jac_rows], pos[self.jac_cols]
        lband, uband = int(max((prow - pcol).max(), 0)), int(max((pcol - prow).max(), 0))
        self._perm = perm
        self.band = (lband, uband, uband + prow - pcol, pcol)
        return perm, lband, uband

    def rhs_permuted(self, s, zp):
        out = np.empty(self.size)
        self.rhs_into(s, zp, out, layout="banded")
        return out

    def jac_data_banded(self, s, zp):
        """:meth:`jac_data` at a state in the banded layout."""
        z = np.empty_like(zp)
        z[self._perm] = zp
        return self.jac_data(s, z)

    def jac_banded(self, s, zp):
        lband, uband, brow, bcol = self.band
        out = np.zeros((lband + uband + 1, self.size))
        out[brow, bcol] = self.jac_data_banded(s, zp)
        return out


def lyapunov_rates(design, observer, alpha, dlog, X, Xd, Xh, Xhd):
    """V (35) / (12), dV/dtau and the magnitude of its terms, batched over samples.

    ``etahat = Lambda_r (xhat_k - xhat_0)``, ``eps = Lambda_r (x_k - x_0) - etahat``
    (29); ``d Lambda_r/dt = (dlog r/dt) D_c Lambda_r``, so
    ``d etahat/dt = (dlog r/dt) D_c etahat + Lambda_r (dxhat_k/dt - dxhat_0/dt)``.
    For state feedback V is ``V_c = eta' Pc eta`` (12), ``eta = Lambda_r (x_k - x_0)``.
    The derivatives are those of the real loop, not of the paper's (30)/(33), which omit two
    of its terms (``docs/findings.md``).

    Parameters
    ----------
    design : the run's design (its b and its V, ``design.lyapunov``)
    observer : bool
    alpha, dlog : (M,) ndarray
        ``alpha`` and ``dlog r/dt`` at the samples.
    X, Xd, Xh, Xhd : (M, N + 1, n) ndarray
        States and their time derivatives (Xh, Xhd unused without an observer).

    Returns
    -------
    V, dV_dtau, scale : (M,) ndarray
    """
    M, na, n = X.shape
    b = float(design.b)
    pw = np.arange(n, 0, -1, dtype=float)
    lam = ((b * alpha)[:, None] ** pw)[:, None, :]
    dl = (dlog[:, None] * pw)[:, None, :]
    eta = (X[:, 1:] - X[:, :1]) * lam
    eta_dot = dl * eta + (Xd[:, 1:] - Xd[:, :1]) * lam
    if observer:
        eh = (Xh[:, 1:] - Xh[:, :1]) * lam
        eh_dot = dl * eh + (Xhd[:, 1:] - Xhd[:, :1]) * lam
        parts = (eh.reshape(M, -1), (eta - eh).reshape(M, -1))
        rates = (eh_dot.reshape(M, -1), (eta_dot - eh_dot).reshape(M, -1))
    else:
        parts, rates = (eta.reshape(M, -1),), (eta_dot.reshape(M, -1),)
    weights = design.lyapunov.weights(parts)
    V = sum(np.einsum("ij,ij->i", x, w) for x, w in zip(parts, weights))
    terms = [2 * w * xd for w, xd in zip(weights, rates)]
    dV = sum(t.sum(axis=1) for t in terms) / alpha
    scale = sum(np.abs(t).sum(axis=1) for t in terms) / alpha
    return V, dV, scale
