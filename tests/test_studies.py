import json

import numpy as np
import pytest

from lmi_ptc import ModelError
from lmi_ptc.studies import SweepTable, build_problem, plot_allowable_vs_n, plot_sweep, run_configuration, sweep


def test_serial_sweep_rows_keep_configuration(paper):
    table = sweep(paper, {"c1": [0.5, 0.9], "N": [4, 6]}, ("c", "b", "allowable_frobenius"),
                  executor="serial", progress=False)
    assert len(table) == 4
    rows = list(table)
    assert [(r["c1"], r["N"]) for r in rows] == [(0.5, 4), (0.5, 6), (0.9, 4), (0.9, 6)]
    assert all(r["error"] is None and r["c"] > 0 for r in rows)
    # a row can be rerun alone and gives the same numbers
    again = run_configuration(paper, {"c1": 0.9, "N": 6}, ("c", "b"))
    assert again["c"] == pytest.approx(rows[3]["c"], rel=1e-9)


def test_paper_row_matches_direct_design(paper, paper_design):
    row = run_configuration(paper, {"c1": 0.9}, ("c", "b", "allowable_exact"))
    # a fresh compile and a cached re-solve of the block SDPs agree to the solver's accuracy
    assert row["c"] == pytest.approx(paper_design.c, rel=1e-6)
    assert row["allowable_exact"] == pytest.approx(paper_design.delta_theta_scale_exact * 0.09, rel=1e-6)


def test_failing_configuration_is_an_error_row(paper):
    table = sweep(paper, {"c1": [0.9, 1.5]}, ("c",), executor="serial", progress=False)
    ok, bad = list(table)
    assert ok["error"] is None
    assert bad["c"] is None and bad["error"].startswith("ModelError") and "c1" in bad["error"]


def test_non_hurwitz_configuration_is_an_error_row(paper):
    row = run_configuration(paper, {"K": [-1.0, 1.0]}, ("c",))
    assert row["error"].startswith("NotHurwitzError")


@pytest.mark.slow
def test_process_pool_gives_the_same_rows(paper):
    grid = [{"c1": 0.7}, {"c1": 0.9, "topology": "ring", "N": 5}, {"c1": 2.0}]
    serial = sweep(paper, grid, ("c", "b"), executor="serial", progress=False)
    pooled = sweep(paper, grid, ("c", "b"), max_workers=2, progress=False)
    for a, b in zip(serial, pooled):
        assert (a["error"] is None) == (b["error"] is None)
        if a["error"] is None:
            # workers run one BLAS thread, this process two: equal to the SDP's accuracy
            assert a["c"] == pytest.approx(b["c"], rel=1e-6)


@pytest.mark.slow
def test_dask_local_cluster_gives_identical_rows(paper):
    distributed = pytest.importorskip("dask.distributed")
    grid = {"c1": [0.6, 0.9]}
    pooled = sweep(paper, grid, ("c", "b"), max_workers=2, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        dask_rows = sweep(paper, grid, ("c", "b"), executor=client, progress=False)
    assert [r["c"] for r in dask_rows] == pytest.approx([r["c"] for r in pooled], rel=1e-12)


def test_build_problem_axes(paper):
    pb = build_problem(paper, {"N": 7, "topology": "random", "seed": 3, "delta_theta_scale": 0.5})
    assert pb.N == 7 and np.allclose(pb.delta_theta, 0.045)
    assert build_problem(paper, {"topology": "star", "N": 5}).network.adjacency[0].sum() == 4
    with pytest.raises(ModelError, match="unknown sweep axes"):
        build_problem(paper, {"nope": 1})
    with pytest.raises(ModelError, match="topology"):
        build_problem(paper, {"topology": "torus"})


def test_unknown_measure_and_axis(paper):
    with pytest.raises(ModelError, match="unknown measures"):
        sweep(paper, {"c1": [0.9]}, ("nope",), executor="serial")
    with pytest.raises(ModelError, match="unknown sweep axes"):
        sweep(paper, {"colour": [1]}, ("c",), executor="serial")


def test_exports(tmp_path, paper):
    table = sweep(paper, {"c1": [0.6, 0.9]}, ("c", "certified"), executor="serial", progress=False)
    table.to_csv(tmp_path / "t.csv")
    text = (tmp_path / "t.csv").read_text().splitlines()
    assert (text[0] == "c1,c,certified,failed,delta_theta_used,time,error,retries"
            and len(text) == 3)
    import csv
    rows = list(csv.DictReader(text))   # c1 = 0.6 fails (allowable); the profile is the base's
    assert [r["failed"] for r in rows] == ["allowable", ""]
    assert json.loads(rows[0]["delta_theta_used"]) == [0.08, 0.09, 0.08, 0.09]
    data = json.loads(table.to_json(tmp_path / "t.json"))
    assert data["rows"][1]["c1"] == 0.9
    pd = pytest.importorskip("pandas")
    df = table.to_pandas()
    assert isinstance(df, pd.DataFrame) and list(df["c1"]) == [0.6, 0.9]


def test_plots_without_display(paper):
    table = sweep(paper, {"N": [3, 4, 6], "c1": [0.9]},
                  ("allowable_frobenius", "allowable_spectral", "allowable_exact"),
                  executor="serial", progress=False)
    fig = plot_sweep(table, "N", "allowable_frobenius", hue="c1")
    ax = fig.axes[0]
    assert len(ax.lines) == 1 and list(ax.lines[0].get_xdata()) == [3, 4, 6]
    # the paper's remark: the bound shrinks as N grows
    y = ax.lines[0].get_ydata()
    assert y[0] > y[1] > y[2]
    fig2 = plot_allowable_vs_n(table)
    assert len(fig2.axes[0].lines) == 3
    assert isinstance(table, SweepTable)


@pytest.mark.slow
def test_empirical_limit_brackets_from_above_the_certified_values(paper_design):
    from lmi_ptc.robust import certified_delta_theta
    from lmi_ptc.studies import empirical_delta_theta_limit
    emp = empirical_delta_theta_limit(paper_design, rtol=0.5, max_runs=3)
    assert emp.log[0]["max_delta_theta"] == 0.95 and not emp.log[0]["converged"]
    assert emp.lower < emp.upper <= 0.95
    assert any(e["converged"] for e in emp.log)
    certified_pencil = paper_design.delta_theta_scale_exact * paper_design.problem.delta_theta.max()
    certified_lmi = certified_delta_theta(paper_design.problem).max_delta_theta
    assert certified_pencil <= certified_lmi <= emp.upper
    assert certified_lmi <= emp.lower  # this adversary does not break what the direct LMI certifies


@pytest.mark.slow
def test_real_loop_measures(paper):
    """The real-loop measures of a sweep: its certified box beyond (33)'s, within its necessary
    limit, its design's b, the Theorem 3 design's own V failing along it."""
    from lmi_ptc.studies import MEASURES, sweep
    names = ("direct_lmi", "direct_lmi_real", "constant_theta_limit_real", "b_real",
             "real_loop_residual")
    assert set(names) <= set(MEASURES)
    row = sweep(paper, {"c1": [0.9]}, names, executor="serial", progress=False).rows[0]
    assert row["error"] is None
    assert row["direct_lmi"] < 0.48 <= row["direct_lmi_real"] <= row["constant_theta_limit_real"]
    assert row["b_real"] >= paper.T and row["real_loop_residual"] > 0


def test_a_row_does_not_depend_on_the_rows_before_it(paper):
    # Rows no longer clear the compiled SDPs: every solve starts a new Clarabel solver, so the
    # same configuration gives the same row after another one (as on a fresh worker).
    from lmi_ptc.synthesis import clear_cache
    a, b = {"N": 30, "topology": "ring", "c1": 0.9}, {"N": 7, "topology": "path", "c1": 0.5}
    clear_cache()
    first = run_configuration(paper, a, ("c", "b", "kappa_b"))
    run_configuration(paper, b, ("c", "b", "kappa_b"))
    again = run_configuration(paper, a, ("c", "b", "kappa_b"))
    assert first["error"] is None
    assert [first[m] for m in ("c", "b", "kappa_b")] == [again[m] for m in ("c", "b", "kappa_b")]
