"""Sensor-sensitivity models ``theta_k(t)`` of Assumption 2, agents 0..N (leader first).

A model gives the sensitivities of the measured outputs ``y_k = theta_k x_{k,1}``
of (model) that the observers (observer) see. :func:`as_sensitivity_model`
turns what :func:`~lmi_ptc.simulation.simulate` accepts as ``theta`` (a model,
a callable, a constant) into a model.
"""

import numpy as np

from .._validation import (finite_array, nonnegative_real, positive_int, positive_real,
                           readonly, real_array, sensitivity_errors)
from ..exceptions import ModelError, SensitivityError
from ..paper import PAPER
from ..tolerances import MAX_RESTARTS

__all__ = [
    "SensitivityModel",
    "ConstantSensitivity",
    "SinusoidalSensitivity",
    "PiecewiseConstantSensitivity",
    "AdversarialSensitivity",
    "SampledAdversarialSensitivity",
    "paper_sensitivity",
    "as_sensitivity_model",
    "PAPER_SENSITIVITY_FREQUENCY",
]

#: Default hold of :class:`SampledAdversarialSensitivity`, in tau: 1382 holds over a run of
#: (alpha-t) to its default stop (tau = ln 1e6).
ADVERSARY_HOLD = 0.01

#: ``omega`` of the example's ``theta_k(t) = 1 + kappa_k |sin(omega t)|``, rad/s (Section
#: "Simulations").
PAPER_SENSITIVITY_FREQUENCY = 10.0


def _per_agent(value, N, name, leader_default):
    """Broadcast a scalar / (N,) followers / (N + 1,) all-agents vector to (N + 1,)."""
    arr = finite_array(value, name)
    if arr.ndim == 0:
        out = np.full(N + 1, float(arr))
        out[0] = leader_default
        return out
    if arr.shape == (N,):
        return np.concatenate([[leader_default], arr])
    if arr.shape == (N + 1,):
        return arr.copy()
    raise ModelError(f"{name} must be a scalar, ({N},) (followers) or ({N + 1},) "
                     f"(agents 0..N, leader first); got shape {arr.shape}")


class SensitivityModel:
    """Sensor sensitivity ``theta_k(t)`` of agents 0..N (leader first), Assumption 2.

    The analysis assumes the leader's sensitivity is exactly 1 (its error
    enters (30) through ``theta_0 x_{0,1}`` and is not covered by any bound);
    the models below fix ``theta_0 = 1`` unless told otherwise, and
    :func:`~lmi_ptc.simulation.simulate` warns
    (:class:`~lmi_ptc.exceptions.SimulationWarning`) when it is not 1.

    Subclasses implement :meth:`values`; they may declare the largest
    deviation ``|theta_k - 1|`` (:meth:`declared_deviation`) that
    :func:`~lmi_ptc.simulation.simulate` checks against the design's
    ``delta_theta`` before integrating, and times of discontinuity
    (:meth:`breakpoints`) at which the integrator is restarted.
    """

    #: True when theta depends on the state (the adversarial model).
    state_dependent = False
    #: True when theta is constant between :meth:`breakpoints` (``simulate(method="expm")``
    #: propagates such a loop exactly).
    piecewise_constant = False

    def values(self, t, N):
        """``theta(t)``, shape (N + 1,)."""
        raise NotImplementedError

    def values_batch(self, t, N):
        """``theta`` at several times, shape (len(t), N + 1)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        values = [self.values(float(ti), N) for ti in t]
        return np.array(values, dtype=float).reshape(t.size, N + 1)

    def declared_deviation(self, N):
        """Largest ``|theta_k(t) - 1|`` over all t, shape (N + 1,), or None if unknown."""
        return None

    def breakpoints(self, t0, t1):
        """Times in (t0, t1) where theta jumps (default none)."""
        return np.empty(0)

    def restarts(self, gain, t_stop):
        """The times in (0, t_stop) at which a run restarts (:meth:`breakpoints`; ``gain``, the
        run's :class:`~lmi_ptc.simulation.closed_loop.GainSchedule`, is for models whose
        switches are set in tau)."""
        return self.breakpoints(0.0, t_stop)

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

    piecewise_constant = True

    def __init__(self, theta=1.0):
        self._theta = finite_array(theta, "theta")
        if self._theta.ndim > 1:
            raise ModelError(f"theta must be a scalar or a 1-d array; "
                             f"got shape {self._theta.shape}")
        if np.any(self._theta <= 0):
            raise SensitivityError(f"theta must be > 0; got {self._theta.tolist()}")
        self._cache = {}

    def values(self, t, N):
        if N not in self._cache:
            self._cache[N] = readonly(_per_agent(self._theta, N, "theta", 1.0))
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

    def __init__(self, amplitudes, frequency=PAPER_SENSITIVITY_FREQUENCY):
        self._amp = finite_array(amplitudes, "amplitudes")
        if self._amp.ndim != 1:
            raise ModelError(f"amplitudes must be a 1-d array; got shape {self._amp.shape}")
        if np.any(np.abs(self._amp) >= 1):
            raise SensitivityError(f"amplitudes must lie in (-1, 1) so that theta > 0; "
                                   f"got {self._amp.tolist()}")
        self.frequency = positive_real(frequency, "frequency")
        self._cache = {}

    def _amp_for(self, N):
        if N not in self._cache:
            self._cache[N] = readonly(_per_agent(self._amp, N, "amplitudes", 0.0))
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
    """The example's ``theta_k(t) = 1 + kappa_k |sin(10 t)|``,
    ``kappa = PAPER["sensitivity_amplitudes"]`` (:mod:`lmi_ptc.paper`)."""
    return SinusoidalSensitivity(PAPER["sensitivity_amplitudes"],
                                 frequency=PAPER_SENSITIVITY_FREQUENCY)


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

    #: Pieces drawn per generator (one generator per block of pieces).
    _BLOCK = 1024
    piecewise_constant = True

    def __init__(self, delta_theta, period=0.1, seed=0):
        self._dth = sensitivity_errors(delta_theta)
        self.period = positive_real(period, "period")
        self.seed = positive_int(seed, "seed", minimum=0)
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
        """The jumps in (t0, t1); at most ``MAX_RESTARTS`` (the integrator restarts at each)."""
        pieces = (t1 - t0) / self.period
        if pieces > MAX_RESTARTS:
            raise SensitivityError(
                f"period = {self.period:.3g} makes ~{pieces:.3g} constant pieces over "
                f"[{t0:g}, {t1:g}], each an integrator restart; at most {MAX_RESTARTS} "
                "(lmi_ptc.tolerances.MAX_RESTARTS): choose a longer period")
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
        self._dth = None if delta_theta is None else sensitivity_errors(delta_theta)
        self.smoothing = nonnegative_real(smoothing, "smoothing")

    def deviation(self, N, default):
        """``|theta_k - 1|`` of agents 0..N: the given half-widths, else ``default`` (N,)."""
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
        smoothing = f", smoothing {self.smoothing:g}" if self.smoothing else ""
        return "adversarial (maximizes dV/dtau)" + smoothing


class SampledAdversarialSensitivity(AdversarialSensitivity):
    """The adversary sampled and held: theta chosen as by :class:`AdversarialSensitivity` at
    ``tau = 0, h, 2 h, ...`` and held until the next.

    At each hold time the maximizer ``theta_k = 1 + dtheta_k sign(g_k)`` of ``dV/dtau`` at the
    state of that instant is taken, and kept constant until the next hold time: an admissible,
    piecewise-constant theta of Assumption 2, so every certificate of the box must hold along
    the run. It is the continuous adversary's sample-and-hold version (closer to it as h
    shrinks, without the chattering that makes the continuous one slow to integrate), and the loop
    between hold times is linear without F, so ``simulate(method="expm")`` propagates it exactly.

    Parameters
    ----------
    delta_theta : float or (N,) array_like, optional
        Followers' half-widths; default the design's ``problem.delta_theta``.
    hold : float
        The hold ``h`` in tau (of (time-transformation), or the integral of alpha_0 for
        (alpha0-t)); default ``ADVERSARY_HOLD``.

    Notes
    -----
    It is weaker than the continuous adversary, and is not a worst case: on the example's
    Theorem 3 design it lets the loop converge at boxes where the continuous one does not
    (``docs/findings.md`` 14).
    """

    piecewise_constant = True

    def __init__(self, delta_theta=None, hold=ADVERSARY_HOLD):
        super().__init__(delta_theta)
        self.hold = positive_real(hold, "hold")

    def restarts(self, gain, t_stop):
        """The hold times in (0, t_stop), uniform in tau; at most ``MAX_RESTARTS``."""
        h = self.hold
        tau_stop = float(gain.tau_of(t_stop))
        if tau_stop / h > MAX_RESTARTS:
            raise SensitivityError(
                f"hold = {h:.3g} makes ~{tau_stop / h:.3g} holds over tau in [0, {tau_stop:.4g}], "
                f"each an integrator restart; at most {MAX_RESTARTS} "
                "(lmi_ptc.tolerances.MAX_RESTARTS): choose a longer hold")
        t = gain.t_of_tau(h * np.arange(1, int(np.ceil(tau_stop / h)) + 1))
        return t[(t > 0) & (t < t_stop)]

    def describe(self):
        return f"adversarial (maximizes dV/dtau), sampled and held over tau steps of {self.hold:g}"


class _CallableSensitivity(SensitivityModel):
    """A user's ``theta(t) -> (N + 1,)``."""

    def __init__(self, func):
        self._func = func

    def values(self, t, N):
        out = real_array(self._func(t), "theta(t)", SensitivityError, copy=False)
        if not np.all(np.isfinite(out)):
            k = int(np.flatnonzero(~np.isfinite(out.ravel()))[0])
            raise SensitivityError(f"theta(t) returned {out.ravel()[k]} at t = {t:.6g} "
                                   f"(entry {k}); a sensitivity must be a finite number")
        if out.shape != (N + 1,):
            raise ModelError(f"theta(t) must return shape ({N + 1},) (agents 0..N, leader first); "
                             f"got {out.shape}")
        return out

    def describe(self):
        return f"callable {getattr(self._func, '__name__', repr(self._func))}"


def as_sensitivity_model(theta):
    """The :class:`SensitivityModel` of :func:`~lmi_ptc.simulation.simulate`'s ``theta``.

    None is exact sensitivity (``theta = 1``); a model is used as is; a callable is
    ``theta(t) -> (N + 1,)``; anything else is a constant (:class:`ConstantSensitivity`).
    """
    if theta is None:
        return ConstantSensitivity(1.0)
    if isinstance(theta, SensitivityModel):
        return theta
    if callable(theta):
        return _CallableSensitivity(theta)
    return ConstantSensitivity(theta)
