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
from lmi_ptc.studies import empirical_delta_theta_limit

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
_DESIGNS = {}


def _paper_design():
    if "d" not in _DESIGNS:
        _DESIGNS["d"] = lmi_ptc.design_output_feedback(PB, c1=0.9, kappa_a=0.001)
    return _DESIGNS["d"]


def _run(plant=None, **kw):
    """A short run of the example's design (the design computed once)."""
    from lmi_ptc.simulation import paper_sensitivity, robot_manipulators, simulate
    args = dict(x0=paper_initial_state(), theta=paper_sensitivity(), t_end=0.1, n_points=20)
    args.update(kw)
    return simulate(_paper_design(), plant or robot_manipulators(), **args)


def _given(scale):
    d = _paper_design()
    return lmi_ptc.design_output_feedback(PB, c1=0.9, kappa_a=0.001, Pc=d.Pc * scale,
                                          P0=d.P0 * scale)


def _nan_plant():
    from lmi_ptc.simulation import IntegratorChain
    return IntegratorChain(2, PB.N, F=lambda t, X: np.where(t > 0.01, np.nan, 0.0) * X,
                           name="nan plant")


def _sweep_problem(config):
    from lmi_ptc.studies.sweep import build_problem
    return build_problem(PB, config)


def _piecewise(period):
    from lmi_ptc.simulation import PiecewiseConstantSensitivity
    return PiecewiseConstantSensitivity(0.05, period=period)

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
    # T = 1e300 was "certified" with b = 1e300, every product near the end of the doubles
    ("T of 1e300", lambda: _problem(T=1e300), ModelError, r"T \(prescribed time\) must lie in"),
    ("T of 1e-300", lambda: _problem(T=1e-300), ModelError, r"T \(prescribed time\) must lie in"),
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
    # no silent coercion (#17 item 7): integers, real numbers, flags, each where it is meant
    ("sweep axis N = 2.5", lambda: _sweep_problem({"N": 2.5}), ModelError, "N must be an integer"),
    ("sweep axis N = True", lambda: _sweep_problem({"N": True}), ModelError, "N must be an integer"),
    ("sweep axis N = '3'", lambda: _sweep_problem({"N": "3"}), ModelError, "N must be an integer"),
    ("sweep axis seed = 1.5", lambda: _sweep_problem({"topology": "random", "seed": 1.5}), ModelError,
     "seed must be an integer"),
    ("sweep axis edge_probability = 2", lambda: _sweep_problem({"topology": "random", "edge_probability": 2}),
     ModelError, "edge_probability"),
    ("sweep axis pinned out of range", lambda: _sweep_problem({"N": 3, "pinned": (5,)}), ModelError, "pinned"),
    ("sweep axis delta_theta_scale = 'x'", lambda: _sweep_problem({"delta_theta_scale": "x"}), ModelError,
     "delta_theta_scale"),
    ("n = 2.5", lambda: _problem(n=2.5), ModelError, "n must be an integer"),
    ("n = True", lambda: _problem(n=True), ModelError, "n must be an integer"),
    ("Network.path(2.0)", lambda: Network.path(2.0), ModelError, "N must be an integer"),
    ("complex adjacency", lambda: Network(np.array([[0, 1 + 1j], [1 + 1j, 0]]), [1, 0]), ModelError, "real"),
    ("complex K", lambda: _problem(K=np.array([8, 9 + 1j])), ModelError, "K must be real"),
    ("complex entry in a list", lambda: _problem(K=[8, 9 + 1j]), ModelError, "K must be real"),
    ("complex delta_theta", lambda: _problem(delta_theta=np.full(3, 0.01 + 0.1j)), ModelError, "real"),
    ("complex Pc", lambda: _given(1 + 1e-3j), ModelError, "Pc must be real"),
    ("complex x0", lambda: _run(x0=paper_initial_state() + 1j), ModelError, "x0 must be real"),
    ("complex profile", lambda: lmi_ptc.robust.constant_theta_limit(PB, profile=np.full(PB.N, 1 + 1j)),
     ModelError, "profile must be real"),
    ("complex theta(t)", lambda: _run(theta=lambda t: np.full(PB.N + 1, 1 + 1j)), SensitivityError,
     "theta"),
    ("complex pencil side", lambda: lmi_ptc.pencil.sigma(np.eye(2), np.eye(2) * (1 + 1j)), PencilError, "real"),
    # block multiplicities: NaN passed (NaN < 1 is false), complex ones were cast to float
    ("NaN block count", lambda: lmi_ptc.eigen.block_counts([1.0, np.nan], 2), PencilError,
     "multiplicity >= 1"),
    ("complex block count", lambda: lmi_ptc.eigen.block_counts([1.0, 2 + 1j], 2), PencilError,
     "counts must be real"),
    ("numeric strings as K", lambda: _problem(K=["8", "9"]), ModelError, "K must be numeric"),
    ("bool in K", lambda: _problem(K=[True, 9]), ModelError, "K must be numeric"),
    ("numeric string delta_theta", lambda: _problem(delta_theta="0.01"), ModelError, "delta_theta must be numeric"),
    ("bool delta_theta", lambda: _problem(delta_theta=False), ModelError, "delta_theta must be numeric"),
    ("numeric string rho", lambda: _problem(rho="0.1"), ModelError, "rho must be numeric"),
    ("bool rho", lambda: _problem(rho=True), ModelError, "rho must be numeric"),
    ("string pinning", lambda: Network([[0, 1], [1, 0]], ["1", "0"]), ModelError, "pinning must be numeric"),
    ("bool pinning", lambda: Network([[0, 1], [1, 0]], [True, False]), ModelError, "pinning must be numeric"),
    ("bool adjacency", lambda: Network([[False, True], [True, False]], [1, 0]), ModelError, "numeric"),
    ("string Pc", lambda: lmi_ptc.design_output_feedback(PB, c1=0.9, kappa_a=0.001,
                                                        Pc=_paper_design().Pc.astype(str),
                                                        P0=_paper_design().P0),
     ModelError, "Pc must be numeric"),
    ("string x0", lambda: _run(x0=paper_initial_state().astype(str)), ModelError, "x0 must be numeric"),
    ("T = '2'", lambda: _problem(T="2"), ModelError, "T"),
    ("T = True", lambda: _problem(T=True), ModelError, "T"),
    ("permuted with a repeat", lambda: Network.path(3).permuted([0, 0, 1]), GraphError, "permutation"),
    ("permuted too short", lambda: Network.path(3).permuted([0, 1]), GraphError, "permutation"),
    ("permuted with floats", lambda: Network.path(3).permuted([0.0, 1.0, 2.0]), GraphError, "integers"),
    ("pinned as floats", lambda: Network.path(3, pinned=[0.0]), GraphError, "pinned"),
    ("c1 = '0.9'", lambda: _design(c1="0.9"), ModelError, "c1"),
    ("c1 = nan", lambda: _design(c1=np.nan), ModelError, "c1"),
    ("kappa_a = True", lambda: _design(kappa_a=True), ModelError, "kappa_a"),
    ("margin = 'x'", lambda: _design(margin="x"), ModelError, "margin"),
    ("time_limit = nan", lambda: _design(time_limit=np.nan), ModelError, "time_limit"),
    ("time_limit = -5", lambda: _design(time_limit=-5), ModelError, "time_limit"),
    ("time_limit = '1'", lambda: _design(time_limit="1"), ModelError, "time_limit"),
    ("time_limit = -5, certified search", lambda: lmi_ptc.robust.certified_delta_theta(
        PB, design=False, time_limit=-5), ModelError, "time_limit"),
    ("time_limit = -5, least b", lambda: lmi_ptc.robust.min_b_gevp(PB, time_limit=-5), ModelError, "time_limit"),
    ("time_limit = 0, solve_sdp", lambda: lmi_ptc.solver.solve_sdp(None, "toy", time_limit=0), ModelError,
     "time_limit"),
    ("strict = 'no'", lambda: _design(strict="no"), ModelError, "strict must be True or False"),
    ("strict = 0", lambda: lmi_ptc.design_state_feedback(PB, kappa_0=1.0, strict=0), ModelError, "strict"),
    ("strict = None, Theorem 4", lambda: _practical(strict=None), ModelError, "strict"),
    ("strict = 1, real loop", lambda: lmi_ptc.design_real_loop(PB, strict=1), ModelError, "strict"),
    ("design = 'yes', certified search", lambda: lmi_ptc.robust.certified_delta_theta(PB, design="yes"),
     ModelError, "design must be True or False"),
    ("enforce_bounds = 'no'", lambda: _run(enforce_bounds="no"), ModelError, "enforce_bounds"),
    ("lyapunov = 1", lambda: _run(lyapunov=1), ModelError, "lyapunov"),
    ("pin_weight = 'x'", lambda: Network.path(3, pin_weight="x"), GraphError, "pin_weight must be a real"),
    ("pin_weight = True", lambda: Network.path(3, pin_weight=True), GraphError, "pin_weight"),
    ("weight = 'x'", lambda: Network.ring(3, weight="x"), GraphError, "weight must be a real"),
    ("upper_start = '0.5'", lambda: empirical_delta_theta_limit(_paper_design(),
                                                                                upper_start="0.5"),
     ModelError, "upper_start"),
    ("workers = 2.5", lambda: empirical_delta_theta_limit(_paper_design(), workers=2.5),
     ModelError, "workers"),
    ("workers = 0", lambda: empirical_delta_theta_limit(_paper_design(), workers=0),
     ModelError, "workers"),
    # bad values fail fast, with a reason (#17 item 8)
    ("10^6 followers", lambda: Network.path(10 ** 6), ModelError, r"need ~36.4 TiB"),
    ("10^6 followers, complete", lambda: Network.complete(10 ** 6), ModelError, "DENSE_MEMORY_MAX_BYTES"),
    ("n so large the matrices cannot fit", lambda: ConsensusProblem(10 ** 5, Network.path(1), np.ones(10  ** 5),
                                                                    np.ones(10 ** 5)),
     ModelError, r"n = 100000: the 8 dense \(100000 x 100000\) matrices"),
    ("sweep to 10^6 random followers", lambda: _sweep_problem({"N": 10 ** 6, "topology": "random"}), ModelError,
     "random graph"),
    ("n_points = 10^9", lambda: _run(n_points=10 ** 9), ModelError, "n_points = 1000000000"),
    ("piecewise theta with period 1e-9", lambda: _run(theta=_piecewise(1e-9)), SensitivityError,
     "period = 1e-09"),
    ("t_margin below the resolution of T", lambda: _run(t_end=2.0, t_margin=1e-20), ModelError,
     "resolution of T"),
    ("max_step = 0", lambda: _run(max_step=0.0), ModelError, "max_step"),
    ("max_step = -1", lambda: _run(max_step=-1.0), ModelError, "max_step"),
    ("max_step = nan", lambda: _run(max_step=np.nan), ModelError, "max_step"),
    ("Pc scaled by 1e200", lambda: _given(1e200), ModelError, "rescale"),
    ("Pc scaled by 1e-300", lambda: _given(1e-300), ModelError, "rescale"),
    ("weights of 1e308", lambda: Network.path(3, weight=1e308), GraphError, "MAGNITUDE_MAX"),
    ("pinning of 1e308", lambda: Network.path(3, pin_weight=1e308), GraphError, "pinning"),
    ("Lbar of 1e308", lambda: Network.from_lbar([[1e308]]), GraphError, "lbar"),
    ("empty Lbar", lambda: Network.from_lbar(np.zeros((0, 0))), GraphError, "at least one follower"),
    ("theta(t) returns NaN", lambda: _run(theta=lambda t: np.full(PB.N + 1, np.nan if t > 0.05 else 1.0)),
     SensitivityError, r"theta\(t\) returned nan at t = "),
    ("the plant's F returns NaN", lambda: _run(plant=_nan_plant()), ModelError,
     r"the plant's F \(nan plant\) returned NaN at t = "),
]


@pytest.mark.parametrize("name,call,error,match", CASES, ids=[c[0] for c in CASES])
def test_bad_input(name, call, error, match):
    with pytest.raises(error, match=match) as info:
        call()
    assert not isinstance(info.value, (IndexError, np.linalg.LinAlgError))
    assert isinstance(info.value, (ValueError, TypeError, RuntimeError))


def test_matrix_size():
    assert len(CASES) >= 110


CLI_CASES = [
    ("unknown key", "[design]\ncolour = 1\n", "unknown key 'colour'"),
    ("wrong type", "[design]\nc1 = 'big'\n", "must be of type"),
    ("unknown section", "[plant]\nx = 1\n", "unknown section"),
    ("bad TOML", "[design\n", "not valid TOML"),
    ("bad value", "[problem]\nexample = 'paper'\nT = -1.0\n", "T"),
    ("not certified", "[problem]\nexample = 'paper'\ndelta_theta = 0.5\n", "allowable"),
    ("theorem 5", "[design]\ntheorem = 5\n", "theorem must be 2, 3 or 4"),
    # values checked against lmi_ptc.config.SCHEMA when the file is read, before any work
    ("objective unknown", "[design]\nobjective = 'best'\n",
     "[design] objective must be 'allowable', 'trace' or 'feasibility'; got 'best'"),
    ("c1 out of range", "[design]\nc1 = 1.5\n", "c1 must be a number in (0, 1)"),
    ("kappa_a zero", "[design]\nkappa_a = 0\n", "[design] kappa_a must be"),
    # an integer beyond the floats is refused as not finite (it failed inside numpy's isnan)
    ("kappa_a beyond the floats", "[design]\nkappa_a = 1" + "0" * 400 + "\n",
     "[design] kappa_a must be a finite number > 0"),
    ("robust method for the paper model", "[design]\nmethod = 'vertices'\n",
     "[design] method must be 'decomposed', 'full' or 'lyapunov' with model = 'paper'"),
    ("synthesis method for the real loop", "[design]\nmodel = 'real'\nmethod = 'full'\n",
     "method must be 'auto', 'vertices', 's-procedure' or 'eigenbasis' with model = 'real'"),
    ("T zero", "[problem]\nT = 0\n", "[problem] T must be"),
    ("sensitivity unknown", "[simulation]\nsensitivity = 'sine'\n",
     "[simulation] sensitivity must be 'paper', 'constant', 'random', 'adversarial' or "
     "'sampled_adversarial'"),
    ("seed negative", "[simulation]\nseed = -1\n", "[simulation] seed must be an integer >= 0"),
    ("grid topology unknown", "[grid]\ntopology = ['ring', 'circle']\n",
     "[grid] topology must be 'path', 'ring', 'star', 'complete' or 'random'; got 'circle'"),
    ("grid N not an integer", "[grid]\nN = [4, 2.5]\n", "[grid] N must be of type int"),
    # settled: an axis of list values takes a list of lists; [8, 9] was "got int 8"
    ("grid K one row", "[grid]\nK = [8, 9]\n",
     "[grid] K takes a list of its values, each a list: K = [[8, 9]] for the one value [8, 9]"),
    ("grid c1 out of range", "[grid]\nc1 = [0.5, 1.0]\n", "c1 must be a number in (0, 1)"),
    ("grid robust_method unknown", "[grid]\nrobust_method = 'exact'\n",
     "[grid] robust_method must be 'auto', 'vertices', 's-procedure' or 'eigenbasis'"),
    ("grid axis empty", "[grid]\nc1 = []\n", "[grid] c1 has no values"),
    ("grid axis unknown", "[grid]\ncolour = [1]\n", "unknown key 'colour' in [grid]"),
    ("measures empty", "[grid]\nc1 = [0.5]\n[sweep]\nmeasures = []\n", "[sweep] measures is empty"),
    ("measures twice", "[grid]\nc1 = [0.5]\n[sweep]\nmeasures = ['c', 'c']\n",
     "[sweep] measures lists ['c'] more than once"),
    ("executor unknown", "[sweep]\nexecutor = 'threads'\n",
     '[sweep] executor must be "process", "serial" or "dask://HOST:PORT"'),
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


def test_an_integer_beyond_64_bits_is_a_float_where_it_fits(tmp_path):
    """``kappa_a = 99999999999999999999999999`` (TOML reads it as a Python int) is the number
    1e26, not an internal TypeError."""
    from lmi_ptc._validation import nonnegative_real, positive_real
    big = 99999999999999999999999999
    assert positive_real(big, "kappa_a") == 1e26 and nonnegative_real(big, "x") == 1e26
    path = tmp_path / "c.toml"
    path.write_text(f"[design]\nkappa_a = {big}\n")
    assert load_config(path)["design"]["kappa_a"] == big     # checked, not refused


def test_sweep_refuses_no_measures_a_measure_twice_and_a_grid_beyond_its_budget(paper):
    """Before any configuration is built: ``measures=()`` (it computed nothing), ``("c", "c")``
    (computed twice), and a grid of 10^8 configurations (it ended in a MemoryError)."""
    from lmi_ptc.studies import sweep
    with pytest.raises(ModelError, match="measures is empty"):
        sweep(paper, {"c1": [0.5]}, (), executor="serial", progress=False)
    with pytest.raises(ModelError, match=r"lists \['c'\] more than once"):
        sweep(paper, {"c1": [0.5]}, ("c", "c"), executor="serial", progress=False)
    huge = {"c1": np.linspace(0.1, 0.9, 10_000), "margin": np.linspace(0.1, 1.0, 10_000)}
    with pytest.raises(ModelError, match=r"grid has 100,000,000 configurations \(10000 x 10000\)"):
        sweep(paper, huge, ("c",), executor="serial", progress=False)


def test_output_paths_empty_or_dangling_and_matrices_without_json(tmp_path, capsys):
    """``--out ""`` wrote into the current folder; a dangling symlink was called "a file";
    ``--matrices`` without ``--json`` was ignored silently."""
    from lmi_ptc import ConfigError
    with pytest.raises(ConfigError, match="--out '': is empty"):
        output_folder("", "--out")
    with pytest.raises(ConfigError, match="--figure '': is empty"):
        output_file("", "--figure", figure=True)
    link = tmp_path / "gone"
    link.symlink_to(tmp_path / "nowhere")
    with pytest.raises(ConfigError, match="symbolic link to .*nowhere.*which does not exist"):
        output_folder(link, "--out")
    config = Path(__file__).resolve().parents[1] / "examples" / "paper_design.toml"
    assert main(["design", str(config), "--matrices"]) == 2
    assert "--matrices needs --json" in capsys.readouterr().err


def test_valid_edge_cases_work():
    one = ConsensusProblem(2, Network.path(1), [8, 9], [2, 2], 0.01, 0.1, 1.0)
    assert lmi_ptc.design_output_feedback(one, c1=0.9, kappa_a=0.01).certified
    first_order = ConsensusProblem(1, Network.ring(4), [2.0], [3.0], 0.01, 0.1, 1.0)
    assert lmi_ptc.design_output_feedback(first_order, c1=0.9, kappa_a=0.01).certified


def test_numpy_scalars_and_lists_are_accepted():
    """The strict rule keeps the valid spellings: numpy integers where ints are meant, numpy
    floats (float32 too) where reals are meant, numpy bools as flags, lists as arrays."""
    from lmi_ptc.studies.sweep import build_problem
    net = Network.path(np.int64(3), pinned=np.array([0]), weight=np.float32(1.0),
                       pin_weight=np.float64(1.0))
    pb = ConsensusProblem(np.int64(2), net, [np.float32(8), 9], (2, 2), np.float32(0.01),
                          [0.1, 0.1], np.float32(1.0))
    assert (pb.n, pb.N, pb.T) == (2, 3, 1.0) and isinstance(pb.n, int)
    d = lmi_ptc.design_output_feedback(pb, c1=np.float32(0.9), kappa_a=np.float64(0.01),
                                       margin=np.float32(0.1), strict=np.bool_(True),
                                       time_limit=np.float32(30))
    assert d.certified and d.c1 == pytest.approx(0.9)
    flipped = net.permuted(np.array([2, 1, 0]))
    assert flipped.pinning.tolist() == [0.0, 0.0, 1.0]
    assert build_problem(PB, {"N": np.int64(4), "pinned": [np.int64(1)]}).N == 4
    from lmi_ptc.simulation import robot_manipulators, simulate
    res = simulate(_paper_design(), robot_manipulators(), x0=paper_initial_state().tolist(),
                   t_end=np.float32(0.05), n_points=np.int64(20), max_step=np.float32(0.5),
                   enforce_bounds=np.bool_(True))
    assert res.success


@pytest.mark.parametrize("call, match", [
    (lambda: lmi_ptc.design_practical(PB, c1=0.9, kappa_a=0.001, t_f=1.98, delta=0.02,
                                      x0=np.zeros((4, 2))), r"x0 must have shape \(5, 2\)"),
    (lambda: lmi_ptc.design_practical(PB, c1=0.9, kappa_a=0.001, t_f=1.98, delta=0.02,
                                      x0=paper_initial_state(), xhat0=np.zeros(3)), "xhat0"),
    (lambda: lmi_ptc.design_practical(PB, c1=0.9, kappa_a=0.001, t_f=1.98, delta=0.02,
                                      x0=paper_initial_state(), V0=1.0), "not both"),
    (lambda: lmi_ptc.design_practical(PB, c1=0.9, kappa_a=0.001, t_f=1.98, delta=0.02,
                                      xhat0=np.zeros((5, 2))), "x0 is missing"),
    (lambda: lmi_ptc.design_practical(PB, c1=0.9, kappa_a=0.001, t_f=1.98, delta=0.02,
                                      V0=-1.0), "V0"),
    (lambda: lmi_ptc.design_real_loop(PB, t_f=1.98, delta=0.02, x0=np.full((5, 2), np.nan)),
     "x0"),
    (lambda: lmi_ptc.design_real_loop(PB, x0=paper_initial_state()), "practical design"),
], ids=["x0 shape", "xhat0 shape", "x0 and V0", "xhat0 alone", "V0 < 0", "x0 NaN (real loop)",
        "x0 without t_f (real loop)"])
def test_initial_value_inputs_refused_before_any_sdp(call, match, monkeypatch):
    """V(0)'s inputs are checked before the SDPs (they were checked after 3.5 s of them)."""
    import lmi_ptc.solver

    def no_sdp(*args, **kwargs):
        raise AssertionError("an SDP was solved before the inputs were checked")

    monkeypatch.setattr(lmi_ptc.solver, "solve_sdp", no_sdp)
    for module in ("lmi_ptc.synthesis", "lmi_ptc.robust.spectral", "lmi_ptc.robust.forms"):
        mod = __import__(module, fromlist=["x"])
        if hasattr(mod, "solve_sdp"):
            monkeypatch.setattr(mod, "solve_sdp", no_sdp)
    with pytest.raises(ModelError, match=match):
        call()
