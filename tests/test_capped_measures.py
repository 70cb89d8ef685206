"""Capped measures: a sweep's ``<measure>_capped`` columns and the figures' mark of them.

A measure is capped when its search reached the end of the allowed range (delta_theta -> 1)
without a failure: the real loop's constant-theta limit on the example is (every vertex of
the real loop stays Hurwitz up to delta_theta = 1, docs/findings.md 9), (33)'s direct LMI is
not (0.2035)."""

import numpy as np
import pytest

from lmi_ptc.studies import plot_sweep, sweep
from lmi_ptc.studies.measures import CAPPED, MEASURES
from lmi_ptc.studies.plots import CAPPED_MARKER


@pytest.fixture(scope="module")
def table():
    from lmi_ptc.examples import paper_problem
    return sweep(paper_problem(), {"c1": [0.8, 0.9]},
                 ("direct_lmi", "constant_theta_limit_real", "c"), executor="serial",
                 progress=False)


def test_capped_columns_follow_their_measures(table):
    cols = table.columns
    for m in ("direct_lmi", "constant_theta_limit_real"):
        assert cols[cols.index(m) + 1] == f"{m}_capped"
    assert "c_capped" not in cols and "c" not in CAPPED
    header = table.to_csv().splitlines()[0].split(",")
    assert header[header.index("direct_lmi") + 1] == "direct_lmi_capped"
    assert "constant_theta_limit_real_capped" in table.to_text()


def test_capped_means_the_end_of_the_range(table):
    """Capped exactly where the value is the end of the allowed range, max delta_theta -> 1
    (the real loop's constant-theta limit loses a vertex at theta_k ~ 3e-9 only)."""
    for r in table:
        assert r["error"] is None
        for m in ("direct_lmi", "constant_theta_limit_real"):
            assert r[f"{m}_capped"] == (r[m] >= 1.0 - 1e-6)
    assert [r["constant_theta_limit_real_capped"] for r in table] == [True, True]
    assert [r["direct_lmi_capped"] for r in table] == [False, False]


def test_figures_mark_the_capped_points(table):
    import matplotlib
    matplotlib.use("Agg")
    ax = plot_sweep(table, "c1", ["direct_lmi", "constant_theta_limit_real"]).axes[0]
    marks = [ln for ln in ax.lines if ln.get_marker() == CAPPED_MARKER]
    assert len(marks) == 1
    assert np.allclose(marks[0].get_xdata(), [0.8, 0.9])
    assert np.allclose(marks[0].get_ydata(), [r["constant_theta_limit_real"] for r in table])
    assert marks[0].get_label() == "capped"
    notes = " ".join(t.get_text() for t in ax.texts)
    assert "up arrow" in notes and "_capped" in notes
    # without a capped value, no mark and no note
    ax = plot_sweep(table, "c1", "direct_lmi").axes[0]
    assert not [ln for ln in ax.lines if ln.get_marker() == CAPPED_MARKER]
    assert "up arrow" not in " ".join(t.get_text() for t in ax.texts)


def test_an_error_row_has_no_capped_value():
    from lmi_ptc.examples import paper_problem
    from lmi_ptc.studies import run_configuration
    row = run_configuration(paper_problem(), {"K": [-1.0, 1.0]}, ("direct_lmi",))
    assert row["error"] and row["direct_lmi"] is None and row["direct_lmi_capped"] is None


def test_every_capped_measure_is_a_measure():
    assert set(CAPPED) <= set(MEASURES)
