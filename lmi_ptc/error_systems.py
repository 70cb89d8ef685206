"""Error systems in the transformed time tau, with theta frozen (docs/conventions.md §5.2, §8).

With ``xi = [etahat; eps]`` (29) and a constant sensitivity ``theta``, the
linear part of an error system in ``tau`` is
``d xi / d tau = b M(Theta) xi + blockdiag(D, D) xi + b [0; Phi]``. The
uncertainty enters affinely, ``M(Theta) = M(I) + E diag(theta - 1) Fb``, with
``Fb = [F, F]``, ``H = kron(I_N, G')`` and ``F = kron(I_N, e_1')`` restricted
to the followers with ``delta_theta_k > 0``. :class:`PaperErrorSystem` is the
paper's (33); :class:`RealErrorSystem` is the closed loop that actually runs (it
differs from (33) by two terms, docs/conventions.md §8). The robust LMIs of
:mod:`lmi_ptc.robust` certify either (``model="paper"`` or ``"real"``).

References
----------
Paper (33), (30), (Ag), (29), (observer), (32).
"""

import copy
from functools import cached_property
import itertools

import numpy as np
import scipy.linalg as sla

from ._validation import finite_array, one_of, sensitivity_errors

__all__ = ["sign_vertices", "column_scaled", "vertex_deviations", "uncertainty_factors",
           "ErrorSystem", "PaperErrorSystem", "RealErrorSystem", "ERROR_SYSTEMS", "MODELS",
           "error_system", "EigenvalueBlock", "leader_bias_bound", "LEADER_ASSUMPTION",
           "certificate_assumption"]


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


class ErrorSystem:
    """An error system ``d xi / d tau = b M(Theta) xi + D2 xi + b E_phi Phi`` with theta frozen,
    ``M(Theta) = M(I) + E diag(theta - 1) Fb`` over the box ``|theta_k - 1| <= delta_theta_k``.

    Parameters
    ----------
    problem : ConsensusProblem
    delta_theta : (N,) ndarray
        The box; the uncertainty factors are restricted to the followers with
        ``delta_theta_k > 0``.

    Attributes
    ----------
    model : str
        ``"paper"`` (:class:`PaperErrorSystem`, (33)) or ``"real"``
        (:class:`RealErrorSystem`, the closed loop that runs).
    D2 : (2nN, 2nN) ndarray
        ``blockdiag(D, D)``.
    nominal : (2nN, 2nN) ndarray
        ``M(I) = [[Ac, Ag], [0, A0]]`` (the same for both models).
    E, Fb : ndarray
        ``M(Theta) = M(I) + E diag(theta - 1) Fb``; ``Fb = [F, F]``.
    H, F : ndarray
        ``Ag kron(Theta - I, I_n) = H diag(theta - 1) F`` on the uncertain followers.
    E_phi : (2nN, nN) ndarray
        ``[0; I]``: where the nonlinearity Phi enters.
    """

    model = None

    def __init__(self, problem, delta_theta):
        self.problem = problem
        self.delta_theta = np.asarray(delta_theta, dtype=float)
        self.active = self.delta_theta > 0
        self.m = int(self.active.sum())

    # Every stacked matrix is built on first use: (33)'s etahat-block tests never need the
    # 2nN-sized ones, and the eigenbasis method (EigenvalueBlock) needs none of them.
    @cached_property
    def _factors(self):
        return uncertainty_factors(self.problem, self.active)

    @property
    def H(self):
        return self._factors[0]

    @property
    def F(self):
        return self._factors[1]

    @cached_property
    def E(self):
        return self._uncertainty_columns()

    @cached_property
    def Fb(self):
        return np.hstack([self.F, self.F])

    @cached_property
    def D2(self):
        return sla.block_diag(self.problem.D, self.problem.D)

    @cached_property
    def nominal(self):
        pb = self.problem
        return np.block([[pb.Ac, pb.Ag], [np.zeros((pb.nN, pb.nN)), pb.A0]])

    @cached_property
    def E_phi(self):
        nN = self.problem.nN
        return np.vstack([np.zeros((nN, nN)), np.eye(nN)])

    def _uncertainty_columns(self):
        raise NotImplementedError

    def matrix(self, deviation):
        """``M(Theta)`` at ``theta = 1 + deviation`` (deviation of shape (N,))."""
        pb = self.problem
        Dl = column_scaled(pb.Ag, deviation, pb.n)
        Z = np.zeros((pb.nN, pb.nN))
        return np.block([[pb.Ac + Dl, column_scaled(pb.Ag, 1.0 + deviation, pb.n)],
                         [self._eps_row_coupling(Dl, Z), pb.A0 + self._eps_row_coupling(Dl, Z)]])

    def _eps_row_coupling(self, Dl, Z):
        raise NotImplementedError

    def vertex_matrices(self):
        """``M(Theta_v)`` at every vertex of the box."""
        return [self.matrix(dev) for dev in vertex_deviations(self.delta_theta)]

    def stability_system(self):
        """``(A, H, F)`` of the matrix whose quadratic stability over the box the robust LMIs
        test, ``A + H diag(theta - 1) F``: the whole system, ``(M(I), E, Fb)``."""
        return self.nominal, self.E, self.Fb

    def stability_perturbation(self, deviation):
        """``H diag(deviation) F`` of :meth:`stability_system` (deviation of shape (N,))."""
        return self.E @ np.diag(deviation[self.active]) @ self.Fb


class PaperErrorSystem(ErrorSystem):
    """The paper's error system (33): ``M(Theta) = [[Ac + Ag Dl, Ag Th], [0, A0]]``,
    ``Dl = kron(Theta - I, I_n)``, ``Th = kron(Theta, I_n)``; ``E = [H; 0]``.

    Its eps block ``A0`` does not depend on theta, so quadratic stability over a box reduces to
    the etahat block ``Ac + Ag Dl`` (docs/conventions.md §5.2).
    """

    model = "paper"

    def _uncertainty_columns(self):
        return np.vstack([self.H, np.zeros((self.problem.nN, self.m))])

    def _eps_row_coupling(self, Dl, Z):
        return Z

    def eta_block(self, deviation):
        """``Ac + Ag kron(Theta - I, I_n)``, the etahat block of (33)."""
        return self.problem.Ac + self.stability_perturbation(deviation)

    def stability_system(self):
        """The etahat block, ``(Ac, H, F)``: (33)'s eps block ``A0`` does not depend on theta."""
        return self.problem.Ac, self.H, self.F

    def stability_perturbation(self, deviation):
        """``Ag kron(diag(deviation), I_n)`` (equal to ``H diag(deviation) F``)."""
        pb = self.problem
        return column_scaled(pb.Ag, deviation, pb.n)


class RealErrorSystem(ErrorSystem):
    """The real closed loop, (model) with (observer) and (32), in the coordinates (29) with the
    leader at rest at the origin: ``M(Theta) = [[Ac + Ag Dl, Ag Th], [-Ag Dl, A0 - Ag Dl]]``,
    ``E = [H; -H]`` (docs/conventions.md §8).

    The observer's innovation is ``theta_k x_{k,1} - xhat_{k,1}``; (30)/(33) keep its effect on
    etahat and drop its effect on eps, the two ``-Ag Dl`` terms here. A leader whose first state
    is not identically zero adds the forcing ``b r^n G' (theta_k - 1) x_{0,1}`` to both blocks,
    which this matrix does not contain (:func:`leader_bias_bound`).
    """

    model = "real"

    def _uncertainty_columns(self):
        return np.vstack([self.H, -self.H])

    def _eps_row_coupling(self, Dl, Z):
        return -Dl


class EigenvalueBlock:
    """The error system ``model`` over a uniform box, restricted to one eigenvalue mu of Lbar
    (docs/conventions.md §9).

    For a uniform box ``|theta_k - 1| <= delta`` every matrix of an error system is
    ``kron(I_N, X)`` or ``kron(Lbar, X)``, so in the eigenbasis of Lbar (``kron(U, I_n)`` on
    etahat, on eps and ``U`` on the uncertainty channel) it splits into one block per
    eigenvalue mu: the error system of a *single follower pinned to the leader with weight
    mu*. Its matrices, with ``e_1 = [1, 0, ..., 0]``:

    * ``nominal = M(mu) = [[A - mu B K, G' e_1], [0, A - G' C]] = base - mu slope``;
    * ``E = [G'; 0]`` ((33)) or ``[G'; -G']`` (the real loop), ``Fb = [e_1, e_1]``;
    * ``D2 = blockdiag(D_c, D_c)``, ``E_phi = [0; I_n]``.

    The attributes are those of :class:`ErrorSystem` that the builders of
    :mod:`lmi_ptc.inequalities` read, so a block goes through the same builders as the whole
    system (one uncertain channel, ``m = 1``). ``mu`` may be a number or a CVXPY parameter
    (the SDPs of :mod:`lmi_ptc.robust.spectral` compile once for every eigenvalue).

    Parameters
    ----------
    problem : ConsensusProblem
        Its n, K and G (nothing of size N is read).
    model : {"paper", "real"}
    delta : float
        The uniform box's half-width (the scale of a unit profile in the scale searches).
    mu : float or cvxpy expression
        The eigenvalue.
    """

    def __init__(self, problem, model, delta, mu):
        self.problem, self.model = problem, one_of(model, "model", tuple(ERROR_SYSTEMS))
        self.mu = mu
        n = problem.n
        A, B, C = problem.agent_matrices
        G = problem.G.T
        e1 = np.eye(1, n)
        Z = np.zeros((n, n))
        self.delta_theta = np.array([float(delta)])
        self.active = np.array([True])
        self.m = 1
        self.base = np.block([[A, G @ e1], [Z, A - G @ C]])
        self.slope = np.block([[B @ problem.K, Z], [Z, Z]])
        # slope = slope_range @ [K, 0]: a block matrix P1 with P1 @ slope_range = 0 makes
        # (P0 + mu P1) M(mu) affine in mu (the affine pieces of docs/conventions.md §9)
        self.slope_range = np.vstack([B, np.zeros_like(B)])
        self.E = np.vstack([G, np.zeros((n, 1)) if self.model == "paper" else -G])
        self.Fb = np.hstack([e1, e1])
        self.H, self.F = G, e1
        self.D2 = sla.block_diag(problem.Dc, problem.Dc)
        self.E_phi = np.vstack([Z, np.eye(n)])

    @property
    def nominal(self):
        """``M(mu) = base - mu slope``."""
        return self.base - self.mu * self.slope

    def at(self, mu):
        """The same block at another eigenvalue (its mu-free matrices shared, not rebuilt)."""
        other = copy.copy(self)
        other.mu = mu
        return other

    def stability_system(self):
        """``(A, H, F)`` whose quadratic stability over the box the scale search tests: (33)'s
        etahat block ``(A - mu B K, G', e_1)`` (its eps block does not depend on theta), the
        real loop's whole block ``(M(mu), E, Fb)``."""
        if self.model == "paper":
            n = self.problem.n
            return self.nominal[:n, :n], self.H, self.F
        return self.nominal, self.E, self.Fb

    def stability_slope(self):
        """``(slope, slope_range)`` of the matrix of :meth:`stability_system`: its A is
        ``base - mu slope`` and ``slope = slope_range @ (a row)``."""
        if self.model == "paper":
            n = self.problem.n
            return self.slope[:n, :n], self.slope_range[:n]
        return self.slope, self.slope_range


#: The error systems by name.
ERROR_SYSTEMS = {"paper": PaperErrorSystem, "real": RealErrorSystem}
#: The names of the error systems (the ``model`` argument and field).
MODELS = tuple(ERROR_SYSTEMS)


def error_system(problem, delta_theta, model="paper"):
    """The :class:`ErrorSystem` of ``model`` (``"paper"``, (33), or ``"real"``) over a box."""
    return ERROR_SYSTEMS[one_of(model, "model", MODELS)](problem, delta_theta)


#: What every certificate of an error system assumes (both models).
LEADER_ASSUMPTION = ("the leader at rest at the origin (x_0 = 0 with F_0(t, 0) = 0) and "
                     "theta_0 = 1: with a leader away from the origin and some theta_k != 1 exact "
                     "consensus is impossible (docs/conventions.md §8)")


def certificate_assumption(model):
    """The assumption a certificate of ``model`` is made under, as a sentence."""
    if model == "real":
        return "the real closed loop, with " + LEADER_ASSUMPTION
    return ("the paper's error system (33), which omits two terms of the real loop "
            "(docs/findings.md), with " + LEADER_ASSUMPTION)


def certified_model_phrase(model):
    """What a certificate of ``model`` is a certificate of, for the ``certified:`` line of a
    summary (a design of (33) says that it is not one of the loop that runs)."""
    return ("for the real closed loop" if model == "real" else
            "for the paper's error system (33), not the real loop")


def leader_bias_bound(delta_theta, x01):
    """The bias of a follower when the leader's first state is not zero: followers with a constant
    sensitivity settle on ``x_{0,1} / theta_k``, so
    ``|x_{k,1} - x_{0,1}| <= |x_{0,1}| dtheta_k / (1 - dtheta_k)`` (docs/conventions.md §8).

    Parameters
    ----------
    delta_theta : float or (N,) array_like
        Sensitivity errors in [0, 1).
    x01 : float
        The leader's first state (at T, or its largest magnitude).

    Returns
    -------
    float or (N,) ndarray

    Examples
    --------
    >>> round(float(leader_bias_bound(0.05, 1.0)), 4)
    0.0526
    """
    d = sensitivity_errors(delta_theta)
    x = float(finite_array(x01, "x01"))
    out = abs(x) * d / (1.0 - d)
    return float(out) if out.ndim == 0 else out
