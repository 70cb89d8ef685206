"""Progress reports of the long calls (#18): silent by default, a tqdm bar with progress=True
(silent without tqdm), or a callback progress(done, total, message) after every step."""

import numpy as np
import pytest

from lmi_ptc import ModelError
from lmi_ptc.robust import (certified_delta_theta, compare_pencil_lmi, conservatism_table,
                            constant_theta_limit, design_real_loop, min_b_gevp)
from lmi_ptc.simulation import IntegratorChain, simulate
from lmi_ptc.studies import empirical_delta_theta_limit
from lmi_ptc.tolerances import SIMULATION_PROGRESS_STEPS


class Calls(list):
    def __call__(self, done, total, message):
        assert isinstance(message, str)
        self.append((done, total, message))


def check_reports(calls, n_steps):
    """n_steps step reports, done counting up within one total, then the final done == total."""
    assert len(calls) >= n_steps + 1
    totals = {t for _, t, _ in calls}
    assert len(totals) == 1
    total = totals.pop()
    dones = [d for d, _, _ in calls]
    assert dones == sorted(dones) and dones[-1] == total and max(dones[:-1]) <= total
    assert sorted(set(dones[:-1])) == list(range(1, n_steps + 1))
    return total


def test_certified_delta_theta_reports_every_sdp(paper):
    calls = Calls()
    kwargs = dict(method="s-procedure", max_iter=10)
    res = certified_delta_theta(paper, progress=calls, **kwargs)
    total = check_reports(calls, len(res.statuses))
    assert total == 10
    assert "certified" in calls[0][2] and "max delta_theta" in calls[0][2]
    assert calls[-1][2] == f"certified max delta_theta {res.max_delta_theta:.6g}"
    plain = certified_delta_theta(paper, **kwargs)
    assert res.scale == plain.scale and res.scale_upper == plain.scale_upper
    assert np.array_equal(res.Pc, plain.Pc) and res.b == plain.b


@pytest.mark.slow
def test_min_b_gevp_reports_every_sdp(paper):
    calls = Calls()
    res = min_b_gevp(paper, method="s-procedure", b_rtol=0.1, progress=calls)
    check_reports(calls, len(res.solves))
    # the bisection stops before its budget, and says after how many steps
    assert calls[-1][2] == (f"after {calls[-2][0]} of at most {calls[-1][1]} steps: "
                            f"least b {res.b:.6g}")
    plain = min_b_gevp(paper, method="s-procedure", b_rtol=0.1)
    assert res.b == plain.b and np.array_equal(res.P, plain.P)


def test_design_real_loop_passes_progress_on(paper):
    calls = Calls()
    res = design_real_loop(paper, b_rtol=0.1, progress=calls)
    check_reports(calls, len(res.solves))
    assert "least b" in calls[-1][2]


def test_constant_theta_limit_reports_every_scale(paper):
    calls = Calls()
    res = constant_theta_limit(paper, profile="uniform", rtol=1e-3, progress=calls)
    total = check_reports(calls, len(calls) - 1)
    assert total == 64 + 10
    assert res.scale == constant_theta_limit(paper, profile="uniform", rtol=1e-3).scale


@pytest.mark.slow
def test_empirical_limit_reports_every_simulation(paper_design):
    # converging runs are fast (diverging ones take seconds): a strict criterion fails them
    kwargs = dict(upper_start=0.5, contraction=1e-13, rtol=0.1, max_runs=3)
    calls = Calls()
    emp = empirical_delta_theta_limit(paper_design, progress=calls, **kwargs)
    assert check_reports(calls, len(emp.log)) == 3
    assert [c[2].endswith("did not converge") for c in calls[:-1]] == \
        [not e["converged"] for e in emp.log]
    plain = empirical_delta_theta_limit(paper_design, **kwargs)
    assert (emp.lower, emp.upper, emp.log) == (plain.lower, plain.upper, plain.log)


def test_progress_true_draws_a_tqdm_bar(paper, capsys):
    pytest.importorskip("tqdm")
    res = certified_delta_theta(paper, method="s-procedure", progress=True)
    last = capsys.readouterr().err.rstrip("\n").split("\r")[-1]
    n = len(res.statuses)
    assert "certified delta_theta: 100%" in last and f"{n}/{n}" in last


def test_progress_true_without_tqdm_is_silent(paper, no_tqdm, capsys, recwarn):
    res = certified_delta_theta(paper, method="s-procedure", progress=True)
    out = capsys.readouterr()
    assert res.converged and out.out == "" and out.err == "" and len(recwarn) == 0


def test_silent_by_default(paper, capsys):
    pytest.importorskip("tqdm")
    certified_delta_theta(paper, method="s-procedure")
    out = capsys.readouterr()
    assert out.out == "" and out.err == ""


@pytest.mark.parametrize("bad", [1, "yes", 0.5, [print]])
def test_bad_progress_refused(paper, paper_design, bad):
    calls = [lambda: certified_delta_theta(paper, method="s-procedure", progress=bad),
             lambda: min_b_gevp(paper, progress=bad),
             lambda: design_real_loop(paper, progress=bad),
             lambda: constant_theta_limit(paper, progress=bad),
             lambda: empirical_delta_theta_limit(paper_design, progress=bad),
             lambda: run_paper(paper_design, progress=bad),
             lambda: conservatism_table(paper, progress=bad),
             lambda: compare_pencil_lmi(paper_design, progress=bad)]
    for call in calls:
        with pytest.raises(ModelError, match="progress must be True, False, None or a callable"):
            call()


def test_the_bar_is_closed_when_the_call_fails(paper, monkeypatch):
    """A failing callback (a user's cancel) propagates; the bar does not stay open."""
    tqdm = pytest.importorskip("tqdm.auto")
    closed = []
    original = tqdm.tqdm.close
    monkeypatch.setattr(tqdm.tqdm, "close", lambda self: (closed.append(1), original(self)))

    def cancel(done, total, message):
        raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        certified_delta_theta(paper, method="s-procedure", progress=cancel)
    from lmi_ptc import _progress
    with pytest.raises(RuntimeError):
        with _progress.reporter(True, 5, "x") as report:
            report.step("one")
            raise RuntimeError
    assert closed


def run_paper(design, **kwargs):
    """The example's design on the linear plant (a fraction of a second)."""
    from lmi_ptc.examples import paper_initial_state
    return simulate(design, IntegratorChain(2, 4), x0=paper_initial_state(),
                    t_end=design.problem.T, **kwargs)


def has_cvode():
    import importlib.util
    return importlib.util.find_spec("sksundae") is not None


# ODEPACK's path, scipy's step by step, SUNDIALS' (optional)
@pytest.mark.parametrize("method", ["auto", "BDF", pytest.param(
    "CVODE", marks=pytest.mark.skipif(not has_cvode(), reason="scikit-sundae not installed"))])
def test_simulate_reports_the_samples_it_passes(paper_design, method):
    calls = Calls()
    run = run_paper(paper_design, method=method, progress=calls)
    dones = [d for d, _, _ in calls]
    assert {t for _, t, _ in calls} == {SIMULATION_PROGRESS_STEPS}
    # one report a count, counting up; the end once, with what the run did
    assert dones == sorted(set(dones)) and len(dones) > 10
    assert dones.count(SIMULATION_PROGRESS_STEPS) == 1
    assert calls[-1][2] == f"integrated to t = {run.t_stop:.6g} (prescribed_time)"
    assert calls[0][2].startswith("t = ") and calls[0][2].endswith(f" of {run.t_stop:.4g}")
    plain = run_paper(paper_design, method=method)
    assert np.array_equal(run.x, plain.x) and run.info["nfev"] == plain.info["nfev"]


def test_simulate_stopped_early_still_reports_the_end(paper_design):
    calls = Calls()
    run = run_paper(paper_design, method="BDF", max_steps=30, progress=calls)
    assert run.stop_reason == "max_steps"
    assert calls[-1] == (SIMULATION_PROGRESS_STEPS, SIMULATION_PROGRESS_STEPS,
                         f"after {calls[-2][0]} of at most {SIMULATION_PROGRESS_STEPS} steps: "
                         f"integrated to t = {run.t_stop:.6g} (max_steps)")
    assert calls[-2][0] < SIMULATION_PROGRESS_STEPS // 2


def test_simulate_cancelled_by_its_callback_runs_no_fallback(paper_design):
    """ODEPACK's path repeats a failed segment step by step: not when the callback raised."""
    calls = []

    def cancel(done, total, message):
        calls.append(done)
        if len(calls) >= 3:
            raise ValueError("cancelled")
    with pytest.raises(ValueError, match="cancelled"):
        run_paper(paper_design, progress=cancel)
    assert len(calls) == 3


def test_simulate_progress_true_draws_a_bar_throttled(paper_design, capsys):
    pytest.importorskip("tqdm")
    run_paper(paper_design, progress=True)
    err = capsys.readouterr().err
    last = err.rstrip("\n").split("\r")[-1].split("\n")[-1]
    assert "simulation: 100%" in last and "100/100" in last and "(prescribed_time)" in last
    # tqdm redraws at most every 0.1 s, not once a report (about 40 here; a run of ~0.1 s)
    assert err.count("simulation:") < 20


def test_sweep_reports_rows_to_a_callback(paper, tmp_path):
    """sweep took only True/False (a bar or nothing): a callback hears every row (by its index, as the summary and the journal), and
    the end; a resumed study counts its journaled rows first."""
    from lmi_ptc.studies import sweep
    calls, journal = Calls(), tmp_path / "rows.jsonl"
    grid = {"c1": [0.5, 0.7, 0.9]}
    sweep(paper, grid, ("c",), executor="serial", progress=calls)
    assert [c[:2] for c in calls] == [(1, 3), (2, 3), (3, 3), (3, 3)]
    assert [c[2] for c in calls[:3]] == ["row 0: done", "row 1: done", "row 2: done"]
    assert calls[-1][2] == "3 rows, 0 with errors"
    # a journal holding row 1, then the resume: 1 from the journal, rows 2 and 3, the end
    from lmi_ptc.exceptions import SweepInterrupted

    def stop_after_first(done, total, message):
        if done == 1:
            raise KeyboardInterrupt
    with pytest.raises(SweepInterrupted):
        sweep(paper, grid, ("c",), executor="serial", progress=stop_after_first, journal=journal)
    resumed = Calls()
    sweep(paper, grid, ("c",), executor="serial", progress=resumed, journal=journal, resume=True)
    assert [c[0] for c in resumed] == [1, 2, 3, 3]
    assert resumed[0][2] == "1 rows from the journal"


def test_sweep_bad_progress_refused_before_the_journal(paper, tmp_path):
    from lmi_ptc.studies import sweep
    journal = tmp_path / "rows.jsonl"
    with pytest.raises(ModelError, match="progress must be"):
        sweep(paper, {"c1": [0.9]}, ("c",), executor="serial", progress="yes", journal=journal)
    assert not journal.exists()


def test_conservatism_table_reports_each_bound(paper):
    """conservatism_table runs a direct LMI per method and model (minutes from N = 8 with the
    vertices): a report after the pencil bounds, each direct LMI and each constant-theta limit."""
    calls = Calls()
    rows = conservatism_table(paper, methods=("s-procedure",), real_methods=("s-procedure",),
                              progress=calls)
    total = check_reports(calls, 5)
    assert total == 5 and len(rows) == 1 + 6 + 4
    assert [c[2] for c in calls][0] == "the pencil bounds"
    assert calls[1][2].startswith("direct LMI of (33) (s-procedure): ")
    assert calls[-1][2] == f"{len(rows)} rows"


def test_compare_pencil_lmi_reports_each_inequality(paper_design):
    calls = Calls()
    rows = compare_pencil_lmi(paper_design, progress=calls)
    check_reports(calls, len(rows))
    assert [c[2] for c in calls[:-1]] == [r.constant for r in rows]


def test_an_early_finish_says_after_how_many_steps():
    """A search that stopped at 10 of its 60-step budget went from 10/60 to 10/10 without a
    word; now its last report says so. A call that used its budget says nothing more."""
    from lmi_ptc._progress import Reporter

    class Bar:
        total, n, postfix = 60, 0, ""

        def update(self, k):
            self.n += k

        def set_postfix_str(self, text, refresh=False):
            self.postfix = text

        def refresh(self):
            pass

        def close(self):
            pass

    calls, bar = Calls(), Bar()
    early = Reporter(60, callback=calls, bar=bar)
    for _ in range(10):
        early.step("probe")
    early.finish("least b 3.8")
    assert calls[-1] == (60, 60, "after 10 of at most 60 steps: least b 3.8")
    assert (bar.total, bar.n) == (10, 10) and bar.postfix.startswith("after 10 of at most 60")
    full = Reporter(3, callback=Calls())
    for _ in range(3):
        full.step()
    full.finish("done")
    assert full.callback[-1] == (3, 3, "done")
