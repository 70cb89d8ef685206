"""Saved results load back as themselves (lmi_ptc.to_json / from_json, save / load): every result
type, its nested results, problem, arrays (dtype and shape) and tuples; provenance in every
saved result; a loaded design runs as the original does; bad files give a LoadError."""

import dataclasses
import importlib
import json
import pkgutil

import numpy as np
import pytest

import lmi_ptc
from lmi_ptc import LoadError, from_json, load, save, to_json
from lmi_ptc._results import SAVED_TYPES, Result
from lmi_ptc.cli import main
from lmi_ptc.eigenbasis import EigenbasisMatrix
from lmi_ptc.examples import paper_initial_state, paper_problem
from lmi_ptc.model import ConsensusProblem, Network
from lmi_ptc.simulation import IntegratorChain, simulate


def differences(a, b, path="value"):
    """Where ``a`` and ``b`` differ, field by field: types exactly, arrays by dtype, shape and
    entries, problems by their dicts and networks, eigenbasis matrices by their dense forms."""
    if type(a) is not type(b):
        return [f"{path}: {type(a).__name__} != {type(b).__name__}"]
    if isinstance(a, np.ndarray):
        same = (a.dtype == b.dtype and a.shape == b.shape
                and np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
        return [] if same else [f"{path}: array {a.dtype}{a.shape} != {b.dtype}{b.shape}"]
    if isinstance(a, Result):
        return [d for f in dataclasses.fields(a)
                for d in differences(getattr(a, f.name), getattr(b, f.name), f"{path}.{f.name}")]
    if isinstance(a, ConsensusProblem):
        same = a.to_dict() == b.to_dict() and a.network == b.network
        return [] if same else [f"{path}: problems differ"]
    if isinstance(a, EigenbasisMatrix):
        return [] if np.array_equal(a.toarray(), b.toarray()) else [f"{path}: matrices differ"]
    if isinstance(a, dict):
        if list(a) != list(b):
            return [f"{path}: keys {list(a)} != {list(b)}"]
        return [d for k in a for d in differences(a[k], b[k], f"{path}[{k!r}]")]
    if isinstance(a, (list, tuple)):
        if len(a) != len(b):
            return [f"{path}: length {len(a)} != {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in differences(x, y, f"{path}[{i}]")]
    if isinstance(a, float) and np.isnan(a) and np.isnan(b):
        return []
    return [] if a == b else [f"{path}: {a!r} != {b!r}"]


def _ring(N, dtheta=0.05):
    pb = paper_problem()
    return pb.replace(network=Network.ring(N, pinned=(0,)), delta_theta=np.full(N, dtheta),
                      rho=0.0)


def _instances():
    """One instance of every saved result type, on small problems (about 15 s in all)."""
    from lmi_ptc import examples, pencil, robust
    from lmi_ptc.spectrum import eigenvalue_enclosure, hurwitz_gains
    from lmi_ptc.studies import sweep
    from lmi_ptc.studies.empirical import empirical_delta_theta_limit
    pb = paper_problem()
    d3 = lmi_ptc.design_output_feedback(pb, c1=0.9, kappa_a=0.001)
    sim = simulate(d3, IntegratorChain(pb.n, pb.N), x0=paper_initial_state(), t_end=0.5,
                   n_points=51)
    H = np.array([[2.0, 0.0], [0.0, -1.0]])
    out = {
        "OutputFeedbackDesign": d3,
        "StateFeedbackDesign": lmi_ptc.design_state_feedback(pb, kappa_0=0.001),
        "PracticalDesign": lmi_ptc.design_practical(pb, c1=0.9, kappa_a=2e6, t_f=1.98,
                                                    delta=0.02),
        "RobustDesign": lmi_ptc.design_real_loop(pb, kappa_a=0.001),
        "RobustDesign, eigenbasis": lmi_ptc.design_real_loop(_ring(4), kappa_a=0.001,
                                                             method="eigenbasis"),
        "RobustPracticalDesign": lmi_ptc.design_real_loop(pb, kappa_a=100.0, t_f=1.98,
                                                          delta=0.02),
        "CertifiedSensitivity": robust.certified_delta_theta(pb, design=False, rtol=1e-3),
        "ConstantThetaLimit": lmi_ptc.constant_theta_limit(pb),
        "PencilLmiRow": lmi_ptc.compare_pencil_lmi(d3)[0],
        "ConservatismRow": lmi_ptc.conservatism_table(pb)[0],
        "SpectralSet": robust.spectral_set(pb.network),
        "DesignChart": robust.design_chart(pb, mu=[0.5, 1.0]),
        "CodesignResult": lmi_ptc.codesign(pb, objective="min_b", max_evaluations=6),
        "CodesignFront": robust.codesign_front(pb, [0.1], max_evaluations=6, n_samples=2,
                                               delta_limit=False),
        "SimulationResult": sim,
        "LyapunovCheck": sim.check_lyapunov_decrease(),
        "EmpiricalLimit": empirical_delta_theta_limit(d3, upper_start=0.5, max_runs=2),
        "EigenvalueEnclosure": eigenvalue_enclosure(pb.network),
        "HurwitzGains": hurwitz_gains(pb.A, pb.B, pb.K),
        "PencilSpectrum": pencil.pencil_spectrum(H, np.eye(2)),
        "PencilThreshold": pencil.threshold(H, np.eye(2)),
        "ReproductionRow": examples.reproduce_paper()[0],
        "ModelCheck": examples.model_check(),
        "SweepTable": sweep(pb, {"N": [3]}, measures=["c"], progress=False, executor="serial"),
    }
    out["RealLoopCheck"] = d3.real_loop_check()
    return out


@pytest.fixture(scope="module")
def instances():
    return _instances()


def _saved_names(value, names):
    """The type names of ``value`` and of every result inside it."""
    if isinstance(value, Result):
        names.add(type(value).__name__)
        for f in dataclasses.fields(value):
            _saved_names(getattr(value, f.name), names)
    elif isinstance(value, (tuple, list)):
        for v in value:
            _saved_names(v, names)
    elif isinstance(value, dict):
        for v in value.values():
            _saved_names(v, names)
    return names


def test_every_result_class_is_a_saved_type_and_every_saved_type_resolves():
    for module in pkgutil.walk_packages(lmi_ptc.__path__, "lmi_ptc."):
        if module.name not in ("lmi_ptc.__main__", "lmi_ptc.lmi"):   # the CLI; deprecated
            importlib.import_module(module.name)
    todo, classes = [Result], set()
    while todo:
        for sub in todo.pop().__subclasses__():
            classes.add(sub)
            todo.append(sub)
    bases = {"DesignResult"}   # abstract: never returned by itself
    assert {c.__name__ for c in classes} - bases == set(SAVED_TYPES) - {
        "ConsensusProblem", "Network", "EigenbasisMatrix"}
    for name, module in SAVED_TYPES.items():
        assert getattr(importlib.import_module(module), name).__name__ == name


@pytest.mark.slow
def test_every_result_type_round_trips_exactly(instances):
    covered = set()
    for label, value in instances.items():
        back = from_json(to_json(value))
        assert differences(value, back) == [], label
        assert to_json(back).split('"provenance"')[0] == to_json(value).split('"provenance"')[0]
        _saved_names(value, covered)
    expected = set(SAVED_TYPES) - {"ConsensusProblem", "Network", "EigenbasisMatrix"}
    assert covered == expected   # every result type was exercised, nested ones included


@pytest.mark.slow
def test_without_matrices_a_result_loads_with_its_matrices_none(instances):
    for label, value in instances.items():
        back = from_json(to_json(value, matrices=False))
        assert type(back) is type(value), label
        for f in dataclasses.fields(value):
            original, loaded = getattr(value, f.name), getattr(back, f.name)
            if isinstance(original, np.ndarray) and original.ndim >= 2:
                assert loaded is None, (label, f.name)
            elif isinstance(original, (float, int, str, bool)):
                assert differences(original, loaded) == [], (label, f.name)


def test_a_loaded_design_simulates_and_reports_as_the_original(paper, paper_design, tmp_path):
    path = save(paper_design, tmp_path / "design.json")
    assert not list(tmp_path.glob(".*.partial"))   # written through a renamed temporary file
    loaded = load(path)
    assert type(loaded) is type(paper_design) and differences(paper_design, loaded) == []
    assert loaded.summary() == paper_design.summary()
    assert loaded.certified and loaded.model == "paper"
    assert loaded.Pc.flags.writeable is False
    assert loaded.real_loop_check().residual == paper_design.real_loop_check().residual
    plant = IntegratorChain(paper.n, paper.N)
    runs = [simulate(d, plant, x0=paper_initial_state(), t_end=0.4, n_points=21)
            for d in (paper_design, loaded)]
    np.testing.assert_array_equal(runs[0].x, runs[1].x)
    assert differences(runs[0], from_json(to_json(runs[0])))[:1] == []


def test_saved_results_carry_provenance_at_the_top_only(paper_design, strict_json):
    plain = strict_json(to_json(paper_design))
    assert plain["lmi_ptc_type"] == "OutputFeedbackDesign"
    assert plain["provenance"]["lmi_ptc"] == lmi_ptc.__version__
    assert "provenance" not in plain["synthesis"] and "provenance" not in plain["problem"]
    assert from_json(to_json(paper_design), typed=False)["provenance"] == plain["provenance"]
    assert plain["lmi_ptc_arrays"]["Pc"] == ["<f8", [8, 8]]
    assert plain["lmi_ptc_tuples"] == {"failed": 1}


def test_results_inside_plain_containers_load_too(paper_design):
    back = from_json(to_json({"designs": [paper_design], "note": "x"}))
    assert back["note"] == "x" and type(back["designs"][0]) is type(paper_design)
    assert differences(paper_design, back["designs"][0]) == []


def test_plain_json_stays_plain():
    assert from_json('{"a": [1, 2], "b": null, "b_reason": "nan"}')["a"] == [1, 2]
    assert np.isnan(from_json('{"b": null, "b_reason": "nan"}')["b"])


def test_cli_design_json_loads_as_the_design(tmp_path, capsys):
    from pathlib import Path
    config = Path(__file__).resolve().parent.parent / "examples" / "paper_design.toml"
    assert main(["design", str(config), "--json", "--matrices"]) == 0
    design = from_json(capsys.readouterr().out)
    assert type(design).__name__ == "OutputFeedbackDesign" and design.certified
    assert design.Pc.shape == (8, 8)
    assert main(["design", str(config), "--json"]) == 0   # without matrices: Pc is None
    assert from_json(capsys.readouterr().out).Pc is None


def _saved(paper_design):
    return json.loads(to_json(paper_design))


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.update(lmi_ptc_type="Nonesuch"), "'Nonesuch' is not a type lmi_ptc saves"),
    (lambda d: d.pop("b"), "has no field 'b'"),
    (lambda d: d.update(b_prime=1.0), "fields ['b_prime'] that OutputFeedbackDesign does not"),
    (lambda d: d["lmi_ptc_arrays"].update(Pc=["<f8", [3, 3]]), "field 'Pc' of a saved"),
    (lambda d: d["problem"].update(n=0), "a saved ConsensusProblem does not rebuild"),
    (lambda d: d["problem"].pop("T"), "a saved ConsensusProblem does not rebuild"),
])
def test_a_damaged_file_is_a_load_error_naming_what(paper_design, edit, message):
    saved = _saved(paper_design)
    edit(saved)
    with pytest.raises(LoadError) as err:
        from_json(json.dumps(saved))
    assert message in str(err.value)


def test_an_eigenbasis_matrix_without_its_problem_is_refused():
    design = lmi_ptc.design_real_loop(_ring(4), kappa_a=0.001, method="eigenbasis")
    assert isinstance(design.P, EigenbasisMatrix)
    saved = json.loads(to_json(design))
    with pytest.raises(LoadError, match="needs its network"):
        from_json(json.dumps(saved["P"]))


def test_a_design_loaded_without_its_matrices_is_refused_before_a_run(paper, paper_design):
    light = from_json(to_json(paper_design, matrices=False))
    assert light.Pc is None and "loaded without its matrices" in light.summary()
    plant = IntegratorChain(paper.n, paper.N)
    for attempt in (lambda: simulate(light, plant, x0=paper_initial_state(), t_end=0.2),
                    light.real_loop_check):
        with pytest.raises(lmi_ptc.ModelError, match="saved without its matrices"):
            attempt()
