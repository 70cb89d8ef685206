"""Gain co-design (lmi_ptc.robust.gain_codesign): the co-designed gains' certified figures checked by
other formulations (the full S-procedure, the small-gain limit of every eigenvalue block by a
frequency sweep, the constant-theta limit) and by simulation of their design; bad input refused
before any SDP."""

import numpy as np
import pytest

from lmi_ptc import ConsensusProblem, ModelError, Network, codesign, to_json
from lmi_ptc.examples import paper_problem
from lmi_ptc.robust import certified_delta_theta, constant_theta_limit, min_b_gevp
from lmi_ptc.robust import gain_codesign as codesign_module
from lmi_ptc.simulation import (AdversarialSensitivity, ConstantSensitivity, IntegratorChain,
                                simulate)
from lmi_ptc.tolerances import CERTIFICATE_RTOL

from independent_checks import block_limit, vertex_residuals

PB = paper_problem()


@pytest.fixture(scope="module")
def widest():
    return codesign(PB, objective="max_delta_theta", max_evaluations=30)


@pytest.fixture(scope="module")
def least_b():
    return codesign(PB, objective="min_b", max_evaluations=24)


@pytest.fixture(scope="module")
def ring():
    pb = ConsensusProblem(2, Network.ring(6), K=[8, 9], G=[2, 2], delta_theta=0.05, rho=0.0, T=2)
    return codesign(pb, objective="min_b", kappa_a=0.5, max_evaluations=10)


def _entries(result):
    return np.concatenate([result.K.ravel(), result.G.ravel()])


@pytest.mark.slow
def test_widest_box_improves_on_the_papers_gains_within_the_bounds(widest):
    r = widest
    assert r.success and r.model == "real" and r.objective == "max_delta_theta"
    assert r.value > r.start_value > 0 and r.residual < 0 and r.start_residual < 0
    assert np.all(_entries(r) > 0) and np.all(_entries(r) <= 50)
    np.testing.assert_array_equal(r.codesigned.K, r.K)
    np.testing.assert_array_equal(r.codesigned.G, r.G)
    assert r.n_evaluations == 30 and len(r.phases) == 30 and r.phases[0] == "start"
    assert r.n_sdps > r.n_evaluations
    # the history holds the result: its best certified value is the result's gains'
    k = int(np.nanargmax(r.evaluated_values))
    np.testing.assert_allclose(r.evaluated_gains[k], _entries(r))


@pytest.mark.slow
def test_widest_box_is_every_blocks_small_gain_limit(widest):
    """Independently of the SDPs: for one scalar uncertainty channel, quadratic stability with a
    full-block multiplier is the small-gain limit 1 / ||f (sI - M)^-1 e||_inf of each eigenvalue
    block; the network's box is the least over Lbar's eigenvalues, for both gains."""
    for problem, value in ((PB, widest.start_value), (widest.codesigned, widest.value)):
        limits = [block_limit(problem, "real", mu) for mu in problem.network.eigenvalues]
        assert value <= min(limits) * (1 + 1e-9)
        np.testing.assert_allclose(value, min(limits), rtol=2e-3)


@pytest.mark.slow
def test_widest_box_holds_on_the_assembled_P_at_every_vertex(widest):
    """Quadratic stability of the full 2nN-sized real loop, rebuilt here: He(P M(Theta)) < 0 at
    every vertex of the certified box, and not at every vertex of a box 1 % wider."""
    P = widest.certificate.Pc_stability.toarray()
    box = np.full(PB.N, widest.value)
    assert np.all(vertex_residuals(widest.codesigned, P, 1.0, 0.0, box, D2_factor=0.0) < 0)
    assert vertex_residuals(widest.codesigned, P, 1.0, 0.0, 1.01 * box, D2_factor=0.0).max() > 0


@pytest.mark.slow
def test_widest_box_against_the_full_s_procedure_and_the_constant_theta_limit(widest):
    """The full S-procedure (the 2nN-sized LMI) certifies about as much for the co-designed
    gains (within 1 %: with entries from 0.03 to 40 Clarabel stops certifying it a little
    below, docs/findings.md), and the constant-theta limit, a necessary condition, is not
    below."""
    full = certified_delta_theta(widest.codesigned, profile="uniform", model="real",
                                 method="s-procedure", design=False)
    assert widest.value * 0.99 <= full.max_delta_theta <= widest.value * (1 + 2e-3)
    limit = constant_theta_limit(widest.codesigned, model="real", profile="uniform")
    assert limit.max_delta_theta >= widest.value * (1 - 1e-3)


@pytest.mark.slow
def test_least_b_improves_and_its_design_holds_at_every_vertex(least_b):
    r = least_b
    assert r.success and r.value < r.start_value and r.residual <= CERTIFICATE_RTOL
    assert np.all(_entries(r) > 0) and np.all(_entries(r) <= 50)
    d = r.design
    assert d is not None and d.certified and d.method == "eigenbasis"
    assert d.b >= r.value * (1 - 1e-9)
    P = d.P.toarray()
    residuals = vertex_residuals(r.codesigned, P, d.b, d.kappa_a, d.delta_theta)
    assert np.all(residuals <= CERTIFICATE_RTOL)
    # the full S-procedure with the problem's own profile (less conservative than the uniform
    # box of its largest entry) needs no more b for the same gains
    full = min_b_gevp(r.codesigned, model="real", method="s-procedure", kappa_a=d.kappa_a,
                      strict=False)
    assert full.certified and full.b <= r.value * (1 + 1e-2)


@pytest.mark.slow
@pytest.mark.parametrize("theta", ["corner+", "corner-", "adversarial"])
def test_codesigned_design_runs_converge_and_pass_the_lyapunov_check(ring, theta):
    """A ring of 6, linear chains: the design of the co-designed gains under the box's corners
    and the adversary converges before T with its own V decreasing."""
    d = ring.design
    assert ring.success and d.certified
    dev = np.concatenate([[0.0], d.delta_theta])
    model = {"corner+": ConstantSensitivity(1 + dev), "corner-": ConstantSensitivity(1 - dev),
             "adversarial": AdversarialSensitivity()}[theta]
    x0 = np.vstack([np.zeros((1, 2)), np.c_[np.linspace(-1, 1, 6), np.cos(np.arange(6))]])
    run = simulate(d, IntegratorChain(2, 6), x0=x0, theta=model, t_end=ring.problem.T,
                   n_points=201)
    check = run.check_lyapunov_decrease()
    assert run.success and run.consensus and check.ok and check.design_certified


@pytest.mark.slow
def test_no_time_keeps_the_problems_gains_certified():
    """With no time for the search, the result is the problem's own gains, certified."""
    r = codesign(PB, objective="min_b", time_limit=1e-9)
    assert r.n_evaluations == 0 and r.success
    np.testing.assert_array_equal(r.K, PB.K)
    np.testing.assert_array_equal(r.G, PB.G)
    assert r.value == r.start_value and r.design is not None
    assert "Gain co-design" in r.summary() and "NOT" not in r.summary().splitlines()[0]
    assert '"objective": "min_b"' in to_json(r, matrices=False)
    assert r.plot() is not None


@pytest.fixture(scope="module")
def widest_at_b():
    return codesign(PB, objective="max_delta_theta", b_bound=10.0, n_samples=4,
                    max_evaluations=16)


@pytest.mark.slow
def test_widest_box_at_bounded_b_improves_and_its_design_holds_at_every_vertex(widest_at_b):
    """b <= 10: the certificate is the least-b design at the certified box, rechecked here on
    its assembled P at every vertex; 1 % wider, the least b exceeds the bound."""
    r = widest_at_b
    assert r.success and r.b_bound == 10.0 and r.value > r.start_value > 0
    assert "b <= 10" in r.summary()
    d = r.certificate
    assert d.certified and d.b <= 10.0 and np.all(d.delta_theta == r.value)
    residuals = vertex_residuals(r.codesigned, d.P.toarray(), d.b, d.kappa_a, d.delta_theta)
    assert np.all(residuals <= CERTIFICATE_RTOL)
    wider = min_b_gevp(r.codesigned, delta_theta=1.01 * r.value, model="real",
                       method="eigenbasis", kappa_a=d.kappa_a, strict=False)
    assert not (wider.certified and wider.b <= 10.0)


@pytest.fixture
def no_sdp(monkeypatch):
    """Any certified evaluation fails the test: the errors come before any SDP."""
    def refuse(*args, **kwargs):
        raise AssertionError("an SDP was started")
    monkeypatch.setattr(codesign_module, "certified_objective", refuse)


@pytest.mark.parametrize("kwargs, match", [
    ({"objective": "max_b"}, "objective"),
    ({"gain_bound": float("nan")}, "gain_bound"),
    ({"gain_bound": -1.0}, "gain_bound"),
    ({"gain_bound": [50, 50, 50]}, "gain_bound"),
    ({"gain_bound": "big"}, "gain_bound"),
    ({"max_evaluations": 2.5}, "max_evaluations"),
    ({"n_samples": -1}, "n_samples"),
    ({"kappa_a": 0.0}, "kappa_a"),
    ({"b_bound": float("nan")}, "b_bound"),
    ({"b_bound": 1.0}, "b_bound = 1 must be at least T"),
    ({"b_bound": 10.0, "objective": "min_b"}, "b_bound bounds the b"),
])
def test_bad_inputs_are_refused_before_any_sdp(no_sdp, kwargs, match):
    with pytest.raises(ModelError, match=match):
        codesign(PB, **kwargs)


def test_bounds_that_exclude_every_hurwitz_pair_are_refused_before_any_sdp(no_sdp):
    """Third order: A - mu B K is Hurwitz only if mu k2 k3 > k1, which no K in these bounds
    meets at Lbar's eigenvalues (and the problem's own K is outside them)."""
    pb = ConsensusProblem(3, Network.path(3), K=[1, 3, 3], G=[3, 3, 1], delta_theta=0.1,
                          rho=0.0, T=2)
    with pytest.raises(ModelError, match="gain_bound.*Hurwitz"):
        codesign(pb, gain_bound=[0.5, 1e-3, 1e-3, 50, 50, 50])


def test_min_b_stops_once_b_reaches_T(monkeypatch):
    """b >= T is part of every design: once an evaluation certifies b = T the search stops
    (here every evaluation is made to certify T; no SDP runs)."""
    calls = []

    def at_floor(problem, objective, *args):
        calls.append(problem)
        return float(problem.T), -1.0, None, 1
    monkeypatch.setattr(codesign_module, "certified_objective", at_floor)
    monkeypatch.setattr(codesign_module, "_design", lambda *args: (None, "not built here"))
    r = codesign(PB, objective="min_b")
    assert r.n_evaluations == 1 and r.value == PB.T and "b = T = 2 reached" in r.message
    assert len(calls) == 3        # the one evaluation, then the start and the result certified


@pytest.fixture(scope="module")
def front():
    from lmi_ptc.examples import paper_initial_state
    from lmi_ptc.robust import codesign_front
    from lmi_ptc.simulation import robot_manipulators
    return codesign_front(PB, [0.3, 0.1], max_evaluations=12, n_samples=2, delta_limit=False,
                          x0=paper_initial_state(), plant=robot_manipulators())


@pytest.mark.slow
def test_front_is_monotone_no_worse_than_the_problems_gains_and_holds_at_every_vertex(front):
    f = front
    np.testing.assert_array_equal(f.boxes, [0.1, 0.3])
    assert f.success and f.model == "real" and f.delta_limit is None
    assert f.b[0] <= f.b[1] * (1 + 2e-3)
    assert np.all(f.b <= f.start_b * (1 + 2e-3)) and np.all(f.b < f.start_b)   # improved
    for box, point in zip(f.boxes, f.points):
        d = point.design
        assert d.certified and np.all(d.delta_theta == box)
        residuals = vertex_residuals(point.codesigned, d.P.toarray(), d.b, d.kappa_a,
                                     d.delta_theta)
        assert np.all(residuals <= CERTIFICATE_RTOL)
    assert np.all(f.simulations_ok) and np.all(np.isfinite(f.peak_input))
    assert np.all(np.isfinite(f.start_peak_input))
    assert "box against b" in f.summary() and f.plot() is not None


@pytest.mark.slow
def test_front_reference_b_and_peak_inputs_against_other_computations(front):
    """The problem's gains' b at each box against the full S-procedure (the 2nN-sized LMI), and
    each reported peak input against max |u_k(t)| of a run made here."""
    from lmi_ptc.examples import paper_initial_state
    from lmi_ptc.robust import design_real_loop
    from lmi_ptc.simulation import robot_manipulators
    full = [min_b_gevp(PB.replace(delta_theta=box), model="real", method="s-procedure",
                       kappa_a=front.points[0].design.kappa_a, strict=False).b
            for box in front.boxes]
    np.testing.assert_allclose(front.start_b, full, rtol=2e-3)

    def peak(design):
        run = simulate(design, robot_manipulators(), x0=paper_initial_state(),
                       theta=AdversarialSensitivity(), t_end=PB.T, n_points=201)
        return np.abs(run.u).max()
    for i, (box, point) in enumerate(zip(front.boxes, front.points)):
        assert front.peak_input[i] == pytest.approx(peak(point.design), rel=1e-9)
        own = design_real_loop(PB.replace(delta_theta=box), kappa_a=point.design.kappa_a,
                               method="eigenbasis", strict=False)
        assert front.start_peak_input[i] == pytest.approx(peak(own), rel=1e-9)


def test_front_bad_boxes_are_refused_before_any_sdp(no_sdp):
    from lmi_ptc.robust import codesign_front
    for boxes in ([], [0.1, 1.0], [float("nan")], "wide"):
        with pytest.raises(ModelError, match="boxes"):
            codesign_front(PB, boxes)
    with pytest.raises(ModelError, match="gain_bound"):
        codesign_front(PB, [0.1], gain_bound=-1.0)


# -- the command line ----------------------------------------------------------------------------

def _config(tmp_path, text):
    path = tmp_path / "c.toml"
    path.write_text("[problem]\nexample = \"paper\"\n" + text)
    return path


@pytest.mark.slow
def test_codesign_command_prints_json_with_provenance_and_saves_the_figure(tmp_path, capsys,
                                                                          strict_json):
    from lmi_ptc.cli import main
    fig = tmp_path / "search.png"
    cfg = _config(tmp_path, "[codesign]\nobjective = \"min_b\"\nmax_evaluations = 6\n")
    assert main(["codesign", str(cfg), "--json", "--figure", str(fig)]) == 0
    out = capsys.readouterr()
    data = strict_json(out.out)
    assert data["objective"] == "min_b" and data["model"] == "real" and data["success"]
    assert data["value"] <= data["start_value"] and "git_commit" in data["provenance"]
    assert len(data["evaluated_values"]) == 6 and fig.stat().st_size > 5000
    assert "codesign" in out.err          # the progress, on stderr


@pytest.mark.parametrize("text, match", [
    ("objective = \"widest\"\n", "objective"),
    ("gain_bound = -1\n", "gain_bound"),
    ("gain_bound = [50, \"x\"]\n", "gain_bound"),
    ("front = [0.1, 1.5]\n", "front"),
    ("max_evaluations = 2.5\n", "max_evaluations"),
    ("front = [0.1]\nobjective = \"max_delta_theta\"\n", "front co-designs the least b"),
    ("front = [0.1]\nb_bound = 10\n", "front co-designs the least b"),
    ("b_bound = 1\n", "b_bound = 1 must be at least T"),
])
def test_codesign_command_refuses_bad_configurations(tmp_path, capsys, no_sdp, text, match):
    from lmi_ptc.cli import main
    assert main(["codesign", str(_config(tmp_path, "[codesign]\n" + text))]) == 2
    err = capsys.readouterr().err
    assert match in err and "Traceback" not in err
