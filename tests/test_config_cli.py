import json
from pathlib import Path

import pytest

from lmi_ptc import ConfigError
from lmi_ptc.cli import main
from lmi_ptc.config import design_from_config, load_config, problem_from_config

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _write(tmp_path, text, name="c.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_shipped_paper_config_runs(capsys):
    assert main(["design", str(EXAMPLES / "paper_design.toml")]) == 0
    out = capsys.readouterr().out
    assert "certified: yes" in out and "OutputFeedbackDesign" in out


def test_design_json(capsys):
    assert main(["design", str(EXAMPLES / "paper_design.toml"), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["certified"] is True and "Pc" not in data


def test_config_network_as_adjacency(tmp_path):
    cfg = load_config(_write(tmp_path, """
[problem]
n = 1
adjacency = [[0, 1], [1, 0]]
pinning = [1, 0]
K = [2.0]
G = [3.0]
delta_theta = 0.01
T = 1.0
[design]
theorem = 3
c1 = 0.5
kappa_a = 0.1
"""))
    pb = problem_from_config(cfg)
    assert pb.N == 2 and pb.n == 1
    assert design_from_config(cfg).certified


def test_unknown_key_and_wrong_type(tmp_path, capsys):
    with pytest.raises(ConfigError, match="unknown key 'colour' in \\[design\\]"):
        load_config(_write(tmp_path, "[design]\ncolour = 1\n"))
    with pytest.raises(ConfigError, match="c1 must be of type int/float"):
        load_config(_write(tmp_path, "[design]\nc1 = 'big'\n"))
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(_write(tmp_path, "[design\n"))
    rc = main(["design", str(_write(tmp_path, "[problem]\nfoo = 2\n"))])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "unknown key 'foo'" in err


def test_cli_bad_value_one_line(tmp_path, capsys):
    rc = main(["design", str(_write(tmp_path, "[problem]\nexample = 'paper'\ndelta_theta = 1.5\n"))])
    err = capsys.readouterr().err
    assert rc == 2 and "SensitivityError" in err and err.count("\n") == 1


def test_cli_not_certified_exits_nonzero(tmp_path, capsys):
    rc = main(["design", str(_write(tmp_path, "[problem]\nexample = 'paper'\ndelta_theta = 0.5\n"))])
    assert rc == 2 and "allowable" in capsys.readouterr().err


def test_sweep_command_writes_table_and_figures(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["sweep", str(EXAMPLES / "study_paper.toml"), "--out", str(out), "--quiet"]) == 0
    assert (out / "table.csv").exists() and (out / "b_vs_margin.png").stat().st_size > 1000
    data = json.loads((out / "table.json").read_text())
    assert len(data["rows"]) == 9 and all(r["error"] is None for r in data["rows"])


def test_simulate_command(tmp_path, capsys):
    fig = tmp_path / "sim.png"
    assert main(["simulate", str(EXAMPLES / "paper_simulate.toml"), "--figure", str(fig)]) == 0
    out = capsys.readouterr().out
    assert "PracticalDesign" in out and "Lyapunov check" in out and fig.stat().st_size > 10_000


@pytest.mark.parametrize("kind", ["constant", "random", "adversarial"])
def test_simulate_json_sensitivity_models(tmp_path, capsys, kind):
    cfg = _write(tmp_path, f"""
[problem]
n = 1
lbar = [[2.0, -1.0], [-1.0, 1.0]]
K = [2.0]
G = [3.0]
delta_theta = 0.01
T = 1.0
[design]
theorem = 3
c1 = 0.5
kappa_a = 0.1
[simulation]
sensitivity = "{kind}"
plant = "linear"
""")
    assert main(["simulate", str(cfg), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["stop_reason"] == "prescribed_time"
    assert data["metrics"]["tracking_error_final"] < 1e-3 * data["metrics"]["tracking_error_initial"]


def test_real_loop_config_designs_and_simulates(capsys):
    """[design] model = "real": the real-loop design of Theorem 4, simulated against its own V."""
    path = str(Path(__file__).resolve().parent.parent / "examples" / "real_loop.toml")
    assert main(["design", path]) == 0
    out = capsys.readouterr().out
    assert "RobustPracticalDesign" in out and "real error system" in out
    assert "certified: yes" in out and "Theorem 4 for the real loop" in out
    assert main(["simulate", path, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["design_certified"] and data["lyapunov_check"]["ok"]
    with pytest.raises(ConfigError, match="model must be"):
        design_from_config({"design": {"model": "nope"}})
