"""Results read from Python as the command line shows them: short reprs, summary() equal to the
printed text, SimulationResult.to_pandas."""

from pathlib import Path
import re
import sys

import numpy as np
import pytest

from lmi_ptc import ModelError, design_state_feedback, simulate
from lmi_ptc.cli import main
from lmi_ptc.config import design_from_config, load_config, simulation_from_config
from lmi_ptc.examples import format_reproduction, model_check, reproduce_paper
from lmi_ptc.simulation import IntegratorChain

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


@pytest.fixture(scope="module")
def observer_run(paper_design):
    x0 = np.linspace(-1, 1, 5 * 2).reshape(5, 2)
    return simulate(paper_design, IntegratorChain(n=2, N=4), x0=x0, t_end=1.0, n_points=21)


@pytest.fixture(scope="module")
def state_run(paper):
    design = design_state_feedback(paper, kappa_0=1.0)
    x0 = np.linspace(-1, 1, 5 * 2).reshape(5, 2)
    return simulate(design, IntegratorChain(n=2, N=4), x0=x0, t_end=1.0, n_points=11)


def test_to_pandas_states_is_tidy(observer_run):
    pytest.importorskip("pandas")
    r = observer_run
    df = r.to_pandas()
    M, agents, n = r.x.shape
    assert list(df.columns) == ["t", "agent", "state", "x", "xhat"] and len(df) == M * agents * n
    assert sorted(set(df.agent)) == list(range(agents)) and sorted(set(df.state)) == [1, 2]
    i, k, j = 7, 3, 2   # sample 7, follower 3, state x_{3,2}
    row = df[(df.t == r.t[i]) & (df.agent == k) & (df.state == j)]
    assert row.x.item() == r.x[i, k, j - 1] and row.xhat.item() == r.xhat[i, k, j - 1]
    wide = df[df.state == 1].pivot(index="t", columns="agent", values="x")
    np.testing.assert_array_equal(wide.to_numpy(), r.x[:, :, 0])


def test_to_pandas_agents_and_time(observer_run, state_run):
    pytest.importorskip("pandas")
    r = observer_run
    agents = r.to_pandas("agents")
    assert list(agents.columns) == ["t", "agent", "u", "theta"]
    np.testing.assert_array_equal(agents.u.to_numpy().reshape(r.u.shape), r.u)
    time = r.to_pandas("time")
    assert len(time) == r.t.size and "observer_error" in time and "V" in time
    np.testing.assert_array_equal(time.tracking_error, r.tracking_error)
    assert "xhat" not in state_run.to_pandas() and "observer_error" not in state_run.to_pandas(
        "time")
    with pytest.raises(ModelError, match="kind must be one of"):
        r.to_pandas("wide")


def test_to_pandas_without_pandas(observer_run, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)   # as if not installed
    with pytest.raises(ImportError, match="to_pandas needs pandas: pip install pandas"):
        observer_run.to_pandas()


def test_reprs_are_short(paper_design, observer_run, state_run):
    from lmi_ptc.studies import sweep
    table = sweep(paper_design.problem, {"c1": [0.9]}, ["c"], executor="serial", progress=False)
    results = [paper_design, paper_design.synthesis, state_run, observer_run,
               observer_run.check_lyapunov_decrease(), reproduce_paper()[0],
               model_check(paper_design), table]
    for result in results:
        text = repr(result)
        assert len(text) < 300 and "\n" not in text and "array(" not in text, text
        assert text.startswith(type(result).__name__ + "(")
        assert isinstance(result.summary(), str) and result.summary()
    assert "rows=1" in repr(table) and "c1" in table.summary()


def _untimed(text):
    """``text`` without its wall and solver times (the one part that differs run to run)."""
    return re.sub(r"[0-9.]+ ms", "_ ms", text)


def test_cli_prints_the_summaries(capsys):
    config = load_config(EXAMPLES / "paper_design.toml")
    assert main(["design", str(EXAMPLES / "paper_design.toml")]) == 0
    printed = capsys.readouterr().out
    assert _untimed(design_from_config(config).summary()) in _untimed(printed)
    assert main(["paper", "--no-simulate"]) == 0
    out = capsys.readouterr().out
    assert format_reproduction(reproduce_paper()) in out


def test_cli_simulate_prints_the_run_summary(tmp_path, capsys):
    config = tmp_path / "run.toml"
    config.write_text((EXAMPLES / "paper_simulate.toml").read_text().replace(
        "t_end = 4.0", "t_end = 0.5").replace('plant = "robot"', 'plant = "linear"'))
    assert main(["simulate", str(config)]) == 0
    cfg = load_config(config)
    design = design_from_config(dict(cfg, design=dict(cfg["design"], strict=False)))
    assert simulation_from_config(cfg, design).summary() in capsys.readouterr().out
