"""The figure of a run, like the paper's Fig. (fig-state-4).

Built with the object-oriented API of matplotlib (:class:`matplotlib.figure.Figure`), without
pyplot, so it works without a display; matplotlib is imported only when a figure is drawn.
The time axis is logarithmic beyond a short linear stretch at 0 by default, so the transient
(the first few percent of the run) is readable; every follower has its own colour, the leader
is black; t_f and T are labelled; a failed Lyapunov check is flagged in red.
"""

import numpy as np

from .._plotting import distinct_colors
from .._validation import one_of, positive_int
from ..tolerances import SYMLOG_LINEAR

__all__ = ["plot_result", "TIME_AXES"]

_TITLES = {"state_feedback": "Prescribed-time state-feedback protocol (Theorem 2)",
           "output_feedback": "Prescribed-time output-feedback protocol (Theorem 3)",
           "practical": "Practical prescribed-time protocol (Theorem 4)"}
_STOPS = {"t_end": "ran to t_end", "prescribed_time": "stopped just before T (the gain is "
          "unbounded at T)", "diverged": "DIVERGED", "solver_failure": "the integrator FAILED",
          "max_steps": "stopped at the step limit"}
#: ``"log"``: symmetric-log time axis, linear on [0, SYMLOG_LINEAR * t_end], logarithmic beyond;
#: ``"linear"``: a linear time axis.
TIME_AXES = ("log", "linear")
#: t_f or T is marked when it is at most this factor beyond the last sample (its rounding).
_MARK_SLACK = 1.0000001
#: With more followers than this the legend names the leader and events, a colour bar the
#: followers.
_LEGEND_FOLLOWERS_MAX = 20


def plot_result(result, *, max_followers=None, time_axis="log", figsize=None,
                show_lyapunov=True, ax=None):
    """Figure like the paper's Fig. (fig-state-4): states, observer errors, inputs, theta and
    (optionally) V and the tracking error.

    Parameters
    ----------
    result : SimulationResult
    max_followers : int, optional
        Plot the leader and at most this many followers (the first ones); default all. When
        some are left out the title says "showing k of N followers".
    time_axis : {"log", "linear"}
        ``"log"`` (default): linear near 0 and logarithmic beyond (:data:`SYMLOG_LINEAR`), so
        the transient is readable; ``"linear"``: a linear axis.
    figsize : (float, float), optional
    show_lyapunov : bool
        Add a row with V and the tracking error (log scale).
    ax : matplotlib Axes, Figure or SubFigure, optional
        Draw into it: a Figure/SubFigure gets the panels; an Axes is replaced by a grid of
        panels in its place.

    Returns
    -------
    matplotlib.figure.Figure
        Save it with ``fig.savefig("run.png")``. A failed Lyapunov check
        (:meth:`SimulationResult.check_lyapunov_decrease`) is written on it in red.

    Raises
    ------
    ModelError
        ``max_followers`` is not a positive integer or ``time_axis`` is not one of
        :data:`TIME_AXES`.
    """
    one_of(time_axis, "time_axis", TIME_AXES)
    N = result.x.shape[1] - 1
    shown = N if max_followers is None else min(N, positive_int(max_followers, "max_followers"))
    agents = np.arange(shown + 1)
    n = result.x.shape[2]
    rows = n + 1 + (1 if show_lyapunov else 0)
    fig, axes = _panels(ax, rows, figsize or (11, 2.4 * rows))
    colors = ["k"] + distinct_colors(shown)
    _state_rows(result, axes, agents, colors)
    _input_row(result, axes[n], agents, colors)
    if show_lyapunov:
        _lyapunov_row(result, axes[n + 1])
    _time_axes(result, axes, time_axis)
    legend = _legend(fig, axes, N, shown, colors)
    fig.suptitle(_title(result, N, shown), fontsize="medium")
    _flag_lyapunov(result, legend)
    return fig


def _time_axes(result, axes, time_axis):
    """Events, scale and limits of the (shared) time axis."""
    t_end = float(result.t[-1])
    linthresh = 10.0 ** np.floor(np.log10(SYMLOG_LINEAR * t_end)) if t_end > 0 else 1.0
    for a in axes.ravel():
        _mark_times(result, a)
        if time_axis == "log":  # a decade-wide linear stretch: 0 and linthresh do not collide
            a.set_xscale("symlog", linthresh=linthresh, linscale=1.0)
    axes[0, 0].set_xlim(float(result.t[0]), t_end)
    note = f" (linear to {linthresh:.2g} s, log beyond)" if time_axis == "log" else ""
    for a in axes[-1]:
        a.set_xlabel("t [s]" + note)


def _panels(ax, rows, size):
    """(figure, rows x 2 array of axes) in ``ax`` (None: a new Figure)."""
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure, FigureBase
    if ax is None:
        fig = Figure(figsize=size, layout="constrained")
        return fig, fig.subplots(rows, 2, sharex=True, squeeze=False)
    if isinstance(ax, FigureBase):
        return ax, ax.subplots(rows, 2, sharex=True, squeeze=False)
    if isinstance(ax, Axes):
        fig = ax.figure
        grid = ax.get_subplotspec().subgridspec(rows, 2)
        ax.remove()
        axes = np.array([[fig.add_subplot(grid[i, j]) for j in range(2)] for i in range(rows)])
        for a in axes.ravel()[1:]:
            a.sharex(axes[0, 0])
        return fig, axes
    from ..exceptions import ModelError
    raise ModelError(f"ax must be a matplotlib Axes, Figure or SubFigure; got {type(ax).__name__}")


#: What each model's V is (the figure's V axis and title).
_V_OF_MODEL = {"real": (r"$V = \xi' P \xi$ (real loop)", "the real loop's certificate"),
               "paper": ("V (35)", "the paper's (35), of (33)")}
#: The sensitivity's description in a title is cut to this many characters.
_TITLE_THETA_CHARS = 60


def _title(result, N, shown):
    stop = _STOPS.get(result.stop_reason, result.stop_reason)
    showing = "" if shown == N else f"; showing {shown} of {N} followers"
    lines = [f"{_TITLES[result.protocol]}: states, observer errors, inputs and tracking errors",
             f"{stop} at t = {result.t_stop:.4g} s; leader and {N} followers{showing}"]
    if result.xhat is not None:
        theta = str(result.info.get("sensitivity", ""))
        if len(theta) > _TITLE_THETA_CHARS:
            theta = theta[:_TITLE_THETA_CHARS - 3] + "..."
        model = _V_OF_MODEL.get(result.model, ("", "a user's V"))[1]
        lines.append(f"theta: {theta}; V: {model}")
    return "\n".join(lines)


def _flag_lyapunov(result, legend):
    """A failed Lyapunov check in red, as the title of the figure's legend (which the layout
    makes room for)."""
    if not np.any(np.isfinite(result.V)):
        return
    check = result.check_lyapunov_decrease()
    if not check.ok:
        legend.set_title(check.line(), prop={"weight": "bold", "size": "small"})
        legend.get_title().set_color("red")


def _legend(fig, axes, N, shown, colors):
    handles, labs = axes[0, 0].get_legend_handles_labels()
    if shown > _LEGEND_FOLLOWERS_MAX:  # a legend of hundreds of names says nothing; a colour bar
        from matplotlib.cm import ScalarMappable
        from matplotlib.colors import BoundaryNorm, ListedColormap
        keep = [i for i, lab in enumerate(labs) if not lab.startswith("follower ")]
        handles, labs = [handles[i] for i in keep], [labs[i] for i in keep]
        norm = BoundaryNorm(np.arange(0.5, shown + 1.5), shown)
        fig.colorbar(ScalarMappable(norm=norm, cmap=ListedColormap(colors[1:])),
                     ax=axes.ravel().tolist(), label="follower", shrink=0.6,
                     ticks=np.unique(np.linspace(1, shown, min(shown, 10)).round().astype(int)))
    return fig.legend(handles, labs, loc="outside lower center", ncol=min(len(labs), 8),
                      fontsize="small")


def _mark_times(result, ax):
    """Labelled vertical lines at t_f (Theorem 4's switch) and T, where they lie in the run."""
    t = result.t
    events = (("t_f", "t_f = %.4g s (switch to a constant gain)", "tab:gray", "--"),
              ("T", "T = %.4g s (prescribed time)", "tab:red", ":"))
    for key, label, color, ls in events:
        tt = result.metrics.get(key)
        if tt is not None and t[0] <= tt <= t[-1] * _MARK_SLACK:
            ax.axvline(tt, color=color, ls=ls, lw=1.0, label=label % tt)


def _agent_label(k):
    return "leader" if k == 0 else f"follower {k}"


def _style(k, colors):
    return {"color": colors[k], "lw": 1.8 if k == 0 else 1.0, "zorder": 3 if k == 0 else 2}


def _state_rows(result, axes, agents, colors):
    """Rows 0..n-1: the states x_{k,i} (left) and the observer errors (right)."""
    t = result.t
    for i in range(result.x.shape[2]):
        ax = axes[i, 0]
        for k in agents:
            ax.plot(t, result.x[:, k, i], label=_agent_label(k), **_style(k, colors))
        ax.set_ylabel(f"state $x_{{k,{i + 1}}}$")
        ax = axes[i, 1]
        if result.xhat is None:
            ax.text(0.5, 0.5, "state feedback: no observer", ha="center", va="center",
                    transform=ax.transAxes)
            continue
        for k in agents:
            ax.plot(t, result.x[:, k, i] - result.xhat[:, k, i], **_style(k, colors))
        ax.set_ylabel(f"observer error $x_{{k,{i + 1}}} - \\hat x_{{k,{i + 1}}}$")


def _input_row(result, axes, agents, colors):
    """The inputs u_k (left) and the sensitivities theta_k (right)."""
    for k in agents:
        axes[0].plot(result.t, result.u[:, k], **_style(k, colors))
        axes[1].plot(result.t, result.theta[:, k], **_style(k, colors))
    axes[0].set_ylabel("input $u_k$")
    axes[1].set_ylabel(r"sensitivity $\theta_k$")


def _lyapunov_row(result, axes):
    """V (35), the real loop's ``xi' P xi`` or V_c (12) (left) and the tracking error (right),
    log scale."""
    t = result.t
    pos = result.V > 0
    axes[0].semilogy(t[pos], result.V[pos], color="k", lw=1.0)
    label = (_V_OF_MODEL.get(result.model, ("V",))[0] if result.xhat is not None
             else "$V_c$ (12)")
    axes[0].set_ylabel(f"Lyapunov function {label}")
    pos = result.tracking_error > 0
    axes[1].semilogy(t[pos], result.tracking_error[pos], color="k", lw=1.0)
    axes[1].set_ylabel(r"tracking error $\max_k |x_k - x_0|$")
