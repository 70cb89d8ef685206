"""The study layer's measures and rows: what the robust measures' cache keys on, the direct LMI's
form, the profile of a rebuilt network, the failed column, the sweep's summary, MEASURE_INFO."""

import numpy as np
import pytest

from lmi_ptc import ModelError
from lmi_ptc.studies import (MEASURE_INFO, MEASURES, run_configuration, study_fingerprint, sweep)
from lmi_ptc.studies.measures import clear_problem_cache


@pytest.fixture
def robust_calls(monkeypatch):
    """Every call of certified_delta_theta and constant_theta_limit, by name and method."""
    import lmi_ptc.robust as robust
    calls = []
    for name in ("certified_delta_theta", "constant_theta_limit"):
        original = getattr(robust, name)

        def spy(problem, *args, _original=original, _name=name, **kwargs):
            calls.append((_name, kwargs.get("method"), kwargs.get("model")))
            return _original(problem, *args, **kwargs)

        monkeypatch.setattr(robust, name, spy)
    clear_problem_cache()
    yield calls
    clear_problem_cache()


def test_robust_measures_computed_once_per_what_they_depend_on(paper, robust_calls):
    """T and rho do not enter the direct LMI or the constant-theta limit: T = 1 and T = 4 share
    one computation (the key once held the whole problem); another K does not."""
    names = ("direct_lmi", "constant_theta_limit")
    rows = [run_configuration(paper, config, names)
            for config in ({"T": 1.0}, {"T": 4.0}, {"T": 4.0, "rho": 0.5},
                           {"K": [9.0, 10.0]})]
    assert all(r["error"] is None for r in rows)
    assert rows[0]["direct_lmi"] == rows[1]["direct_lmi"] == rows[2]["direct_lmi"]
    assert rows[3]["direct_lmi"] != rows[0]["direct_lmi"]
    assert [c[0] for c in robust_calls] == ["certified_delta_theta", "constant_theta_limit"] * 2


@pytest.mark.slow
def test_keyed_out_fields_do_not_change_the_robust_values(paper):
    """The cache's premise, without the cache: the values do not depend on T or rho."""
    from lmi_ptc.robust import certified_delta_theta, constant_theta_limit
    other = paper.replace(T=4.0, rho=0.5)
    for model in ("paper", "real"):
        a, b = (certified_delta_theta(p, method="s-procedure", model=model, design=False)
                for p in (paper, other))
        assert a.max_delta_theta == b.max_delta_theta
        a, b = (constant_theta_limit(p, model=model) for p in (paper, other))
        assert a.max_delta_theta == b.max_delta_theta


@pytest.mark.slow
def test_direct_lmi_form_is_an_option_auto_resolved_per_problem(paper, robust_calls):
    """A study's "auto" reaches the library, which resolves it per problem (the example's box is
    not uniform: the S-procedure at N = 4)."""
    table = sweep(paper, {"robust_method": ["auto", "vertices"]}, ("direct_lmi",),
                  executor="serial", progress=False)
    auto, vertices = table.rows
    assert [c[1] for c in robust_calls] == ["auto", "vertices"]
    assert auto["robust_method"] == "auto" and auto["direct_lmi"] == pytest.approx(
        vertices["direct_lmi"], rel=1e-3)   # the paper example: the same limit
    # the sweep option sets the rows without the axis, and becomes an axis
    robust_calls.clear()
    table = sweep(paper, {"N": [3]}, ("direct_lmi_real",), executor="serial", progress=False,
                  robust_method="vertices")
    assert table.axes == ("N", "robust_method") and table.rows[0]["robust_method"] == "vertices"
    assert robust_calls == [("certified_delta_theta", "vertices", "real")]


@pytest.mark.slow
def test_direct_lmi_beyond_the_vertex_limit(paper):
    """N = 13 was an error row ("use method='s-procedure'"): "auto" is the S-procedure."""
    row = run_configuration(paper, {"N": 13, "topology": "ring"}, ("direct_lmi",))
    assert row["error"] is None and 0 < row["direct_lmi"] < 0.09


def test_robust_method_refused_before_work(paper):
    with pytest.raises(ModelError, match="robust_method must be one of"):
        sweep(paper, {"robust_method": ["s-procedure", "lmi"]}, ("direct_lmi",),
              executor="serial", progress=False)
    with pytest.raises(ModelError, match="robust_method must be one of"):
        sweep(paper, {"c1": [0.9]}, ("direct_lmi",), robust_method="exact", progress=False)


def test_robust_method_is_part_of_the_fingerprint(paper):
    base = study_fingerprint(paper, {"c1": [0.9]}, ("direct_lmi",))
    assert study_fingerprint(paper, {"c1": [0.9]}, ("direct_lmi",), robust_method="vertices") \
        != base


def test_a_sweep_over_n_has_one_profile(paper):
    """The base's own profile (0.08, 0.09, ...) at its N = 4, a uniform 0.09 elsewhere, was a kink
    in every curve over N: a rebuilt network takes the uniform profile at every N."""
    table = sweep(paper, {"N": [3, 4, 5]}, ("allowable_exact",), executor="serial",
                  progress=False)
    assert [r["delta_theta_used"] for r in table] == [[0.09] * 3, [0.09] * 4, [0.09] * 5]
    # without a network axis the base's own profile stays, and an explicit one is kept
    assert run_configuration(paper, {"c1": 0.9}, ())["delta_theta_used"] == [0.08, 0.09] * 2
    row = run_configuration(paper, {"N": 2, "delta_theta": [0.01, 0.02]}, ())
    assert row["delta_theta_used"] == [0.01, 0.02]


def test_rebuilt_network_takes_the_largest_growth_rate(paper):
    from lmi_ptc.studies import build_problem
    base = paper.replace(rho=[[1.0, 0.1], [2.0, 0.05], [1.0, 0.1], [1.0, 0.1]])
    assert np.array_equal(build_problem(base, {"N": 4}).rho, np.tile([2.0, 0.1], (4, 1)))


def test_failed_column(paper):
    table = sweep(paper, {"c1": [0.6, 0.9]}, ("c",), executor="serial", progress=False)
    assert table.column("failed") == ["allowable", ""]
    # no measure built the design: no certificates to name
    assert run_configuration(paper, {"c1": 0.6}, ("constant_theta_limit",))["failed"] is None
    assert run_configuration(paper, {"c1": 1.5}, ("c",))["failed"] is None   # an error row


def test_summary_names_error_rows_and_uncertified_rows(paper):
    table = sweep(paper, [{"c1": 0.6}, {"c1": 0.9}, {"c1": 1.5}], ("c",), executor="serial",
                  progress=False)
    text = table.summary()
    assert "1 rows with errors:\n  row 2 (c1=1.5): ModelError:" in text
    assert "1 rows whose design is not certified:\n  row 0 (c1=0.6): failed allowable" in text
    assert "row 1" not in text and "c1" in table.to_text().splitlines()[0]
    clean = sweep(paper, {"c1": [0.9]}, ("c",), executor="serial", progress=False)
    assert "every row computed without error" in clean.summary()


def test_every_measure_has_readable_info():
    assert set(MEASURE_INFO) == set(MEASURES)
    for name, (label, unit, description) in MEASURE_INFO.items():
        assert label and description and unit in ("", "s"), name


def test_real_loop_design_shared_by_rows_of_other_theorem3_options(paper, monkeypatch):
    """b_real reads the problem and kappa_a only: rows that differ in c1 or the margin share one
    real-loop design; another kappa_a does not."""
    import lmi_ptc.robust as robust
    calls = []
    original = robust.design_real_loop

    def spy(problem, **kwargs):
        calls.append(kwargs["kappa_a"])
        return original(problem, **kwargs)

    monkeypatch.setattr(robust, "design_real_loop", spy)
    clear_problem_cache()
    small = {"N": 2, "topology": "path"}
    rows = [run_configuration(paper, dict(small, **opts), ("b_real",))
            for opts in ({"c1": 0.5}, {"c1": 0.9, "margin": 1.0}, {"kappa_a": 0.01})]
    clear_problem_cache()
    assert all(r["error"] is None for r in rows) and rows[0]["b_real"] == rows[1]["b_real"]
    assert calls == [0.001, 0.01]


@pytest.mark.slow
def test_real_loop_least_b_searched_once_over_T(paper, monkeypatch):
    """The real loop's robust decay LMI has neither T nor rho: rows at T = 1, 2, 4 and another
    rho share one search from b >= REAL_B_FLOOR (it ran once per T), each row's b is within
    B_RTOL of that row's own search, and a T above the searched least b gives b = T, rechecked on
    the shared P; a T below the floor is its own search."""
    import lmi_ptc.robust as robust
    from lmi_ptc.studies.rows import build_problem
    from lmi_ptc.tolerances import B_RTOL, REAL_B_FLOOR
    floors = []
    original = robust.design_real_loop

    def spy(problem, **kwargs):
        floors.append(problem.T)
        return original(problem, **kwargs)

    monkeypatch.setattr(robust, "design_real_loop", spy)
    clear_problem_cache()
    small = {"N": 3, "topology": "ring"}
    configs = [dict(small, T=T, **extra) for T, extra in
               ((1.0, {}), (2.0, {}), (2.0, {"rho": 0.5}), (4.0, {}), (0.5, {}))]
    rows = [run_configuration(paper, config, ("b_real",)) for config in configs]
    clear_problem_cache()
    assert all(r["error"] is None for r in rows)
    assert floors == [REAL_B_FLOOR, 0.5]
    monkeypatch.setattr(robust, "design_real_loop", original)
    for config, row in zip(configs, rows):
        own = original(build_problem(paper, config), strict=False)
        assert own.certified and row["b_real"] >= config["T"]
        assert row["b_real"] == pytest.approx(own.b, rel=B_RTOL), config
    b_min = rows[0]["b_real"]
    assert 1.0 < b_min < 4.0 and rows[3]["b_real"] == 4.0  # the T above b_min: b = T


def test_real_loop_least_b_not_certified_is_nan_not_an_error_row(paper):
    """A box beyond the real loop's certified limit (0.5091 uniform on the example's network):
    no b is certified by the shared search, so b_real is NaN in a row without an error, as the
    other measures of a not certified design."""
    clear_problem_cache()
    row = run_configuration(paper, {"N": 2, "topology": "path", "delta_theta": 0.9},
                            ("b_real",))
    clear_problem_cache()
    assert row["error"] is None and np.isnan(row["b_real"])


def test_real_loop_least_b_at_T_rechecked_on_the_shared_P(paper):
    """A design's residual_at(b) holds above its least b and fails below it."""
    from lmi_ptc.design.certificates import holds
    from lmi_ptc.robust import design_real_loop
    from lmi_ptc.studies.rows import build_problem
    d = design_real_loop(build_problem(paper, {"N": 3, "topology": "ring", "T": 1.0}))
    assert holds("robust_decay", d.residual_at(d.b)) and holds("robust_decay",
                                                               d.residual_at(10 * d.b))
    assert not holds("robust_decay", d.residual_at(0.9 * d.b))
    with pytest.raises(ModelError, match="b"):
        d.residual_at(-1.0)


@pytest.mark.slow
def test_real_loop_empirical_limit_keyed_on_what_its_runs_read(paper, monkeypatch):
    """empirical_limit_real was keyed on the whole problem: another rho (which its runs on the
    linear chains do not read) recomputed it. Rows differing in rho or c1 share one; another T
    (the runs' horizon) or kappa_a (the design) does not."""
    import lmi_ptc.studies.measures as measures
    calls = []

    class Limit:
        upper = 0.5

    def stub(design):
        calls.append((design.problem.T, design.kappa_a))
        return Limit()

    monkeypatch.setattr(measures, "empirical_delta_theta_limit", stub)
    clear_problem_cache()
    small = {"N": 2, "topology": "path"}
    for extra in ({}, {"rho": 0.5}, {"c1": 0.5}, {"T": 3.0}, {"kappa_a": 0.01}, {"N": 3}):
        row = run_configuration(paper, dict(small, **extra), ("empirical_limit_real",))
        assert row["error"] is None and row["empirical_limit_real"] == 0.5
    clear_problem_cache()
    assert calls == [(paper.T, 0.001), (3.0, 0.001), (paper.T, 0.01), (paper.T, 0.001)]


@pytest.mark.slow
def test_real_loop_empirical_limit_does_not_read_rho(paper):
    """The premise of that key, without the cache: rho does not change the limit."""
    from lmi_ptc.robust import design_real_loop
    from lmi_ptc.studies import empirical_delta_theta_limit
    from lmi_ptc.studies.rows import build_problem
    pb = build_problem(paper, {"N": 2, "topology": "path"})
    a, b = (empirical_delta_theta_limit(design_real_loop(p), max_runs=4)
            for p in (pb, pb.replace(rho=0.5)))
    assert a.upper == b.upper and a.lower == b.lower


def test_progress_bar_stays_when_done(paper, capsys):
    """The bar vanished at the end (leave=False: its line blanked), taking the study's duration
    with it; it stays, at 100 %."""
    pytest.importorskip("tqdm")
    sweep(paper, {"c1": [0.9]}, ("c",), executor="serial", progress=True)
    err = capsys.readouterr().err
    last = err.rstrip("\n").split("\r")[-1]
    assert "sweep: 100%" in last and "1/1" in last


def test_auto_is_the_s_procedure_in_the_library_too(paper):
    """The library's "auto" took the 2^m vertex LMIs for (33) up to 12 uncertain followers
    (97 s at N = 8 against 0.48 s): it is the S-procedure, as in a study; on the example it
    certifies the vertex form's limit (the exact one for quadratic stability) to the bisection's
    width."""
    from lmi_ptc.robust import certified_delta_theta
    from lmi_ptc.tolerances import SCALE_RTOL
    auto = certified_delta_theta(paper, design=False)
    vertices = certified_delta_theta(paper, method="vertices", design=False)
    assert auto.method == "s-procedure" and vertices.method == "vertices"
    assert auto.max_delta_theta == pytest.approx(vertices.max_delta_theta, rel=2 * SCALE_RTOL)
