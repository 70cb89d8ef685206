"""Error systems in the transformed time tau, with theta frozen (docs/conventions.md §5.2, §8).

With ``xi = [etahat; eps]`` (29) and a constant sensitivity ``theta``, the
linear part of an error system in ``tau`` is
``d xi / d tau = b M(Theta) xi + blockdiag(D, D) xi + b [0; Phi]``. The
uncertainty enters affinely, ``M(Theta) = M(I) + E diag(theta - 1) Fb``, with
``Fb = [F, F]``, ``H = kron(I_N, G')`` and ``F = kron(I_N, e_1')`` restricted
to the followers with ``delta_theta_k > 0``. :class:`PaperErrorSystem` is the
paper's (33); the robust LMIs of :mod:`lmi_ptc.robust` certify it.

References
----------
Paper (33), (Ag), (29).
"""

import itertools

import numpy as np
import scipy.linalg as sla

__all__ = ["sign_vertices", "column_scaled", "vertex_deviations", "uncertainty_factors",
           "PaperErrorSystem"]


def sign_vertices(m):
    """All 2^m sign vectors, shape (2^m, m) (one empty row for m = 0)."""
    return np.array(list(itertools.product((-1.0, 1.0), repeat=m)), dtype=float).reshape(2 ** m, m)


def column_scaled(Ag, delta, n):
    """``Ag kron(diag(delta), I_n)``: Ag with its agent-k columns scaled by ``delta_k``."""
    return Ag * np.repeat(delta, n)[None, :]


def vertex_deviations(delta_theta, signs=None):
    """``theta - 1`` at the vertices of the box ``|theta_k - 1| <= delta_theta_k``, shape (V, N):
    every sign pattern of the uncertain followers (``delta_theta_k > 0``), or the given ``signs``
    (rows over the uncertain followers)."""
    active = delta_theta > 0
    signs = sign_vertices(int(active.sum())) if signs is None else signs
    out = np.zeros((signs.shape[0], delta_theta.size))
    out[:, active] = signs * delta_theta[active][None, :]
    return out


def uncertainty_factors(problem, active):
    """``H = kron(I_N, G')`` and ``F = kron(I_N, e_1')`` restricted to the ``active`` followers:
    ``Ag kron(Theta - I, I_n) = H diag(theta - 1) F``."""
    N, n = problem.N, problem.n
    H = np.kron(np.eye(N), problem.G.T)[:, active]
    F = np.kron(np.eye(N), np.eye(1, n))[active, :]
    return H, F


class PaperErrorSystem:
    """The paper's error system (33): ``M(Theta) = [[Ac + Ag Dl, Ag Th], [0, A0]]``,
    ``Dl = kron(Theta - I, I_n)``, ``Th = kron(Theta, I_n)``.

    Its eps block ``A0`` does not depend on theta, so quadratic stability over a box reduces to
    the etahat block ``Ac + Ag Dl`` (docs/conventions.md §5.2).

    Parameters
    ----------
    problem : ConsensusProblem
    delta_theta : (N,) ndarray
        The box ``|theta_k - 1| <= delta_theta_k``; the uncertainty factors are restricted to the
        followers with ``delta_theta_k > 0``.

    Attributes
    ----------
    model : str
        ``"paper"``.
    D2 : (2nN, 2nN) ndarray
        ``blockdiag(D, D)``.
    nominal : (2nN, 2nN) ndarray
        ``M(I) = [[Ac, Ag], [0, A0]]``.
    E, Fb : ndarray
        ``E = [H; 0]``, ``Fb = [F, F]``: ``M(Theta) = M(I) + E diag(theta - 1) Fb``.
    H, F : ndarray
        The factors of the etahat block's uncertainty.
    """

    model = "paper"

    def __init__(self, problem, delta_theta):
        self.problem = problem
        self.delta_theta = np.asarray(delta_theta, dtype=float)
        nN = problem.nN
        self.active = self.delta_theta > 0
        self.m = int(self.active.sum())
        self.H, self.F = uncertainty_factors(problem, self.active)
        self.E = np.vstack([self.H, np.zeros((nN, self.m))])
        self.Fb = np.hstack([self.F, self.F])
        self.D2 = sla.block_diag(problem.D, problem.D)
        self.nominal = np.block([[problem.Ac, problem.Ag], [np.zeros((nN, nN)), problem.A0]])

    def matrix(self, deviation):
        """``M(Theta)`` at ``theta = 1 + deviation`` (deviation of shape (N,))."""
        pb = self.problem
        Z = np.zeros((pb.nN, pb.nN))
        return np.block([[self.eta_block(deviation), column_scaled(pb.Ag, 1.0 + deviation, pb.n)],
                         [Z, pb.A0]])

    def eta_block(self, deviation):
        """``Ac + Ag kron(Theta - I, I_n)``, the etahat block of (33)."""
        pb = self.problem
        return pb.Ac + column_scaled(pb.Ag, deviation, pb.n)

    def vertex_matrices(self):
        """``M(Theta_v)`` at every vertex of the box."""
        return [self.matrix(dev) for dev in vertex_deviations(self.delta_theta)]
