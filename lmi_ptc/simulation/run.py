""":func:`simulate`: the real closed loop of a prescribed-time consensus design, phase by phase.

The driver checks its inputs, fixes the stop time and the gain schedule ((alpha-t) in the tau of
(time-transformation), or (alpha0-t) in t), checks the sensitivities against the design's
bounds, lays out the samples and restarts, lets :mod:`~lmi_ptc.simulation.integrators` choose
the integrator, integrates the segments, evaluates u, theta, V of (35) and dV/dtau along the
trajectory, and gathers the metrics into a :class:`~lmi_ptc.simulation.SimulationResult`.
"""

from dataclasses import dataclass
import time
from typing import Optional
import warnings

import numpy as np

from .._progress import reporter
from .._validation import (finite_array, flag, memory_budget, one_of, positive_int, positive_real,
                           progress_option, readonly)
from ..design import OutputFeedbackDesign, PracticalDesign, StateFeedbackDesign
from ..exceptions import ModelError, SensitivityError, SimulationWarning
from ..tolerances import (DEFAULT_T_MARGIN, DIVERGENCE_LIMIT, GAIN_OVERFLOW_CAP,
                          INITIAL_LAYER_START, INITIAL_LAYER_WIDTHS, SENSITIVITY_ATOL,
                          SIMULATION_PROGRESS_STEPS, THETA_PROBE_POINTS)
from .closed_loop import ClosedLoop, GainSchedule, lyapunov_rates
from .metrics import check_leader, consensus, decay_bound, run_metrics
from .integrators import METHODS, StepControl, choose_integrator, integrate_segment
from .plants import IntegratorChain
from .result import SimulationResult
from .sensitivity import AdversarialSensitivity, as_sensitivity_model

__all__ = ["simulate"]

#: Samples evaluated together in the post-processing (bounds its temporary arrays).
_CHUNK = 256
#: The stop reasons of a run that reached its stop time (``SimulationResult.success``).
_REACHED = ("t_end", "prescribed_time")
#: Warnings of a phase point at the caller of simulate: simulate -> phase -> warn.
_PHASE_STACKLEVEL = 3


@dataclass(frozen=True)
class _Inputs:
    """simulate's checked arguments."""

    design: object
    plant: IntegratorChain
    kind: str
    b: float
    x0: np.ndarray
    xhat0: Optional[np.ndarray]
    t_end: float
    method: str
    rtol: float
    atol: object
    n_points: int
    max_steps: int
    max_step: float
    enforce_bounds: bool
    lyapunov: bool

    @property
    def observer(self):
        return self.kind != "state_feedback"

    @property
    def problem(self):
        return self.design.problem

    def check_memory(self, n_samples, what):
        """Refuse ``n_samples`` samples whose arrays would not fit in the memory budget."""
        N, n = self.problem.N, self.problem.n
        states = (N + 1) * n * (2 if self.observer else 1)
        # z per sample, gathered and copied into the result's x (and xhat); u, theta; scalars
        per_sample = 8 * (3 * states + 2 * (N + 1) + 16)
        memory_budget(float(n_samples) * per_sample,
                      f"{what}: ~{n_samples:.3g} samples of {states} states each")

    def initial_state(self):
        """z(0) = [x0; xhat0] (agent-major), or x0 for state feedback."""
        if self.observer:
            return np.concatenate([self.x0.ravel(), self.xhat0.ravel()])
        return self.x0.ravel().copy()


@dataclass(frozen=True)
class _Stop:
    """Why the run stopped: ``reason`` (SimulationResult.stop_reason) and a sentence."""

    reason: str
    message: str


# -- check inputs ------------------------------------------------------------------------------

def _classify(design):
    from ..robust import RobustDesign
    if isinstance(design, PracticalDesign) or (isinstance(design, RobustDesign)
                                               and design.is_practical):
        return "practical"
    if isinstance(design, RobustDesign):
        if design.P is None:
            raise ModelError("the robust design has no certified P (design.notes say why), or "
                             "it was loaded from a file saved without its matrices "
                             "(matrices=False)")
        return "output_feedback"
    if isinstance(design, OutputFeedbackDesign):
        return "output_feedback"
    if isinstance(design, StateFeedbackDesign):
        return "state_feedback"
    raise ModelError(f"design must be a StateFeedbackDesign, OutputFeedbackDesign, "
                     f"PracticalDesign or a lmi_ptc.robust design; got {type(design).__name__}")


def _state_atol(value, n):
    """atol of :func:`simulate`: a positive float, or an (n,) array of positive per-state values."""
    if np.ndim(value) == 0:
        return positive_real(value, "atol")
    a = finite_array(value, "atol", writable=True)
    if a.shape != (n,) or np.any(a <= 0):
        raise ModelError(f"atol must be a positive number or {n} positive numbers (one per state "
                         f"of an agent); got {value!r}")
    return a


def _agent_states(value, name, N, n, what):
    """A checked (N + 1, n) array of states."""
    arr = finite_array(value, name, writable=True)
    if arr.shape != (N + 1, n):
        raise ModelError(f"{name} must have shape ({N + 1}, {n}) ({what}); got {arr.shape}")
    return arr


def _check_design_and_plant(design, plant):
    """The protocol of the design, after checking the plant and the design's gain."""
    kind = _classify(design)
    design.lyapunov   # a design loaded without its matrices is refused here, before the run
    if not isinstance(plant, IntegratorChain):
        raise ModelError(f"plant must be a lmi_ptc.simulation.IntegratorChain (e.g. "
                         f"robot_manipulators()); got {type(plant).__name__}")
    pb = design.problem
    if plant.n != pb.n or plant.N != pb.N:
        raise ModelError(f"the design is for n = {pb.n}, N = {pb.N} followers but the plant has "
                         f"n = {plant.n}, N = {plant.N} followers")
    b = float(design.b)
    if not np.isfinite(b) or b <= 0:
        raise ModelError(f"the design's gain b = {b!r} is not a finite positive number")
    return kind, b


def _check_inputs(design, plant, x0, xhat0, t_end, method, rtol, atol, n_points, steps,
                  flags):
    """simulate's arguments checked, in the order of its documentation (``steps`` is
    ``(max_step, max_steps)``, ``flags`` ``(enforce_bounds, lyapunov)``)."""
    kind, b = _check_design_and_plant(design, plant)
    N, n = design.problem.N, design.problem.n
    x0 = _agent_states(x0, "x0", N, n, "agents 0..N, leader first, n states")
    if kind != "state_feedback":
        xhat0 = (np.zeros_like(x0) if xhat0 is None
                 else _agent_states(xhat0, "xhat0", N, n, "leader first"))
    elif xhat0 is not None:
        warnings.warn("xhat0 is ignored: state feedback (u_k_1) has no observer",
                      SimulationWarning, stacklevel=_PHASE_STACKLEVEL)
        xhat0 = None
    inputs = _Inputs(design=design, plant=plant, kind=kind, b=b, x0=x0, xhat0=xhat0,
                     t_end=positive_real(t_end, "t_end"), method=one_of(method, "method", METHODS),
                     rtol=positive_real(rtol, "rtol"), atol=_state_atol(atol, n),
                     n_points=positive_int(n_points, "n_points", minimum=2),
                     max_step=positive_real(steps[0], "max_step", allow_inf=True),
                     max_steps=positive_int(steps[1], "max_steps"),
                     enforce_bounds=flag(flags[0], "enforce_bounds"),
                     lyapunov=flag(flags[1], "lyapunov"))
    # the default grid: n_points in t, n_points // 2 in tau, n_points // 4 in the initial layer
    inputs.check_memory(1.75 * inputs.n_points, f"n_points = {inputs.n_points}")
    return inputs


# -- stop time and gain schedule ---------------------------------------------------------------

def _stop_time(inputs, t_margin):
    """The gain schedule, the stop time and why the run stops there (unless it fails)."""
    design, b, t_end = inputs.design, inputs.b, inputs.t_end
    T, n = inputs.problem.T, inputs.problem.n
    if inputs.kind == "practical":
        gain = GainSchedule(b, T, t_f=float(design.t_f), delta=float(design.delta))
        return gain, t_end, _Stop("t_end", f"reached t_end = {t_end:g}")
    gain = GainSchedule(b, T)
    t_margin = DEFAULT_T_MARGIN * T if t_margin is None else positive_real(t_margin, "t_margin")
    if t_margin >= T:
        raise ModelError(f"t_margin must be < T = {T:g}; got {t_margin:g}")
    # keep r^{n+1} and its products far from overflow
    r_cap = GAIN_OVERFLOW_CAP ** (1.0 / (n + 1))
    t_margin = max(t_margin, b / r_cap)
    if T - t_margin == T:
        raise ModelError(f"t_margin = {t_margin:.3g} is below the resolution of T = {T:g} "
                         f"(T - t_margin rounds to T; doubles near T are {np.spacing(T):.3g} "
                         "apart); give a larger t_margin")
    if t_end < T - t_margin:
        return gain, t_end, _Stop("t_end", f"reached t_end = {t_end:g}")
    msg = (f"stopped at t = T - {t_margin:.3g} = {T - t_margin:.16g} "
           f"(tau = {gain.s_of(T - t_margin):.4g}): the gain r = b/(T - t) of (alpha-t) is "
           f"unbounded at T = {T:g}")
    if t_end > T:
        msg += f"; t_end = {t_end:g} was not reached"
    return gain, T - t_margin, _Stop("prescribed_time", msg)


# -- sensitivity checks ------------------------------------------------------------------------

def _check_theta_bounds(values, dev_allowed, where, enforce, stacklevel):
    """values: (..., N + 1); follower k must satisfy |theta_k - 1| <= dtheta_k.

    ``stacklevel`` is that of a warning issued by the caller (this function adds its own frame).
    """
    dev = np.abs(np.asarray(values)[..., 1:] - 1.0)
    excess = dev - dev_allowed
    if np.any(excess > SENSITIVITY_ATOL):
        idx = np.unravel_index(np.argmax(excess), excess.shape)
        k = int(idx[-1])
        msg = (f"theta of follower {k + 1} (agent index {k + 1}, leader = 0) {where} deviates "
               f"from 1 by {float(dev[idx]):.6g}, beyond its bound delta_theta[{k}] = "
               f"{float(dev_allowed[k]):.6g} of the design's problem (Assumption 2); pass "
               f"enforce_bounds=False to simulate it anyway")
        if enforce:
            raise SensitivityError(msg)
        warnings.warn(msg, SimulationWarning, stacklevel=stacklevel + 1)


def _sensitivity(inputs, theta, t_stop):
    """The sensitivity model and the adversary's deviations, checked against Assumption 2."""
    model = as_sensitivity_model(theta)
    pb, enforce, level = inputs.problem, inputs.enforce_bounds, _PHASE_STACKLEVEL
    if inputs.kind == "state_feedback":
        if theta is not None:
            warnings.warn("theta does not enter the state-feedback protocol (u_k_1); it is only "
                          "recorded", SimulationWarning, stacklevel=_PHASE_STACKLEVEL)
        return model, np.zeros(pb.N + 1)
    if isinstance(model, AdversarialSensitivity):
        dev = model.deviation(pb.N, pb.delta_theta)
        _check_theta_bounds(1.0 + dev, pb.delta_theta, "(adversarial range)", enforce, level)
        return model, dev
    declared = model.declared_deviation(pb.N)
    if declared is not None:
        _check_theta_bounds(1.0 + np.asarray(declared), pb.delta_theta, "(declared range)",
                            enforce, level)
    probe = np.linspace(0.0, t_stop, THETA_PROBE_POINTS)
    vals = np.array([model.values(tt, pb.N) for tt in probe])
    if np.any(vals <= 0):
        raise SensitivityError("theta must stay > 0")
    _check_theta_bounds(vals, pb.delta_theta, "(sampled)", enforce, level)
    if np.any(np.abs(vals[:, 0] - 1.0) > SENSITIVITY_ATOL):
        warnings.warn("the leader's sensitivity theta_0 is not 1; the analysis of (30) assumes "
                      "theta_0 = 1 and does not cover the resulting error", SimulationWarning,
                      stacklevel=_PHASE_STACKLEVEL)
    return model, None


# -- samples and restarts ----------------------------------------------------------------------

def _sample_grid(gain, t_stop, n_points, extra):
    """The default samples in s: uniform in t (and in tau), the initial layer, ``extra``."""
    t_grid = np.linspace(0.0, t_stop, n_points)
    if gain.axis == "tau":
        s_stop = gain.s_of(t_stop)
        s_grid = np.concatenate([gain.s_of(t_grid[:-1]),
                                 np.linspace(0.0, s_stop, max(n_points // 2, 2)), [s_stop]])
    else:
        s_stop = t_stop
        s_grid = t_grid
    s_extra = np.asarray([gain.s_of(t) for t in extra if 0 < t < t_stop], dtype=float)
    # the initial layer: the observers converge on the time scale 1/r(0) = T/b (1/b in tau)
    width = (1.0 if gain.axis == "tau" else gain.T) / gain.b
    lo, hi = INITIAL_LAYER_START * width, min(INITIAL_LAYER_WIDTHS * width, s_stop)
    s_layer = np.geomspace(lo, hi, max(n_points // 4, 2)) if hi > lo else np.empty(0)
    s = np.unique(np.concatenate([s_grid, s_extra, s_layer, [0.0, s_stop]]))
    return s[(s >= 0) & (s <= s_stop)], s_stop


def _samples(inputs, gain, model, t_stop, t_eval):
    """Samples (in s), segment bounds (in s) and restart times (in t).

    The gain of (alpha0-t) is continuous at t_f (only its slope jumps), so the integrator steps
    across t_f (a restart there would begin again with tiny steps at the largest gain b/delta);
    t_f is a sample. Jumps of theta restart it.
    """
    restarts = sorted(set(float(v) for v in model.restarts(gain, t_stop)))
    at_tf = inputs.kind == "practical" and 0 < gain.t_f < t_stop
    extra = list(restarts) + ([gain.t_f] if at_tf else [])
    if t_eval is None:
        s_samples, s_stop = _sample_grid(gain, t_stop, inputs.n_points, extra)
    else:
        te = finite_array(t_eval, "t_eval")
        if te.ndim != 1 or te.size < 1 or np.any(np.diff(te) <= 0) or te[0] < 0 or te[-1] > t_stop:
            raise ModelError(f"t_eval must be strictly increasing in [0, {t_stop:.12g}]")
        inputs.check_memory(te.size, f"t_eval of {te.size} times")
        s_stop = gain.s_of(t_stop)
        s_samples = np.unique(np.concatenate([[gain.s_of(t) for t in te], [0.0, s_stop],
                                              [gain.s_of(t) for t in extra]]))
    s_bounds = [0.0] + [gain.s_of(t) for t in restarts] + [s_stop]
    return s_samples, s_bounds, restarts


# -- integrate the segments --------------------------------------------------------------------

def _early_stop(segment, plan, gain, max_steps, note):
    """The stop of a segment that did not finish."""
    at = f"t = {gain.t_of(segment.s_last):.6g}"
    if segment.status == "diverged":
        return _Stop("diverged", f"a state exceeded {DIVERGENCE_LIMIT:.0e} in magnitude or became "
                                 f"non-finite at {at}")
    if segment.status == "max_steps":
        return _Stop("max_steps", f"max_steps = {max_steps} integration steps taken by {at}")
    if plan.fallback == plan.method:
        return _Stop("solver_failure", f"{plan.method} failed at {at}: {segment.message}")
    return _Stop("solver_failure",
                 f"{plan.method} did not finish the segment (in {gain.axis}: {note}); repeated "
                 f"step by step with scipy's {plan.fallback}, which failed at {at}: "
                 f"{segment.message}")


def _integrate(plan, inputs, gain, s_samples, s_bounds, stop):
    """Integrate segment by segment (restarting at each bound); stop at the first that fails.

    Returns the samples S and states Z (agent-major, z(0) included, no duplicate times), the
    step and LU counts, the stop and the seconds spent integrating.
    """
    control = StepControl(inputs.rtol, plan.state_atol(inputs.atol, inputs.problem.n),
                          inputs.max_step)
    z = inputs.initial_state()
    S_out, Z_out, nlu, n_steps = [], [], 0, 0
    started = time.perf_counter()
    for s0, s1 in zip(s_bounds[:-1], s_bounds[1:]):
        if s1 <= s0:
            continue
        seg = s_samples[(s_samples > s0) & (s_samples <= s1)]
        seg = np.unique(np.concatenate([seg, [s1]]))
        if plan.loop.sampled:
            plan.loop.hold(s0, z)
        y0 = z if plan.perm is None else z[plan.perm]
        budget = inputs.max_steps - (n_steps or 0)
        segment, note = integrate_segment(plan, s0, s1, y0, seg, control, budget)
        n_steps = None if segment.steps is None or n_steps is None else n_steps + segment.steps
        nlu += segment.nlu
        seg_y = plan.to_agents(segment.y)
        S_out.append(segment.s)
        Z_out.append(seg_y)
        if segment.status != "finished":
            stop = _early_stop(segment, plan, gain, inputs.max_steps, note)
            break
        z = seg_y[-1]
    integration_time = time.perf_counter() - started
    S = np.concatenate([[0.0]] + S_out)
    Z = np.concatenate([inputs.initial_state()[None, :]] + Z_out)
    S, idx = np.unique(S, return_index=True)   # drop duplicate times at restarts
    return S, Z[idx], n_steps, nlu, stop, integration_time


class _ProgressWatch:
    """Called by the closed loop's right-hand side with the integration variable s: reports the
    share of the run's samples passed (the furthest s seen: the integrators try steps ahead of
    the last accepted one), so the initial layer's log-spaced samples, where the integrator
    works hardest, count as much as the rest. A callback that raised (a user's cancel) raises
    again at the next call, so no fallback integrator repeats the segment."""

    def __init__(self, report, gain, s_samples):
        self.report, self.gain = report, gain
        self.samples = s_samples[s_samples > 0]
        self.of = f" of {gain.t_of(self.samples[-1]):.4g}"
        self.next = self._threshold(1)
        self.failed = None

    def _threshold(self, done):
        """The least s at which ``done`` steps are reported (inf from the last on)."""
        if done >= self.report.total:
            return np.inf
        count = -(-done * self.samples.size // self.report.total)   # ceil
        return self.samples[count - 1]

    def __call__(self, s):
        if self.failed is not None:
            raise self.failed
        if s < self.next:
            return
        passed = int(np.searchsorted(self.samples, s, side="right"))
        # the last step is the end of the integration (Reporter.finish), not its last sample
        done = min(passed * self.report.total // self.samples.size, self.report.total - 1)
        self.next = self._threshold(done + 1)
        try:
            self.report.advance(done, f"t = {self.gain.t_of(self.samples[passed - 1]):.4g}"
                                + self.of)
        except BaseException as exc:
            self.failed = exc
            raise


def _integrate_reporting(report, plan, inputs, gain, s_samples, s_bounds, stop):
    """:func:`_integrate`, its closed loop's right-hand side reporting to ``report``."""
    loop = plan.loop
    loop.watch = None if report.silent else _ProgressWatch(report, gain, s_samples)
    try:
        out = _integrate(plan, inputs, gain, s_samples, s_bounds, stop)
    finally:
        loop.watch = None
    S, stop = out[0], out[4]
    message = f"integrated to t = {gain.t_of(S[-1]):.6g} ({stop.reason})"
    if stop.reason in _REACHED:
        report.advance(report.total, message)
    else:
        report.finish(message)   # the bar shows the steps taken
    return out


# -- post-process: u, theta, V, dV/dtau --------------------------------------------------------

@dataclass(frozen=True)
class _Trajectory:
    """The samples of a run and what is evaluated along them."""

    t: np.ndarray
    alpha: np.ndarray
    X: np.ndarray
    Xh: Optional[np.ndarray]
    u: np.ndarray
    theta: np.ndarray
    V: np.ndarray
    dV: np.ndarray
    scale: np.ndarray
    tracking: np.ndarray
    observer_error: Optional[np.ndarray]


def _post_process(loop, inputs, model, gain, S, Z, lyapunov):
    """u, theta, V (35)/(12), dV/dtau and the errors at the samples (in chunks of _CHUNK)."""
    N, n, observer = inputs.problem.N, inputs.problem.n, inputs.observer
    M, na = S.size, N + 1
    t = np.array([gain.t_of(s) for s in S])
    X = Z[:, :na * n].reshape(M, na, n)
    Xh = Z[:, na * n:].reshape(M, na, n) if observer else None
    gains = np.array([gain.at(si) for si in S]).reshape(M, 4)
    alpha, dlog = gains[:, 1], gains[:, 2]
    u, th = np.zeros((M, na)), np.ones((M, na))
    V, dV, scale = (np.full(M, np.nan) for _ in range(3))
    with np.errstate(over="ignore", invalid="ignore"):
        for lo in range(0, M, _CHUNK):
            sl = slice(lo, min(lo + _CHUNK, M))
            Xhs = Xh[sl] if observer else X[sl]
            Xd, Xhd, us, ths = loop.evaluate(t[sl], alpha[sl], X[sl], Xhs)
            u[sl, 1:] = us
            if ths is not None:
                th[sl] = ths
            elif not isinstance(model, AdversarialSensitivity):
                th[sl] = model.values_batch(t[sl], N)
            if lyapunov:
                V[sl], dV[sl], scale[sl] = lyapunov_rates(inputs.design, observer, alpha[sl],
                                                          dlog[sl], X[sl], Xd, Xhs, Xhd)
    tracking = np.linalg.norm(X[:, 1:] - X[:, :1], axis=2).max(axis=1)
    obs_err = np.linalg.norm(X - Xh, axis=2).max(axis=1) if observer else None
    return _Trajectory(t, alpha, X, Xh, u, th, V, dV, scale, tracking, obs_err)


def _check_theta_used(inputs, model, traj):
    """The bound check of Assumption 2 on the theta the run actually used."""
    if inputs.observer and not isinstance(model, AdversarialSensitivity):
        _check_theta_bounds(traj.theta, inputs.problem.delta_theta, "(along the run)",
                            inputs.enforce_bounds, _PHASE_STACKLEVEL)


def _info(inputs, plan, loop, gain, bound, counts, times, restarts, model, t_margin):
    """SimulationResult.info."""
    design, kind = inputs.design, inputs.kind
    n_steps, nlu = counts
    wall_time, integration_time = times
    ka, kb, label = bound
    atol = inputs.atol
    sensitivity = model.describe() if kind != "state_feedback" else "not used (u_k_1)"
    return {"method": plan.label, "t_end": inputs.t_end, "rtol": inputs.rtol,
            "atol": atol.tolist() if np.ndim(atol) else atol, "axis": gain.axis,
            "nfev": loop.nfev, "n_steps": n_steps, "njev": loop.njev, "nlu": nlu,
            "n_restarts": len(restarts), "wall_time": wall_time,
            "integration_time": integration_time, "model_time": loop.model_time,
            "b": inputs.b, "kappa_decay": ka, "kappa_growth": kb, "bound_label": label,
            "design_certified": bool(design.certified), "design_failed": list(design.failed),
            "sensitivity": sensitivity, "plant": inputs.plant.name,
            "n": inputs.problem.n, "N": inputs.problem.N, "t_margin": t_margin}


# -- the driver --------------------------------------------------------------------------------

def simulate(design, plant, *, x0, xhat0=None, theta=None, t_end, t_margin=None, n_points=1001,
             t_eval=None, method="auto", rtol=1e-6, atol=1e-9, max_step=np.inf,
             max_steps=1_000_000, enforce_bounds=True, lyapunov=True, progress=None):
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
      ``alpha_0 = 1/(t_f + delta - t)`` before t_f and ``1/delta`` after (alpha0-t);
    * a design of :mod:`lmi_ptc.robust` (:func:`lmi_ptc.design_real_loop`, a
      :class:`~lmi_ptc.robust.RobustDesign` with a certified P): the observers and (32) with
      its b, the saturated gain for a :class:`~lmi_ptc.robust.RobustPracticalDesign`.

    V and the bound checked by :meth:`SimulationResult.check_lyapunov_decrease` are the
    design's own (``design.lyapunov``: (35) for the paper's designs, ``xi' P xi`` for a
    real-loop certificate), and so is the V the adversarial sensitivity plays against. The
    result's ``consensus`` says whether the agents agreed, separately from ``success`` (the
    integration finished); a leader whose first state leaves the origin while some
    ``theta_k != 1`` draws a :class:`SimulationWarning` with the bias bound of
    :func:`lmi_ptc.error_systems.leader_bias_bound` (exact consensus is then impossible).

    Parameters
    ----------
    design : StateFeedbackDesign, OutputFeedbackDesign, PracticalDesign or RobustDesign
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
        ``DEFAULT_T_MARGIN * T``); it must be resolved at T (``T - t_margin < T`` in floating
        point).
    n_points : int
        Number of uniform output samples in t. Runs in tau add ``n_points // 2``
        samples uniform in tau (they resolve the approach to T); every run adds
        ``n_points // 4`` log-spaced samples over the initial layer
        ``t <~ 100 T / b`` where the observers converge. t_f and restart times
        are always samples. Metrics such as ``peak_abs_u`` are over the samples. A grid whose
        arrays would exceed ``DENSE_MEMORY_MAX_BYTES`` is refused with the estimate.
    t_eval : array_like, optional
        Explicit sample times in [0, t_stop] instead of the default grid.
    method : {"auto", "LSODA", "BDF", "Radau", "CVODE", "dopri", "expm"}
        Stiff integrator (:data:`lmi_ptc.simulation.integrators.INTEGRATORS`). "auto":
        LSODA (ODEPACK, via :func:`scipy.integrate.odeint`) with the analytic Jacobian,
        dense up to 64 states, banded above when the reverse Cuthill-McKee band is at
        most 96 wide, else BDF with the analytic sparse Jacobian. "BDF" and "Radau"
        (:mod:`scipy.integrate` solvers) always use the sparse Jacobian. "CVODE":
        SUNDIALS CVODE (BDF, orders 1 to 5) with the same Jacobian forms (sparse,
        SuperLU_MT, where LSODA would not band or above 8192 states); it needs the
        optional package scikit-sundae (``pip install 'lmi_ptc[sundials]'``) and is 1.2
        to 1.9 times as fast as LSODA for a thousand followers (``docs/benchmarks.md``);
        a segment it does not finish is repeated step by step with scipy's LSODA
        (banded) or BDF. "dopri": an explicit Dormand-Prince pair (DOP853) whose step loop
        runs compiled by numba with the right-hand side (:mod:`lmi_ptc.simulation.dopri`;
        needs the extra ``lmi_ptc[fast]``), for a loop without F, with a dense Laplacian and at
        most ``COMPILED_RHS_MAX`` states, under the continuous adversary or a theta constant
        between restarts: several times as fast as LSODA on the chattering adversarial runs,
        slower on smooth stiff ones (its steps are bounded by stability); a divergence stops
        it, a segment it fails is repeated step by step with scipy's LSODA; ``max_steps`` is
        per segment. "expm": no integrator: the linear loop (a plant without F) under a
        piecewise-constant theta (:class:`ConstantSensitivity`,
        :class:`PiecewiseConstantSensitivity`) propagated exactly from sample to sample by
        matrix exponentials in the scaled states and tau (``docs/conventions.md`` §8); above
        ``EXACT_DENSE_MAX`` states it needs one theta for every follower and the leader's state
        at the origin, and splits the loop in the Laplacian eigenbasis (``docs/benchmarks.md``);
        ``rtol``, ``atol``, ``max_step`` and ``max_steps`` do not apply to it.
        ``info["method"]`` says what was used.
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
        Largest step in the integration variable (tau for Theorems 2, 3; t for 4), > 0
        (``inf``: no limit).
    max_steps : int
        Stop (``stop_reason = "max_steps"``) after this many steps (on the
        ODEPACK and CVODE paths: per interval between samples; a segment that
        exceeds it is repeated step by step, where the limit is global).
    enforce_bounds : bool
        A flag (True/False, not a truthy value). True (default): a follower's theta
        outside ``[1 - dtheta_k, 1 + dtheta_k]`` (the design's ``problem.delta_theta``), on
        the model's declared range
        or on sampled values, raises :class:`~lmi_ptc.exceptions.SensitivityError`.
        False: a :class:`SimulationWarning` instead (to study designs outside
        their certified range).
    lyapunov : bool
        Compute V and dV/dtau along the trajectory (cost: one right-hand side
        and two products with Pc, P0 per sample).
    progress : None, bool or callable
        Progress of the integration (the library never prints): None or False (default)
        silent; True a tqdm bar when tqdm is installed (silent without it); a callable
        ``progress(done, total, message)`` is called as the run passes each of
        ``total = SIMULATION_PROGRESS_STEPS`` equal shares of its output samples (the message
        the time t reached; counts may be skipped, ``done`` never decreases) and once, with
        ``done == total``, when the integration ends, however it ends. An exception the
        callable raises (a cancel) ends the run and propagates.

    Returns
    -------
    SimulationResult

    Raises
    ------
    ModelError
        Wrong design or plant type, n or N mismatch, wrong x0 / xhat0 shape,
        NaN, bool, text or complex entries, ``t_end <= 0``, ``max_step <= 0``, a
        ``t_margin`` below the resolution of T, a flag that is not a bool, unknown method,
        a ``progress`` that is not None, a bool or a callable,
        non-finite design gain b, samples beyond the memory budget; the plant's F returning
        NaN at a finite state (named with the time and agent).
    SensitivityError
        theta outside its bound (with ``enforce_bounds=True``), a theta(t) that returns NaN
        or inf (named with the time), a piecewise-constant theta with more than
        ``MAX_RESTARTS`` pieces.

    References
    ----------
    Paper: (model), (alpha-t), (time-transformation), (u_k_1), (observer), (32),
    (29), (35), (dV-final), (alpha0-t), (dV-O), (omega).
    """
    wall0 = time.perf_counter()
    inputs = _check_inputs(design, plant, x0, xhat0, t_end, method, rtol, atol, n_points,
                           (max_step, max_steps), (enforce_bounds, lyapunov))
    progress = progress_option(progress)
    gain, t_stop, stop = _stop_time(inputs, t_margin)
    model, dev = _sensitivity(inputs, theta, t_stop)
    loop_kind = "state" if inputs.kind == "state_feedback" else inputs.kind
    loop = ClosedLoop(design, plant, model, loop_kind, gain, dev)
    s_samples, s_bounds, restarts = _samples(inputs, gain, model, t_stop, t_eval)
    plan = choose_integrator(loop, inputs.method)
    with reporter(progress, SIMULATION_PROGRESS_STEPS, "simulation") as report:
        S, Z, n_steps, nlu, stop, integration_time = _integrate_reporting(
            report, plan, inputs, gain, s_samples, s_bounds, stop)
    traj = _post_process(loop, inputs, model, gain, S, Z, inputs.lyapunov)
    _check_theta_used(inputs, model, traj)
    check_leader(inputs, traj, _PHASE_STACKLEVEL)
    bound = decay_bound(inputs)
    metrics = run_metrics(inputs, traj, inputs.lyapunov)
    t_margin = inputs.problem.T - t_stop if stop.reason == "prescribed_time" else None
    info = _info(inputs, plan, loop, gain, bound, (n_steps, nlu),
                 (time.perf_counter() - wall0, integration_time), restarts, model, t_margin)
    return _result(inputs, gain, traj, bound, stop, metrics, info)


def _result(inputs, gain, traj, bound, stop, metrics, info):
    """The read-only :class:`SimulationResult`."""
    ka, kb, _ = bound
    Xh = traj.Xh
    arrays = dict(t=traj.t, tau=gain.tau_of(traj.t), alpha=traj.alpha, r=inputs.b * traj.alpha,
                  x=traj.X.copy(), xhat=None if Xh is None else Xh.copy(), u=traj.u,
                  theta=traj.theta, V=traj.V, dV_dtau=traj.dV, V_bound_rate=-(ka - kb / traj.alpha),
                  dV_scale=traj.scale, tracking_error=traj.tracking,
                  observer_error=traj.observer_error)
    arrays = {name: readonly(value) for name, value in arrays.items()}
    reached, tolerance = consensus(traj)
    return SimulationResult(protocol=inputs.kind, **arrays, t_stop=float(traj.t[-1]),
                            stop_reason=stop.reason, stop_message=stop.message,
                            success=stop.reason in _REACHED,
                            metrics=metrics, info=info, consensus=reached,
                            consensus_tolerance=tolerance,
                            model=getattr(inputs.design, "model", None))
