"""Shared internals of the figures (:mod:`lmi_ptc.studies.plots`, :mod:`lmi_ptc.simulation.plot`):
distinct colours for any number of lines and log axes whose tick labels do not overlap.

matplotlib is imported inside the functions, only when a figure is drawn.
"""

import numpy as np

#: Up to this many lines take tab10's colours, up to 20 tab20's; more are sampled from a
#: continuous map (turbo), so that no two lines of a figure share a colour.
_TAB10_MAX, _TAB20_MAX = 10, 20


def distinct_colors(n):
    """``n`` pairwise different RGBA colours (none of them black, which marks the leader)."""
    from matplotlib import colormaps
    if n <= _TAB20_MAX:
        cmap = colormaps["tab10" if n <= _TAB10_MAX else "tab20"]
        return [cmap(i) for i in range(n)]
    cmap = colormaps["turbo"]
    # the ends of turbo are near-black and dark red; keep to its bright middle
    return [cmap(float(s)) for s in np.linspace(0.05, 0.95, n)]


def set_log_axis(ax, which, narrow_ratio=10.0):
    """Log scale on the ``which`` (``"x"`` or ``"y"``) axis of ``ax``, called after the data
    are drawn: labels at the decades (and at 2 and 5 when the view spans less than
    ``narrow_ratio``, a decade by default), unlabelled minor ticks, so that tick labels never
    overlap."""
    from matplotlib.ticker import LogFormatterSciNotation, LogLocator, NullFormatter
    (ax.set_xscale if which == "x" else ax.set_yscale)("log")
    axis = ax.xaxis if which == "x" else ax.yaxis
    lo, hi = sorted(axis.get_view_interval())
    narrow = lo > 0 and hi / lo < narrow_ratio
    axis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0) if narrow else (1.0,),
                                      numticks=12))
    axis.set_major_formatter(LogFormatterSciNotation(labelOnlyBase=False))
    axis.set_minor_locator(LogLocator(base=10.0, subs=np.arange(2, 10) * 1.0, numticks=12))
    axis.set_minor_formatter(NullFormatter())
