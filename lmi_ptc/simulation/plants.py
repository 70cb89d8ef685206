"""The agents of the simulation: chains of integrators with a nonlinearity (model).

:class:`IntegratorChain` is the leader and the N followers of (model), each
``dx_k/dt = A x_k + B u_k + F_k(t, x_k)``; :func:`robot_manipulators` is the
paper's example plant (model-robot), with its data from :mod:`lmi_ptc.paper`.
"""

import numpy as np

from .._validation import finite_array, positive_int, readonly, real_array
from ..exceptions import ModelError
from ..paper import PAPER
from ..tolerances import FINITE_DIFFERENCE_STEP

__all__ = ["IntegratorChain", "robot_manipulators"]


class IntegratorChain:
    """Leader and N followers, each an n-th order chain of integrators, (model).

    ``dx_k/dt = A x_k + B u_k + F_k(t, x_k)`` for k = 0 (leader) .. N, with
    ``A`` the shift, ``B = e_n``. The nonlinearity enters only the plant; the
    controllers never see it (its growth rates rho of Assumption 1 enter only
    the design constants).

    Parameters
    ----------
    n : int
        Order of each chain, n >= 1.
    N : int
        Number of followers (there are N + 1 agents, leader first).
    F : callable, optional
        ``F(t, X) -> (N + 1, n)``, vectorized over agents: ``X`` has shape
        ``(N + 1, n)``, row k the state of agent k. Default: no nonlinearity.
    jacobian : callable, optional
        ``jacobian(t, X) -> (N + 1, n, n)``, block k the Jacobian of F_k with
        respect to x_k. Default: forward differences (n evaluations of F,
        each perturbing one component of every agent at once, valid because
        F_k depends on x_k only).
    jacobian_pattern : (n, n) array_like of bool, optional
        Entries of the blocks that may be nonzero (default all when F is given).
    name : str, optional

    See Also
    --------
    robot_manipulators : the paper's example plant (model-robot).
    """

    def __init__(self, n, N, F=None, jacobian=None, jacobian_pattern=None,
                 name="integrator chain"):
        self.n = positive_int(n, "n")
        self.N = positive_int(N, "N")
        if F is not None and not callable(F):
            raise ModelError(f"F must be a callable F(t, X) or None; got {type(F).__name__}")
        if jacobian is not None and not callable(jacobian):
            raise ModelError(f"jacobian must be a callable jacobian(t, X) or None; "
                             f"got {type(jacobian).__name__}")
        if jacobian is not None and F is None:
            raise ModelError("a jacobian was given without F")
        self.F = F
        self.jacobian = jacobian
        self.jacobian_pattern = readonly(self._pattern(F, jacobian_pattern))
        self.name = str(name)

    def _pattern(self, F, jacobian_pattern):
        """The (n, n) boolean pattern of the blocks dF_k/dx_k."""
        if F is None:
            return np.zeros((self.n, self.n), dtype=bool)
        if jacobian_pattern is None:
            return np.ones((self.n, self.n), dtype=bool)
        pattern = np.asarray(jacobian_pattern, dtype=bool)
        if pattern.shape != (self.n, self.n):
            raise ModelError(f"jacobian_pattern must have shape ({self.n}, {self.n}); "
                             f"got {pattern.shape}")
        return pattern

    @classmethod
    def from_agent_functions(cls, n, functions, name="integrator chain"):
        """Build from one function per agent, ``functions[k](t, x_k) -> (n,)``, k = 0..N."""
        functions = list(functions)
        if len(functions) < 2:
            raise ModelError("functions must list F_0 (leader) and at least one follower's F_k")
        for k, f in enumerate(functions):
            if not callable(f):
                raise ModelError(f"functions[{k}] must be callable f(t, x_k)")

        def F(t, X):
            return np.array([real_array(f(t, X[k]), f"functions[{k}](t, x_k)",
                                        copy=False).reshape(n) for k, f in enumerate(functions)])

        return cls(n, len(functions) - 1, F=F, name=name)

    @property
    def is_linear(self):
        return self.F is None

    def nonlinearity(self, t, X):
        """``F(t, X)``, shape (N + 1, n) (zeros without F)."""
        if self.F is None:
            return np.zeros((self.N + 1, self.n))
        out = real_array(self.F(t, X), "F(t, X)", copy=False)
        if out.shape != (self.N + 1, self.n):
            raise ModelError(f"F(t, X) must return shape ({self.N + 1}, {self.n}) "
                             f"(agents x states); got {out.shape}")
        _check_not_nan(out, X, t, f"the plant's F ({self.name})")
        return out

    def nonlinearity_jacobian(self, t, X, F0=None):
        """Blocks ``dF_k/dx_k``, shape (N + 1, n, n)."""
        if self.F is None:
            return np.zeros((self.N + 1, self.n, self.n))
        if self.jacobian is not None:
            Jf = real_array(self.jacobian(t, X), "jacobian(t, X)", copy=False)
            if Jf.shape != (self.N + 1, self.n, self.n):
                raise ModelError(f"jacobian(t, X) must return shape "
                                 f"({self.N + 1}, {self.n}, {self.n}); got {Jf.shape}")
            return Jf
        F0 = self.nonlinearity(t, X) if F0 is None else F0
        Jf = np.empty((self.N + 1, self.n, self.n))
        for m in range(self.n):
            h = FINITE_DIFFERENCE_STEP * np.maximum(1.0, np.abs(X[:, m]))
            Xp = X.copy()
            Xp[:, m] += h
            Jf[:, :, m] = (self.nonlinearity(t, Xp) - F0) / h[:, None]
        return Jf

    def __repr__(self):
        return f"IntegratorChain(n={self.n}, N={self.N}, name={self.name!r})"


def _check_not_nan(out, X, t, what):
    """A NaN that ``what`` returned at a finite state is its own fault, not a divergence."""
    if not np.isnan(out.sum()):   # no NaN (a sum with one is NaN): no scan on the hot path
        return
    bad = np.isnan(out)
    if np.any(bad):
        k, j = (int(i) for i in np.argwhere(bad)[0])
        if np.all(np.isfinite(X[k])):
            raise ModelError(f"{what} returned NaN at t = {t:.6g} for agent {k} (leader = 0), "
                             f"state {j}, at the finite state x_{k} = {np.asarray(X[k]).tolist()}")


def _agent_parameters(J, B, h, m):
    """J, B, h, m as checked 1-d arrays over agents 0..N, the paper's where not given."""
    vals = {}
    for key, value in (("J", J), ("B", B), ("h", h), ("m", m)):
        arr = finite_array(PAPER[key] if value is None else value, key)
        if arr.ndim != 1 or arr.size < 2:
            raise ModelError(f"{key} must be a 1-d array over agents 0..N (N >= 1); "
                             f"got shape {arr.shape}")
        vals[key] = arr
    sizes = {k: v.size for k, v in vals.items()}
    if len(set(sizes.values())) != 1:
        raise ModelError(f"J, B, h, m must have one entry per agent (leader first); "
                         f"got sizes {sizes}")
    if np.any(vals["J"] <= 0):
        raise ModelError(f"J (inertia) must be > 0; got {vals['J'].tolist()}")
    return vals


def robot_manipulators(J=None, B=None, h=None, m=None, g=None):
    """The paper's single-link manipulators (model-robot) as an :class:`IntegratorChain`.

    ``J_k q'' + B_k q' + m_k g h_k sin q = u_k`` in the paper's coordinates
    ``x_k = [J_k q_k, J_k q_k']``:
    ``F_k = [0; -B_k x_{k,2}/J_k - m_k g h_k sin(x_{k,1}/J_k)]``.

    Parameters
    ----------
    J, B, h, m : (N + 1,) array_like, optional
        Inertia, damping, length to the mass centre and mass of agents 0..N
        (leader first). Default: ``lmi_ptc.paper.PAPER``.
    g : float, optional
        Gravity (default ``PAPER["g"]`` = 9.8).

    Returns
    -------
    IntegratorChain
        n = 2, N = len(J) - 1, with the analytic Jacobian.

    References
    ----------
    Paper, Section "Simulations", (model-robot).
    """
    vals = _agent_parameters(J, B, h, m)
    g = finite_array(PAPER["g"] if g is None else g, "g")
    if g.ndim != 0:
        raise ModelError("g must be a scalar")
    Jv, Bv, hv, mv, gv = vals["J"], vals["B"], vals["h"], vals["m"], float(g)
    damp = Bv / Jv
    grav = mv * gv * hv

    def F(t, X):
        out = np.zeros_like(X)
        out[:, 1] = -damp * X[:, 1] - grav * np.sin(X[:, 0] / Jv)
        return out

    def jacobian(t, X):
        Jf = np.zeros((X.shape[0], 2, 2))
        Jf[:, 1, 0] = -grav * np.cos(X[:, 0] / Jv) / Jv
        Jf[:, 1, 1] = -damp
        return Jf

    plant = IntegratorChain(2, Jv.size - 1, F=F, jacobian=jacobian,
                            jacobian_pattern=[[False, False], [True, True]],
                            name="robot manipulators")
    plant.parameters = {"J": Jv.copy(), "B": Bv.copy(), "h": hv.copy(), "m": mv.copy(), "g": gv}
    return plant
