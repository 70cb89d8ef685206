"""Closed-loop simulation of the prescribed-time protocols in original coordinates.

:func:`simulate` integrates the *real* closed loop, not the paper's transformed
error system: the agents (model) ``dx_k/dt = A x_k + B u_k + F_k(t, x_k)``
with measured outputs ``y_k = theta_k(t) x_{k,1}``, and, for output feedback,
every agent's observer (observer), the leader's included (``u_0 = 0``). Three
protocols are supported, chosen by the type of the design:

* :class:`~lmi_ptc.design.StateFeedbackDesign` -- protocol (u_k_1) with the
  prescribed gain ``r = b alpha(t)``, ``alpha(t) = 1/(T - t)`` (alpha-t);
* :class:`~lmi_ptc.design.OutputFeedbackDesign` -- observer (observer) and
  protocol (32) with the same gain (Theorem 3);
* :class:`~lmi_ptc.design.PracticalDesign` -- observer (observer) and protocol
  (32) with the saturated gain ``r = b alpha_0(t)`` of (alpha0-t) (Theorem 4).

Time axes
---------
The gain of Theorems 2 and 3 is unbounded at ``t = T``. Those runs are
integrated in ``tau = ln(T / (T - t))`` (time-transformation), in which
``t = T (1 - e^-tau)`` and ``T - t = T e^-tau`` are computed without
cancellation and the closed-loop rates stay of order b, and they stop at
``T - t_margin`` (default ``T * DEFAULT_T_MARGIN``), reported in
``SimulationResult.stop_reason``. The states are still the original ``x``,
``xhat``: only the independent variable changes. Theorem 4 runs use ``t``.

Integration is stiff (the observer and consensus rates are ``~ r``, up to
``b / delta`` and beyond). ``method="auto"`` (default) runs ODEPACK's LSODA
(:func:`scipy.integrate.odeint`) with the analytic Jacobian, dense for small
systems and banded (agents in reverse Cuthill-McKee order, each agent's
``x_k, xhat_k`` together) for large ones whose graph allows a narrow band;
otherwise scipy's BDF with the analytic sparse (CSC) Jacobian. Radau, BDF and
SUNDIALS CVODE (the optional package scikit-sundae) can be chosen explicitly.
Every step is checked for divergence on the step-by-step path; a failed LSODA
or CVODE segment is repeated step by step so that the failure is located.

Findings the simulation exposes (tests in ``tests/test_simulate.py``)
---------------------------------------------------------------------
* The error system (30)/(33) of the paper omits two terms of the real loop.
  With ``eta_k = Lambda_r (x_k - x_0)`` and ``theta_0 = 1`` the exact dynamics are
  ``d eps_k/dtau = b((A - G'C) eps_k - G'(theta_k - 1) eta_{k,1} + Phi_k) + D_c eps_k - b r^n G'(theta_k - 1) x_{0,1}``
  and ``d etahat_k/dtau`` = (30) ``+ b r^n G'(theta_k - 1) x_{0,1}``.
* The last term grows like ``r^n`` unless the leader's first state is zero:
  with ``theta_k != 1`` a follower's observer locks on ``theta_k x_{k,1}`` and
  exact consensus is impossible for a leader away from the origin
  (``x_{k,1} -> x_{0,1} / theta_k``). The paper's example has its leader at
  rest at the origin, where this term vanishes.
* The first term breaks (dV-final) even there: on the paper example with
  ``rho = 0`` (``kappa_b = 0``), a certified design and constant theta at the
  corners of its box, ``dV/dtau + kappa_a V <= s V`` holds with
  ``s ~ -15`` for the paper's (33) but only with ``s ~ +826`` for the real
  loop. :meth:`SimulationResult.check_lyapunov_decrease` evaluates the *true*
  ``dV/dtau`` and so reports such states (the runs still converge). With
  exact sensitivity both terms vanish and the check passes.

References
----------
Paper equations (model), (alpha-t), (time-transformation), (u_k_1), (observer),
(29), (30), (32), (33), (35), (dV-2), (dV-final), (alpha0-t), (dV-O), (dV-O-2),
(omega), (59-1), (model-robot).
"""

import contextlib
from dataclasses import dataclass, field, fields
import io
import numbers
import time as _time
import warnings

import numpy as np
import scipy.sparse as sp
from scipy.integrate import BDF, LSODA, Radau, odeint
from scipy.sparse.csgraph import reverse_cuthill_mckee

from .design import OutputFeedbackDesign, PracticalDesign, StateFeedbackDesign
from .exceptions import ModelError, SensitivityError
from ._validation import finite_array as _as_finite_array

__all__ = [
    "LYAPUNOV_RTOL",
    "DEFAULT_T_MARGIN",
    "DIVERGENCE_LIMIT",
    "SENSITIVITY_ATOL",
    "SimulationWarning",
    "IntegratorChain",
    "robot_manipulators",
    "SensitivityModel",
    "ConstantSensitivity",
    "SinusoidalSensitivity",
    "PiecewiseConstantSensitivity",
    "AdversarialSensitivity",
    "paper_sensitivity",
    "LyapunovCheck",
    "SimulationResult",
    "simulate",
    "benchmark_inputs",
    "benchmark_row",
]

#: Relative tolerance of :meth:`SimulationResult.check_lyapunov_decrease`.
#: A sample violates ``dV/dtau <= -(kappa_a - kappa_b/alpha) V`` when
#: ``dV/dtau - bound > LYAPUNOV_RTOL * scale``, where ``scale`` is the sum of
#: the magnitudes of the terms that make up ``dV/dtau`` (``2 |P w|_e' |dw/dtau|_e``
#: summed over both quadratic forms) plus ``|bound|``. The check is pointwise in
#: the state (the inequality of the theorems holds for every state, not only on
#: the true trajectory), so integration error does not enter; ``scale`` absorbs
#: the rounding of the right-hand side, which is ~1e-16 relative to it.
LYAPUNOV_RTOL = 1e-6

#: Default stop of the runs with the unbounded gain of (alpha-t): ``T - t`` is
#: at least ``DEFAULT_T_MARGIN * T`` (``tau <= ln(1e6) = 13.8``). By then
#: ``r = b/(T - t)`` is 1e6 times its initial value and the tracking error in
#: original coordinates is far below any integration tolerance; going further
#: only integrates rounding noise scaled by ``r^n``.
DEFAULT_T_MARGIN = 1e-6

#: A run stops with ``stop_reason = "diverged"`` when a state exceeds this in magnitude.
DIVERGENCE_LIMIT = 1e100

#: Slack of the sensitivity bound check ``|theta_k - 1| <= delta_theta_k``.
SENSITIVITY_ATOL = 1e-12

_METHODS = ("auto", "Radau", "BDF", "LSODA", "CVODE")
#: "auto", LSODA and CVODE use a dense Jacobian up to this many states ...
_DENSE_MAX = 64
#: ... and above it a banded one (reverse Cuthill-McKee agent ordering) when its
#: total bandwidth is at most this; otherwise "auto" picks BDF with the sparse Jacobian
#: and CVODE its sparse (SuperLU_MT) solver.
_BAND_MAX = 96
#: scikit-sundae hands CVODE's band Jacobian over as a dense (size x size) array;
#: above this many states CVODE uses its sparse solver instead (memory).
_CVODE_BAND_MAX_SIZE = 8192
#: ODEPACK right-hand-side calls at one t before the run counts as stalled.
_STALL_CALLS = 200
#: The same for CVODE, whose Newton iterations make at most about 7 calls at one t
#: (3 per attempt, one retry with a fresh Jacobian) ...
_CVODE_STALL_CALLS = 20
#: ... and a CVODE step shorter than this times |t| counts as stalled too (CVODE
#: cuts a step by at most 10x per retry, so this is reached before t + h == t).
_CVODE_STEP_RESOLUTION = 128 * np.finfo(float).eps


class SimulationWarning(UserWarning):
    """A simulation input that is allowed but outside what the analysis covers."""


def _finite_array(value, name, shape=None):
    """A writable copy of :func:`lmi_ptc.model._as_finite_array`'s checked array."""
    return _as_finite_array(value, name, shape=shape).copy()


def _positive_int(value, name, minimum=1):
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ModelError(f"{name} must be an integer >= {minimum}; got {value!r}")
    return int(value)


def _positive_real(value, name):
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value) or value <= 0:
        raise ModelError(f"{name} must be a finite number > 0; got {value!r}")
    return float(value)


def _state_atol(value, n):
    """atol of :func:`simulate`: a positive float, or an (n,) array of positive per-state values."""
    if np.ndim(value) == 0:
        return _positive_real(value, "atol")
    a = _finite_array(value, "atol")
    if a.shape != (n,) or np.any(a <= 0):
        raise ModelError(f"atol must be a positive number or {n} positive numbers (one per state of an agent); "
                         f"got {value!r}")
    return a


def _readonly(a):
    if isinstance(a, np.ndarray):
        a.setflags(write=False)
    return a


# -- plants ------------------------------------------------------------------------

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

    def __init__(self, n, N, F=None, jacobian=None, jacobian_pattern=None, name="integrator chain"):
        self.n = _positive_int(n, "n")
        self.N = _positive_int(N, "N")
        if F is not None and not callable(F):
            raise ModelError(f"F must be a callable F(t, X) or None; got {type(F).__name__}")
        if jacobian is not None and not callable(jacobian):
            raise ModelError(f"jacobian must be a callable jacobian(t, X) or None; got {type(jacobian).__name__}")
        if jacobian is not None and F is None:
            raise ModelError("a jacobian was given without F")
        self.F = F
        self.jacobian = jacobian
        if F is None:
            pattern = np.zeros((self.n, self.n), dtype=bool)
        elif jacobian_pattern is None:
            pattern = np.ones((self.n, self.n), dtype=bool)
        else:
            pattern = np.asarray(jacobian_pattern, dtype=bool)
            if pattern.shape != (self.n, self.n):
                raise ModelError(f"jacobian_pattern must have shape ({self.n}, {self.n}); got {pattern.shape}")
        self.jacobian_pattern = _readonly(pattern)
        self.name = str(name)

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
            return np.array([np.asarray(f(t, X[k]), dtype=float).reshape(n) for k, f in enumerate(functions)])

        return cls(n, len(functions) - 1, F=F, name=name)

    @property
    def is_linear(self):
        return self.F is None

    def nonlinearity(self, t, X):
        """``F(t, X)``, shape (N + 1, n) (zeros without F)."""
        if self.F is None:
            return np.zeros((self.N + 1, self.n))
        out = np.asarray(self.F(t, X), dtype=float)
        if out.shape != (self.N + 1, self.n):
            raise ModelError(f"F(t, X) must return shape ({self.N + 1}, {self.n}) (agents x states); "
                             f"got {out.shape}")
        return out

    def nonlinearity_jacobian(self, t, X, F0=None):
        """Blocks ``dF_k/dx_k``, shape (N + 1, n, n)."""
        if self.F is None:
            return np.zeros((self.N + 1, self.n, self.n))
        if self.jacobian is not None:
            Jf = np.asarray(self.jacobian(t, X), dtype=float)
            if Jf.shape != (self.N + 1, self.n, self.n):
                raise ModelError(f"jacobian(t, X) must return shape ({self.N + 1}, {self.n}, {self.n}); "
                                 f"got {Jf.shape}")
            return Jf
        F0 = self.nonlinearity(t, X) if F0 is None else F0
        Jf = np.empty((self.N + 1, self.n, self.n))
        for m in range(self.n):
            h = 1.4901161193847656e-08 * np.maximum(1.0, np.abs(X[:, m]))
            Xp = X.copy()
            Xp[:, m] += h
            Jf[:, :, m] = (self.nonlinearity(t, Xp) - F0) / h[:, None]
        return Jf

    def __repr__(self):
        return f"IntegratorChain(n={self.n}, N={self.N}, name={self.name!r})"


def robot_manipulators(J=None, B=None, h=None, m=None, g=None):
    """The paper's single-link manipulators (model-robot) as an :class:`IntegratorChain`.

    ``J_k q'' + B_k q' + m_k g h_k sin q = u_k`` in the paper's coordinates
    ``x_k = [J_k q_k, J_k q_k']``: ``F_k = [0; -B_k x_{k,2}/J_k - m_k g h_k sin(x_{k,1}/J_k)]``.

    Parameters
    ----------
    J, B, h, m : (N + 1,) array_like, optional
        Inertia, damping, length to the mass centre and mass of agents 0..N
        (leader first). Default: ``lmi_ptc.examples.PAPER``.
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
    from .paper import PAPER

    vals = {}
    for key, value in (("J", J), ("B", B), ("h", h), ("m", m)):
        arr = _finite_array(PAPER[key] if value is None else value, key)
        if arr.ndim != 1 or arr.size < 2:
            raise ModelError(f"{key} must be a 1-d array over agents 0..N (N >= 1); got shape {arr.shape}")
        vals[key] = arr
    sizes = {k: v.size for k, v in vals.items()}
    if len(set(sizes.values())) != 1:
        raise ModelError(f"J, B, h, m must have one entry per agent (leader first); got sizes {sizes}")
    if np.any(vals["J"] <= 0):
        raise ModelError(f"J (inertia) must be > 0; got {vals['J'].tolist()}")
    g = _finite_array(PAPER["g"] if g is None else g, "g")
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
                            jacobian_pattern=[[False, False], [True, True]], name="robot manipulators")
    plant.parameters = {"J": Jv.copy(), "B": Bv.copy(), "h": hv.copy(), "m": mv.copy(), "g": gv}
    return plant


# -- sensitivity models -----------------------------------------------------------

def _per_agent(value, N, name, leader_default):
    """Broadcast a scalar / (N,) followers / (N + 1,) all-agents vector to (N + 1,)."""
    arr = _finite_array(value, name)
    if arr.ndim == 0:
        out = np.full(N + 1, float(arr))
        out[0] = leader_default
        return out
    if arr.shape == (N,):
        return np.concatenate([[leader_default], arr])
    if arr.shape == (N + 1,):
        return arr.copy()
    raise ModelError(f"{name} must be a scalar, ({N},) (followers) or ({N + 1},) (agents 0..N, leader first); "
                     f"got shape {arr.shape}")


class SensitivityModel:
    """Sensor sensitivity ``theta_k(t)`` of agents 0..N (leader first), Assumption 2.

    The analysis assumes the leader's sensitivity is exactly 1 (its error
    enters (30) through ``theta_0 x_{0,1}`` and is not covered by any bound);
    the models below fix ``theta_0 = 1`` unless told otherwise, and
    :func:`simulate` warns (:class:`SimulationWarning`) when it is not 1.

    Subclasses implement :meth:`values`; they may declare the largest
    deviation ``|theta_k - 1|`` (:meth:`declared_deviation`) that
    :func:`simulate` checks against the design's ``delta_theta`` before
    integrating, and times of discontinuity (:meth:`breakpoints`) at which the
    integrator is restarted.
    """

    #: True when theta depends on the state (the adversarial model).
    state_dependent = False

    def values(self, t, N):
        """``theta(t)``, shape (N + 1,)."""
        raise NotImplementedError

    def values_batch(self, t, N):
        """``theta`` at several times, shape (len(t), N + 1)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return np.array([self.values(float(ti), N) for ti in t], dtype=float).reshape(t.size, N + 1)

    def declared_deviation(self, N):
        """Largest ``|theta_k(t) - 1|`` over all t, shape (N + 1,), or None if unknown."""
        return None

    def breakpoints(self, t0, t1):
        """Times in (t0, t1) where theta jumps (default none)."""
        return np.empty(0)

    def describe(self):
        return type(self).__name__


class ConstantSensitivity(SensitivityModel):
    """Constant ``theta_k``.

    Parameters
    ----------
    theta : float, (N,) or (N + 1,) array_like
        A scalar or an (N,) vector applies to the followers (the leader gets 1);
        an (N + 1,) vector lists every agent, leader first.
    """

    def __init__(self, theta=1.0):
        self._theta = _finite_array(theta, "theta")
        if self._theta.ndim > 1:
            raise ModelError(f"theta must be a scalar or a 1-d array; got shape {self._theta.shape}")
        if np.any(self._theta <= 0):
            raise SensitivityError(f"theta must be > 0; got {self._theta.tolist()}")
        self._cache = {}

    def values(self, t, N):
        if N not in self._cache:
            self._cache[N] = _readonly(_per_agent(self._theta, N, "theta", 1.0))
        return self._cache[N]

    def values_batch(self, t, N):
        return np.broadcast_to(self.values(0.0, N), (np.size(t), N + 1))

    def declared_deviation(self, N):
        return np.abs(self.values(0.0, N) - 1.0)

    def describe(self):
        return f"constant theta = {np.round(self._theta, 6).tolist()}"


class SinusoidalSensitivity(SensitivityModel):
    """The paper's ``theta_k(t) = 1 + kappa_k |sin(omega t)|`` (Section "Simulations").

    Parameters
    ----------
    amplitudes : (N + 1,) or (N,) array_like
        ``kappa_k``, leader first (the paper's ``kappa_0 = 0``); an (N,)
        vector gives the followers' and sets ``kappa_0 = 0``.
    frequency : float
        ``omega`` in rad/s (paper: 10).
    """

    def __init__(self, amplitudes, frequency=10.0):
        self._amp = _finite_array(amplitudes, "amplitudes")
        if self._amp.ndim != 1:
            raise ModelError(f"amplitudes must be a 1-d array; got shape {self._amp.shape}")
        if np.any(np.abs(self._amp) >= 1):
            raise SensitivityError(f"amplitudes must lie in (-1, 1) so that theta > 0; got {self._amp.tolist()}")
        self.frequency = _positive_real(frequency, "frequency")
        self._cache = {}

    def _amp_for(self, N):
        if N not in self._cache:
            self._cache[N] = _readonly(_per_agent(self._amp, N, "amplitudes", 0.0))
        return self._cache[N]

    def values(self, t, N):
        return 1.0 + self._amp_for(N) * abs(np.sin(self.frequency * t))

    def values_batch(self, t, N):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        return 1.0 + self._amp_for(N)[None, :] * np.abs(np.sin(self.frequency * t))[:, None]

    def declared_deviation(self, N):
        return np.abs(self._amp_for(N))

    def describe(self):
        return f"1 + kappa |sin({self.frequency:g} t)|, kappa = {self._amp.tolist()}"


def paper_sensitivity():
    """The example's ``theta_k(t) = 1 + kappa_k |sin(10 t)|``, ``kappa = PAPER["sensitivity_amplitudes"]``."""
    from .paper import PAPER

    return SinusoidalSensitivity(PAPER["sensitivity_amplitudes"], frequency=10.0)


class PiecewiseConstantSensitivity(SensitivityModel):
    """Random piecewise-constant ``theta_k``, uniform in ``[1 - dtheta_k, 1 + dtheta_k]``.

    The value on ``[i period, (i + 1) period)`` is drawn from a generator
    seeded with ``(seed, i // 1024)``, so a run is reproducible and does not
    depend on the horizon. The integrator restarts at every jump.

    Parameters
    ----------
    delta_theta : float, (N,) or (N + 1,) array_like
        Half-widths; a scalar or (N,) vector applies to the followers
        (the leader keeps ``theta_0 = 1``).
    period : float
        Length of the constant pieces.
    seed : int
    """

    _BLOCK = 1024

    def __init__(self, delta_theta, period=0.1, seed=0):
        self._dth = _finite_array(delta_theta, "delta_theta")
        if np.any(self._dth < 0) or np.any(self._dth >= 1):
            raise SensitivityError(f"delta_theta must lie in [0, 1); got {self._dth.tolist()}")
        self.period = _positive_real(period, "period")
        if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
            raise ModelError(f"seed must be an integer >= 0; got {seed!r}")
        self.seed = int(seed)
        self._cache = {}

    def _block(self, j, N):
        key = (j, N)
        if key not in self._cache:
            rng = np.random.default_rng([self.seed, j])
            self._cache[key] = rng.uniform(-1.0, 1.0, size=(self._BLOCK, N + 1))
        return self._cache[key]

    def values(self, t, N):
        i = max(int(np.floor(t / self.period)), 0)
        j, i_in = divmod(i, self._BLOCK)
        key = ("dth", N)
        if key not in self._cache:
            self._cache[key] = _per_agent(self._dth, N, "delta_theta", 0.0)
        return 1.0 + self._cache[key] * self._block(j, N)[i_in]

    def declared_deviation(self, N):
        return np.abs(_per_agent(self._dth, N, "delta_theta", 0.0))

    def breakpoints(self, t0, t1):
        i0 = int(np.floor(t0 / self.period)) + 1
        i1 = int(np.ceil(t1 / self.period))
        pts = np.arange(i0, i1) * self.period
        return pts[(pts > t0) & (pts < t1)]

    def describe(self):
        return f"random piecewise constant, period {self.period:g}, seed {self.seed}"


class AdversarialSensitivity(SensitivityModel):
    """Worst-case sensitivity: at each instant ``theta_k = 1 +- dtheta_k`` maximizing ``dV/dtau``.

    ``V = etahat' Pc etahat + c eps' P0 eps`` (35) with ``etahat, eps`` from
    (29). theta enters ``dV/dt`` only through the observers' innovation
    ``r^{n+1} Lambda_r^{-1} G' theta_k x_{k,1}``, linearly, with coefficient
    ``g_k = 2 r^{n+1} x_{k,1} G (Pc etahat - c P0 eps)_k`` (block k of the
    stacked vectors), so the maximizer is ``theta_k = 1 + dtheta_k sign(g_k)``
    (``theta_k = 1`` when ``g_k = 0``). The leader keeps ``theta_0 = 1``.

    For state feedback (u_k_1) theta does not enter and this model gives 1.

    Parameters
    ----------
    delta_theta : float or (N,) array_like, optional
        Followers' half-widths; default the design's ``problem.delta_theta``.
    smoothing : float
        0 (default) for the exact bang-bang choice. A positive value uses
        ``dtheta_k tanh(g_k / (smoothing * s_k))``, ``s_k`` the magnitude of
        the terms of ``g_k``: continuous, easier on the integrator, and within
        ``smoothing`` (relative) of the worst case.

    Notes
    -----
    The right-hand side is discontinuous in the state; the integrator's
    Jacobian treats theta as frozen.
    """

    state_dependent = True

    def __init__(self, delta_theta=None, smoothing=0.0):
        if delta_theta is not None:
            dth = _finite_array(delta_theta, "delta_theta")
            if np.any(dth < 0) or np.any(dth >= 1):
                raise SensitivityError(f"delta_theta must lie in [0, 1); got {dth.tolist()}")
            self._dth = dth
        else:
            self._dth = None
        if isinstance(smoothing, bool) or not isinstance(smoothing, numbers.Real) or not np.isfinite(smoothing) \
                or smoothing < 0:
            raise ModelError(f"smoothing must be a finite number >= 0; got {smoothing!r}")
        self.smoothing = float(smoothing)

    def deviation(self, N, default):
        if self._dth is None:
            return np.concatenate([[0.0], np.broadcast_to(default, (N,))])
        return np.abs(_per_agent(self._dth, N, "delta_theta", 0.0))

    def values(self, t, N):  # without a state: the nominal value
        return np.ones(N + 1)

    def values_batch(self, t, N):
        return np.ones((np.size(t), N + 1))

    def choose(self, g, scale, dev):
        """theta from the gradient coefficients ``g`` (N + 1,) and their magnitudes ``scale``."""
        if self.smoothing > 0:
            with np.errstate(divide="ignore", invalid="ignore"):
                z = np.where(scale > 0, g / (self.smoothing * scale), 0.0)
            return 1.0 + dev * np.tanh(z)
        return 1.0 + dev * np.sign(g)

    def describe(self):
        return "adversarial (maximizes dV/dtau)" + (f", smoothing {self.smoothing:g}" if self.smoothing else "")


class _CallableSensitivity(SensitivityModel):
    def __init__(self, func):
        self._func = func

    def values(self, t, N):
        out = np.asarray(self._func(t), dtype=float)
        if out.shape != (N + 1,):
            raise ModelError(f"theta(t) must return shape ({N + 1},) (agents 0..N, leader first); got {out.shape}")
        return out

    def describe(self):
        return f"callable {getattr(self._func, '__name__', repr(self._func))}"


def _as_sensitivity(theta):
    if theta is None:
        return ConstantSensitivity(1.0)
    if isinstance(theta, SensitivityModel):
        return theta
    if callable(theta):
        return _CallableSensitivity(theta)
    return ConstantSensitivity(theta)


# -- the closed loop ----------------------------------------------------------------

class _Gain:
    """The gain schedule and the independent variable s of the integration.

    ``axis == "tau"``: s = tau, t = T (1 - e^-s); (alpha-t).
    ``axis == "t"``: s = t; saturated gain (alpha0-t).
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
        return np.log(self.T / (self.T - t)) if np.ndim(t) == 0 else -np.log1p(-np.asarray(t) / self.T)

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

    def tau_of(self, t):
        """``integral_0^t alpha_0``: tau of (time-transformation) before t_f, then ``+ (t - t_f)/delta``."""
        t = np.asarray(t, dtype=float)
        if not self.practical:
            return -np.log1p(-t / self.T)
        before = -np.log1p(-np.minimum(t, self.t_f) / self.T)
        return before + np.maximum(t - self.t_f, 0.0) / self.delta


class _Layout:
    """Views of a closed-loop state vector as (N + 1, n) arrays of x and xhat.

    ``order is None``: z = [x; xhat], agent-major, leader first. Otherwise
    agent ``order[p]`` sits at position p and each agent's x_k, xhat_k are
    together (:meth:`_ClosedLoop.banded_ordering`); ``lfull`` is then the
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


class _ClosedLoop:
    """Right-hand side and sparse Jacobian of the real closed loop in (x, xhat)."""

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
        self.lbar = sp.csr_matrix(np.asarray(pb.network.lbar, dtype=float))
        self._lbar_dense = np.asarray(pb.network.lbar, dtype=float) if N <= 64 else None
        self._mK = -self.K
        # u_all = Lfull @ w over agents 0..N: row 0 (the leader, u_0 = 0) is zero, rows 1..N are
        # Lext = [-p | Lbar]; dense for small N, CSR above
        lfull = np.zeros((N + 1, N + 1))
        lfull[1:, 0] = -np.asarray(pb.network.pinning, dtype=float)
        lfull[1:, 1:] = np.asarray(pb.network.lbar, dtype=float)
        self._lfull = lfull if N <= 64 else sp.csr_matrix(lfull)
        self._layouts = {}
        self.pinning = np.asarray(pb.network.pinning, dtype=float)
        self.dev = dev
        self.adversarial = bool(getattr(model, "state_dependent", False)) and self.observer
        if self.adversarial or kind != "state":
            self.Pc = np.asarray(design.Pc, dtype=float)
        if self.observer:
            self.P0c = float(design.c) * np.asarray(design.P0, dtype=float)
        self.size = (2 if self.observer else 1) * self.na * n
        self.nfev = 0
        self.njev = 0
        self.model_time = 0.0   # wall seconds inside rhs_into and jac_data (where an integrator's time goes)
        self._build_template()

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
        if self.adversarial:
            M = X.shape[0]
            etahat = (Xh[:, 1:] - Xh[:, :1]) * lam[:, None, :]
            eps = (X[:, 1:] - X[:, :1]) * lam[:, None, :] - etahat
            w = (etahat.reshape(M, -1) @ self.Pc).reshape(M, self.N, self.n)
            q = (eps.reshape(M, -1) @ self.P0c).reshape(M, self.N, self.n)
            g = np.zeros((M, self.na))
            sc = np.zeros((M, self.na))
            g[:, 1:] = X[:, 1:, 0] * ((w - q) @ self.G)
            sc[:, 1:] = np.abs(X[:, 1:, 0]) * ((np.abs(w) + np.abs(q)) @ np.abs(self.G))
            return self.model.choose(g, sc, self.dev)
        return self.model.values_batch(t, self.N)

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
        started = _time.perf_counter()
        t, alpha, _, sigma = self.gain.at(s)
        r = self.gain.b * alpha
        n = self.n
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
            F = self.plant.nonlinearity(t, lay.to_agents(X))
            O[...] = lay.from_agents(F)
            O[:, :-1] += X[:, 1:]
            O[:, -1] += u
        if self.observer:
            if self.adversarial:
                th = self.theta_batch(np.array([t]), (r ** self.pw)[None], lay.to_agents(X)[None],
                                      lay.to_agents(Xh)[None])[0]
            else:
                th = self.model.values(t, self.N)
            th = lay.from_agents(th)
            # (observer): r^{n+1} Lambda_r^{-1} G' (theta_k x_{k,1} - xhat_{k,1})
            innovation = th * X[:, 0] - Xh[:, 0]
            ell = (r ** self.pw_obs) * self.G
            for j in range(n - 1):
                np.multiply(innovation, ell[j], out=Oh[:, j])
                Oh[:, j] += Xh[:, j + 1]
            np.multiply(innovation, ell[-1], out=Oh[:, -1])
            Oh[:, -1] += u
        if sigma != 1.0:
            out *= sigma
        self.model_time += _time.perf_counter() - started
        return out

    def _layout(self, name):
        lay = self._layouts.get(name)
        if lay is None:
            if name == "agents":
                lay = _Layout(self.na, self.n, self.observer, None, self._lfull)
            elif name == "banded":
                if not hasattr(self, "_perm"):
                    self.banded_ordering()
                order = self._perm[:: (2 if self.observer else 1) * self.n] // self.n
                L = self._lfull[order][:, order]
                lay = _Layout(self.na, self.n, self.observer, order, L)
            else:
                raise ValueError(f"unknown layout {name!r}")
            self._layouts[name] = lay
        return lay

    # -- Jacobian -------------------------------------------------------
    def _build_template(self):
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
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        nrows = self.size
        key = cols * nrows + rows
        uniq, inv = np.unique(key, return_inverse=True)
        self._inv, self._nuniq = inv, uniq.size
        self._indices = (uniq % nrows).astype(np.int32)
        self._ucol = (uniq // nrows).astype(np.int64)
        self._urow = self._indices.astype(np.int64)
        counts = np.bincount(uniq // nrows, minlength=nrows)
        self._indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        self._nvals = rows.size

    def jac(self, s, z):
        """Analytic Jacobian of ``rhs`` (theta frozen for the adversarial model), CSC."""
        return sp.csc_matrix((self.jac_data(s, z), self._indices, self._indptr), shape=(self.size, self.size))

    def jac_data(self, s, z):
        """Values of the Jacobian's nonzeros (in CSC order of the fixed pattern)."""
        self.njev += 1
        started = _time.perf_counter()
        t, alpha, _, sigma = self.gain.at(s)
        r = self.gain.b * alpha
        lam = r ** self.pw
        na = self.na
        v = np.empty(self._nvals)
        sl = self._slices
        if "shift_x" in sl:
            v[sl["shift_x"]] = 1.0
            if self.observer:
                v[sl["shift_xh"]] = 1.0
        X, Xh = self.split(z)
        if "dF" in sl:
            Jf = self.plant.nonlinearity_jacobian(t, X)
            v[sl["dF"]] = Jf[:, self._fpat[:, 0], self._fpat[:, 1]].ravel()
        uv = (-self._lv[:, None] * (self.K * lam)[None, :]).ravel()
        v[sl["u_x"]] = uv
        if self.observer:
            v[sl["u_xh"]] = uv
            th = self.theta_batch(np.array([t]), lam[None], X[None], Xh[None])[0]
            ellG = (r ** self.pw_obs) * self.G
            v[sl["obs_x"]] = (th[:, None] * ellG[None, :]).ravel()
            v[sl["obs_xh"]] = np.tile(-ellG, na)
        values = np.bincount(self._inv, weights=v, minlength=self._nuniq) * sigma
        self.model_time += _time.perf_counter() - started
        return values

    def jac_dense(self, s, z):
        out = np.zeros((self.size, self.size))
        out[self._urow, self._ucol] = self.jac_data(s, z)
        return out

    # -- banded form for LSODA ------------------------------------------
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
        prow, pcol = pos[self._urow], pos[self._ucol]
        lband, uband = int(max((prow - pcol).max(), 0)), int(max((pcol - prow).max(), 0))
        self._perm = perm
        self._band = (lband, uband, uband + prow - pcol, pcol)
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
        lband, uband, brow, bcol = self._band
        out = np.zeros((lband + uband + 1, self.size))
        out[brow, bcol] = self.jac_data_banded(s, zp)
        return out


# -- results ------------------------------------------------------------------------

@dataclass(frozen=True)
class LyapunovCheck:
    """Outcome of :meth:`SimulationResult.check_lyapunov_decrease`.

    Attributes
    ----------
    ok : bool
        No checked sample violates the bound by more than the tolerance.
    bound : str
        The inequality checked, with its equation label.
    rtol : float
        The relative tolerance used.
    worst_violation : float
        ``max_i (dV/dtau_i - bound_i) / scale_i``; negative means every sample
        has margin, > rtol means a violation.
    worst_time : float
        t of that sample.
    failure_times : ndarray
        t of every violating sample.
    n_checked, n_failed : int
    design_certified : bool
        Whether the design's certificates hold (the bound is only claimed then).
    """

    ok: bool
    bound: str
    rtol: float
    worst_violation: float
    worst_time: float
    failure_times: np.ndarray
    n_checked: int
    n_failed: int
    design_certified: bool

    def to_dict(self):
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["failure_times"] = self.failure_times.tolist()
        return d


@dataclass(frozen=True)
class SimulationResult:
    """Trajectory of a closed-loop run of :func:`simulate` (plain numpy arrays, read-only).

    Attributes
    ----------
    protocol : str
        ``"state_feedback"`` (u_k_1), ``"output_feedback"`` (observer)+(32) or
        ``"practical"`` (observer)+(32) with (alpha0-t).
    t : (M,) ndarray
        Sample times.
    tau : (M,) ndarray
        ``integral_0^t alpha_0``: ``ln(T/(T - t))`` (time-transformation), after
        t_f (Theorem 4) ``ln(T/delta) + (t - t_f)/delta``.
    alpha, r : (M,) ndarray
        The gain ``alpha(t)`` (alpha-t) or ``alpha_0(t)`` (alpha0-t), ``r = b alpha``.
    x : (M, N + 1, n) ndarray
        States, leader first.
    xhat : (M, N + 1, n) ndarray or None
        Observer states (None for state feedback).
    u : (M, N + 1) ndarray
        Inputs (``u[:, 0] = 0``, the leader's).
    theta : (M, N + 1) ndarray
        Sensor sensitivities actually used.
    V : (M,) ndarray
        ``etahat' Pc etahat + c eps' P0 eps`` (35) with (29); for state feedback
        ``eta' Pc eta`` (12), ``eta = Lambda_r (x_k - x_0)``.
    dV_dtau : (M,) ndarray
        ``(dV/dt) / alpha``, the true derivative along the closed loop.
    V_bound_rate : (M,) ndarray
        ``-(kappa_a - kappa_b / alpha)`` (dV-final), (dV-O-2), or
        ``-(kappa_0 - kappa_1 / alpha)`` (dV-2) for state feedback.
    dV_scale : (M,) ndarray
        Magnitude of the terms of ``dV/dtau`` (see :data:`LYAPUNOV_RTOL`).
    tracking_error : (M,) ndarray
        ``max_k |x_k - x_0|`` over followers (Euclidean norm).
    observer_error : (M,) ndarray or None
        ``max_k |x_k - xhat_k|`` over agents 0..N.
    t_stop : float
        Where the integration stopped (the last sample, ``t[-1]``; for a
        failed or diverged run the last valid state).
    stop_reason : str
        ``"t_end"``, ``"prescribed_time"`` (stopped at T - t_margin because the
        gain of (alpha-t) is unbounded at T), ``"diverged"`` (a state exceeded
        :data:`DIVERGENCE_LIMIT` or became non-finite), ``"solver_failure"``
        or ``"max_steps"``.
    stop_message : str
        A sentence with the numbers.
    success : bool
        ``stop_reason`` is ``"t_end"`` or ``"prescribed_time"``.
    metrics : dict
        ``tracking_error_initial``, ``tracking_error_at_tf`` (Theorem 4: at t_f,
        else None), ``tracking_error_final``, ``peak_abs_u``,
        ``observer_error_at_tf``, ``observer_error_final``, ``observer_error_peak``,
        ``V0``, ``V_final``, ``t_f``, ``T``, ``omega_radius`` (the design's),
        ``omega_radius_run`` ((omega) with this run's V(0)), ``within_omega``.
    info : dict
        Solver, tolerances, counts (nfev, njev, nlu; n_steps, None when CVODE
        integrated a segment: scikit-sundae does not expose its count), wall
        time (``wall_time``: the whole call; ``integration_time``: the
        integrator's; ``model_time``: the part of it spent evaluating the closed
        loop's right-hand side and Jacobian, so that
        ``integration_time - model_time`` is the integrator's own work and the
        glue of its callbacks), design constants.
    """

    protocol: str
    t: np.ndarray
    tau: np.ndarray
    alpha: np.ndarray
    r: np.ndarray
    x: np.ndarray
    xhat: np.ndarray
    u: np.ndarray
    theta: np.ndarray
    V: np.ndarray
    dV_dtau: np.ndarray
    V_bound_rate: np.ndarray
    dV_scale: np.ndarray
    tracking_error: np.ndarray
    observer_error: np.ndarray
    t_stop: float
    stop_reason: str
    stop_message: str
    success: bool
    metrics: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    # -- analysis --------------------------------------------------------
    def check_lyapunov_decrease(self, rtol=LYAPUNOV_RTOL, t_min=None, t_max=None):
        """Check ``dV/dtau <= -(kappa_a - kappa_b/alpha) V`` at every sample.

        For Theorem 3 this is (dV-final); for Theorem 4 the same with
        ``alpha_0`` of (alpha0-t), which after t_f is the constant-gain
        (dV-O-2) ``dV/dt <= -(kappa_a/delta - kappa_b) V`` divided by
        ``alpha_0 = 1/delta``; for Theorem 2 it is (dV-2) with
        ``kappa_0, kappa_1`` and ``V_c``. ``dV/dtau = (dV/dt)/alpha`` is the
        true derivative along the closed loop at each sample.

        Parameters
        ----------
        rtol : float
            A sample fails when ``dV/dtau - bound > rtol * scale``
            (default :data:`LYAPUNOV_RTOL`; ``scale`` is ``dV_scale`` plus ``|bound|``).
        t_min, t_max : float, optional
            Restrict the check to samples in ``[t_min, t_max]``.

        Returns
        -------
        LyapunovCheck
        """
        rtol = float(rtol)
        if not np.isfinite(rtol) or rtol < 0:
            raise ModelError(f"rtol must be a finite number >= 0; got {rtol!r}")
        if not np.any(np.isfinite(self.V)):
            raise ModelError("this run has no V along the trajectory; simulate with lyapunov=True")
        bound = self.V_bound_rate * self.V
        excess = self.dV_dtau - bound
        scale = self.dV_scale + np.abs(bound)
        sel = np.ones(self.t.size, dtype=bool)
        if t_min is not None:
            sel &= self.t >= t_min
        if t_max is not None:
            sel &= self.t <= t_max
        sel &= np.isfinite(excess) & (scale > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.where(sel, excess / np.where(scale > 0, scale, 1.0), -np.inf)
        fail = sel & (rel > rtol)
        if np.any(sel):
            i = int(np.argmax(rel))
            worst, worst_t = float(rel[i]), float(self.t[i])
        else:
            worst, worst_t = float("nan"), float("nan")
        label = self.info.get("bound_label", "")
        return LyapunovCheck(ok=not bool(np.any(fail)), bound=label, rtol=rtol, worst_violation=worst,
                             worst_time=worst_t, failure_times=_readonly(self.t[fail].copy()),
                             n_checked=int(np.count_nonzero(sel)), n_failed=int(np.count_nonzero(fail)),
                             design_certified=bool(self.info.get("design_certified", False)))

    def at(self, t):
        """Index of the sample closest to time t."""
        return int(np.argmin(np.abs(self.t - t)))

    def to_dict(self):
        """Plain-Python dict (arrays as nested lists)."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = _plain(v)
        return out

    # -- figure ------------------------------------------------------------
    def plot(self, *, max_agents=12, figsize=None, show_lyapunov=True):
        """Figure like the paper's Fig. (fig-state-4): states, inputs, observer errors, theta.

        Built with the object-oriented API (:class:`matplotlib.figure.Figure`),
        without pyplot, so it works without a display; save it with
        ``fig.savefig("run.png")``.

        Parameters
        ----------
        max_agents : int
            Plot at most this many agents (the leader and the first followers).
        figsize : (float, float), optional
        show_lyapunov : bool
            Add a row with V and the tracking error (log scale).

        Returns
        -------
        matplotlib.figure.Figure
        """
        from matplotlib.figure import Figure

        n = self.x.shape[2]
        agents = np.arange(min(self.x.shape[1], max(int(max_agents), 1)))
        rows = n + 1 + (1 if show_lyapunov else 0)
        fig = Figure(figsize=figsize or (11, 2.4 * rows), layout="constrained")
        axes = fig.subplots(rows, 2, sharex=True, squeeze=False)
        t = self.t
        styles = dict(lw=1.0)
        labels = ["leader" if k == 0 else f"follower {k}" for k in agents]

        def vlines(ax):
            for tt, name in ((self.metrics.get("t_f"), "t_f"), (self.metrics.get("T"), "T")):
                if tt is not None and t[0] <= tt <= t[-1] * 1.0000001:
                    ax.axvline(tt, color="0.6", ls=":", lw=0.8)

        for i in range(n):
            ax = axes[i, 0]
            for j, k in enumerate(agents):
                ax.plot(t, self.x[:, k, i], label=labels[j], **styles)
            ax.set_ylabel(f"$x_{{k,{i + 1}}}$")
            vlines(ax)
            ax = axes[i, 1]
            if self.xhat is not None:
                for j, k in enumerate(agents):
                    ax.plot(t, self.x[:, k, i] - self.xhat[:, k, i], **styles)
                ax.set_ylabel(f"$x_{{k,{i + 1}}} - \\hat x_{{k,{i + 1}}}$")
            else:
                ax.text(0.5, 0.5, "state feedback (u_k_1): no observer", ha="center", va="center",
                        transform=ax.transAxes)
            vlines(ax)
        ax = axes[n, 0]
        for j, k in enumerate(agents):
            ax.plot(t, self.u[:, k], **styles)
        ax.set_ylabel("$u_k$")
        vlines(ax)
        ax = axes[n, 1]
        for j, k in enumerate(agents):
            ax.plot(t, self.theta[:, k], **styles)
        ax.set_ylabel(r"$\theta_k$")
        vlines(ax)
        if show_lyapunov:
            ax = axes[n + 1, 0]
            pos = self.V > 0
            ax.semilogy(t[pos], self.V[pos], color="k", lw=1.0)
            ax.set_ylabel("V (35)" if self.xhat is not None else "$V_c$ (12)")
            vlines(ax)
            ax = axes[n + 1, 1]
            pos = self.tracking_error > 0
            ax.semilogy(t[pos], self.tracking_error[pos], color="k", lw=1.0)
            ax.set_ylabel(r"$\max_k |x_k - x_0|$")
            vlines(ax)
        for ax in axes[-1]:
            ax.set_xlabel("t [s]")
        handles, labs = axes[0, 0].get_legend_handles_labels()
        fig.legend(handles, labs, loc="outside lower center", ncol=min(len(labs), 6), fontsize="small")
        title = {"state_feedback": "state feedback (u_k_1)",
                 "output_feedback": "output feedback (observer)+(32), r = b/(T - t)",
                 "practical": "practical (observer)+(32), r = b alpha_0 (alpha0-t)"}[self.protocol]
        fig.suptitle(f"{title}; stop: {self.stop_reason} at t = {self.t_stop:.6g}", fontsize="medium")
        return fig


def _plain(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    if isinstance(v, dict):
        return {k: _plain(w) for k, w in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(w) for w in v]
    return v


# -- simulate -------------------------------------------------------------------------

def _classify(design):
    if isinstance(design, PracticalDesign):
        return "practical"
    if isinstance(design, OutputFeedbackDesign):
        return "output_feedback"
    if isinstance(design, StateFeedbackDesign):
        return "state_feedback"
    raise ModelError(f"design must be a StateFeedbackDesign, OutputFeedbackDesign or PracticalDesign; "
                     f"got {type(design).__name__}")


def _check_theta_bounds(values, dev_allowed, where, enforce):
    """values: (..., N + 1); follower k must satisfy |theta_k - 1| <= dtheta_k."""
    dev = np.abs(np.asarray(values)[..., 1:] - 1.0)
    excess = dev - dev_allowed
    if np.any(excess > SENSITIVITY_ATOL):
        idx = np.unravel_index(np.argmax(excess), excess.shape)
        k = int(idx[-1])
        msg = (f"theta of follower {k + 1} (agent index {k + 1}, leader = 0) {where} deviates from 1 by "
               f"{float(dev[idx]):.6g}, beyond its bound delta_theta[{k}] = {float(dev_allowed[k]):.6g} of the "
               f"design's problem (Assumption 2); pass enforce_bounds=False to simulate it anyway")
        if enforce:
            raise SensitivityError(msg)
        warnings.warn(msg, SimulationWarning, stacklevel=3)


def _sample_grid(gain, t_stop, n_points, extra):
    t_grid = np.linspace(0.0, t_stop, n_points)
    if gain.axis == "tau":
        s_stop = gain.s_of(t_stop)
        s_grid = np.concatenate([gain.s_of(t_grid[:-1]), np.linspace(0.0, s_stop, max(n_points // 2, 2)),
                                 [s_stop]])
    else:
        s_stop = t_stop
        s_grid = t_grid
    s_extra = np.asarray([gain.s_of(t) for t in extra if 0 < t < t_stop], dtype=float)
    # the initial layer: the observers converge on the time scale 1/r(0) = T/b (1/b in tau)
    width = (1.0 if gain.axis == "tau" else gain.T) / gain.b
    hi = min(100.0 * width, s_stop)
    s_layer = np.geomspace(1e-3 * width, hi, max(n_points // 4, 2)) if hi > 1e-3 * width else np.empty(0)
    s = np.unique(np.concatenate([s_grid, s_extra, s_layer, [0.0, s_stop]]))
    return s[(s >= 0) & (s <= s_stop)], s_stop


_CHUNK = 256


def _lyapunov_rates(design, observer, alpha, dlog, X, Xd, Xh, Xhd):
    """V (35) / (12), dV/dtau and the magnitude of its terms, batched over samples.

    ``etahat = Lambda_r (xhat_k - xhat_0)``, ``eps = Lambda_r (x_k - x_0) - etahat``
    (29); ``d Lambda_r/dt = (dlog r/dt) D_c Lambda_r``, so
    ``d etahat/dt = (dlog r/dt) D_c etahat + Lambda_r (dxhat_k/dt - dxhat_0/dt)``.
    """
    M, na, n = X.shape
    b = float(design.b)
    pw = np.arange(n, 0, -1, dtype=float)
    lam = ((b * alpha)[:, None] ** pw)[:, None, :]
    dl = (dlog[:, None] * pw)[:, None, :]
    eta = (X[:, 1:] - X[:, :1]) * lam
    eta_dot = dl * eta + (Xd[:, 1:] - Xd[:, :1]) * lam
    Pc = np.asarray(design.Pc, dtype=float)
    if observer:
        eh = (Xh[:, 1:] - Xh[:, :1]) * lam
        eh_dot = dl * eh + (Xhd[:, 1:] - Xhd[:, :1]) * lam
        ep, ep_dot = (eta - eh).reshape(M, -1), (eta_dot - eh_dot).reshape(M, -1)
        eh, eh_dot = eh.reshape(M, -1), eh_dot.reshape(M, -1)
        w1 = eh @ Pc
        w2 = ep @ (float(design.c) * np.asarray(design.P0, dtype=float))
        V = np.einsum("ij,ij->i", eh, w1) + np.einsum("ij,ij->i", ep, w2)
        t1, t2 = 2 * w1 * eh_dot, 2 * w2 * ep_dot
        dV = (t1.sum(axis=1) + t2.sum(axis=1)) / alpha
        scale = (np.abs(t1).sum(axis=1) + np.abs(t2).sum(axis=1)) / alpha
    else:
        eta, eta_dot = eta.reshape(M, -1), eta_dot.reshape(M, -1)
        w1 = eta @ Pc
        V = np.einsum("ij,ij->i", eta, w1)
        t1 = 2 * w1 * eta_dot
        dV = t1.sum(axis=1) / alpha
        scale = np.abs(t1).sum(axis=1) / alpha
    return V, dV, scale


_SOLVERS = {"Radau": Radau, "BDF": BDF, "LSODA": LSODA}


def _integrate_segment_odeint(fun, s0, s1, y0, samples, jac, band, rtol, atol, max_step, max_steps):
    """The LSODA path: the whole segment in ODEPACK (``scipy.integrate.odeint``), no per-step Python.

    Returns the tuple of :func:`_integrate_segment`, or None when ODEPACK did not
    finish cleanly (the caller then repeats the segment step by step, which
    locates a failure or divergence exactly).
    """
    pts = np.concatenate([[s0], samples])
    kw = dict(ml=band[0], mu=band[1]) if band is not None else {}
    # ODEPACK goes on (with warnings) when t + h == t: calls within 4 ulp of the last count as one t
    guard = _RunGuard(_STALL_CALLS, same_rtol=4 * np.finfo(float).eps)

    def guarded(s, y):
        guard.before(s)
        return guard.after(fun(s, y))

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            y, info = odeint(guarded, y0, pts, Dfun=jac, tfirst=True, full_output=True, rtol=rtol, atol=atol,
                             hmax=0.0 if not np.isfinite(max_step) else max_step, mxstep=int(max_steps), **kw)
        except Exception:  # a callback failed (overflow in a diverging run): redo step by step
            return None
    if info.get("message") != "Integration successful." or not np.all(np.isfinite(y)) \
            or np.max(np.abs(y)) > DIVERGENCE_LIMIT:
        return None
    steps = int(info["nst"][-1]) if len(info.get("nst", [])) else 0
    return pts[1:], y[1:], "finished", float(s1), "", steps, 0


class _RunGuard:
    """Stops a compiled integrator's run with FloatingPointError (its caller then repeats the
    segment step by step, which reports the failure) when it stalls at one t or its right-hand
    side is not finite.

    ``before(s)`` on each call: calls within ``same_rtol |s|`` of the previous one count as the
    same t, and more than ``max_same`` of them in a row are a stall; a step that is not the same
    t but shorter than ``resolution |s|`` is one too. ``after(f)`` checks f and returns it.
    """

    def __init__(self, max_same, same_rtol=0.0, resolution=0.0):
        self.max_same, self.same_rtol, self.resolution = max_same, same_rtol, resolution
        self.last, self.same = None, 0

    def before(self, s):
        last, self.last = self.last, s
        if last is not None and abs(s - last) <= self.same_rtol * max(abs(s), 1e-300):
            self.same += 1
            if self.same > self.max_same:
                raise FloatingPointError("step size below the resolution of t")
            return
        self.same = 0
        if last is not None and abs(s - last) < self.resolution * abs(s):
            raise FloatingPointError(f"step size {abs(s - last):.3g} at the resolution of t = {s:.17g}")

    @staticmethod
    def after(f):
        if not np.isfinite(f.sum()):   # a finite f whose sum overflows only sends the segment step by step
            raise FloatingPointError("non-finite right-hand side")
        return f


def _import_cvode():
    try:
        from sksundae.cvode import CVODE
    except ImportError as exc:
        raise ModelError("method='CVODE' needs the optional package scikit-sundae (SUNDIALS CVODE): "
                         "pip install 'lmi_ptc[sundials]'") from exc
    return CVODE


def _integrate_segment_cvode(loop, s0, s1, y0, samples, linsolver, rtol, atol, max_step, max_steps):
    """The CVODE path: SUNDIALS CVODE (BDF, orders 1-5, via scikit-sundae) over the whole segment.

    ``linsolver`` is ``"dense"``, ``"band"`` (z in the banded layout of
    :meth:`_ClosedLoop.banded_ordering`) or ``"sparse"`` (CSC pattern of the Jacobian). The
    right-hand side writes into CVODE's own vector; the Jacobian's nonzeros go
    into the template scikit-sundae provides. Returns (the tuple of
    :func:`_integrate_segment` (steps: None, CVODE's count is not exposed), "")
    or, when CVODE did not finish cleanly, (None, what CVODE said): the caller
    then repeats the segment step by step, which locates a failure or
    divergence exactly.
    """
    CVODE = _import_cvode()
    if linsolver == "band":
        lband, uband, brow, bcol = loop._band
        rows = brow - uband + bcol                  # back from band storage to (row, column)

        def jacfn(s, zp, _f, JJ):
            JJ[rows, bcol] = loop.jac_data_banded(s, zp)
        options = dict(linsolver="band", lband=lband, uband=uband)
    elif linsolver == "sparse":
        def jacfn(s, z, _f, JJ):
            JJ[:] = loop.jac_data(s, z)
        pattern = sp.csc_matrix((np.ones(loop._indices.size), loop._indices, loop._indptr),
                                shape=(loop.size, loop.size))
        options = dict(linsolver="sparse", sparsity=pattern, nthreads=1)
    else:
        def jacfn(s, z, _f, JJ):
            JJ[loop._urow, loop._ucol] = loop.jac_data(s, z)
        options = dict(linsolver="dense")

    # As for ODEPACK; a step within _CVODE_STEP_RESOLUTION of |s| stops the run before t + h == t,
    # where SUNDIALS would log warnings to stderr. (A floor on the step, CVODE's min_step, would do
    # the same but changed CVODE's step sequence: 1.6 times the steps on 1000 followers.)
    guard = _RunGuard(_CVODE_STALL_CALLS, resolution=_CVODE_STEP_RESOLUTION)
    layout = "banded" if linsolver == "band" else "agents"

    def rhsfn(s, z, out):
        guard.before(s)
        guard.after(loop.rhs_into(s, z, out, layout))

    if np.isfinite(max_step):
        options["max_step"] = float(max_step)
    with warnings.catch_warnings():
        # scikit-sundae notes that our jacfn replaces its own sparse approximation
        warnings.simplefilter("ignore")
        solver = CVODE(rhsfn, jacfn=jacfn, rtol=rtol, atol=atol, max_num_steps=int(max_steps), **options)
        log = io.StringIO()   # scikit-sundae prints SUNDIALS' error messages
        try:
            with contextlib.redirect_stdout(log):
                res = solver.solve(np.concatenate([[s0], samples]), np.ascontiguousarray(y0, dtype=float))
        except Exception as exc:  # a callback failed (overflow in a diverging run): redo step by step
            return None, f"{type(exc).__name__}: {exc}"
    y = np.asarray(res.y, dtype=float)
    if not res.success or y.shape[0] != samples.size + 1 or not np.all(np.isfinite(y)) \
            or np.max(np.abs(y)) > DIVERGENCE_LIMIT:
        if res.success:
            return None, f"a state became non-finite or exceeded {DIVERGENCE_LIMIT:.0e}"
        return None, " ".join(log.getvalue().split()) or str(res.message)
    return (samples, y[1:], "finished", float(s1), "", None, 0), ""


def _integrate_segment(cls, fun, s0, s1, y0, samples, jac, options, max_steps):
    """Step a scipy OdeSolver from s0 to s1, sampling by dense output at ``samples`` (in (s0, s1]).

    Stops early when a state exceeds :data:`DIVERGENCE_LIMIT` or is not finite
    (checked after every step), when the solver fails, or after ``max_steps`` steps.

    Returns (s, y (k, size), status, s_last, message, steps, nlu).
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = _step_segment(cls, fun, s0, s1, y0, samples, jac, options, max_steps)
    if out[2] != "finished" and caught:
        out = out[:4] + ((out[4] + "; " if out[4] else "") + "; ".join(str(w.message) for w in caught),) + out[5:]
    return out


def _step_segment(cls, fun, s0, s1, y0, samples, jac, options, max_steps):
    solver = cls(fun, s0, y0, s1, jac=jac, **options)
    ss, ys = [], []
    idx, steps, status, message = 0, 0, "finished", ""
    last_good = (s0, np.array(y0, dtype=float))
    while solver.status == "running":
        s_old = solver.t
        message = solver.step()
        steps += 1
        if solver.status == "failed":
            status = "failed"
            break
        y_new = solver.y
        if not np.all(np.isfinite(y_new)) or np.max(np.abs(y_new)) > DIVERGENCE_LIMIT:
            status = "diverged"
            break
        last_good = (solver.t, y_new)
        j = int(np.searchsorted(samples, solver.t, side="right"))
        if j > idx:
            pts = samples[idx:j]
            if pts[-1] == solver.t:
                inner = pts[:-1]
                Y = solver.dense_output()(inner).T if inner.size else np.empty((0, y_new.size))
                Y = np.vstack([Y, y_new[None, :]])
            else:
                Y = solver.dense_output()(pts).T
            ss.append(pts)
            ys.append(Y)
            idx = j
        if steps >= max_steps and solver.status == "running":
            status = "max_steps"
            break
        if solver.t == s_old:
            status, message = "failed", "the step size became zero"
            break
    if status != "finished":
        # end the record with the last valid state, where the integration stopped
        s_good, y_good = last_good
        if s_good > (ss[-1][-1] if ss else s0):
            ss.append(np.array([s_good]))
            ys.append(np.array(y_good, dtype=float)[None, :])
    s_out = np.concatenate(ss) if ss else np.empty(0)
    y_out = np.concatenate(ys) if ys else np.empty((0, np.size(y0)))
    return s_out, y_out, status, float(solver.t), message or "", steps, int(getattr(solver, "nlu", 0) or 0)


def simulate(design, plant, *, x0, xhat0=None, theta=None, t_end, t_margin=None, n_points=1001,
             t_eval=None, method="auto", rtol=1e-6, atol=1e-9, max_step=np.inf, max_steps=1_000_000,
             enforce_bounds=True, lyapunov=True):
    """Simulate the real closed loop of a prescribed-time consensus design.

    The protocol follows the design type:

    * :class:`~lmi_ptc.design.StateFeedbackDesign`: (u_k_1)
      ``u_k = -K Lambda_r (sum_j a_kj (x_k - x_j) + p_k (x_k - x_0))``;
    * :class:`~lmi_ptc.design.OutputFeedbackDesign`: the observers (observer)
      ``dxhat_k/dt = A xhat_k + B u_k + r^{n+1} Lambda_r^{-1} G' (y_k - xhat_{k,1})``,
      ``y_k = theta_k(t) x_{k,1}``, for k = 0..N (the leader's with ``u_0 = 0``),
      and (32) ``u_k = -K Lambda_r (sum_j a_kj (xhat_k - xhat_j) + p_k (xhat_k - xhat_0))``,
      ``r = b/(T - t)`` (alpha-t);
    * :class:`~lmi_ptc.design.PracticalDesign`: the same with ``r = b alpha_0(t)``,
      ``alpha_0 = 1/(t_f + delta - t)`` before t_f and ``1/delta`` after (alpha0-t).

    Parameters
    ----------
    design : StateFeedbackDesign, OutputFeedbackDesign or PracticalDesign
    plant : IntegratorChain
        Must have the design's n and N.
    x0 : (N + 1, n) array_like
        Initial states, leader first.
    xhat0 : (N + 1, n) array_like, optional
        Initial observer states (default zero; the paper gives none).
        Ignored for state feedback.
    theta : SensitivityModel, callable, float or array_like, optional
        Sensor sensitivities: a model (:class:`ConstantSensitivity`,
        :class:`SinusoidalSensitivity` (the paper's, see
        :func:`paper_sensitivity`), :class:`PiecewiseConstantSensitivity`,
        :class:`AdversarialSensitivity`), a callable ``theta(t) -> (N + 1,)``,
        or a constant (scalar or (N,) for the followers, (N + 1,) for all).
        Default: exact sensitivity, ``theta = 1``. The analysis assumes the
        leader's ``theta_0 = 1``; another value draws a :class:`SimulationWarning`.
        It does not enter state feedback (u_k_1).
    t_end : float
        Requested final time, > 0. For Theorems 2 and 3 the run stops at
        ``min(t_end, T - t_margin)``.
    t_margin : float, optional
        Distance to T at which runs with the unbounded gain stop (default
        ``DEFAULT_T_MARGIN * T``).
    n_points : int
        Number of uniform output samples in t. Runs in tau add ``n_points // 2``
        samples uniform in tau (they resolve the approach to T); every run adds
        ``n_points // 4`` log-spaced samples over the initial layer
        ``t <~ 100 T / b`` where the observers converge. t_f and restart times
        are always samples. Metrics such as ``peak_abs_u`` are over the samples.
    t_eval : array_like, optional
        Explicit sample times in [0, t_stop] instead of the default grid.
    method : {"auto", "LSODA", "BDF", "Radau", "CVODE"}
        Stiff integrator. "auto": LSODA (ODEPACK, via :func:`scipy.integrate.odeint`)
        with the analytic Jacobian, dense up to 64 states, banded above when the
        reverse Cuthill-McKee band is at most 96 wide, else BDF with the analytic
        sparse Jacobian. "BDF" and "Radau" (:mod:`scipy.integrate` solvers)
        always use the sparse Jacobian. "CVODE": SUNDIALS CVODE (BDF, orders
        1 to 5) with the same Jacobian forms (sparse, SuperLU_MT, where LSODA
        would not band or above 8192 states); it needs the optional package scikit-sundae
        (``pip install 'lmi_ptc[sundials]'``) and is 1.2 to 1.9 times as fast
        as LSODA for a thousand followers (``docs/benchmarks.md``); a segment it
        does not finish is repeated step by step with scipy's LSODA (banded) or
        BDF. ``info["method"]`` says what was used.
    rtol : float
        Relative tolerance (on the original states x, xhat).
    atol : float or (n,) array_like
        Absolute tolerance: one value for every state, or ``atol[j]`` for the
        j-th state of every agent (``x_{k,j}`` and ``xhat_{k,j}``). The states
        of a chain have different units: in the transient ``x_{k,j+1} ~ r
        x_{k,j}``, so one value keeps resolving the velocities of modes whose
        positions are already far below atol. ``atol = a * (b / T) **
        np.arange(n)`` asks for the same positional accuracy a of every state
        (``docs/benchmarks.md``: about half the steps for 1000 followers, at
        1.1 to 2 times the global position error of ``atol = a``).
    max_step : float
        Largest step in the integration variable (tau for Theorems 2, 3; t for 4).
    max_steps : int
        Stop (``stop_reason = "max_steps"``) after this many steps (on the
        ODEPACK and CVODE paths: per interval between samples; a segment that
        exceeds it is repeated step by step, where the limit is global).
    enforce_bounds : bool
        True (default): a follower's theta outside ``[1 - dtheta_k, 1 + dtheta_k]``
        (the design's ``problem.delta_theta``), on the model's declared range
        or on sampled values, raises :class:`~lmi_ptc.exceptions.SensitivityError`.
        False: a :class:`SimulationWarning` instead (to study designs outside
        their certified range).
    lyapunov : bool
        Compute V and dV/dtau along the trajectory (cost: one right-hand side
        and two products with Pc, P0 per sample).

    Returns
    -------
    SimulationResult

    Raises
    ------
    ModelError
        Wrong design or plant type, n or N mismatch, wrong x0 / xhat0 shape,
        NaN, ``t_end <= 0``, unknown method, non-finite design gain b.
    SensitivityError
        theta outside its bound (with ``enforce_bounds=True``).

    References
    ----------
    Paper: (model), (alpha-t), (time-transformation), (u_k_1), (observer), (32),
    (29), (35), (dV-final), (alpha0-t), (dV-O), (omega).
    """
    wall0 = _time.perf_counter()
    kind = _classify(design)
    if not isinstance(plant, IntegratorChain):
        raise ModelError(f"plant must be a lmi_ptc.simulate.IntegratorChain (e.g. robot_manipulators()); "
                         f"got {type(plant).__name__}")
    pb = design.problem
    n, N, T = pb.n, pb.N, pb.T
    if plant.n != n or plant.N != N:
        raise ModelError(f"the design is for n = {n}, N = {N} followers but the plant has n = {plant.n}, "
                         f"N = {plant.N} followers")
    b = float(design.b)
    if not np.isfinite(b) or b <= 0:
        raise ModelError(f"the design's gain b = {b!r} is not a finite positive number")
    x0 = _finite_array(x0, "x0")
    if x0.shape != (N + 1, n):
        raise ModelError(f"x0 must have shape ({N + 1}, {n}) (agents 0..N, leader first, n states); got {x0.shape}")
    observer = kind != "state_feedback"
    if observer:
        xhat0 = np.zeros_like(x0) if xhat0 is None else _finite_array(xhat0, "xhat0")
        if xhat0.shape != (N + 1, n):
            raise ModelError(f"xhat0 must have shape ({N + 1}, {n}) (leader first); got {xhat0.shape}")
    elif xhat0 is not None:
        warnings.warn("xhat0 is ignored: state feedback (u_k_1) has no observer", SimulationWarning, stacklevel=2)
    t_end = _positive_real(t_end, "t_end")
    if method not in _METHODS:
        raise ModelError(f"method must be one of {_METHODS}; got {method!r}")
    rtol = _positive_real(rtol, "rtol")
    atol = _state_atol(atol, n)
    n_points = _positive_int(n_points, "n_points", minimum=2)
    max_steps = _positive_int(max_steps, "max_steps")

    # -- gain schedule and stop time
    if kind == "practical":
        t_f, delta = float(design.t_f), float(design.delta)
        gain = _Gain(b, T, t_f=t_f, delta=delta)
        t_stop, reason = t_end, "t_end"
        msg = f"reached t_end = {t_end:g}"
    else:
        gain = _Gain(b, T)
        t_margin = DEFAULT_T_MARGIN * T if t_margin is None else _positive_real(t_margin, "t_margin")
        if t_margin >= T:
            raise ModelError(f"t_margin must be < T = {T:g}; got {t_margin:g}")
        # keep r^{n+1} and its products far from overflow
        r_cap = 1e250 ** (1.0 / (n + 1))
        t_margin = max(t_margin, b / r_cap)
        if t_end < T - t_margin:
            t_stop, reason, msg = t_end, "t_end", f"reached t_end = {t_end:g}"
        else:
            t_stop, reason = T - t_margin, "prescribed_time"
            msg = (f"stopped at t = T - {t_margin:.3g} = {T - t_margin:.16g} (tau = {gain.s_of(T - t_margin):.4g}): "
                   f"the gain r = b/(T - t) of (alpha-t) is unbounded at T = {T:g}"
                   + (f"; t_end = {t_end:g} was not reached" if t_end > T else ""))

    # -- sensitivity
    model = _as_sensitivity(theta)
    if kind == "state_feedback":
        if theta is not None:
            warnings.warn("theta does not enter the state-feedback protocol (u_k_1); it is only recorded",
                          SimulationWarning, stacklevel=2)
        dev = np.zeros(N + 1)
    elif isinstance(model, AdversarialSensitivity):
        dev = model.deviation(N, pb.delta_theta)
        _check_theta_bounds(1.0 + dev, pb.delta_theta, "(adversarial range)", enforce_bounds)
    else:
        dev = None
        declared = model.declared_deviation(N)
        if declared is not None:
            _check_theta_bounds(1.0 + np.asarray(declared), pb.delta_theta, "(declared range)", enforce_bounds)
        probe = np.linspace(0.0, t_stop, 257)
        vals = np.array([model.values(tt, N) for tt in probe])
        if np.any(vals <= 0):
            raise SensitivityError("theta must stay > 0")
        _check_theta_bounds(vals, pb.delta_theta, "(sampled)", enforce_bounds)
        if np.any(np.abs(vals[:, 0] - 1.0) > SENSITIVITY_ATOL):
            warnings.warn("the leader's sensitivity theta_0 is not 1; the analysis of (30) assumes "
                          "theta_0 = 1 and does not cover the resulting error", SimulationWarning, stacklevel=2)

    loop = _ClosedLoop(design, plant, model, "state" if kind == "state_feedback" else kind, gain, dev)
    z = np.concatenate([x0.ravel(), xhat0.ravel()]) if observer else x0.ravel().copy()

    # -- samples and restarts
    # The gain of (alpha0-t) is continuous at t_f (only its slope jumps), so the
    # integrator steps across t_f (a restart there would begin again with tiny
    # steps at the largest gain b/delta); t_f is a sample. Jumps of theta restart it.
    restarts = sorted(set(float(v) for v in model.breakpoints(0.0, t_stop)))
    extra_samples = list(restarts) + ([gain.t_f] if kind == "practical" and 0 < gain.t_f < t_stop else [])
    if t_eval is None:
        s_samples, s_stop = _sample_grid(gain, t_stop, n_points, extra_samples)
    else:
        te = _finite_array(t_eval, "t_eval")
        if te.ndim != 1 or te.size < 1 or np.any(np.diff(te) <= 0) or te[0] < 0 or te[-1] > t_stop:
            raise ModelError(f"t_eval must be strictly increasing in [0, {t_stop:.12g}]")
        s_stop = gain.s_of(t_stop)
        s_samples = np.unique(np.concatenate([[gain.s_of(t) for t in te], [0.0, s_stop],
                                              [gain.s_of(t) for t in extra_samples]]))
    s_bounds = [0.0] + [gain.s_of(t) for t in restarts] + [s_stop]

    # -- integrator and Jacobian form
    perm = None
    if method == "CVODE":
        _import_cvode()
    if method in ("auto", "LSODA", "CVODE") and loop.size > _DENSE_MAX:
        perm_, lb, ub = loop.banded_ordering()
        if lb + ub + 1 <= _BAND_MAX and (method != "CVODE" or loop.size <= _CVODE_BAND_MAX_SIZE):
            perm = perm_
            method = "LSODA" if method == "auto" else method
        elif method == "auto":
            method = "BDF"
    elif method == "auto":
        method = "LSODA"
    cvode_solver = "band" if perm is not None else "dense" if loop.size <= _DENSE_MAX else "sparse"
    if perm is not None:
        # the step-by-step fallback of CVODE is scipy's LSODA on the same banded system
        fun, jac, extra = loop.rhs_permuted, loop.jac_banded, dict(lband=lb, uband=ub)
        method_label = (f"{method} ({'SUNDIALS via scikit-sundae; ' if method == 'CVODE' else ''}banded Jacobian, "
                        f"lband={lb}, uband={ub}, reverse Cuthill-McKee order)")
    elif method == "CVODE":
        fun, jac, extra = loop.rhs, loop.jac, {}    # fallback: scipy's BDF with the sparse Jacobian
        method_label = f"CVODE (SUNDIALS via scikit-sundae; {cvode_solver} Jacobian)"
    else:
        fun, jac, extra = loop.rhs, (loop.jac_dense if method == "LSODA" else loop.jac), {}
        method_label = method + (" (dense Jacobian)" if method == "LSODA" else " (sparse Jacobian)")
    fallback = method if method != "CVODE" else ("LSODA" if perm is not None else "BDF")
    if np.ndim(atol):
        atol_z = atol[np.arange(loop.size) % n]   # z = [x; xhat], agent-major, n states an agent
        atol_z = atol_z if perm is None else atol_z[perm]
    else:
        atol_z = atol
    S_out, Z_out, nlu, n_steps = [], [], 0, 0
    cvode_said = ""
    integration_started = _time.perf_counter()
    for s0, s1 in zip(s_bounds[:-1], s_bounds[1:]):
        if s1 <= s0:
            continue
        seg = s_samples[(s_samples > s0) & (s_samples <= s1)]
        seg = np.unique(np.concatenate([seg, [s1]]))
        y0 = z if perm is None else z[perm]
        with np.errstate(over="ignore", invalid="ignore"):
            out = None
            budget = max_steps - (n_steps or 0)
            if method == "LSODA":
                out = _integrate_segment_odeint(fun, s0, s1, y0, seg, jac, (lb, ub) if perm is not None else None,
                                                rtol, atol_z, max_step, budget)
            elif method == "CVODE":
                out, cvode_said = _integrate_segment_cvode(loop, s0, s1, y0, seg, cvode_solver, rtol, atol_z,
                                                           max_step, budget)
            if out is None:
                out = _integrate_segment(_SOLVERS[fallback], fun, s0, s1, y0, seg, jac,
                                         dict(rtol=rtol, atol=atol_z, max_step=max_step,
                                              **(extra if fallback == "LSODA" else {})), budget)
        seg_s, seg_y, status, s_last, solver_msg, steps, seg_nlu = out
        n_steps = None if steps is None or n_steps is None else n_steps + steps
        nlu += seg_nlu
        if perm is not None and seg_y.size:
            y = np.empty_like(seg_y)
            y[:, perm] = seg_y
            seg_y = y
        S_out.append(seg_s)
        Z_out.append(seg_y)
        if status == "diverged":
            reason = "diverged"
            msg = (f"a state exceeded {DIVERGENCE_LIMIT:.0e} in magnitude or became non-finite at "
                   f"t = {gain.t_of(s_last):.6g}")
            break
        if status == "failed":
            reason = "solver_failure"
            msg = (f"{method} failed at t = {gain.t_of(s_last):.6g}: {solver_msg}" if fallback == method else
                   f"{method} did not finish the segment (in {gain.axis}: {cvode_said}); repeated step by step "
                   f"with scipy's {fallback}, which failed at t = {gain.t_of(s_last):.6g}: {solver_msg}")
            break
        if status == "max_steps":
            reason = "max_steps"
            msg = f"max_steps = {max_steps} integration steps taken by t = {gain.t_of(s_last):.6g}"
            break
        z = seg_y[-1]
    integration_time = _time.perf_counter() - integration_started
    z_init = np.concatenate([x0.ravel(), xhat0.ravel()]) if observer else x0.ravel().copy()
    S = np.concatenate([[0.0]] + S_out)
    Z = np.concatenate([z_init[None, :]] + Z_out)
    # drop duplicate times at restarts
    S, idx = np.unique(S, return_index=True)
    Z = Z[idx]

    # -- post-processing
    M = S.size
    t_arr = np.array([gain.t_of(s) for s in S])
    t_final = float(t_arr[-1])
    na = N + 1
    X = Z[:, :na * n].reshape(M, na, n)
    Xh = Z[:, na * n:].reshape(M, na, n) if observer else None
    gains = np.array([gain.at(si) for si in S]).reshape(M, 4)
    alpha, dlog = gains[:, 1], gains[:, 2]
    u = np.zeros((M, na))
    th = np.ones((M, na))
    V, dV, scale = (np.full(M, np.nan) for _ in range(3))
    with np.errstate(over="ignore", invalid="ignore"):
        for lo in range(0, M, _CHUNK):
            sl = slice(lo, min(lo + _CHUNK, M))
            Xhs = Xh[sl] if observer else X[sl]
            Xd, Xhd, us, ths = loop.evaluate(t_arr[sl], alpha[sl], X[sl], Xhs)
            u[sl, 1:] = us
            if ths is not None:
                th[sl] = ths
            elif not isinstance(model, AdversarialSensitivity):
                th[sl] = model.values_batch(t_arr[sl], N)
            if lyapunov:
                V[sl], dV[sl], scale[sl] = _lyapunov_rates(design, observer, alpha[sl], dlog[sl], X[sl], Xd,
                                                            Xhs, Xhd)
    if kind == "state_feedback":
        ka, kb = float(design.kappa_0), float(design.kappa_1)
        bound_label = "(dV-2): dV_c/dtau <= -(kappa_0 - kappa_1/alpha) V_c, V_c = eta' Pc eta (12)"
    else:
        ka, kb = float(design.kappa_a), float(design.kappa_b)
        bound_label = ("(dV-final): dV/dtau <= -(kappa_a - kappa_b/alpha) V, V of (35)" if kind == "output_feedback"
                       else "(75)/(dV-O-2): dV/dtau <= -(kappa_a - kappa_b/alpha_0) V, alpha_0 of (alpha0-t), "
                            "V of (35)")
    bound_rate = -(ka - kb / alpha)
    if observer:
        tracking = np.linalg.norm(X[:, 1:] - X[:, :1], axis=2).max(axis=1)
        obs_err = np.linalg.norm(X - Xh, axis=2).max(axis=1)
    else:
        tracking = np.linalg.norm(X[:, 1:] - X[:, :1], axis=2).max(axis=1)
        obs_err = None

    # final bound check on what was actually used
    if kind != "state_feedback" and not isinstance(model, AdversarialSensitivity):
        _check_theta_bounds(th, pb.delta_theta, "(along the run)", enforce_bounds)

    # -- metrics
    tf = float(design.t_f) if kind == "practical" else None
    metrics = {"T": T, "t_f": tf, "t_final": t_final,
               "tracking_error_initial": float(tracking[0]),
               "tracking_error_final": float(tracking[-1]),
               "tracking_error_at_tf": None,
               "peak_abs_u": float(np.max(np.abs(u))) if u.size else 0.0,
               "observer_error_peak": float(obs_err.max()) if obs_err is not None else None,
               "observer_error_final": float(obs_err[-1]) if obs_err is not None else None,
               "observer_error_at_tf": None,
               "V0": float(V[0]) if lyapunov else None,
               "V_final": float(V[-1]) if lyapunov else None,
               "omega_radius": None, "omega_radius_run": None, "within_omega": None}
    if tf is not None and t_final >= tf:
        j = int(np.argmin(np.abs(t_arr - tf)))
        metrics["tracking_error_at_tf"] = float(tracking[j])
        metrics["observer_error_at_tf"] = float(obs_err[j])
    if kind == "practical":
        metrics["omega_radius"] = None if design.omega_radius is None else float(design.omega_radius)
        gamma = float(design.gamma)
        if lyapunov and np.isfinite(gamma) and gamma > 0:
            lmin = min(np.linalg.eigvalsh(design.Pc)[0], float(design.c) * np.linalg.eigvalsh(design.P0)[0])
            metrics["omega_radius_run"] = float(2 * design.delta * np.sqrt(V[0]) * (design.delta / T) ** (gamma / 2)
                                                / (b * np.sqrt(lmin)))
            if metrics["tracking_error_at_tf"] is not None:
                metrics["within_omega"] = bool(metrics["tracking_error_at_tf"] <= metrics["omega_radius_run"])

    info = {"method": method_label, "t_end": t_end, "rtol": rtol,
            "atol": atol.tolist() if np.ndim(atol) else atol, "axis": gain.axis,
            "nfev": loop.nfev, "n_steps": n_steps,
            "njev": loop.njev, "nlu": nlu, "n_restarts": len(restarts), "wall_time": _time.perf_counter() - wall0,
            "integration_time": integration_time, "model_time": loop.model_time,
            "b": b, "kappa_decay": ka, "kappa_growth": kb, "bound_label": bound_label,
            "design_certified": bool(design.certified), "design_failed": list(design.failed),
            "sensitivity": model.describe() if kind != "state_feedback" else "not used (u_k_1)",
            "plant": plant.name, "n": n, "N": N, "t_margin": (T - t_stop) if reason == "prescribed_time" else None}
    arrays = dict(t=t_arr, tau=gain.tau_of(t_arr), alpha=alpha, r=b * alpha, x=X.copy(),
                  xhat=None if Xh is None else Xh.copy(), u=u, theta=th, V=V, dV_dtau=dV,
                  V_bound_rate=bound_rate, dV_scale=scale, tracking_error=tracking, observer_error=obs_err)
    for v in arrays.values():
        _readonly(v)
    success = reason in ("t_end", "prescribed_time")
    return SimulationResult(protocol=kind, **arrays, t_stop=t_final, stop_reason=reason, stop_message=msg,
                            success=success, metrics=metrics, info=info)


def benchmark_inputs(design, seed=0):
    """The benchmark runs' plant, initial state and sensitivity for a design's problem.

    A linear plant (:class:`IntegratorChain` without F), the leader at rest at
    the origin, followers' initial states uniform in [-1, 1] (seeded),
    ``theta_k = 1 + kappa_k |sin(10 t)|`` with ``|kappa_k| = delta_theta_k / 2``
    of alternating signs.

    Returns
    -------
    plant : IntegratorChain
    x0 : (N + 1, n) ndarray
    theta : SinusoidalSensitivity
    """
    pb = design.problem
    N, n = pb.N, pb.n
    x0 = np.zeros((N + 1, n))
    x0[1:] = np.random.default_rng(seed).uniform(-1.0, 1.0, size=(N, n))
    signs = np.where(np.arange(N) % 2 == 0, 1.0, -1.0)
    theta = SinusoidalSensitivity(np.concatenate([[0.0], 0.5 * pb.delta_theta * signs]), frequency=10.0)
    return IntegratorChain(n, N), x0, theta


def benchmark_row(design, *, t_end=5.0, plant=None, x0=None, theta=None, seed=0, **kwargs):
    """Time one :func:`simulate` run, for benchmark tables (``benchmarks/bench_simulate.py``,
    ``benchmarks/bench_scale.py``).

    Defaults for plant, x0 and theta: :func:`benchmark_inputs` (with ``seed``).

    Returns
    -------
    dict
        ``table = "simulation"``, N, n, t_end, ``time_s`` (also under
        ``"time (s)"``), ``peak_mb`` (max RSS of the process, also ``"peak MB"``),
        stop_reason, method, nfev, njev, ``integration_s`` and ``model_s``
        (``info["integration_time"]``, ``info["model_time"]``), n_samples,
        tracking errors.
    """
    import resource

    pb = design.problem
    N, n = pb.N, pb.n
    default_plant, default_x0, default_theta = benchmark_inputs(design, seed)
    plant = default_plant if plant is None else plant
    x0 = default_x0 if x0 is None else x0
    theta = default_theta if theta is None else theta
    t0 = _time.perf_counter()
    res = simulate(design, plant, x0=x0, theta=theta, t_end=t_end, **kwargs)
    dt = _time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return {"table": "simulation", "N": N, "n": n, "protocol": res.protocol, "t_end": float(t_end),
            "time_s": dt, "time (s)": dt, "peak_mb": peak, "peak MB": peak, "stop_reason": res.stop_reason,
            "t_stop": res.t_stop, "method": res.info["method"], "nfev": res.info["nfev"], "njev": res.info["njev"],
            "integration_s": res.info["integration_time"], "model_s": res.info["model_time"],
            "n_samples": int(res.t.size), "tracking_error_initial": res.metrics["tracking_error_initial"],
            "tracking_error_final": res.metrics["tracking_error_final"], "peak_abs_u": res.metrics["peak_abs_u"]}
