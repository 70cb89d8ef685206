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

Integrators
-----------
Integration is stiff (the observer and consensus rates are ``~ r``, up to
``b / delta`` and beyond). ``method="auto"`` (default) runs ODEPACK's LSODA
(:func:`scipy.integrate.odeint`) with the analytic Jacobian, dense for small
systems and banded (agents in reverse Cuthill-McKee order, each agent's
``x_k, xhat_k`` together) for large ones whose graph allows a narrow band;
otherwise scipy's BDF with the analytic sparse (CSC) Jacobian. Radau, BDF and
SUNDIALS CVODE (the optional package scikit-sundae) can be chosen explicitly, and so can
``method="expm"``: the linear loop (no F) under a piecewise-constant theta propagated exactly
by matrix exponentials (``exact``). With numba installed (``pip install "lmi_ptc[fast]"``) the
right-hand side of a small linear loop is compiled (``compiled``): the adversarial runs, whose
right-hand side LSODA evaluates some 10^5 times, take a fifth of the time.
Every step is checked for divergence on the step-by-step path; a failed LSODA
or CVODE segment is repeated step by step so that the failure is located.

Modules
-------
===============  =============================================================================
``run``          :func:`simulate`, a short driver over named phases
``plants``       :class:`IntegratorChain` (model) and :func:`robot_manipulators` (model-robot)
``sensitivity``  the sensor-sensitivity models of Assumption 2
``closed_loop``  internal: gain schedule, state layouts, right-hand side and Jacobian, V
``integrators``  internal: the table of integrators, one entry per method
``exact``        internal: the exact propagation of the linear loop (``method="expm"``)
``compiled``     internal: the right-hand side compiled by numba (the extra ``lmi_ptc[fast]``)
``dopri``        internal: an explicit Dormand-Prince integrator compiled by numba (``"dopri"``)
``result``       :class:`SimulationResult` and :class:`LyapunovCheck`
``plot``         the figure of a run (fig-state-4)
``benchmark``    the inputs and timing rows of the benchmark tables
===============  =============================================================================

What the simulation shows about the paper's error system (30)/(33), which omits two
terms of the real loop, is written up in ``docs/findings.md``.

References
----------
Paper equations (model), (alpha-t), (time-transformation), (u_k_1), (observer),
(29), (30), (32), (33), (35), (dV-2), (dV-final), (alpha0-t), (dV-O), (dV-O-2),
(omega), (59-1), (model-robot).
"""
from .._lazy import lazy_names

#: Where each public name lives, imported on first use (lmi_ptc._lazy).
_WHERE = {
    "SimulationWarning": "..exceptions",
    "DEFAULT_T_MARGIN": "..tolerances", "DIVERGENCE_LIMIT": "..tolerances",
    "LYAPUNOV_RTOL": "..tolerances", "SENSITIVITY_ATOL": "..tolerances",
    "benchmark_inputs": ".benchmark", "benchmark_row": ".benchmark",
    "IntegratorChain": ".plants", "robot_manipulators": ".plants",
    "LyapunovCheck": ".result", "SimulationResult": ".result",
    "simulate": ".run",
    "AdversarialSensitivity": ".sensitivity", "ConstantSensitivity": ".sensitivity",
    "PiecewiseConstantSensitivity": ".sensitivity", "SensitivityModel": ".sensitivity",
    "SampledAdversarialSensitivity": ".sensitivity",
    "SinusoidalSensitivity": ".sensitivity", "paper_sensitivity": ".sensitivity",
}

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
    "SampledAdversarialSensitivity",
    "paper_sensitivity",
    "LyapunovCheck",
    "SimulationResult",
    "simulate",
    "benchmark_inputs",
    "benchmark_row",
]

__getattr__, __dir__ = lazy_names(__name__, _WHERE)
