"""Exact propagation of the linear real loop under piecewise-constant theta (internal; its names
may change; tests and benchmarks may use it): ``simulate(method="expm")``.

Without the plant's F and with theta constant between restarts, the real loop in the scaled
states ``zeta = r^p z`` (``Lambda_r`` of (29) on every agent's x and xhat) and in tau (the
integral of alpha: (time-transformation), or that of alpha_0 for (alpha0-t)) is linear and
time-invariant, ``d zeta/d tau = Z zeta`` with ``Z = b J_1 + D`` while the gain grows and
``b J_1`` where it is saturated (``docs/conventions.md`` §8;
:meth:`~lmi_ptc.simulation.closed_loop.ClosedLoop.generator` builds Z from the Jacobian the
integrators use). Between two samples the state is then ``expm(Z h) zeta``, exactly:

* ``"dense"``: up to :data:`~lmi_ptc.tolerances.EXACT_DENSE_MAX` states, ``scipy.linalg.expm``
  of the whole loop per sample interval (any theta, any initial state);
* ``"sparse"``: above it, with thetas that differ between followers (a random piecewise-constant
  theta, a corner of the box, the sampled adversary), the action ``expm(Z h) zeta`` of the
  sparse generator's exponential per interval (a truncated Taylor series with scaling, Al-Mohy
  and Higham 2011, to :data:`~lmi_ptc.tolerances.EXACT_TAYLOR_TOL`);
* ``"eigenbasis"``: above it, with one theta for every follower and the leader at the origin,
  the followers' errors ``zeta_k - zeta_0`` obey ``kron(I, A_theta) + kron(Lbar, C)`` (checked
  on Z to :data:`~lmi_ptc.tolerances.EXACT_SPLIT_RTOL`), which the eigenvectors of Lbar split
  into one small block ``A_theta + mu C`` per eigenvalue; each block is propagated through its own
  eigenvectors (``scipy.linalg.expm`` per interval for a block whose eigenvectors are worse
  conditioned than :data:`~lmi_ptc.tolerances.EXACT_EIGVEC_COND_MAX`), the leader's observer
  by its own exponential.

The map back is ``z = r^-p zeta`` at each sample; the run's stop before T is that of the
integrators. The step count reported is the number of sample intervals.
"""

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp

from ..exceptions import ModelError
from ..tolerances import (EXACT_DENSE_MAX, EXACT_EIGVEC_COND_MAX, EXACT_SPLIT_RTOL,
                          EXACT_TAYLOR_TOL, TINY)
from .integrators import Segment, diverged_rows
from .sensitivity import ConstantSensitivity

__all__ = ["check_exact", "exact_segment", "exact_form"]


def _uniform_followers(loop):
    """Whether every follower has one constant theta (state feedback does not use theta)."""
    if not loop.observer:
        return True
    if not isinstance(loop.model, ConstantSensitivity):
        return False
    th = loop.model.values(0.0, loop.N)[1:]
    return bool(np.all(th == th[0]))


def exact_form(loop):
    """``"dense"``, ``"eigenbasis"`` or ``"sparse"``: how :func:`exact_segment` propagates this
    loop."""
    if loop.size <= EXACT_DENSE_MAX:
        return "dense"
    return "eigenbasis" if _uniform_followers(loop) else "sparse"


def check_exact(loop):
    """Raise ModelError when ``method="expm"`` cannot propagate this loop exactly."""
    why = None
    if loop.plant.F is not None:
        why = "the plant has a nonlinearity F (the loop is linear only without it)"
    elif loop.observer and not getattr(loop.model, "piecewise_constant", False):
        why = (f"theta ({loop.model.describe()}) is not piecewise constant (ConstantSensitivity, "
               "PiecewiseConstantSensitivity and SampledAdversarialSensitivity are; the "
               "continuous adversary changes with the state)")
    if why is not None:
        raise ModelError(f"method='expm' propagates the linear loop exactly, but {why}; "
                         "use method='auto'")


def exact_segment(plan, s0, s1, y0, samples, control, max_steps):
    """The ``"expm"`` segment: the states at ``samples`` (in (s0, s1]) from ``y0`` at s0, exact.

    The signature is that of the integrators' compiled paths (control and max_steps unused).
    """
    loop = plan.loop
    gain = loop.gain
    pts = np.concatenate([[s0], samples])
    tau = pts if gain.axis == "tau" else gain.tau_of(pts)
    r = gain.b * np.array([gain.at(s)[1] for s in pts])
    mids = 0.5 * (pts[:-1] + pts[1:])
    growing = np.array([gain.at(s)[2] > 0 for s in mids])
    theta = loop.theta_at(gain.t_of(0.5 * (s0 + s1))) if loop.observer else None
    powers = loop.state_powers()
    zeta0 = y0 * r[0] ** powers
    form = exact_form(loop)
    if form == "eigenbasis":
        zeta = _Eigenbasis(loop, theta).run(zeta0, tau, growing)
    else:
        zeta = _PROPAGATE[form](loop, theta, zeta0, np.diff(tau), growing)
    y = zeta / r[1:, None] ** powers
    bad = diverged_rows(y)
    if bad.any():
        j = int(np.argmax(bad))
        return Segment(samples[:j], y[:j], "diverged", float(pts[j]), "", j, 0), ""
    return Segment(samples, y, "finished", float(s1), "", samples.size, 0), ""


def _dense(loop, theta, zeta, steps, growing):
    """``expm(Z h) zeta`` interval by interval, the whole loop dense."""
    Z = {g: loop.generator(theta, g, dense=True) for g in set(growing.tolist())}
    return _intervals(lambda g, h, z: la.expm(Z[g] * h) @ z, zeta, steps, growing)


def _sparse(loop, theta, zeta, steps, growing):
    """``expm(Z h) zeta`` interval by interval, Z sparse: the action of the exponential, never
    the exponential (:class:`_TaylorAction`)."""
    Z = {g: _TaylorAction(loop.generator(theta, g)) for g in set(growing.tolist())}
    return _intervals(lambda g, h, z: Z[g](z, h), zeta, steps, growing)


#: ``theta_m`` of the truncated Taylor series for a backward error of at most 2^-53: degree m
#: -> the largest ``||t A||_1 / s`` for it (Higham, *Functions of Matrices*, 2008, Table A.3,
#: and Al-Mohy and Higham 2011, Table 3.1; the values scipy's ``expm_multiply`` uses).
_TAYLOR_THETA = {1: 2.29e-16, 2: 2.58e-8, 3: 1.39e-5, 4: 3.40e-4, 5: 2.40e-3, 6: 9.07e-3,
                 7: 2.38e-2, 8: 5.00e-2, 9: 8.96e-2, 10: 1.44e-1, 11: 2.14e-1, 12: 3.00e-1,
                 13: 4.00e-1, 14: 5.14e-1, 15: 6.41e-1, 16: 7.81e-1, 17: 9.31e-1, 18: 1.09,
                 19: 1.26, 20: 1.44, 21: 1.62, 22: 1.82, 23: 2.01, 24: 2.22, 25: 2.43, 26: 2.64,
                 27: 2.86, 28: 3.08, 29: 3.31, 30: 3.54, 35: 4.7, 40: 6.0, 45: 7.2, 50: 8.5,
                 55: 9.9}
_DEGREES = np.array(list(_TAYLOR_THETA), dtype=float)
_THETAS = np.array(list(_TAYLOR_THETA.values()))


class _TaylorAction:
    """``expm(t A) v`` by the truncated Taylor series with scaling (Al-Mohy and Higham 2011,
    Algorithm 3.2), A shifted by ``mu = trace(A) / size``; the degree m and the number of steps
    s minimize ``m s`` subject to ``||t (A - mu I)||_1 / s <= theta_m``. Exact 1-norms only:
    ``scipy.sparse.linalg.expm_multiply`` estimates norms of powers of A per call, which costs
    more than the product itself on the sampled adversary's thousands of short intervals."""

    def __init__(self, A):
        size = A.shape[0]
        self.mu = float(A.diagonal().sum()) / size
        self.A = (A - self.mu * sp.identity(size, format="csc")).tocsr()
        self.norm1 = float(abs(self.A).sum(axis=0).max()) if self.A.nnz else 0.0

    def __call__(self, v, t):
        scaled = self.norm1 * t
        if scaled == 0.0:
            return v * np.exp(self.mu * t)
        steps = np.maximum(np.ceil(scaled / _THETAS), 1.0)
        best = int(np.argmin(_DEGREES * steps))
        m, s = int(_DEGREES[best]), int(steps[best])
        eta = np.exp(self.mu * t / s)
        F = v
        for _ in range(s):
            B, c1 = F, np.abs(F).max()
            for j in range(m):
                B = (self.A @ B) * (t / (s * (j + 1)))
                c2 = np.abs(B).max()
                F = F + B
                if c1 + c2 <= EXACT_TAYLOR_TOL * np.abs(F).max():
                    break
                c1 = c2
            F = eta * F
        return F


def _intervals(step, zeta, steps, growing):
    """The states after each interval, ``step(growing, h, zeta)`` from one to the next."""
    out = np.empty((steps.size, zeta.size))
    for j, (h, g) in enumerate(zip(steps, growing)):
        zeta = step(bool(g), h, zeta)
        out[j] = zeta
    return out


_PROPAGATE = {"dense": _dense, "sparse": _sparse}


class _Eigenbasis:
    """The followers' errors split by the eigenvectors of Lbar, the leader's observer alone.

    In the agent-major scaled state, agent a's states are ``index(a)`` (x then xhat). The
    followers' error ``e_k = zeta_k - zeta_0`` obeys ``kron(I, A_theta) + kron(Lbar, C)`` when every
    follower has one theta and the leader's x is zero (it stays zero: u_0 = 0, F = 0).
    """

    def __init__(self, loop, theta):
        self.loop, self.theta = loop, theta
        self.parts = 2 if loop.observer else 1
        self.m = self.parts * loop.n
        self.lbar = np.asarray(loop.lbar.toarray())
        self.mu, self.U = np.linalg.eigh(self.lbar)
        self.leader_states = self.index(0)
        self.follower_states = np.concatenate([self.index(a) for a in range(1, loop.na)])

    def index(self, a):
        """The scaled state's entries of agent a (0: the leader), x then xhat."""
        n, na = self.loop.n, self.loop.na
        return np.concatenate([p * na * n + a * n + np.arange(n) for p in range(self.parts)])

    def _coupling(self, block):
        """C, the block of ``kron(Lbar, C)``, from an edge; 0 for a single follower (a connected
        follower graph of two or more has an edge)."""
        lbar = self.lbar
        off = np.argwhere((lbar != 0) & ~np.eye(lbar.shape[0], dtype=bool))
        if not off.size:
            return np.zeros((self.m, self.m))
        k, j = off[0]
        return block(k + 1, j + 1) / lbar[k, j]

    def blocks(self, Z):
        """The blocks ``A_theta + mu_i C`` (N, m, m) of the followers' errors, the leader's (m, m),
        and the relative residual of the split on Z (max norms, over the followers' rows)."""
        Z = Z.tocsr()

        def block(a, c):
            return Z[self.index(a)][:, self.index(c)].toarray()

        C = self._coupling(block)
        own = block(1, 1) - self.lbar[0, 0] * C       # A_theta

        Zff = Z[self.follower_states][:, self.follower_states]
        split = sp.kron(sp.identity(self.loop.N), own) + sp.kron(sp.csr_matrix(self.lbar), C)
        diff = abs(Zff - split)
        residual = float(diff.max() / max(abs(Zff).max(), TINY)) if diff.nnz else 0.0
        return own[None] + self.mu[:, None, None] * C[None], block(0, 0), residual

    def run(self, zeta0, tau, growing):
        """The scaled states at ``tau[1:]`` from ``zeta0`` at ``tau[0]`` (``growing``: per
        interval)."""
        loop, lead_idx = self.loop, self.leader_states
        if np.any(zeta0[lead_idx[:loop.n]] != 0):
            raise ModelError(f"method='expm' above {EXACT_DENSE_MAX} states needs the leader's "
                             "state x_0 at the origin (its forcing of the followers' errors does "
                             "not split in the eigenbasis)")
        e = zeta0[self.follower_states].reshape(loop.N, self.m) - zeta0[lead_idx][None]
        w, lead = self.U.T @ e, zeta0[lead_idx]
        M = tau.size - 1
        out_w, out_lead = np.empty((M, loop.N, self.m)), np.empty((M, self.m))
        phases = {}
        for a, b in _runs(growing):
            g = bool(growing[a])
            if g not in phases:
                phases[g] = self._phase(g)
            dt = tau[a + 1:b + 1] - tau[a]
            out_w[a:b], out_lead[a:b] = phases[g].modes(w, dt), phases[g].leader(lead, dt)
            w, lead = out_w[b - 1], out_lead[b - 1]
        # back from the modes: one (N, N) @ (N, M m) product
        e = (self.U @ out_w.transpose(1, 0, 2).reshape(loop.N, -1))
        e = e.reshape(loop.N, M, self.m).transpose(1, 0, 2)
        zeta = np.empty((M, loop.size))
        zeta[:, self.follower_states] = (e + out_lead[:, None, :]).reshape(M, -1)
        zeta[:, lead_idx] = out_lead
        return zeta

    def _phase(self, growing):
        modes, lead, residual = self.blocks(self.loop.generator(self.theta, growing))
        if residual > EXACT_SPLIT_RTOL:
            raise ModelError(f"the loop's generator does not split in the Laplacian eigenbasis "
                             f"(relative residual {residual:.3g} > EXACT_SPLIT_RTOL)")
        return _BlockPropagator(modes, lead)


def _runs(flags):
    """``(a, b)`` of each maximal run of equal entries of ``flags``."""
    cuts = np.flatnonzero(np.diff(flags.astype(np.int8))) + 1
    edges = np.concatenate([[0], cuts, [flags.size]])
    return list(zip(edges[:-1].tolist(), edges[1:].tolist()))


class _BlockPropagator:
    """``expm(B_i t) w_i`` for a stack of small blocks B_i: through their eigenvectors where
    well conditioned, a matrix exponential per time elsewhere; and the leader's own block."""

    def __init__(self, blocks, leader):
        self.blocks, self.leader_block = blocks, leader
        lam, V = np.linalg.eig(blocks)
        cond = np.linalg.cond(V)
        self.good = np.isfinite(cond) & (cond <= EXACT_EIGVEC_COND_MAX)
        self.lam, self.V = lam, V
        self.Vinv = np.zeros_like(V)
        if self.good.any():
            self.Vinv[self.good] = np.linalg.inv(V[self.good])

    def modes(self, w, dt):
        """(len(dt), N, m): the modes at times dt after w."""
        out = np.empty((dt.size,) + w.shape)
        g = self.good
        if g.any():
            c = np.einsum("kij,kj->ki", self.Vinv[g], w[g])
            with np.errstate(over="ignore", under="ignore", invalid="ignore"):
                grow = np.exp(self.lam[g][None] * dt[:, None, None])
            # (k, m, m) @ (k, m, s): one small product per block over every time
            modal = (grow * c[None]).transpose(1, 2, 0)
            out[:, g] = np.matmul(self.V[g], modal).real.transpose(2, 0, 1)
        for k in np.flatnonzero(~g):
            out[:, k] = [la.expm(self.blocks[k] * h) @ w[k] for h in dt]
        return out

    def leader(self, lead, dt):
        return np.array([la.expm(self.leader_block * h) @ lead for h in dt])
