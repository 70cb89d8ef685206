"""Tests of the figures: lmi_ptc.studies.plots (sweeps) and lmi_ptc.simulation.plot (a run).

Sweep tables are built by hand (no SDP); the runs are short simulations of the paper example.
"""
import dataclasses
import itertools

import matplotlib
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.text import Text

from lmi_ptc import design_output_feedback, design_practical
from lmi_ptc.exceptions import ConfigError, ModelError
from lmi_ptc.examples import paper_initial_state, paper_problem
from lmi_ptc.simulation import IntegratorChain, paper_sensitivity, robot_manipulators, simulate
from lmi_ptc.studies import SweepTable, plot_allowable_vs_n, plot_sweep
from lmi_ptc.studies.measures import MEASURE_INFO

matplotlib.use("Agg")
X0 = paper_initial_state()


def _table(rows, axes, measures):
    return SweepTable(rows=tuple(rows), axes=tuple(axes), measures=tuple(measures))


def _texts(fig):
    """Every text drawn on the figure (figure texts, axes texts, legend titles...)."""
    return [t.get_text() for t in fig.findobj(Text) if t.get_text()]


def _lines(ax, fragment):
    return [ln for ln in ax.lines if fragment in ln.get_label()]


def _drawn(fig):
    """Draw ``fig`` on an Agg canvas; its renderer (for the drawn boxes of its artists)."""
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return canvas.get_renderer()


def _readable_ticks(fig, *axes):
    """At least two tick labels on each axis, no two of which overlap."""
    renderer = _drawn(fig)
    for axis in axes:
        boxes = [t.get_window_extent(renderer) for t in axis.get_ticklabels(which="both")
                 if t.get_visible() and t.get_text()]
        assert len(boxes) >= 2
        assert not any(a.overlaps(b) for a, b in itertools.combinations(boxes, 2))


def _inside_figure(fig, artists):
    """Each artist's drawn box lies within the figure (nothing clipped at the edges)."""
    renderer = _drawn(fig)
    box = fig.bbox
    for a in artists:
        ext = a.get_window_extent(renderer)
        assert ext.x0 >= box.x0 - 1 and ext.x1 <= box.x1 + 1, a
        assert ext.y0 >= box.y0 - 1 and ext.y1 <= box.y1 + 1, a


@pytest.fixture
def growth():
    """Bounds against N for two topologies; the direct LMI failed at N = 16 and 32 (the issue's
    case: the rows' other bounds are there)."""
    rows = []
    for topo, N in itertools.product(("ring", "star"), (2, 4, 8, 16, 32)):
        s = 2.0 if topo == "ring" else 1.0
        failed = N >= 16
        rows.append({"N": N, "topology": topo, "allowable_frobenius": 0.5 * s / N ** 2,
                     "allowable_spectral": s / N ** 2, "allowable_exact": s / N ** 2,
                     "direct_lmi": None if failed else 0.8 * s / N ** 2,
                     "error": "SolverError: the direct LMI failed" if failed else None})
    return _table(rows, ("N", "topology"),
                  ("allowable_frobenius", "allowable_spectral", "allowable_exact", "direct_lmi"))


# -- sweep figures --------------------------------------------------------------------------

def test_failed_measure_keeps_the_rows_other_points(growth, tmp_path):
    fig = plot_allowable_vs_n(growth)
    ax = fig.axes[0]
    exact = _lines(ax, MEASURE_INFO["allowable_exact"][0])
    assert [len(ln.get_xdata()) for ln in exact] == [5, 5]          # N = 16, 32 kept
    assert list(exact[0].get_xdata()) == [2, 4, 8, 16, 32]
    direct = _lines(ax, MEASURE_INFO["direct_lmi"][0])
    assert [len(ln.get_xdata()) for ln in direct] == [3, 3]
    assert any("direct_lmi: 4 points omitted (row failed: 4)" in t for t in _texts(fig))
    path = tmp_path / "allowable_vs_N.png"
    fig.savefig(path, dpi=60)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    _inside_figure(fig, ax.texts + [ax.xaxis.label, ax.yaxis.label, ax.get_legend()])


def test_one_line_per_combination_of_the_other_axes(growth):
    ax = plot_sweep(growth, "N", "allowable_exact").axes[0]
    assert sorted(ln.get_label() for ln in ax.lines) == ["topology = ring", "topology = star"]
    # a ring and a star point never share a line: each line's y is of one topology
    ring = _lines(ax, "ring")[0]
    assert np.allclose(ring.get_ydata(), 2.0 / ring.get_xdata() ** 2)
    rows = [dict(r, c1=c1) for r in growth for c1 in (0.5, 0.9)]
    table = _table(rows, ("N", "topology", "c1"), growth.measures)
    ax = plot_sweep(table, "N", "allowable_exact").axes[0]
    assert len(ax.lines) == 4 and "topology = ring, c1 = 0.5" in [ln.get_label() for ln in ax.lines]
    fig = plot_sweep(table, "N", "allowable_exact", hue="c1")
    assert len(fig.axes[0].lines) == 2
    assert any("lines pool rows over topology" in t for t in _texts(fig))


def test_log_axis_for_a_wide_span_with_readable_ticks():
    rows = [{"margin": m, "b": b} for m, b in zip((0.02, 0.1, 0.3, 1.0, 3.0),
                                                  (72000.0, 9000.0, 1500.0, 400.0, 120.0))]
    table = _table(rows, ("margin",), ("b",))
    fig = plot_sweep(table, "margin", "b")
    ax = fig.axes[0]
    assert ax.get_yscale() == "log" and ax.get_xscale() == "log"   # b over 2.8, margin 2.2 decades
    _readable_ticks(fig, ax.xaxis, ax.yaxis)
    # over about a decade matplotlib's default labels minor ticks, which overlap (2 to 32 on a
    # small axis); the decades and unlabelled minor ticks do not
    short = _table([{"N": N, "b": b} for N, b in ((2, 2.0), (3, 8.0), (4, 32.0))], ("N",),
                   ("b",))
    fig = plot_sweep(short, "N", "b", logy=True, ax=Figure(figsize=(3, 2)).add_subplot())
    _readable_ticks(fig, fig.axes[0].yaxis)
    assert plot_sweep(table, "margin", "b", logy=False).axes[0].get_yscale() == "linear"
    narrow = _table([{"margin": m, "b": 100.0 + m} for m in (1.0, 2.0)], ("margin",), ("b",))
    assert plot_sweep(narrow, "margin", "b").axes[0].get_yscale() == "linear"


def test_explicit_log_axis_counts_nonpositive_values():
    table = _table([{"N": N, "real_loop_residual": v} for N, v in ((2, -1.0), (3, 0.5), (4, 5.0))],
                   ("N",), ("real_loop_residual",))
    assert plot_sweep(table, "N", "real_loop_residual").axes[0].get_yscale() == "linear"
    fig = plot_sweep(table, "N", "real_loop_residual", logy=True)
    assert len(fig.axes[0].lines[0].get_xdata()) == 2
    assert any("1 point omitted (<= 0 on a log axis: 1)" in t for t in _texts(fig))


def test_a_categorical_axis_keeps_its_points(growth):
    ax = plot_sweep(growth, "topology", "allowable_exact").axes[0]
    assert len(ax.lines) == 5 and [len(ln.get_xdata()) for ln in ax.lines] == [2] * 5
    assert [ln.get_label() for ln in ax.lines][0] == "N = 2"


def test_labels_come_from_measure_info(growth):
    table = _table([{"N": 2, "solver_time": 0.1}, {"N": 3, "solver_time": 0.2}], ("N",),
                   ("solver_time",))
    ax = plot_sweep(table, "N", "solver_time").axes[0]
    assert ax.get_ylabel() == "solver time [s]" and ax.get_xlabel() == "N (followers)"
    labels = [ln.get_label() for ln in plot_allowable_vs_n(growth).axes[0].lines]
    assert "allowable delta_theta (Frobenius), topology = ring" in labels


def test_coinciding_curves_are_named(growth):
    texts = _texts(plot_allowable_vs_n(growth))
    assert any("allowable_exact coincides with allowable_spectral" in t for t in texts)
    assert not any("allowable_frobenius coincides" in t or "direct_lmi coincides" in t
                   for t in texts)


def test_ax_draws_into_the_given_axes(growth):
    fig = Figure()
    left, right = fig.subplots(1, 2)
    assert plot_sweep(growth, "N", "allowable_exact", ax=right) is fig
    assert len(right.lines) == 2 and not left.lines
    assert plot_allowable_vs_n(growth, ax=left) is fig and len(left.lines) == 8


def test_unknown_columns_are_refused(growth):
    with pytest.raises(ConfigError, match="y: 'b' is no column"):
        plot_sweep(growth, "N", "b")
    with pytest.raises(ConfigError, match="hue: 'c1' is no column"):
        plot_sweep(growth, "N", "allowable_exact", hue="c1")


# -- the figure of a run --------------------------------------------------------------------

@pytest.fixture(scope="module")
def practical_run():
    """Theorem 4 on the paper example, short and coarse: t_f = 1.98 and T = 2 inside the run."""
    d4 = design_practical(paper_problem(), c1=0.9, kappa_a=0.001, t_f=1.98, delta=0.02, x0=X0,
                          strict=False)
    return simulate(d4, robot_manipulators(), x0=X0, theta=paper_sensitivity(), t_end=2.2,
                    n_points=41)


@pytest.fixture(scope="module")
def failing_run():
    """delta_theta = 0.6, far beyond the allowable bound: the Lyapunov check fails."""
    pb = paper_problem(delta_theta=0.6).replace(rho=0.0)
    d = design_output_feedback(pb, c1=0.9, kappa_a=0.001, strict=False)
    r = simulate(d, IntegratorChain(2, 4), x0=X0, theta=paper_sensitivity(), t_end=1.5,
                 n_points=41)
    assert not r.check_lyapunov_decrease().ok
    return r


@pytest.mark.slow
def test_run_figure_titles_events_and_time_axis(practical_run, tmp_path):
    fig = practical_run.plot()
    title = fig.get_suptitle()
    assert title.startswith("Practical prescribed-time protocol (Theorem 4): ")
    assert "showing" not in title                                # every follower is drawn
    labels = [ln.get_label() for ln in fig.axes[0].lines]
    assert "t_f = 1.98 s (switch to a constant gain)" in labels
    assert "T = 2 s (prescribed time)" in labels
    assert fig.axes[0].get_xscale() == "symlog"                  # the transient readable
    assert fig.axes[0].get_xlim() == (0.0, pytest.approx(2.2))
    assert not any("FAILS" in t for t in _texts(fig))            # the check holds: no flag
    fig.savefig(tmp_path / "run.png", dpi=50)
    _inside_figure(fig, [fig._suptitle, fig.legends[0]])
    assert practical_run.plot(time_axis="linear").axes[0].get_xscale() == "linear"


def test_run_figure_says_which_followers_it_shows(practical_run):
    fig = practical_run.plot(max_followers=3)
    assert "showing 3 of 4 followers" in fig.get_suptitle()
    assert [ln.get_label() for ln in fig.axes[0].lines][:4] == ["leader", "follower 1",
                                                                "follower 2", "follower 3"]


def test_run_figure_colours_are_distinct_for_25_followers(practical_run):
    def tile(a):
        return None if a is None else np.concatenate([a[:, :1]] + [a[:, 1:2]] * 25, axis=1)
    wide = dataclasses.replace(practical_run, **{k: tile(getattr(practical_run, k))
                                                 for k in ("x", "xhat", "u", "theta")})
    fig = wide.plot(show_lyapunov=False)
    agents = [ln for ln in fig.axes[0].lines if not ln.get_label().startswith(("t_f", "T "))]
    assert len(agents) == 26
    colours = [matplotlib.colors.to_rgba(ln.get_color()) for ln in agents]
    assert colours[0] == (0.0, 0.0, 0.0, 1.0) and agents[0].get_linewidth() > agents[1].get_linewidth()
    assert len(set(colours)) == 26
    bar = fig.axes[-1]                                   # beyond 20 a colour bar names them
    ticks = bar.get_yticks()
    assert bar.get_ylabel() == "follower" and ticks[0] == 1 and ticks[-1] == 25
    assert np.all(ticks == np.round(ticks))              # follower numbers, not 0.5, 3.5, ...


def test_failed_lyapunov_check_is_flagged_in_red(failing_run):
    fig = failing_run.plot()
    flags = [t for t in fig.findobj(Text) if "FAILS" in t.get_text()]
    assert len(flags) == 1 and matplotlib.colors.to_rgba(flags[0].get_color()) == (1, 0, 0, 1)
    assert flags[0].get_text() == failing_run.check_lyapunov_decrease().line()


def test_run_figure_ax_draws_into_the_given_figure_or_axes(practical_run):
    fig = Figure(figsize=(10, 12))
    assert practical_run.plot(ax=fig) is fig and len(fig.axes) == 8
    fig = Figure(figsize=(10, 12))
    host = fig.add_subplot()
    assert practical_run.plot(ax=host) is fig and len(fig.axes) == 8 and host not in fig.axes


def test_run_figure_bad_options(practical_run):
    with pytest.raises(ModelError, match="time_axis"):
        practical_run.plot(time_axis="semilog")
    with pytest.raises(ModelError, match="max_followers"):
        practical_run.plot(max_followers=0)
    with pytest.raises(ModelError, match="ax must be"):
        practical_run.plot(ax="figure")


def test_one_group_takes_one_colour_per_measure(growth):
    from matplotlib.colors import to_hex
    ring = _table([r for r in growth if r["topology"] == "ring"], growth.axes, growth.measures)
    ax = plot_allowable_vs_n(ring).axes[0]
    colours = [to_hex(ln.get_color()) for ln in ax.lines]
    assert len(ax.lines) > 1 and len(set(colours)) == len(colours)


def test_run_figure_names_the_model_of_v_and_the_sensitivity():
    """A real-loop design's V is xi' P xi, not (35): the figure's V axis and title say which V
    and which theta (the adversary here); the paper's design keeps V (35)."""
    from lmi_ptc import design_real_loop
    from lmi_ptc.simulation import AdversarialSensitivity
    pb = paper_problem()
    plant, x0 = IntegratorChain(2, 4), paper_initial_state()
    real = design_real_loop(pb, kappa_a=0.001, delta_theta=0.09)
    paper = design_output_feedback(pb, c1=0.9, kappa_a=0.001)
    runs = {name: simulate(d, plant, x0=x0, theta=AdversarialSensitivity(), t_end=0.5,
                           n_points=60) for name, d in (("real", real), ("paper", paper))}
    labels = {name: run.plot().axes[-2].get_ylabel() for name, run in runs.items()}
    titles = {name: run.plot().get_suptitle() for name, run in runs.items()}
    assert "xi' P" in labels["real"] and "(35)" not in labels["real"]
    assert "(35)" in labels["paper"]
    assert "real loop's certificate" in titles["real"] and "adversarial" in titles["real"]
    assert "(35), of (33)" in titles["paper"]


# -- aggregated study figures ---------------------------------------------------------------

@pytest.fixture
def seeded():
    """Five random graphs (seeds) per N, two measures: the new user's study, made up."""
    rng = np.random.default_rng(5)
    rows = [{"N": N, "seed": seed, "topology": "random",
             "allowable_exact": float(rng.uniform(0.1, 0.3) / N),
             "direct_lmi_real": float(rng.uniform(0.4, 0.6) / N)}
            for N in (4, 6, 8, 10) for seed in range(5)]
    return _table(rows, ("N", "seed", "topology"), ("allowable_exact", "direct_lmi_real"))


def _by_n(table, measure):
    out = {}
    for r in table:
        out.setdefault(r["N"], []).append(r[measure])
    return {N: np.array(v) for N, v in sorted(out.items())}


@pytest.mark.parametrize("spread", ["std", "minmax", "ci95"])
def test_aggregate_over_the_seeds_with_error_bars(seeded, spread):
    """One point per N: the mean of the five graphs, bars of their spread (computed here from
    the rows), one line per measure, not one per seed."""
    from scipy import stats
    ax = plot_sweep(seeded, "N", ["allowable_exact", "direct_lmi_real"], aggregate="mean",
                    spread=spread).axes[0]
    assert len(ax.containers) == 2                     # two measures, the seeds aggregated
    for container, measure in zip(ax.containers, ["allowable_exact", "direct_lmi_real"]):
        line, (bars,) = container.lines[0], container.lines[2]
        values = _by_n(seeded, measure)
        mean = np.array([v.mean() for v in values.values()])
        assert np.allclose(line.get_xdata(), list(values)) and np.allclose(line.get_ydata(), mean)
        segments = np.array([seg[:, 1] for seg in bars.get_segments()])   # (lower, upper) per N
        if spread == "minmax":
            expected = np.array([[v.min(), v.max()] for v in values.values()])
        else:
            half = np.array([v.std(ddof=1) for v in values.values()])
            if spread == "ci95":
                half *= stats.t.ppf(0.975, 4) / np.sqrt(5)
            expected = np.stack([mean - half, mean + half], axis=1)
        assert np.allclose(np.sort(segments, axis=1), expected)
    assert any("each point the mean of 5 rows over seed" in t for t in _texts(ax.figure))


def test_median_and_no_bars(seeded):
    ax = plot_sweep(seeded, "N", "allowable_exact", aggregate="median").axes[0]
    (line,) = ax.lines
    assert np.allclose(line.get_ydata(), [np.median(v) for v in _by_n(seeded,
                                                                      "allowable_exact").values()])


@pytest.mark.parametrize("hue", [None, ""])
def test_no_grouping_draws_one_series_per_measure(seeded, hue):
    """hue None or "": one series per measure over every row; rows that share an N are markers,
    not a line joining unrelated graphs, and a note says so."""
    ax = plot_sweep(seeded, "N", "allowable_exact", hue=hue).axes[0]
    (line,) = ax.lines
    assert len(line.get_xdata()) == 20 and line.get_linestyle() == "None"
    assert any("points, not lines" in t for t in _texts(ax.figure))
    auto = plot_sweep(seeded, "N", "allowable_exact").axes[0]   # "auto": a line per seed
    assert len(auto.lines) == 5


def test_a_capped_measure_has_no_offset_axis():
    """Values 1 - 1e-9 .. 1 are drawn on a plain axis ("1"), not "1e-9 + 9.9999999e-1"."""
    rows = [{"N": N, "constant_theta_limit": 1.0 - 1e-9 * (N % 2)} for N in range(2, 7)]
    fig = plot_sweep(_table(rows, ("N",), ("constant_theta_limit",)), "N",
                     "constant_theta_limit")
    FigureCanvasAgg(fig).draw()
    assert fig.axes[0].yaxis.get_offset_text().get_text() == ""


def test_allowable_vs_n_draws_the_real_loop_and_titles_name_the_models(seeded):
    fig = plot_allowable_vs_n(seeded, aggregate="mean", spread="std")
    ax = fig.axes[0]
    labels = [c.get_label() for c in ax.containers]
    assert any(MEASURE_INFO["direct_lmi_real"][0] in lab for lab in labels)
    assert ax.get_title() == "of (33): allowable_exact; of the real loop: direct_lmi_real"


@pytest.mark.parametrize("kwargs, match", [
    (dict(aggregate="avg"), "aggregate must be one of mean, median"),
    (dict(spread="std"), "needs aggregate"),
    (dict(aggregate="mean", spread="sem"), "spread must be one of"),
    (dict(aggregate="mean", over="graph"), "over: 'graph' is no axis"),
])
def test_bad_aggregation_arguments(seeded, kwargs, match):
    with pytest.raises(ConfigError, match=match):
        plot_sweep(seeded, "N", "allowable_exact", **kwargs)


def test_every_measure_names_its_model():
    from lmi_ptc.studies import MEASURE_MODEL, MEASURES
    assert set(MEASURE_MODEL) == set(MEASURES)
