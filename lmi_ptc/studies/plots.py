"""Figures of a sweep (matplotlib's object-oriented API, no pyplot).

Every valid point is kept: a row is left out of a measure's curve only where *that* measure is
missing or non-finite, and the figure says how many points were left out and why. One line per
combination of the other varying axes (or of ``hue``), labelled from
:data:`~lmi_ptc.studies.measures.MEASURE_INFO`; curves that coincide are named in a note. With
``aggregate`` the rows of a line that share an x (over the seeds of random graphs, by default)
become one point, their mean or median, with error bars of their spread; without it, a line
whose rows share an x is drawn as markers only (joining them would draw a trend that is not
there). The title names the model each measure is of
(:data:`~lmi_ptc.studies.measures.MEASURE_MODEL`).
"""

import math

import numpy as np

from .._plotting import distinct_colors, set_log_axis
from .._results import format_value
from ..exceptions import ConfigError
from ..tolerances import COINCIDE_RTOL, LOG_SPAN
from .measures import MEASURE_INFO, MEASURE_MODEL, capped_column

__all__ = ["plot_sweep", "plot_allowable_vs_n", "AGGREGATES", "SPREADS"]

#: ``aggregate=``: how the rows of a line at one x become one point.
AGGREGATES = {"mean": np.mean, "median": np.median}
#: ``spread=``: the error bars of an aggregated point.
SPREADS = ("std", "minmax", "ci95")


#: Axis labels of the sweep axes (:data:`lmi_ptc.studies.AXES`); others are shown by name.
AXIS_LABELS = {"N": "N (followers)", "T": "prescribed time T [s]",
               "c1": "c1 (Theorem 3)", "kappa_a": "kappa_a (Theorem 3)",
               "margin": "margin mu of (58)", "delta_theta": "delta_theta (profile max)",
               "delta_theta_scale": "delta_theta scale (profile factor)",
               "edge_probability": "edge probability"}
#: More lines than this put the legend beside the axes.
_LEGEND_INSIDE_MAX = 4
_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
_STYLES = ("-", "--", "-.", ":")
#: The mark of a capped value (a row's ``<measure>_capped``): it is at least this, an up arrow.
CAPPED_MARKER = "$\\uparrow$"


def measure_label(name):
    """The axis label of a measure: its MEASURE_INFO label with the unit, else its name."""
    label, unit, _ = MEASURE_INFO.get(name, (name, "", ""))
    return f"{label} [{unit}]" if unit else label


def plot_sweep(table, x, y, hue="auto", ax=None, logx=None, logy=None, aggregate=None,
               spread=None, over=None):
    """Line plot of measure(s) ``y`` against axis ``x`` of a :class:`SweepTable`.

    Parameters
    ----------
    table : SweepTable
    x : str
        The axis (or column) on the horizontal axis.
    y : str or sequence of str
        The measure(s) plotted (each its own marker and line style).
    hue : "auto", None, "" or str or sequence of str
        The axes that tell the lines apart. ``"auto"`` (default): every other axis of the table
        whose value varies among the rows (but ``over``, when aggregating), one line per
        combination, labelled in the legend; None or ``""``: no grouping, one line per measure
        over all the rows; else the axes named.
    ax : matplotlib Axes, optional
        Draw into these axes (a figure without a layout engine gets constrained layout).
    logx, logy : bool or None
        Log scale; None picks it when the finite positive values span more than
        :data:`LOG_SPAN` and none is <= 0. On a log axis values <= 0 are left out (and counted).
    aggregate : {None, "mean", "median"}
        Each line's rows at one x become one point (:data:`AGGREGATES`); the legend and a note
        say over how many rows.
    spread : {None, "std", "minmax", "ci95"}
        Error bars of the aggregated points: the sample standard deviation, the range, or the
        95 % confidence interval of the mean (Student's t); needs ``aggregate``.
    over : str, optional
        The axis aggregated over, left out of ``hue="auto"``; default ``"seed"`` when the table
        has it (the random graphs of one N), else none (the rows that share x and hue).

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ConfigError
        ``x``, ``y``, ``hue`` or ``over`` names no column of the table; an unknown
        ``aggregate`` or ``spread``; ``spread`` without ``aggregate``.

    Examples
    --------
    >>> fig = plot_sweep(table, "N", "allowable_exact", aggregate="mean", spread="minmax")
    ... # doctest: +SKIP
    """
    measures = (y,) if isinstance(y, str) else tuple(y)
    summary = _Summary.of(table, aggregate, spread, over)
    fig, ax = _figure(ax, (6.5, 4.5))
    _draw(table, ax, x, measures, hue, (logx, logy), summary)
    ax.set_ylabel(measure_label(measures[0]) if len(measures) == 1 else "value")
    return fig


def plot_allowable_vs_n(table, bounds=("allowable_frobenius", "allowable_spectral",
                                       "allowable_exact", "direct_lmi", "direct_lmi_real",
                                       "constant_theta_limit", "constant_theta_limit_real"),
                        ax=None, hue="auto", logy=None, aggregate=None, spread=None, over=None):
    """The allowable sensitivity bounds against N: one line per bound and per combination of
    the other varying axes (e.g. the topology).

    The paper remarks that ``1/|Pc Ag|`` shrinks as N grows; this shows by how much for each
    bound, the real loop's (``direct_lmi_real``, ``constant_theta_limit_real``) beside those of
    the paper's (33). Bounds the table lacks are skipped; a bound's missing or non-finite values
    are left out of its line only (and counted in a note). ``ax``, ``hue``, ``logy``,
    ``aggregate``, ``spread`` and ``over`` as in :func:`plot_sweep`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    present = tuple(b for b in bounds if b in table.measures or any(b in r for r in table))
    summary = _Summary.of(table, aggregate, spread, over)
    fig, ax = _figure(ax, (7.5, 5.0))
    if not present:
        ax.text(0.5, 0.5, "none of the bounds is in the table: " + ", ".join(bounds),
                ha="center", va="center", transform=ax.transAxes, wrap=True)
        return fig
    _draw(table, ax, "N", present, hue, (None, logy), summary)
    ax.set_ylabel("largest max_k delta_theta_k allowed")
    return fig


class _Summary:
    """How a line's rows at one x are drawn: all of them, or their ``aggregate`` with bars of
    ``spread``, over the axis ``over``."""

    def __init__(self, aggregate, spread, over):
        self.aggregate, self.spread, self.over = aggregate, spread, over

    @classmethod
    def of(cls, table, aggregate, spread, over):
        if aggregate is not None and aggregate not in AGGREGATES:
            raise ConfigError(f"aggregate must be one of {', '.join(AGGREGATES)} or None; "
                              f"got {aggregate!r}")
        if spread is not None and spread not in SPREADS:
            raise ConfigError(f"spread must be one of {', '.join(SPREADS)} or None; "
                              f"got {spread!r}")
        if spread is not None and aggregate is None:
            raise ConfigError(f"spread = {spread!r} needs aggregate (\"mean\" or \"median\")")
        if over is not None and over not in table.axes:
            raise ConfigError(f"over: {over!r} is no axis of the table (its axes: "
                              f"{', '.join(table.axes)})")
        if over is None and aggregate is not None and "seed" in table.axes:
            over = "seed"
        return cls(aggregate, spread, over)

    def points(self, pts):
        """(x, y, lower bar, upper bar, rows) of the points of one line, sorted by x."""
        by_x = {}
        for xv, yv in pts:
            by_x.setdefault(xv, []).append(yv)
        out = []
        for xv, ys in by_x.items():
            ys = np.asarray(ys)
            if self.aggregate is None:
                out += [(xv, float(v), 0.0, 0.0, 1) for v in ys]
                continue
            center = float(AGGREGATES[self.aggregate](ys))
            lo, hi = self._bars(ys, center)
            out.append((xv, center, lo, hi, ys.size))
        return sorted(out, key=lambda p: (isinstance(p[0], str), p[0]))

    def _bars(self, ys, center):
        if self.spread is None or ys.size == 1:
            return 0.0, 0.0
        if self.spread == "minmax":
            return center - float(ys.min()), float(ys.max()) - center
        half = float(np.std(ys, ddof=1))
        if self.spread == "ci95":
            from scipy.stats import t as student
            half *= float(student.ppf(0.975, ys.size - 1)) / math.sqrt(ys.size)
        return half, half

    def note(self, counts):
        if self.aggregate is None or not counts:
            return []
        over = f" over {self.over}" if self.over else ""
        bars = {"std": "the standard deviation", "minmax": "the range",
                "ci95": "the 95 % confidence interval of the mean"}.get(self.spread)
        n = f"{min(counts)}" if min(counts) == max(counts) else f"{min(counts)} to {max(counts)}"
        return [f"each point the {self.aggregate} of {n} rows{over}"
                + (f", bars {bars}" if bars else "")]


def _figure(ax, size):
    from matplotlib.figure import Figure
    if ax is None:
        fig = Figure(figsize=size, layout="constrained")
        return fig, fig.add_subplot()
    fig = ax.figure
    if fig.get_layout_engine() is None:  # never clip the labels and notes
        fig.set_layout_engine("constrained")
    return fig, ax


def _draw(table, ax, x, measures, hue, logs, summary):
    """The lines, scales, labels, title and notes of a sweep figure."""
    rows = list(table)
    hue = _hue_axes(table, rows, x, hue, summary)
    _check_columns(table, rows, x, measures, hue)
    groups = _groups(rows, hue)
    logy = _auto_log(logs[1], [r.get(m) for m in measures for r in rows])
    logx = _auto_log(logs[0], [r.get(x) for r in rows])
    omitted = {m: {} for m in measures}
    counts, scattered, capped = [], False, False
    # one colour per group; a single group takes one colour per measure instead
    by_measure = len(groups) == 1
    colors = distinct_colors(len(measures) if by_measure else len(groups))
    for j, m in enumerate(measures):
        for g, (key, members) in enumerate(groups.items()):
            pts = summary.points(_points(members, x, m, logx, logy, omitted[m]))
            counts += [p[4] for p in pts]
            shared = len({p[0] for p in pts}) < len(pts)   # rows at one x, not aggregated
            scattered |= shared
            style = dict(color=colors[j if by_measure else g], marker=_MARKERS[j % len(_MARKERS)],
                         ls="none" if shared else _STYLES[j % len(_STYLES)],
                         fillstyle="full" if j == 0 else "none", ms=5 + 2 * min(j, 3),
                         label=_line_label(m, key, len(measures), groups.axes))
            xs, ys = [p[0] for p in pts], [p[1] for p in pts]
            if summary.spread:
                ax.errorbar(xs, ys, yerr=([p[2] for p in pts], [p[3] for p in pts]), capsize=3,
                            **style)
            else:
                ax.plot(xs, ys, **style)
            capped |= _mark_capped(ax, members, x, m, (logx, logy), style["color"], capped)
    _scales(ax, rows, x, logx, logy)
    ax.set_xlabel(AXIS_LABELS.get(x, x))
    ax.set_title(_models_title(measures), fontsize="small")
    ax.grid(True, which="both", alpha=0.3)
    series = len(measures) * len(groups)
    if series > _LEGEND_INSIDE_MAX:  # beside the axes, off the data
        ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.02, 1.0))
    elif series > 1:
        ax.legend(fontsize="small")
    notes = _omission_notes(omitted, x) + _coincidence_notes(rows, measures)
    notes += _pooled_note(table, rows, x, hue, summary) + summary.note(counts)
    if scattered:
        notes.append("several rows at one x: points, not lines (aggregate= joins their mean "
                     "or median)")
    if capped:
        notes.append("up arrow: a row's value is capped, the end of its search range "
                     "(delta_theta -> 1), not a limit (column <measure>_capped)")
    if notes:
        ax.annotate("\n".join(notes), xy=(0.0, 0.0), xycoords=("axes fraction", ax.xaxis.label),
                    xytext=(0, -4), textcoords="offset points", va="top", ha="left",
                    fontsize="x-small", color="0.25")


def _hue_axes(table, rows, x, hue, summary):
    """The axes that tell the lines apart (``hue``: "auto", None / "" for none, or names)."""
    if isinstance(hue, str) and hue == "auto":
        return tuple(a for a in _varying(table, rows, x) if a != summary.over)
    return () if hue is None or hue == "" else _as_tuple(hue)


def _models_title(measures):
    """Which model each measure is of: "of the real loop: ...; of (33): ..."."""
    by_model = {}
    for m in measures:
        by_model.setdefault(MEASURE_MODEL.get(m, "unknown model"), []).append(m)
    return "; ".join(f"{model}: {', '.join(ms)}" for model, ms in by_model.items())


def _check_columns(table, rows, x, measures, hue):
    known = set(table.axes) | set(table.measures) | {k for r in rows for k in r}
    for arg, names in (("x", (x,)), ("y", measures), ("hue", _as_tuple(hue))):
        for name in names:
            if name not in known:
                raise ConfigError(f"{arg}: {name!r} is no column of the table (its axes: "
                                  f"{', '.join(table.axes)}; measures: "
                                  f"{', '.join(table.measures)})")
    if not measures:
        raise ConfigError("y: no measure to plot")


def _as_tuple(names):
    if names is None:
        return ()
    return (names,) if isinstance(names, str) else tuple(names)


def _key(value):
    return tuple(value) if isinstance(value, list) else value


class _Groups(dict):
    """Rows by the values of ``axes`` (in the order first met)."""

    def __init__(self, axes):
        super().__init__()
        self.axes = axes


def _varying(table, rows, x):
    return tuple(a for a in table.axes
                 if a != x and len({repr(_key(r.get(a))) for r in rows}) > 1)


def _groups(rows, axes):
    groups = _Groups(axes)
    for r in rows:
        groups.setdefault(tuple(_key(r.get(a)) for a in axes), []).append(r)
    return groups


def _line_label(measure, key, n_measures, axes):
    parts = [f"{a} = {format_value(v)}" for a, v in zip(_as_tuple(axes), key)]
    if n_measures > 1 or not parts:
        parts.insert(0, MEASURE_INFO.get(measure, (measure,))[0])
    return ", ".join(parts)


def _finite(value):
    return (isinstance(value, (int, float, np.integer, np.floating))
            and not isinstance(value, bool) and math.isfinite(float(value)))


def _reason(row, name, value, on_log):
    """Why ``row`` has no point for column ``name``, or None when it has one."""
    if value is None:
        return row.get(f"{name}_reason") or ("row failed" if row.get("error") else "missing")
    if not _finite(value):
        return "non-finite"
    if on_log and float(value) <= 0:
        return "<= 0 on a log axis"
    return None


def _mark_capped(ax, rows, x, m, logs, color, labelled):
    """Mark the rows whose ``m`` is capped (column ``<m>_capped``) by :data:`CAPPED_MARKER`, one
    point per row; True when there was one. The first mark of a figure is in the legend."""
    capped = [r for r in rows if r.get(capped_column(m))]
    pts = _points(capped, x, m, *logs, {})
    if not pts:
        return False
    ax.plot([p[0] for p in pts], [p[1] for p in pts], ls="none", marker=CAPPED_MARKER, ms=11,
            mfc="none", mec=color, mew=1.2, label=None if labelled else "capped")
    return True


def _points(rows, x, m, logx, logy, omitted):
    """(x, y) of the rows with a valid value of ``m`` (and of ``x``), sorted by x; the others
    are counted in ``omitted`` (reason -> count)."""
    pts = []
    for r in rows:
        xv = r.get(x)
        why = _reason(r, m, r.get(m), logy) or (None if isinstance(xv, str)  # a category
                                                else _reason(r, x, xv, logx))
        if why:
            omitted[why] = omitted.get(why, 0) + 1
        else:
            pts.append((xv if isinstance(xv, str) else float(xv), float(r[m])))
    return sorted(pts, key=lambda p: (isinstance(p[0], str), p[0]))


def _auto_log(flag, values):
    if flag is not None:
        return bool(flag)
    finite = [float(v) for v in values if _finite(v)]
    pos = [v for v in finite if v > 0]
    return bool(pos) and len(pos) == len(finite) and max(pos) / min(pos) > LOG_SPAN


def _scales(ax, rows, x, logx, logy):
    from matplotlib.ticker import MaxNLocator, ScalarFormatter
    if logy:
        set_log_axis(ax, "y")
    else:   # no offset: 1 - 1e-9 is drawn as 1, not "1e-9 + 9.9999999e-1"
        ax.yaxis.set_major_formatter(ScalarFormatter(useOffset=False))
    if logx:
        set_log_axis(ax, "x")
    elif all(float(r[x]).is_integer() for r in rows if _finite(r.get(x))):
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))


def _omission_notes(omitted, x):
    notes = []
    for m, reasons in omitted.items():
        if reasons:
            n = sum(reasons.values())
            why = "; ".join(f"{k}: {v}" for k, v in sorted(reasons.items()))
            notes.append(f"{m}: {n} point{'s' if n != 1 else ''} omitted ({why})")
    return notes


def _coincide(rows, a, b):
    pairs = [(float(r[a]), float(r[b])) for r in rows if _finite(r.get(a)) and _finite(r.get(b))]
    return bool(pairs) and all(abs(u - v) <= COINCIDE_RTOL * max(abs(u), abs(v))
                               for u, v in pairs)


def _coincidence_notes(rows, measures):
    notes = []
    for j, b in enumerate(measures):
        for a in measures[:j]:
            if _coincide(rows, a, b):
                notes.append(f"{b} coincides with {a} (within {COINCIDE_RTOL:g} relative)")
                break
    return notes


def _pooled_note(table, rows, x, hue, summary):
    pooled = [a for a in _varying(table, rows, x) if a not in hue and a != summary.over]
    return [f"lines pool rows over {', '.join(pooled)}"] if pooled else []
