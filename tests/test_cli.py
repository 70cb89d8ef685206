import json

from lmi_ptc.cli import main


def test_paper_command_prints_table_and_certified_design(capsys):
    assert main(["paper"]) == 0
    out = capsys.readouterr().out
    assert "565.79" in out and "reproduced" in out
    assert "certified: yes" in out
    assert "Clarabel status Solved" in out


def test_paper_json(capsys):
    assert main(["paper", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data["reproduction"]) == 6
    assert data["design"]["certified"] is True
