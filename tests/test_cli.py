import re

import pytest

from lmi_ptc.cli import main


@pytest.mark.slow
def test_paper_command_prints_table_design_and_simulation(capsys, tmp_path):
    fig = tmp_path / "paper.png"
    assert main(["paper", "--figure", str(fig)]) == 0
    out = capsys.readouterr().out
    assert "565.79" in out and "reproduced" in out
    assert "certified: yes" in out
    assert "Clarabel status Solved" in out
    assert "prescribed_time" in out and fig.stat().st_size > 10_000
    # the model check: the omitted terms, (33) unstable where the real loop converges, the
    # moving-leader bias, and the certified box by model
    assert "Model check" in out and "omits two terms" in out and "0.9524" in out
    # the real loop's box within the bisection's 1e-4 below its smallest eigenvalue's block
    # limit, 0.50915 (tests/test_eigenbasis.py computes it by a frequency sweep)
    real = re.search(r"0\.2035 for \(33\), (0\.\d{4}) for the real loop", out)
    assert real and 0.50915 - 1.1e-4 <= float(real.group(1)) <= 0.50915


def test_paper_json(capsys, strict_json):
    assert main(["paper", "--json", "--no-simulate"]) == 0
    data = strict_json(capsys.readouterr().out)
    assert len(data["reproduction"]) == 6
    assert data["design"]["certified"] is True
    check = data["model_check"]
    assert check["abscissa_paper"] > 0 > check["abscissa_real"] and check["error_at_T_unstable"] < 1e-6
    assert abs(check["follower_x1_at_T"] - 1 / 1.05) < 1e-6 and check["certified_real"] >= 0.48


def test_to_json_writes_non_finite_numbers_as_null_with_reason(strict_json):
    import numpy as np
    from lmi_ptc._results import to_json
    from lmi_ptc.studies import SweepTable
    data = strict_json(to_json({"a": np.inf, "b": [1.0, -np.inf, [np.nan]], "c": 2.0,
                                "d": {"e": np.float64("nan")}, "f": [np.nan]}))
    assert data == {"a": None, "a_reason": "inf", "b": [1.0, None, [None]],
                    "b_reason": [None, "-inf", ["nan"]], "c": 2.0,
                    "d": {"e": None, "e_reason": "nan"}, "f": [None], "f_reason": ["nan"]}
    # a row of a worker that died has time = nan
    table = SweepTable(rows=({"c1": 0.9, "b": None, "time": float("nan"), "error": "X: y"},),
                       axes=("c1",), measures=("b",))
    (row,) = strict_json(table.to_json())["rows"]
    assert row["time"] is None and row["time_reason"] == "nan" and row["error"] == "X: y"
