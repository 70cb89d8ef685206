import json
from pathlib import Path

import numpy as np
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


def test_design_json(capsys, strict_json):
    assert main(["design", str(EXAMPLES / "paper_design.toml"), "--json"]) == 0
    data = strict_json(capsys.readouterr().out)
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


def test_sweep_command_writes_table_and_figures(tmp_path, capsys, strict_json):
    out = tmp_path / "out"
    assert main(["sweep", str(EXAMPLES / "study_paper.toml"), "--out", str(out), "--quiet"]) == 0
    assert (out / "table.csv").exists() and (out / "b_vs_margin.png").stat().st_size > 1000
    data = strict_json((out / "table.json").read_text())
    assert len(data["rows"]) == 9 and all(r["error"] is None for r in data["rows"])


@pytest.mark.slow
def test_simulate_command(tmp_path, capsys):
    fig = tmp_path / "sim.png"
    assert main(["simulate", str(EXAMPLES / "paper_simulate.toml"), "--figure", str(fig)]) == 0
    out = capsys.readouterr().out
    assert "PracticalDesign" in out and "Lyapunov check" in out and fig.stat().st_size > 10_000


@pytest.mark.parametrize("kind", ["constant", "random", "adversarial"])
def test_simulate_json_sensitivity_models(tmp_path, capsys, kind, strict_json):
    cfg = _write(tmp_path, LINEAR + f'sensitivity = "{kind}"\n')  # in its [simulation]
    assert main(["simulate", str(cfg), "--json"]) == 0
    data = strict_json(capsys.readouterr().out)
    assert data["stop_reason"] == "prescribed_time"
    assert data["metrics"]["tracking_error_final"] < 1e-3 * data["metrics"]["tracking_error_initial"]


@pytest.mark.slow
def test_real_loop_config_designs_and_simulates(capsys, strict_json):
    """[design] model = "real": the real-loop design of Theorem 4, simulated against its own V."""
    path = str(Path(__file__).resolve().parent.parent / "examples" / "real_loop.toml")
    assert main(["design", path]) == 0
    out = capsys.readouterr().out
    assert "RobustPracticalDesign" in out and "real error system" in out
    assert "certified: yes" in out and "Theorem 4 for the real loop" in out
    assert main(["simulate", path, "--json"]) == 0
    data = strict_json(capsys.readouterr().out)
    assert data["design_certified"] and data["lyapunov_check"]["ok"]
    with pytest.raises(ConfigError, match="model must be"):
        design_from_config({"design": {"model": "nope"}})


# --- the command line never prints a traceback and never loses finished work ---------------

LINEAR = """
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
plant = "linear"
"""

STUDY = """
[problem]
example = "paper"
{problem}
[grid]
c1 = [0.9]
[sweep]
executor = "serial"
{sweep}
[plots]
{plots}
"""


def _one_line_error(capsys, fragment):
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("lmi-ptc: ") and "Traceback" not in err, err
    assert fragment in err, err
    return err


@pytest.fixture
def nothing_runs(monkeypatch):
    """Every command's work replaced by a recorder: a check that must come first leaves it
    empty."""
    import lmi_ptc.config
    import lmi_ptc.examples
    import lmi_ptc.studies
    ran = []
    for module, name in ((lmi_ptc.studies, "sweep"), (lmi_ptc.config, "design_from_config"),
                         (lmi_ptc.examples, "reproduce_paper")):
        monkeypatch.setattr(module, name, lambda *a, _n=name, **k: ran.append(_n))
    return ran


def test_unreadable_config_files(tmp_path, capsys):
    binary = tmp_path / "binary.toml"
    binary.write_bytes(bytes(range(256)))
    latin1 = tmp_path / "latin1.toml"
    latin1.write_bytes("[design]\n# caf\xe9\n".encode("latin-1"))
    for path, fragment in ((tmp_path, "is a folder, not a file"),
                           (binary, "not a text file in UTF-8"),
                           (latin1, "not a text file in UTF-8")):
        assert main(["design", str(path)]) == 2
        _one_line_error(capsys, fragment)
        with pytest.raises(ConfigError, match=str(path.name)):
            load_config(path)


def test_unreadable_config_permission(tmp_path, monkeypatch, capsys):
    path = _write(tmp_path, "[design]\n")

    def denied(*args, **kwargs):
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr("builtins.open", denied)
    assert main(["design", str(path)]) == 2
    _one_line_error(capsys, "cannot be read: Permission denied")


@pytest.mark.parametrize("label,sweep_opts,plots,fragment", [
    ("negative workers", "max_workers = -1", "", "[sweep] max_workers must be an integer >= 1"),
    ("zero workers", "max_workers = 0", "", "[sweep] max_workers must be an integer >= 1"),
    ("unknown measure", 'measures = ["b", "nope"]', "", "[sweep] measures ['nope']"),
    ("x not a column", "", 'x = "nope"', "[plots] x = 'nope' is not a column"),
    ("y not a measure", "", 'y = "c1"', "[plots] y = 'c1' is not a column"),
    ("hue not an axis", "", 'hue = "b"', "[plots] hue = 'b' is not a column"),
    ("allowable_vs_n without N", "", "allowable_vs_n = true", "needs an N axis in [grid]"),
    ("spread without aggregate", "", 'spread = "std"', "[plots] spread = 'std' needs aggregate"),
    ("unknown aggregate", "", 'aggregate = "avg"', "aggregate"),
    ("over not an axis", "", 'over = "b"', "[plots] over = 'b' is not a column"),
    ("bounds not measures", "", 'bounds = ["direct_lmi_real"]', "[plots] bounds ['direct_lmi_real']"),
])
def test_study_values_refused_before_work(label, sweep_opts, plots, fragment, tmp_path, capsys,
                                          nothing_runs):
    cfg = _write(tmp_path, STUDY.format(problem="", sweep=sweep_opts, plots=plots))
    out = tmp_path / "out"
    assert main(["sweep", str(cfg), "--out", str(out), "--quiet"]) == 2
    _one_line_error(capsys, fragment)
    assert nothing_runs == [] and not out.exists()


def test_sweep_output_folder_checked_before_work(tmp_path, capsys, nothing_runs, monkeypatch):
    cfg = _write(tmp_path, STUDY.format(problem="", sweep="", plots=""))
    a_file = _write(tmp_path, "", "a_file")
    for out, fragment in ((a_file, "is a file, not a folder"),
                          (a_file / "sub", "lies under")):
        assert main(["sweep", str(cfg), "--out", str(out), "--quiet"]) == 2
        _one_line_error(capsys, f"--out {str(out)!r}: {fragment}")
    import tempfile

    def read_only(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "TemporaryFile", read_only)  # root ignores chmod
    assert main(["sweep", str(cfg), "--out", str(tmp_path / "ro"), "--quiet"]) == 2
    _one_line_error(capsys, "cannot write there: Permission denied")
    assert nothing_runs == []


@pytest.mark.parametrize("figure,fragment", [
    ("sim.xyz", "unknown figure format 'xyz'; the file name must end in one of"),
    ("sim", "no extension"),
    ("a_file/sim.png", "--figure folder"),
])
def test_figure_checked_before_work(figure, fragment, tmp_path, capsys, nothing_runs):
    cfg = _write(tmp_path, LINEAR)
    _write(tmp_path, "", "a_file")
    assert main(["simulate", str(cfg), "--figure", str(tmp_path / figure)]) == 2
    _one_line_error(capsys, fragment)
    assert main(["paper", "--figure", str(tmp_path / figure)]) == 2
    _one_line_error(capsys, fragment)
    assert nothing_runs == []


@pytest.mark.slow
def test_figure_folder_is_created(tmp_path, capsys):
    fig = tmp_path / "new" / "deeper" / "sim.svg"
    assert main(["simulate", str(_write(tmp_path, LINEAR)), "--figure", str(fig)]) == 0
    assert fig.read_text().lstrip().startswith("<?xml")


@pytest.mark.parametrize("raised,status,fragment", [
    (KeyboardInterrupt(), 130, "lmi-ptc: interrupted"),
    (OSError(28, "No space left on device"), 2, "OSError: [Errno 28] No space left on device"),
    (ZeroDivisionError("oops"), 1, "internal error (a bug in lmi_ptc"),
], ids=["interrupt", "os-error", "bug"])
def test_main_one_line_for_every_exception(raised, status, fragment, tmp_path, monkeypatch,
                                           capsys):
    def fail(path):
        raise raised

    monkeypatch.setattr("lmi_ptc.config.load_config", fail)
    monkeypatch.delenv("LMI_PTC_DEBUG", raising=False)
    assert main(["design", "c.toml"]) == status
    _one_line_error(capsys, fragment)


def test_debug_shows_the_traceback_of_a_bug(monkeypatch):
    def fail(path):
        raise ZeroDivisionError("oops")

    monkeypatch.setattr("lmi_ptc.config.load_config", fail)
    with pytest.raises(ZeroDivisionError):
        main(["--debug", "design", "c.toml"])
    monkeypatch.setenv("LMI_PTC_DEBUG", "1")
    with pytest.raises(ZeroDivisionError):
        main(["design", "c.toml"])


# --- output files are strict JSON -----------------------------------------------------------

def test_zero_sensitivity_design_json_is_strict(tmp_path, capsys, strict_json):
    """delta_theta = 0: the exact scale is unbounded (inf), written as null with its reason."""
    cfg = _write(tmp_path, "[problem]\nexample = 'paper'\ndelta_theta = 0.0\n")
    assert main(["design", str(cfg), "--json"]) == 0
    data = strict_json(capsys.readouterr().out)
    assert data["delta_theta_scale_exact"] is None
    assert data["delta_theta_scale_exact_reason"] == "inf"


def test_zero_sensitivity_sweep_table_is_strict_without_warning(tmp_path, capsys, strict_json):
    """allowable_exact of a zero profile is that of the uniform profile (the spectral bound),
    not inf * 0 = NaN with a RuntimeWarning."""
    import warnings
    cfg = _write(tmp_path, STUDY.format(problem="delta_theta = 0.0", plots="",
                                        sweep='measures = ["allowable_spectral", "allowable_exact"]'))
    out = tmp_path / "out"
    with warnings.catch_warnings():
        warnings.simplefilter("error")   # a warning in a row would make it an error row
        assert main(["sweep", str(cfg), "--out", str(out), "--quiet"]) == 0
    (row,) = strict_json((out / "table.json").read_text())["rows"]
    assert row["error"] is None
    assert row["allowable_exact"] == pytest.approx(row["allowable_spectral"], rel=1e-12)


def test_sweep_section_takes_a_dask_address_and_the_robust_method(tmp_path):
    text = '[problem]\nexample = "paper"\n[grid]\nc1 = [0.9]\n[sweep]\n'
    cfg = load_config(_write(tmp_path, text + 'executor = "dask://127.0.0.1:8786"\n'
                                              'robust_method = "vertices"\n'))
    assert cfg["sweep"]["robust_method"] == "vertices"
    with pytest.raises(ConfigError, match="robust_method"):
        load_config(_write(tmp_path, text + 'robust_method = "fast"\n'))
    with pytest.raises(ConfigError, match="dask://HOST:PORT"):
        load_config(_write(tmp_path, text + 'executor = "threads"\n'))


def test_sweep_robust_method_reaches_the_rows(tmp_path, capsys):
    study = _write(tmp_path, '[problem]\nexample = "paper"\n[grid]\nc1 = [0.9]\n[sweep]\n'
                             'measures = ["direct_lmi"]\nexecutor = "serial"\n'
                             'robust_method = "s-procedure"\n')
    assert main(["sweep", str(study), "--out", str(tmp_path / "out"), "--quiet", "--json"]) == 0
    printed = capsys.readouterr().out
    rows = json.loads(printed)["rows"]
    assert [r["robust_method"] for r in rows] == ["s-procedure"]
    assert printed == (tmp_path / "out" / "table.json").read_text() + "\n"   # one document


def test_simulation_methods_of_the_config_are_simulates():
    from lmi_ptc.config import SIMULATION_METHODS
    from lmi_ptc.simulation.integrators import METHODS
    assert set(SIMULATION_METHODS) == set(METHODS)


@pytest.mark.parametrize("kind", ["constant", "random"])
def test_simulate_command_takes_the_exact_propagation(tmp_path, capsys, kind, strict_json):
    """[simulation] method = "expm" reaches simulate (its info names it); the paper's sinusoid
    is refused with simulate's one-line reason."""
    cfg = _write(tmp_path, LINEAR + f'sensitivity = "{kind}"\nmethod = "expm"\n')
    assert main(["simulate", str(cfg), "--json"]) == 0
    data = strict_json(capsys.readouterr().out)
    assert data["method"].startswith("expm (exact")
    assert data["stop_reason"] == "prescribed_time" and data["consensus"]
    cfg = _write(tmp_path, LINEAR + 'sensitivity = "paper"\nmethod = "expm"\n')
    assert main(["simulate", str(cfg)]) != 0
    assert "not piecewise constant" in capsys.readouterr().err


def test_plot_choices_of_the_config_are_the_figures():
    from lmi_ptc.config import PLOT_AGGREGATES, PLOT_SPREADS
    from lmi_ptc.studies.plots import AGGREGATES, SPREADS
    assert set(PLOT_AGGREGATES) == set(AGGREGATES) and set(PLOT_SPREADS) == set(SPREADS)


def test_plots_hue_empty_is_no_grouping_and_its_absence_every_axis():
    """[plots] hue = "" was documented as none but drew one line per axis value as before."""
    from lmi_ptc.cli import _plot_style
    assert _plot_style({"hue": ""})["hue"] is None
    assert _plot_style({})["hue"] == "auto"
    assert _plot_style({"hue": "c1", "aggregate": "median", "spread": "ci95"}) == \
        {"hue": "c1", "aggregate": "median", "spread": "ci95", "over": None}


def test_plots_bounds_choose_the_allowable_figure_lines():
    from lmi_ptc.cli import _allowable_bounds
    from lmi_ptc.studies import SweepTable, plot_allowable_vs_n
    assert _allowable_bounds({}) == {}
    kw = _allowable_bounds({"bounds": ["allowable_exact"]})
    rows = tuple({"N": N, "allowable_exact": 1 / N, "direct_lmi_real": 2 / N} for N in (2, 4))
    table = SweepTable(rows=rows, axes=("N",), measures=("allowable_exact", "direct_lmi_real"))
    assert len(plot_allowable_vs_n(table, **kw).axes[0].lines) == 1
    assert len(plot_allowable_vs_n(table).axes[0].lines) == 2    # the real loop's by default


def test_a_full_disk_while_writing_the_outputs_names_the_file(tmp_path, capsys, monkeypatch):
    """'error: OSError: [Errno 28] No space left on device' named no file and not the journal."""
    import errno
    from lmi_ptc.studies import SweepTable

    def full(self, path, *args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(SweepTable, "to_csv", full)
    cfg = _write(tmp_path, STUDY.format(problem="", sweep='measures = ["c"]', plots=""))
    out = tmp_path / "out"
    assert main(["sweep", str(cfg), "--out", str(out), "--quiet"]) == 2
    _one_line_error(capsys, "No space left on device while writing")
    assert (out / "journal.jsonl").exists()
    monkeypatch.undo()          # space freed: --resume writes the outputs from the journal
    assert main(["sweep", str(cfg), "--out", str(out), "--quiet", "--resume"]) == 0
    assert (out / "table.csv").exists() and "(1 from the journal)" in capsys.readouterr().out


@pytest.mark.slow
def test_the_random_graph_study_makes_the_aggregated_figure(tmp_path, capsys, strict_json):
    """examples/study_random_graphs.toml: one sweep of 35 rows (five random graphs per N,
    N = 4..10); its allowable-versus-N figure draws the mean over the seeds of the pencil bound,
    (33)'s direct LMI and the real loop's, with bars of their range, ordered at every N as the
    certificates are nested (real loop >= (33)'s direct LMI >= the paper's bound)."""
    out = tmp_path / "out"
    assert main(["sweep", str(EXAMPLES / "study_random_graphs.toml"), "--out", str(out),
                 "--quiet"]) == 0
    rows = strict_json((out / "table.json").read_text())["rows"]
    assert len(rows) == 35 and all(r["error"] is None for r in rows)
    assert (out / "allowable_vs_N.png").stat().st_size > 10_000
    for N in range(4, 11):
        at_n = [r for r in rows if r["N"] == N]
        assert len({r["seed"] for r in at_n}) == 5
        means = [np.mean([r[m] for r in at_n])
                 for m in ("allowable_frobenius", "direct_lmi", "direct_lmi_real")]
        assert means[0] < means[1] < means[2]
