"""The figure of a run, like the paper's Fig. (fig-state-4).

Built with the object-oriented API of matplotlib (:class:`matplotlib.figure.Figure`), without
pyplot, so it works without a display; matplotlib is imported only when a figure is drawn.
"""

import numpy as np

__all__ = ["plot_result"]

_TITLES = {"state_feedback": "state feedback (u_k_1)",
           "output_feedback": "output feedback (observer)+(32), r = b/(T - t)",
           "practical": "practical (observer)+(32), r = b alpha_0 (alpha0-t)"}
#: t_f or T is marked when it is at most this factor beyond the last sample (its rounding).
_MARK_SLACK = 1.0000001


def plot_result(result, *, max_agents=12, figsize=None, show_lyapunov=True):
    """Figure like the paper's Fig. (fig-state-4): states, inputs, observer errors, theta.

    Parameters
    ----------
    result : SimulationResult
    max_agents : int
        Plot at most this many agents (the leader and the first followers).
    figsize : (float, float), optional
    show_lyapunov : bool
        Add a row with V and the tracking error (log scale).

    Returns
    -------
    matplotlib.figure.Figure
        Save it with ``fig.savefig("run.png")``.
    """
    from matplotlib.figure import Figure

    n = result.x.shape[2]
    agents = np.arange(min(result.x.shape[1], max(int(max_agents), 1)))
    rows = n + 1 + (1 if show_lyapunov else 0)
    fig = Figure(figsize=figsize or (11, 2.4 * rows), layout="constrained")
    axes = fig.subplots(rows, 2, sharex=True, squeeze=False)
    _state_rows(result, axes, agents)
    _input_row(result, axes[n], agents)
    if show_lyapunov:
        _lyapunov_row(result, axes[n + 1])
    for ax in axes.ravel():
        _mark_times(result, ax)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    handles, labs = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labs, loc="outside lower center", ncol=min(len(labs), 6), fontsize="small")
    fig.suptitle(f"{_TITLES[result.protocol]}; stop: {result.stop_reason} at "
                 f"t = {result.t_stop:.6g}", fontsize="medium")
    return fig


def _mark_times(result, ax):
    """Dotted vertical lines at t_f and T, where they lie within the run."""
    t = result.t
    for tt in (result.metrics.get("t_f"), result.metrics.get("T")):
        if tt is not None and t[0] <= tt <= t[-1] * _MARK_SLACK:
            ax.axvline(tt, color="0.6", ls=":", lw=0.8)


def _state_rows(result, axes, agents):
    """Rows 0..n-1: the states x_{k,i} (left) and the observer errors (right)."""
    t = result.t
    labels = ["leader" if k == 0 else f"follower {k}" for k in agents]
    for i in range(result.x.shape[2]):
        ax = axes[i, 0]
        for j, k in enumerate(agents):
            ax.plot(t, result.x[:, k, i], label=labels[j], lw=1.0)
        ax.set_ylabel(f"$x_{{k,{i + 1}}}$")
        ax = axes[i, 1]
        if result.xhat is None:
            ax.text(0.5, 0.5, "state feedback (u_k_1): no observer", ha="center", va="center",
                    transform=ax.transAxes)
            continue
        for k in agents:
            ax.plot(t, result.x[:, k, i] - result.xhat[:, k, i], lw=1.0)
        ax.set_ylabel(f"$x_{{k,{i + 1}}} - \\hat x_{{k,{i + 1}}}$")


def _input_row(result, axes, agents):
    """The inputs u_k (left) and the sensitivities theta_k (right)."""
    for k in agents:
        axes[0].plot(result.t, result.u[:, k], lw=1.0)
        axes[1].plot(result.t, result.theta[:, k], lw=1.0)
    axes[0].set_ylabel("$u_k$")
    axes[1].set_ylabel(r"$\theta_k$")


def _lyapunov_row(result, axes):
    """V (35) or V_c (12) (left) and the tracking error (right), log scale."""
    t = result.t
    pos = result.V > 0
    axes[0].semilogy(t[pos], result.V[pos], color="k", lw=1.0)
    axes[0].set_ylabel("V (35)" if result.xhat is not None else "$V_c$ (12)")
    pos = result.tracking_error > 0
    axes[1].semilogy(t[pos], result.tracking_error[pos], color="k", lw=1.0)
    axes[1].set_ylabel(r"$\max_k |x_k - x_0|$")
