"""simulate(method="dopri"): the explicit Dormand-Prince pair compiled with the right-hand side by
numba (lmi_ptc.simulation.dopri) against LSODA, its stops, its refusals, and the verdicts of an
empirical limit (skipped without numba)."""

import warnings

import numpy as np
import pytest

from lmi_ptc import design_output_feedback, design_practical, design_state_feedback
from lmi_ptc.examples import paper_initial_state, paper_problem
from lmi_ptc.exceptions import ModelError
from lmi_ptc.simulation import (AdversarialSensitivity, ConstantSensitivity, IntegratorChain,
                                PiecewiseConstantSensitivity, SampledAdversarialSensitivity,
                                SinusoidalSensitivity, simulate)
from lmi_ptc.simulation import compiled
from lmi_ptc.simulation.closed_loop import ClosedLoop, GainSchedule
from lmi_ptc.simulation.integrators import StepControl, choose_integrator, integrate_segment
from lmi_ptc.studies import empirical_delta_theta_limit
from lmi_ptc.tolerances import DIVERGENCE_LIMIT

pytest.importorskip("numba")
from lmi_ptc.simulation import dopri  # noqa: E402  (after the skip: it needs numba to run)

pytestmark = [pytest.mark.filterwarnings("ignore:theta does not enter:UserWarning"),
              pytest.mark.filterwarnings("ignore::lmi_ptc.exceptions.SimulationWarning")]
X0 = np.asarray(paper_initial_state(), dtype=float)
TIGHT = dict(rtol=1e-10, atol=1e-12)


@pytest.fixture(scope="module")
def designs():
    pb = paper_problem().replace(rho=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return {"state": design_state_feedback(pb, kappa_0=1.0),
                "output_feedback": design_output_feedback(pb, c1=0.9, kappa_a=0.001),
                "practical": design_practical(pb, c1=0.9, kappa_a=0.001, t_f=0.05, delta=1.95,
                                              x0=X0, strict=False)}


@pytest.fixture(scope="module")
def ring4():
    """A Theorem 3 design on a ring of 4 followers (the study's base problem)."""
    from lmi_ptc.studies.rows import build_problem
    pb = build_problem(paper_problem(), {"topology": "ring", "N": 4})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return design_output_feedback(pb, strict=False, c1=0.9, kappa_a=0.001, margin=0.1)


def _loop(design, kind, model, dev=None, plant=None):
    gain = GainSchedule(design.b, design.problem.T, getattr(design, "t_f", None),
                        getattr(design, "delta", None))
    pb = design.problem
    return ClosedLoop(design, plant or IntegratorChain(pb.n, pb.N), model, kind, gain, dev)


MODELS = {"constant": ConstantSensitivity([1.05, 0.97, 1.02, 0.95]),
          "adversary": AdversarialSensitivity(delta_theta=0.3),
          "smoothed adversary": AdversarialSensitivity(delta_theta=0.3, smoothing=0.1)}


@pytest.mark.parametrize("kind", ["state", "output_feedback", "practical"])
@pytest.mark.parametrize("model", list(MODELS))
def test_the_kernel_equals_the_closed_loop_rhs(designs, kind, model):
    """At random states and times (both sides of t_f for Theorem 4): dz/ds within 1e-13 of the
    largest entry of the numpy path's."""
    loop = _loop(designs[kind], kind, MODELS[model], np.r_[0.0, np.full(4, 0.3)])
    data = dopri._data(loop)
    if loop.observer and not loop._compiled.adversarial:
        dopri._set_theta(data, loop.theta_at(0.0))
    rhs = dopri._jit()["rhs"]
    loop._compiled = None                                # the numpy path as the reference
    rng = np.random.default_rng(5)
    for s in (0.02, 0.3, 1.5, 4.0):
        z = rng.standard_normal(loop.size) * 10.0 ** rng.integers(-3, 3, loop.size)
        out = np.empty(loop.size)
        rhs(s, z, out, 0, *data)
        ref = loop.rhs(s, z)
        assert np.abs(out - ref).max() <= 1e-13 * np.abs(ref).max()


def test_the_diagonal_blocks_of_a_block_diagonal_matrix():
    M = np.zeros((6, 6))
    M[:3, :3] = 1.0
    M[3:5, 3:5] = 2.0
    M[5, 5] = 3.0
    M[0, 2] = M[2, 0] = 0.0                              # a zero inside a block keeps it whole
    M[1, 0] = 7.0                                        # entries column by column
    starts, entries = dopri._diagonal_blocks(M)
    assert starts.tolist() == [0, 3, 5, 6]
    assert [e.size for e in entries] == [9, 4, 1]
    assert entries[0].tolist() == [1.0, 7.0, 0.0, 1.0, 1.0, 1.0, 0.0, 1.0, 1.0]


def _both(design, theta, tableau="RK45", monkeypatch=None, **kw):
    plant = IntegratorChain(design.problem.n, design.problem.N)
    x0 = np.repeat(np.arange(design.problem.N + 1.0)[:, None], design.problem.n, axis=1)
    x0 = X0 if design.problem.N == 4 and "x0" not in kw else kw.pop("x0", x0)
    args = dict(x0=x0, theta=theta, t_end=design.problem.T, enforce_bounds=False, lyapunov=False,
                n_points=101, **kw)
    if monkeypatch is not None:
        monkeypatch.setattr(dopri, "TABLEAU", tableau)
    return simulate(design, plant, method="LSODA", **args), simulate(design, plant,
                                                                     method="dopri", **args)


@pytest.mark.parametrize("kind", ["state", "output_feedback", "practical"])
@pytest.mark.parametrize("tableau", ["RK45", "DOP853"])
def test_states_at_common_times_match_lsoda_under_constant_theta(designs, kind, tableau,
                                                                 monkeypatch):
    """Both integrators at tight tolerances: the same samples, stop and consensus; states within
    1e-6 of the largest."""
    ref, run = _both(designs[kind], ConstantSensitivity([1.05, 0.97, 1.02, 0.95]), tableau,
                     monkeypatch, **TIGHT)
    assert run.info["method"].startswith("dopri (explicit Runge-Kutta")
    assert run.info["n_steps"] > 0
    assert (run.stop_reason, run.consensus) == (ref.stop_reason, ref.consensus)
    assert np.array_equal(run.t, ref.t)
    assert np.abs(run.x - ref.x).max() <= 1e-6 * np.abs(ref.x).max()
    if kind != "state":
        assert np.abs(run.xhat - ref.xhat).max() <= 1e-6 * np.abs(ref.xhat).max()


@pytest.mark.parametrize("theta", [AdversarialSensitivity(delta_theta=0.3),
                                   AdversarialSensitivity(delta_theta=0.3, smoothing=0.1),
                                   SampledAdversarialSensitivity(delta_theta=0.3, hold=0.05),
                                   PiecewiseConstantSensitivity(0.05, period=0.2)],
                         ids=["adversary", "smoothed", "sampled", "piecewise"])
def test_states_at_common_times_match_lsoda_under_adversaries(designs, theta):
    """The continuous adversary chatters (its theta is discontinuous in the state): the two
    trajectories agree to the tolerance of the switching, states within 1e-4 of the largest."""
    ref, run = _both(designs["output_feedback"], theta, **TIGHT)
    assert (run.stop_reason, run.consensus) == (ref.stop_reason, ref.consensus)
    assert np.array_equal(run.t, ref.t)
    assert np.abs(run.x - ref.x).max() <= 1e-4 * np.abs(ref.x).max()


def test_a_ring_of_four_under_the_adversary_matches_lsoda(ring4):
    ref, run = _both(ring4, AdversarialSensitivity(delta_theta=0.5), **TIGHT)
    assert (run.stop_reason, run.consensus) == (ref.stop_reason, ref.consensus)
    assert np.array_equal(run.t, ref.t)
    assert np.abs(run.x - ref.x).max() <= 1e-4 * np.abs(ref.x).max()
    e = run.metrics["tracking_error_final"] / run.metrics["tracking_error_initial"]
    e_ref = ref.metrics["tracking_error_final"] / ref.metrics["tracking_error_initial"]
    assert e < 1e-3 and e_ref < 1e-3


def _plan_and_control(design, theta, **control):
    loop = _loop(design, "output_feedback", theta, np.r_[0.0, np.full(4, 0.3)])
    c = dict(rtol=1e-6, atol=1e-9, max_step=np.inf)
    c.update(control)
    return choose_integrator(loop, "dopri"), StepControl(**c)


def test_a_diverging_segment_stops_with_what_was_computed(designs):
    """A state beyond DIVERGENCE_LIMIT: status "diverged", the samples before it, and the last
    valid state at the end (finite, within the limit)."""
    plan, control = _plan_and_control(designs["output_feedback"], ConstantSensitivity(1.0))
    y0 = np.full(plan.loop.size, 1e98)
    y0[:5] = -1e98                                       # the leader far from the followers
    samples = np.linspace(1e-3, 5.0, 50)
    seg, note = dopri.dopri_segment(plan, 0.0, 5.0, y0, samples, control, 10**6)
    assert seg is not None and seg.status == "diverged" and note == ""
    assert seg.s.size == seg.y.shape[0] < samples.size + 1
    assert np.all(np.isfinite(seg.y)) and np.abs(seg.y).max() <= DIVERGENCE_LIMIT
    assert seg.s_last <= 5.0 and np.all(np.diff(seg.s) > 0)


def test_a_failing_segment_goes_to_the_fallback(designs):
    """Too many steps, or a state that is not finite at the start: None and why; simulate then
    repeats the segment step by step with scipy's LSODA (its global max_steps)."""
    plan, control = _plan_and_control(designs["output_feedback"], ConstantSensitivity(1.0))
    y0 = np.random.default_rng(1).standard_normal(plan.loop.size)
    samples = np.array([0.5, 5.0])
    seg, note = dopri.dopri_segment(plan, 0.0, 5.0, y0, samples, control, 3)
    assert seg is None and "max_steps = 3" in note
    seg, note = integrate_segment(plan, 0.0, 5.0, y0, samples, control, 3)
    assert seg.status == "max_steps" and "max_steps = 3" in note
    y0[3] = np.nan
    seg, note = dopri.dopri_segment(plan, 0.0, 5.0, y0, samples, control, 10**6)
    assert seg is None and "not finite" in note
    res = simulate(designs["output_feedback"], IntegratorChain(2, 4), x0=X0, t_end=2.0,
                   method="dopri", max_steps=20, lyapunov=False)
    assert res.stop_reason == "max_steps"


def test_max_step_bounds_the_steps(designs):
    plan, control = _plan_and_control(designs["output_feedback"], ConstantSensitivity(1.0),
                                      max_step=0.01)
    seg, _ = dopri.dopri_segment(plan, 0.0, 1.0, np.ones(plan.loop.size), np.array([1.0]),
                                 control, 10**6)
    assert seg.status == "finished" and seg.steps >= 100


@pytest.mark.slow
def test_per_state_atol_is_honoured(designs):
    """atol per state of an agent (the plan's state_atol): equal values give the scalar's run
    exactly; a loose atol on the velocities changes the steps taken."""
    d = designs["output_feedback"]
    kw = dict(x0=X0, theta=ConstantSensitivity(1.0), t_end=2.0, lyapunov=False, method="dopri",
              rtol=1e-3)
    scalar = simulate(d, IntegratorChain(2, 4), atol=1e-9, **kw)
    equal = simulate(d, IntegratorChain(2, 4), atol=np.array([1e-9, 1e-9]), **kw)
    loose = simulate(d, IntegratorChain(2, 4), atol=np.array([1e-9, 1e3]), **kw)
    assert np.array_equal(scalar.x, equal.x) and scalar.info["n_steps"] == equal.info["n_steps"]
    assert loose.info["n_steps"] != scalar.info["n_steps"]
    assert loose.stop_reason == scalar.stop_reason == "prescribed_time"


def test_loops_it_does_not_cover_are_refused(designs, monkeypatch):
    d = designs["output_feedback"]
    kw = dict(x0=X0, t_end=2.0, method="dopri", lyapunov=False)
    with pytest.raises(ModelError, match="varies in time"):
        simulate(d, IntegratorChain(2, 4), theta=SinusoidalSensitivity([0.0, 0.05, -0.05, 0.05,
                                                                        -0.05]), **kw)
    with pytest.raises(ModelError, match="compiled right-hand side only"):
        simulate(d, IntegratorChain(2, 4, F=lambda t, X: 0.1 * np.sin(X)), **kw)
    monkeypatch.setattr(compiled, "ENABLED", False)
    with pytest.raises(ModelError, match="needs numba"):
        simulate(d, IntegratorChain(2, 4), **kw)


def test_bad_method_of_an_empirical_limit(designs):
    with pytest.raises(ModelError, match="method must be one of"):
        empirical_delta_theta_limit(designs["output_feedback"], method="dop")


@pytest.mark.slow
def test_an_empirical_limit_has_the_same_verdicts_as_lsoda(designs):
    """A short bisection (4 runs) of the paper's Theorem 3 design: the same verdict at every
    step, hence the same bracket."""
    d = designs["output_feedback"]
    ref = empirical_delta_theta_limit(d, max_runs=4, method="LSODA")
    run = empirical_delta_theta_limit(d, max_runs=4, method="dopri")
    assert {r["method"] for r in ref.log} == {"LSODA (dense Jacobian)"}
    assert [r["converged"] for r in run.log] == [r["converged"] for r in ref.log]
    assert (run.lower, run.upper) == (ref.lower, ref.upper)


def test_two_workers_give_the_same_empirical_limit(designs):
    """workers=2 (the next run started in a second thread, without the GIL): the same runs, to
    the last bit of every error ratio, and the same bracket."""
    d = designs["output_feedback"]
    one = empirical_delta_theta_limit(d, max_runs=5)
    two = empirical_delta_theta_limit(d, max_runs=5, workers=2)
    assert two.log == one.log and (two.lower, two.upper) == (one.lower, one.upper)
    assert len(one.log) == 5 and one.log[0]["method"].startswith("dopri")


def test_the_runs_method_is_probed_before_the_first_run(designs, monkeypatch):
    """dopri where it covers the loop (then two workers go side by side), simulate's "auto"
    where it does not (a plant with F, numba disabled), any other method as it is."""
    from lmi_ptc.studies.empirical import _runs_method
    d, x0 = designs["output_feedback"], X0
    chain, with_f = IntegratorChain(2, 4), IntegratorChain(2, 4, F=lambda t, X: 0 * X)
    assert _runs_method(d, chain, x0, "auto") == "dopri"
    assert _runs_method(d, with_f, x0, "auto") == "auto"
    assert _runs_method(d, with_f, x0, "LSODA") == "LSODA"
    monkeypatch.setattr(compiled, "ENABLED", False)
    assert _runs_method(d, chain, x0, "auto") == "auto"


def test_an_empirical_limit_runs_dopri_by_default_where_it_covers_the_loop(designs, monkeypatch):
    d = designs["output_feedback"]
    default = empirical_delta_theta_limit(d, upper_start=0.5, max_runs=1)
    assert default.log[0]["method"].startswith("dopri")
    with_f = empirical_delta_theta_limit(d, plant=IntegratorChain(2, 4, F=lambda t, X: 0 * X),
                                         upper_start=0.5, max_runs=1)
    assert with_f.log[0]["method"].startswith("LSODA")     # a plant with F: simulate's "auto"
    monkeypatch.setattr(compiled, "ENABLED", False)
    without = empirical_delta_theta_limit(d, upper_start=0.5, max_runs=1)
    assert without.log[0]["method"].startswith("LSODA")
    assert without.log[0]["converged"] == default.log[0]["converged"]
