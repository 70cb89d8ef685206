"""The result of a run: :class:`SimulationResult` and its Lyapunov check :class:`LyapunovCheck`."""

from dataclasses import dataclass, field

import numpy as np

from .._results import Result, format_table, format_value
from .._validation import nonnegative_real, one_of, readonly
from ..exceptions import ModelError
from ..tolerances import LYAPUNOV_RTOL, LYAPUNOV_SCALE_FLOOR
from .plot import plot_result

__all__ = ["LyapunovCheck", "SimulationResult"]

#: The metrics :meth:`SimulationResult.summary` lists, in order.
_SUMMARY_METRICS = ("tracking_error_initial", "tracking_error_at_tf", "tracking_error_final",
                    "peak_abs_u", "observer_error_final", "omega_radius", "within_omega")


@dataclass(frozen=True, repr=False)
class LyapunovCheck(Result):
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

    _repr_fields = ("ok", "n_checked", "n_failed", "worst_violation", "worst_time",
                    "design_certified")

    ok: bool
    bound: str
    rtol: float
    worst_violation: float
    worst_time: float
    failure_times: np.ndarray
    n_checked: int
    n_failed: int
    design_certified: bool

    def line(self):
        """One line: the bound and whether it holds (what ``lmi-ptc simulate`` prints)."""
        if self.ok:
            return f"Lyapunov check {self.bound}: holds"
        return (f"Lyapunov check {self.bound}: FAILS at {self.n_failed} of {self.n_checked} "
                f"samples (worst at t = {self.worst_time:.6g})")


@dataclass(frozen=True, repr=False)
class SimulationResult(Result):
    """Trajectory of a closed-loop run of :func:`~lmi_ptc.simulation.simulate` (plain numpy
    arrays, read-only).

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
        Magnitude of the terms of ``dV/dtau`` (see :data:`~lmi_ptc.tolerances.LYAPUNOV_RTOL`).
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
        :data:`~lmi_ptc.tolerances.DIVERGENCE_LIMIT` or became non-finite),
        ``"solver_failure"`` or ``"max_steps"``.
    stop_message : str
        A sentence with the numbers.
    success : bool
        The integration succeeded: ``stop_reason`` is ``"t_end"`` or ``"prescribed_time"``.
        Whether the agents reached consensus is ``consensus``.
    consensus : bool
        The final tracking error is at most ``consensus_tolerance``.
    consensus_tolerance : float
        ``CONSENSUS_RTOL`` times the initial tracking error (``CONSENSUS_RTOL`` when that is
        zero).
    model : str or None
        The error system the design's certificates are of (``"paper"``: (33); ``"real"``: the
        closed loop that runs; None for state feedback, which has no such distinction).
    metrics : dict
        ``tracking_error_initial``, ``tracking_error_at_tf`` (Theorem 4: at t_f,
        else None), ``tracking_error_final``, ``peak_abs_u``,
        ``observer_error_at_tf``, ``observer_error_final``, ``observer_error_peak``,
        ``V0``, ``V_final``, ``t_f``, ``T``, ``omega_radius`` (the design's),
        ``omega_radius_run`` ((omega) with this run's V(0)), ``within_omega`` (None when the
        radius is below the run's ``atol``, which cannot resolve it).
    info : dict
        Solver, tolerances, counts (nfev, njev, nlu; n_steps, None when CVODE
        integrated a segment: scikit-sundae does not expose its count), wall
        time (``wall_time``: the whole call; ``integration_time``: the
        integrator's; ``model_time``: the part of it spent evaluating the closed
        loop's right-hand side and Jacobian, so that
        ``integration_time - model_time`` is the integrator's own work and the
        glue of its callbacks), design constants.
    """

    _repr_fields = ("protocol", "stop_reason", "success", "consensus", "t_stop", "model", "t")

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
    consensus: bool = False
    consensus_tolerance: float = float("nan")
    model: str = None

    # -- analysis --------------------------------------------------------
    def check_lyapunov_decrease(self, rtol=LYAPUNOV_RTOL, t_min=None, t_max=None):
        """Check ``dV/dtau <= -(kappa_a - kappa_b/alpha) V`` at every sample.

        For Theorem 3 this is (dV-final); for Theorem 4 the same with
        ``alpha_0`` of (alpha0-t), which after t_f, where V obeys (dV-O), is the
        constant-gain (dV-O-2) ``dV/dt <= -(kappa_a/delta - kappa_b) V`` divided by
        ``alpha_0 = 1/delta``; for Theorem 2 it is (dV-2) with
        ``kappa_0, kappa_1`` and ``V_c`` of (12). ``dV/dtau = (dV/dt)/alpha`` is the
        true derivative along the closed loop at each sample.

        Parameters
        ----------
        rtol : float
            A sample fails when ``dV/dtau - bound > rtol * scale``
            (default :data:`~lmi_ptc.tolerances.LYAPUNOV_RTOL`; ``scale`` is ``dV_scale``
            plus ``|bound|``; a sample whose scale is below
            :data:`~lmi_ptc.tolerances.LYAPUNOV_SCALE_FLOOR`, computed from subnormal products,
            is not checked).
        t_min, t_max : float, optional
            Restrict the check to samples in ``[t_min, t_max]``.

        Returns
        -------
        LyapunovCheck
        """
        rtol = nonnegative_real(rtol, "rtol")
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
        sel &= np.isfinite(excess) & (scale > LYAPUNOV_SCALE_FLOOR)
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.where(sel, excess / np.where(scale > 0, scale, 1.0), -np.inf)
        fail = sel & (rel > rtol)
        if np.any(sel):
            i = int(np.argmax(rel))
            worst, worst_t = float(rel[i]), float(self.t[i])
        else:
            worst, worst_t = float("nan"), float("nan")
        return LyapunovCheck(ok=not bool(np.any(fail)), bound=self.info.get("bound_label", ""),
                             rtol=rtol, worst_violation=worst, worst_time=worst_t,
                             failure_times=readonly(self.t[fail].copy()),
                             n_checked=int(np.count_nonzero(sel)),
                             n_failed=int(np.count_nonzero(fail)),
                             design_certified=bool(self.info.get("design_certified", False)))

    def at(self, t):
        """Index of the sample closest to time t."""
        return int(np.argmin(np.abs(self.t - t)))

    # -- reports ---------------------------------------------------------
    def summary_rows(self):
        """(metric, value) rows of :meth:`summary`."""
        return [(name, self.metrics.get(name)) for name in _SUMMARY_METRICS]

    def summary(self):
        """Where the run stopped, its metrics and the Lyapunov check: what ``lmi-ptc simulate``
        prints about a run."""
        rows = [[name, format_value(value)] for name, value in self.summary_rows()]
        if np.any(np.isfinite(self.V)):
            check = self.check_lyapunov_decrease().line()
        else:
            check = "Lyapunov check: not computed (simulate with lyapunov=True)"
        reached = ("consensus reached" if self.consensus else "consensus NOT reached") + (
            f" (final tracking error {format_value(self.metrics.get('tracking_error_final'))}, "
            f"tolerance {self.consensus_tolerance:.3g})")
        certified = "" if self.model is None else (
            f"; the design's certificates are of the {self.model} error system"
            + (" (33), not of this loop" if self.model == "paper" else ""))
        return "\n".join([f"simulated to t = {self.t_stop:.6g} ({self.stop_reason})",
                          format_table(["metric", "value"], rows), check, reached + certified])

    def to_pandas(self, kind="states"):
        """The trajectory as a tidy pandas DataFrame (pandas is optional: ``lmi_ptc[pandas]``).

        Agents are numbered as everywhere a user reads them: 0 is the leader, 1..N the
        followers (the index into ``x[:, agent]``); states are numbered 1..n as in the paper's
        ``x_{k,j}`` (``x[:, agent, state - 1]``).

        Parameters
        ----------
        kind : {"states", "agents", "time"}
            ``"states"``: one row per (t, agent, state), columns ``t, agent, state, x`` and
            ``xhat`` (output feedback only). ``"agents"``: one row per (t, agent), columns
            ``t, agent, u, theta``. ``"time"``: one row per sample, columns ``t, tau, alpha, r,
            V, dV_dtau, V_bound_rate, tracking_error`` and ``observer_error`` (output feedback).

        Returns
        -------
        pandas.DataFrame

        Raises
        ------
        ImportError
            pandas is not installed.
        ModelError
            An unknown ``kind``.

        Examples
        --------
        >>> df = result.to_pandas()                                  # doctest: +SKIP
        >>> df[df.state == 1].pivot(index="t", columns="agent", values="x")  # doctest: +SKIP
        """
        kind = one_of(kind, "kind", ("states", "agents", "time"))
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("SimulationResult.to_pandas needs pandas: pip install pandas "
                              "(or lmi_ptc[pandas])") from None
        M, agents, n = self.x.shape
        if kind == "states":
            columns = {"t": np.repeat(self.t, agents * n),
                       "agent": np.tile(np.repeat(np.arange(agents), n), M),
                       "state": np.tile(np.arange(1, n + 1), M * agents), "x": self.x.ravel()}
            if self.xhat is not None:
                columns["xhat"] = self.xhat.ravel()
        elif kind == "agents":
            columns = {"t": np.repeat(self.t, agents), "agent": np.tile(np.arange(agents), M),
                       "u": self.u.ravel(), "theta": self.theta.ravel()}
        else:
            names = ("t", "tau", "alpha", "r", "V", "dV_dtau", "V_bound_rate", "tracking_error",
                     "observer_error")
            columns = {name: getattr(self, name) for name in names
                       if getattr(self, name) is not None}
        return pd.DataFrame(columns)

    def plot(self, **options):
        """Figure like the paper's Fig. (fig-state-4): :func:`~lmi_ptc.simulation.plot.plot_result`
        (``options``: its keywords ``max_followers``, ``time_axis``, ``figsize``,
        ``show_lyapunov``, ``ax``).

        Returns
        -------
        matplotlib.figure.Figure
        """
        return plot_result(self, **options)
