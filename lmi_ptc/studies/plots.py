"""Figures of a sweep (matplotlib's object-oriented API, no pyplot)."""

import numpy as np

__all__ = ["plot_sweep", "plot_allowable_vs_n"]


def plot_sweep(table, x, y, hue=None, ax=None):
    """Line plot of measure ``y`` against axis ``x``, one line per value of ``hue``.

    Rows with an error or a non-finite value are left out. Returns the Figure.
    """
    from matplotlib.figure import Figure
    if ax is None:
        fig = Figure(figsize=(6, 4))
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    groups = {}
    for r in table:
        if r.get("error") or r.get(y) is None or not np.isfinite(float(r[y])):
            continue
        groups.setdefault(r.get(hue) if hue else None, []).append((r[x], float(r[y])))
    for key, pts in groups.items():
        pts.sort(key=lambda p: p[0])
        ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o",
                label=f"{hue} = {key}" if hue else None)
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    if hue:
        ax.legend()
    ax.grid(True, alpha=0.3)
    return fig


def plot_allowable_vs_n(table, bounds=("allowable_frobenius", "allowable_spectral",
                                       "allowable_exact", "direct_lmi",
                                       "constant_theta_limit")):
    """The allowable sensitivity bound against N, one line per bound (log scale).

    The paper remarks that ``1/|Pc Ag|`` shrinks as N grows; this shows by
    how much for each bound. Returns the Figure.
    """
    from matplotlib.figure import Figure
    fig = Figure(figsize=(6.5, 4.5))
    ax = fig.add_subplot()
    for name in bounds:
        pts = sorted((r["N"], float(r[name])) for r in table
                     if not r.get("error") and r.get(name) is not None
                     and np.isfinite(float(r[name])))
        if pts:
            ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", label=name)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("N (followers)")
    ax.set_ylabel("max delta_theta allowed")
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    return fig
