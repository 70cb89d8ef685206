"""The right-hand side compiled by numba (lmi_ptc.simulation.compiled) against the numpy path:
equal to rounding at random states, and the same runs (skipped without numba)."""

import numpy as np
import pytest

from lmi_ptc import design_output_feedback, design_practical, design_state_feedback
from lmi_ptc.examples import paper_initial_state, paper_problem
from lmi_ptc.simulation import (AdversarialSensitivity, ConstantSensitivity, IntegratorChain,
                                SampledAdversarialSensitivity, SinusoidalSensitivity, simulate)
from lmi_ptc.simulation import compiled
from lmi_ptc.simulation.closed_loop import ClosedLoop, GainSchedule

pytest.importorskip("numba")
pytestmark = pytest.mark.filterwarnings("ignore:theta does not enter:UserWarning")
X0 = np.asarray(paper_initial_state(), dtype=float)


@pytest.fixture(scope="module")
def designs():
    pb = paper_problem().replace(rho=0.0)
    return {"state": design_state_feedback(pb, kappa_0=1.0),
            "output_feedback": design_output_feedback(pb, c1=0.9, kappa_a=0.001),
            "practical": design_practical(pb, c1=0.9, kappa_a=0.001, t_f=0.05, delta=1.95,
                                          x0=X0, strict=False)}


def _loop(design, kind, model, dev=None):
    gain = GainSchedule(design.b, design.problem.T, getattr(design, "t_f", None),
                        getattr(design, "delta", None))
    return ClosedLoop(design, IntegratorChain(2, 4), model, kind, gain, dev)


MODELS = {"constant": ConstantSensitivity([1.05, 0.97, 1.02, 0.95]),
          "sinusoid": SinusoidalSensitivity([0.0, 0.05, -0.05, 0.05, -0.05]),
          "adversary": AdversarialSensitivity(delta_theta=0.3),
          "smoothed adversary": AdversarialSensitivity(delta_theta=0.3, smoothing=0.1)}


@pytest.mark.parametrize("kind", ["state", "output_feedback", "practical"])
@pytest.mark.parametrize("model", list(MODELS))
def test_compiled_rhs_and_jacobian_equal_the_numpy_path(designs, kind, model):
    """At random states and times (both sides of t_f for Theorem 4): dz/ds and the Jacobian's
    values within 1e-13 of the largest entry."""
    dev = np.r_[0.0, np.full(4, 0.3)]
    loop = _loop(designs[kind], kind, MODELS[model], dev)
    assert loop._compiled is not None
    rng = np.random.default_rng(3)
    for s in (0.02, 0.3, 1.5, 4.0):
        z = rng.standard_normal(loop.size) * 10.0 ** rng.integers(-3, 3, loop.size)
        fast, fast_jac = loop.rhs(s, z), loop.jac_data(s, z)
        compiled_path, loop._compiled = loop._compiled, None
        slow, slow_jac = loop.rhs(s, z), loop.jac_data(s, z)
        loop._compiled = compiled_path
        assert np.abs(fast - slow).max() <= 1e-13 * np.abs(slow).max()
        assert np.abs(fast_jac - slow_jac).max() <= 1e-13 * np.abs(slow_jac).max()


def test_the_compiled_path_is_not_taken_where_it_does_not_apply(designs, monkeypatch):
    d = designs["output_feedback"]
    plant = IntegratorChain(2, 4, F=lambda t, X: 0.1 * np.sin(X))
    gain = GainSchedule(d.b, 2.0)
    assert ClosedLoop(d, plant, ConstantSensitivity(1.0), "output_feedback", gain,
                      None)._compiled is None
    monkeypatch.setattr(compiled, "ENABLED", False)
    assert _loop(d, "output_feedback", ConstantSensitivity(1.0))._compiled is None


@pytest.mark.parametrize("theta", [AdversarialSensitivity(delta_theta=0.5),
                                   SampledAdversarialSensitivity(delta_theta=0.5, hold=0.05)])
def test_an_adversarial_run_is_the_same_on_both_paths(designs, theta, monkeypatch):
    """The continuous adversary (discontinuous in the state) and the sampled one, LSODA on both
    paths: the same stop and consensus, the same samples, states within 1e-6 of the largest."""
    d = designs["output_feedback"]
    plant = IntegratorChain(2, 4)
    kw = dict(x0=X0, theta=theta, t_end=d.problem.T, enforce_bounds=False, n_points=101)
    with pytest.warns(UserWarning):
        fast = simulate(d, plant, **kw)
    monkeypatch.setattr(compiled, "ENABLED", False)
    with pytest.warns(UserWarning):
        slow = simulate(d, plant, **kw)
    assert (fast.stop_reason, fast.consensus) == (slow.stop_reason, slow.consensus)
    assert np.array_equal(fast.t, slow.t)
    assert np.abs(fast.x - slow.x).max() <= 1e-6 * np.abs(slow.x).max()


def test_a_kernel_that_does_not_compile_falls_back_to_numpy(designs, monkeypatch):
    """numba present but failing: a SimulationWarning, the numpy path, and no further tries."""
    from lmi_ptc.exceptions import SimulationWarning

    def broken(*args):
        raise TypeError("no implementation")
    monkeypatch.setattr(compiled, "compiled_kernel", lambda name: broken)
    monkeypatch.setattr(compiled, "ENABLED", True)
    with pytest.warns(SimulationWarning, match="numpy path runs instead"):
        loop = _loop(designs["output_feedback"], "output_feedback", ConstantSensitivity(1.0))
    assert loop._compiled is None and compiled.ENABLED is False
