"""``--progress`` of ``lmi-ptc design`` and ``simulate`` (#18): progress on stderr only (a tqdm
bar, or throttled lines without tqdm), stdout as without it; nothing on stderr without it."""

import pytest

from lmi_ptc import ModelError
from lmi_ptc.cli import ProgressLines, main
from lmi_ptc.config import design_from_config, load_config, simulation_from_config
from lmi_ptc.tolerances import PROGRESS_LINE_SECONDS, SIMULATION_PROGRESS_STEPS

#: A real-loop design (a search on b of a dozen small SDPs) of two followers: a second or so.
SMALL_REAL_LOOP = """\
[problem]
n = 2
adjacency = [[0, 1], [1, 0]]
pinning = [1, 0]
K = [8, 9]
G = [2, 2]
delta_theta = 0.05
T = 1.0

[design]
theorem = 3
model = "real"

[simulation]
t_end = 1.0
"""


@pytest.fixture
def small_real_loop(tmp_path):
    path = tmp_path / "small_real_loop.toml"
    path.write_text(SMALL_REAL_LOOP)
    return str(path)


class Calls(list):
    def __call__(self, done, total, message):
        self.append((done, total, message))


def test_config_functions_pass_progress_on(small_real_loop):
    config = load_config(small_real_loop)
    design_calls, run_calls = Calls(), Calls()
    design = design_from_config(config, progress=design_calls)
    assert design.certified and design_calls[-1][2] == (
        f"after {design_calls[-2][0]} of at most {design_calls[-1][1]} steps: "
        f"least b {design.b:.6g}")
    assert len(design_calls) == len(design.log) + 1    # a report per step of the search on b
    run = simulation_from_config(config, design, progress=run_calls)
    assert run_calls[-1] == (SIMULATION_PROGRESS_STEPS, SIMULATION_PROGRESS_STEPS,
                             f"integrated to t = {run.t_stop:.6g} (prescribed_time)")
    # the paper's designs (one SDP) take the option and report nothing
    paper_calls = Calls()
    assert design_from_config({"design": {"theorem": 3}}, progress=paper_calls).certified
    assert paper_calls == []
    with pytest.raises(ModelError, match="progress must be True, False, None or a callable"):
        design_from_config(config, progress="yes")


def without_provenance(data):
    return {k: v for k, v in data.items() if k != "provenance"}


def test_design_progress_bar_on_stderr_json_on_stdout(small_real_loop, capsys, strict_json):
    pytest.importorskip("tqdm")
    assert main(["design", small_real_loop, "--json"]) == 0
    plain = capsys.readouterr()
    assert plain.err == ""
    assert main(["design", small_real_loop, "--json", "--progress"]) == 0
    shown = capsys.readouterr()
    data, plain_data = strict_json(shown.out), strict_json(plain.out)
    # the same design (its log and wall time aside: timings)
    assert data.keys() == plain_data.keys() and data["b"] == plain_data["b"] and data["certified"]
    last = shown.err.rstrip("\n").split("\r")[-1].split("\n")[-1]
    assert last.startswith("least b: 100%") and "least b 2.2" in last


def test_simulate_progress_lines_without_tqdm(small_real_loop, capsys, strict_json, no_tqdm):
    assert main(["simulate", small_real_loop, "--json"]) == 0
    plain = capsys.readouterr()
    assert plain.err == ""
    assert main(["simulate", small_real_loop, "--json", "--progress"]) == 0
    shown = capsys.readouterr()
    assert without_provenance(strict_json(shown.out)) == without_provenance(strict_json(plain.out))
    lines = shown.err.splitlines()
    design = [line for line in lines if line.startswith("lmi-ptc design: ")]
    run = [line for line in lines if line.startswith("lmi-ptc simulation: ")]
    assert len(design) + len(run) == len(lines) and design and run
    assert design[0].startswith("lmi-ptc design: 1/") and " least b 2.2" in design[-1]
    assert run[-1].startswith(f"lmi-ptc simulation: {SIMULATION_PROGRESS_STEPS}/"
                              f"{SIMULATION_PROGRESS_STEPS} integrated to t = ")
    # a run of ~0.1 s: its first report and its end, not a line a percent
    assert len(run) <= 3


def test_text_output_unchanged_by_progress(small_real_loop, capsys, no_tqdm):
    assert main(["design", small_real_loop]) == 0
    plain = capsys.readouterr()
    assert main(["design", small_real_loop, "--progress"]) == 0
    shown = capsys.readouterr()
    assert shown.out == plain.out and plain.err == "" and shown.err.startswith("lmi-ptc design: ")


class Clock:
    def __init__(self, *times):
        self.times = list(times)

    def __call__(self):
        return self.times.pop(0)


def test_progress_lines_are_throttled(capsys):
    assert ProgressLines("x").interval == PROGRESS_LINE_SECONDS
    lines = ProgressLines("search", interval=1.0, clock=Clock(0.0, 0.5, 0.99, 1.2, 1.3, 1.35))
    for done, message in [(1, "b 2: certified"), (2, "b 1.5: not certified"), (3, "b 1.7"),
                          (4, "b 1.6"), (5, ""), (9, "least b 1.6")]:
        lines(done, 9, message)
    assert capsys.readouterr().err.splitlines() == [
        "lmi-ptc search: 1/9 b 2: certified", "lmi-ptc search: 4/9 b 1.6",
        "lmi-ptc search: 9/9 least b 1.6"]


def test_progress_is_an_option_of_design_and_simulate_only(capsys):
    for command in ("design", "simulate"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        assert "--progress" in capsys.readouterr().out
    # the sweep's bar is on by default and --quiet turns it off: no second flag for it
    with pytest.raises(SystemExit) as exc:
        main(["sweep", "study.toml", "--progress"])
    assert exc.value.code == 2 and "unrecognized arguments: --progress" in capsys.readouterr().err


def test_sweep_reports_rows_as_lines_without_tqdm(tmp_path, capsys, no_tqdm):
    """Without tqdm the sweep showed nothing: its rows are reported on stderr as throttled
    lines (the first and the end always), and --quiet silences them."""
    study = tmp_path / "study.toml"
    study.write_text('[problem]\nexample = "paper"\n[grid]\nc1 = [0.7, 0.9]\n'
                     '[sweep]\nmeasures = ["c"]\nexecutor = "serial"\n')
    assert main(["sweep", str(study), "--out", str(tmp_path / "a")]) == 0
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("lmi-ptc sweep:")]
    assert lines[0] == "lmi-ptc sweep: 1/2 row 0: done"
    assert lines[-1] == "lmi-ptc sweep: 2/2 2 rows, 0 with errors"
    assert main(["sweep", str(study), "--out", str(tmp_path / "b"), "--quiet"]) == 0
    assert "lmi-ptc sweep:" not in capsys.readouterr().err
