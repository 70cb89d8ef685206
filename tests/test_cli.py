import json

from lmi_ptc.cli import main


def test_paper_command_prints_table_design_and_simulation(capsys, tmp_path):
    fig = tmp_path / "paper.png"
    assert main(["paper", "--figure", str(fig)]) == 0
    out = capsys.readouterr().out
    assert "565.79" in out and "reproduced" in out
    assert "certified: yes" in out
    assert "Clarabel status Solved" in out
    assert "prescribed_time" in out and fig.stat().st_size > 10_000


def test_paper_json(capsys):
    assert main(["paper", "--json", "--no-simulate"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data["reproduction"]) == 6
    assert data["design"]["certified"] is True
