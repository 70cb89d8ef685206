"""The bad-input matrix: every bad input raises its typed error with a clear message, never an
IndexError, a LinAlgError or a traceback from inside a dependency."""

from pathlib import Path

import numpy as np
import pytest

import lmi_ptc
from lmi_ptc import (ConsensusProblem, GraphError, InfeasibleError, ModelError, Network,
                     NotCertifiedError, NotHurwitzError, PencilError, SensitivityError, SolverError)
from lmi_ptc._outputs import output_file, output_folder
from lmi_ptc.cli import main
from lmi_ptc.config import load_config
from lmi_ptc.examples import paper_initial_state, paper_problem

PB = paper_problem()
NN = PB.nN


def _problem(**kw):
    args = dict(n=2, network=Network.path(3), K=[8, 9], G=[2, 2], delta_theta=0.01, rho=0.1, T=1.0)
    args.update(kw)
    return ConsensusProblem(**args)


def _design(**kw):
    args = dict(c1=0.9, kappa_a=0.001)
    args.update(kw)
    return lmi_ptc.design_output_feedback(PB, **args)


def _practical(**kw):
    args = dict(c1=0.9, kappa_a=0.001, t_f=1.98, delta=0.02)
    args.update(kw)
    return lmi_ptc.design_practical(PB, **args)


def _infeasible_sdp():
    import cvxpy as cp
    from lmi_ptc.solver import solve_sdp
    P = cp.Variable((2, 2), symmetric=True)
    solve_sdp(cp.Problem(cp.Minimize(0), [P >> np.eye(2), P << -np.eye(2)]), "toy")


def _simulate(**kw):
    from lmi_ptc.simulation import paper_sensitivity, robot_manipulators, simulate
    d = lmi_ptc.design_output_feedback(PB, c1=0.9, kappa_a=0.001)
    args = dict(x0=paper_initial_state(), theta=paper_sensitivity(), t_end=1.0)
    args.update(kw)
    return simulate(d, robot_manipulators(), **args)


ASYM = np.eye(NN) + np.eye(NN, k=1)

CASES = [
    # graphs
    ("asymmetric adjacency", lambda: Network([[0, 1], [0, 0]], [1, 0]), GraphError, "symmetric"),
    ("negative weight", lambda: Network([[0, -1], [-1, 0]], [1, 0]), GraphError, ">= 0"),
    ("disconnected graph", lambda: Network(np.zeros((2, 2)), [1, 1]), GraphError, "connected"),
    ("no pinned follower", lambda: Network.path(3, pinned=()), GraphError, "pin at least one"),
    ("negative pinning", lambda: Network.path(2, pin_weight=-1.0), GraphError, "pinning weights"),
    ("empty graph, no followers", lambda: Network(np.zeros((0, 0)), []), GraphError, "at least one follower"),
    ("NaN weight", lambda: Network([[0, np.nan], [np.nan, 0]], [1, 0]), ModelError, "NaN"),
    ("non-square adjacency", lambda: Network(np.zeros((2, 3)), [1, 0]), GraphError, "square"),
    ("Lbar with positive off-diagonal", lambda: Network.from_lbar([[1, 1], [1, 1]]), GraphError, "off-diagonal"),
    # problem
    ("inf gain", lambda: _problem(K=[np.inf, 1]), ModelError, "finite"),
    ("K wrong length", lambda: _problem(K=[1, 2, 3]), ModelError, "row of length n = 2"),
    ("delta_theta = 1", lambda: _problem(delta_theta=1.0), SensitivityError, r"\[0, 1\)"),
    ("delta_theta negative", lambda: _problem(delta_theta=-0.1), SensitivityError, "delta_theta"),
    ("delta_theta wrong shape", lambda: _problem(delta_theta=[0.1, 0.1]), ModelError, "one value per follower"),
    ("negative rho", lambda: _problem(rho=-1.0), ModelError, "rho"),
    ("T = 0", lambda: _problem(T=0.0), ModelError, "T"),
    ("T negative", lambda: _problem(T=-1.0), ModelError, "T"),
    ("non-Hurwitz K", lambda: _problem(K=[-1, 1]), NotHurwitzError, "Ac is not Hurwitz"),
    ("non-Hurwitz G", lambda: _problem(G=[2, -1]), NotHurwitzError, "A0 is not Hurwitz"),
    ("n = 0", lambda: _problem(n=0), ModelError, "n must be an integer >= 1"),
    # design parameters
    ("c1 = 0", lambda: _design(c1=0.0), ModelError, "c1"),
    ("c1 = 1", lambda: _design(c1=1.0), ModelError, "c1"),
    ("kappa_a = 0", lambda: _design(kappa_a=0.0), ModelError, "kappa_a"),
    ("kappa_a negative", lambda: _design(kappa_a=-1.0), ModelError, "kappa_a"),
    ("margin = 0 for an SDP", lambda: _design(margin=0.0), ModelError, "margin"),
    ("unknown objective", lambda: _design(objective="fastest"), ModelError, "objective"),
    ("t_f = 0", lambda: _practical(t_f=0.0), ModelError, "t_f"),
    ("delta = 0", lambda: _practical(delta=0.0), ModelError, "delta"),
    ("T != t_f + delta", lambda: _practical(t_f=1.0), ModelError, "must equal t_f"),
    ("kappa_0 = 0", lambda: lmi_ptc.design_state_feedback(PB, kappa_0=0.0), ModelError, "kappa_0"),
    # given Lyapunov matrices
    ("Pc not symmetric", lambda: _design(Pc=ASYM, P0=np.eye(NN)), ModelError, "symmetric"),
    ("Pc not positive definite", lambda: _design(Pc=-np.eye(NN), P0=np.eye(NN)), ModelError, "positive definite"),
    ("Pc wrong shape", lambda: _design(Pc=np.eye(3), P0=np.eye(3)), ModelError, "shape"),
    ("P's violating (58)", lambda: _design(Pc=np.eye(NN), P0=np.eye(NN)), NotCertifiedError, r"\(58\)"),
    ("sensitivity beyond allowable", lambda: lmi_ptc.design_output_feedback(PB.replace(delta_theta=0.4), c1=0.9,
                                                                           kappa_a=0.001),
     NotCertifiedError, "allowable"),
    ("(Kp) fails", lambda: _practical(), NotCertifiedError, r"\(Kp\)"),
    # solver
    ("infeasible SDP", _infeasible_sdp, InfeasibleError, "infeasible"),
    ("solver time limit", lambda: lmi_ptc.synthesize_output_feedback(
        _problem(network=Network.path(8)), c1=0.9, method="full", time_limit=1e-6), SolverError, "MaxTime"),
    # pencils
    ("indefinite pencil side", lambda: lmi_ptc.pencil.sigma(np.eye(2), np.diag([1.0, -1.0])), PencilError,
     "indefinite"),
    ("singular pencil", lambda: lmi_ptc.pencil.sigma(np.diag([1.0, 0]), np.diag([1.0, 0])), PencilError, "singular"),
    # simulation
    ("x0 wrong shape", lambda: _simulate(x0=np.zeros((4, 2))), ModelError, "x0"),
    ("t_end <= 0", lambda: _simulate(t_end=0.0), ModelError, "t_end"),
    ("theta outside its bound", lambda: _simulate(theta=lambda t: np.full(5, 1.5)), SensitivityError, "bound"),
    # command-line files, refused before any work (lmi_ptc._outputs, lmi_ptc.config.load_config)
    ("config file is a folder", lambda: load_config(Path(__file__).parent), lmi_ptc.ConfigError,
     "is a folder, not a file"),
    ("figure format unknown", lambda: output_file("f.xyz", "--figure", figure=True), lmi_ptc.ConfigError,
     "unknown figure format 'xyz'"),
    ("figure without extension", lambda: output_file("f", "--figure", figure=True), lmi_ptc.ConfigError,
     "no extension"),
    ("output file is a folder", lambda: output_file(Path(__file__).parent, "--figure"), lmi_ptc.ConfigError,
     "is a folder; give a file name"),
    ("output folder is a file", lambda: output_folder(__file__, "--out"), lmi_ptc.ConfigError,
     "is a file, not a folder"),
    ("output folder under a file", lambda: output_folder(Path(__file__) / "out", "--out"), lmi_ptc.ConfigError,
     "lies under"),
]


@pytest.mark.parametrize("name,call,error,match", CASES, ids=[c[0] for c in CASES])
def test_bad_input(name, call, error, match):
    with pytest.raises(error, match=match) as info:
        call()
    assert not isinstance(info.value, (IndexError, np.linalg.LinAlgError))
    assert isinstance(info.value, (ValueError, TypeError, RuntimeError))


def test_matrix_size():
    assert len(CASES) >= 30


CLI_CASES = [
    ("unknown key", "[design]\ncolour = 1\n", "unknown key 'colour'"),
    ("wrong type", "[design]\nc1 = 'big'\n", "must be of type"),
    ("unknown section", "[plant]\nx = 1\n", "unknown section"),
    ("bad TOML", "[design\n", "not valid TOML"),
    ("bad value", "[problem]\nexample = 'paper'\nT = -1.0\n", "T"),
    ("not certified", "[problem]\nexample = 'paper'\ndelta_theta = 0.5\n", "allowable"),
    ("theorem 5", "[design]\ntheorem = 5\n", "theorem must be 2, 3 or 4"),
]


@pytest.mark.parametrize("name,text,match", CLI_CASES, ids=[c[0] for c in CLI_CASES])
def test_bad_config_one_line_nonzero(name, text, match, tmp_path, capsys):
    path = tmp_path / "c.toml"
    path.write_text(text)
    assert main(["design", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and match in err and "Traceback" not in err


def test_missing_config_file(capsys):
    assert main(["design", "/nonexistent/config.toml"]) == 2
    assert "not found" in capsys.readouterr().err


def test_valid_edge_cases_work():
    one = ConsensusProblem(2, Network.path(1), [8, 9], [2, 2], 0.01, 0.1, 1.0)
    assert lmi_ptc.design_output_feedback(one, c1=0.9, kappa_a=0.01).certified
    first_order = ConsensusProblem(1, Network.ring(4), [2.0], [3.0], 0.01, 0.1, 1.0)
    assert lmi_ptc.design_output_feedback(first_order, c1=0.9, kappa_a=0.01).certified
