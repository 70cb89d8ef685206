"""simulate(method="expm"): the linear loop propagated exactly under piecewise-constant theta,
checked against the integrators (LSODA at tight tolerances), never against itself.

Every design is the paper example's (n N = 8) or a ring of 12; every run is short.
"""

import numpy as np
import pytest

from lmi_ptc import (ConsensusProblem, Network, design_output_feedback, design_practical,
                     design_state_feedback)
from lmi_ptc.examples import paper_initial_state, paper_problem
from lmi_ptc.exceptions import ModelError
from lmi_ptc.simulation import (AdversarialSensitivity, ConstantSensitivity, IntegratorChain,
                                PiecewiseConstantSensitivity, SimulationWarning,
                                SinusoidalSensitivity, simulate)
import lmi_ptc.simulation.exact as exact
import lmi_ptc.tolerances

X0 = np.asarray(paper_initial_state(), dtype=float)
#: Common samples: the initial layer (log-spaced), two just after Theorem 4's t_f = 0.05, and
#: the approach to T = 2.
T_EVAL = np.concatenate([np.geomspace(1e-5, 0.05, 30), [0.06, 0.08], np.linspace(0.1, 1.99, 25)])
#: The integrators' reference.
REFERENCE = dict(method="LSODA", rtol=1e-10, atol=1e-13)
#: Theorem 2's runs keep theta (restarts at its jumps); it does not enter (u_k_1).
pytestmark = pytest.mark.filterwarnings("ignore:theta does not enter:UserWarning")


@pytest.fixture(scope="module")
def linear_problem():
    return paper_problem().replace(rho=0.0)


@pytest.fixture(scope="module")
def designs(linear_problem):
    return {"Theorem 2": design_state_feedback(linear_problem, kappa_0=1.0),
            "Theorem 3": design_output_feedback(linear_problem, c1=0.9, kappa_a=0.001),
            # t_f early, so that samples after it (the saturated gain) are resolved
            "Theorem 4": design_practical(linear_problem, c1=0.9, kappa_a=0.001, t_f=0.05,
                                          delta=1.95, x0=X0, strict=False)}


def _run(design, theta, x0=X0, **kwargs):
    plant = IntegratorChain(design.problem.n, design.problem.N)
    return simulate(design, plant, x0=x0, theta=theta, t_end=5.0, t_eval=T_EVAL, **kwargs)


def _resolved_until(reference, factor=1e4):
    """The last sample at which the reference's largest state is ``factor`` times its atol:
    beyond it LSODA's V is integration noise (the piecewise-constant Theorem 3 run: V ~ 1e-13
    at t = 1.99, where the exact propagation gives 1e-204, fails the decrease check there)."""
    states = np.abs(_states(reference)).max(axis=(1, 2))
    return float(reference.t[np.flatnonzero(states > factor * REFERENCE["atol"])[-1]])


def _states(run):
    return run.x if run.xhat is None else np.concatenate([run.x, run.xhat], axis=2)


def _relative_error(run, reference):
    """The largest state error over the samples relative to the reference's largest state, and
    the largest at one sample relative to the reference's largest state there, over the samples
    where its atol is below 1e-7 of the state."""
    err = np.abs(_states(run) - _states(reference)).max(axis=(1, 2))
    scale = np.abs(_states(reference)).max(axis=(1, 2))
    until = reference.t <= _resolved_until(reference, 1e7)
    return float(err.max() / scale.max()), float((err[until] / scale[until]).max())


def _agrees(run, reference, overall=1e-8, per_sample=1e-6):
    worst, worst_sample = _relative_error(run, reference)
    return worst < overall and worst_sample < per_sample


THETAS = {"constant, per follower": ConstantSensitivity([1.05, 0.97, 1.02, 0.95]),
          "piecewise constant": PiecewiseConstantSensitivity(0.05, period=0.3, seed=3)}


@pytest.mark.parametrize("theorem", ["Theorem 2", "Theorem 3", "Theorem 4"])
@pytest.mark.parametrize("theta", list(THETAS))
def test_exact_propagation_matches_lsoda(designs, theorem, theta):
    """States at common times within 1e-8 of the largest state (LSODA at rtol 1e-10), and the
    same verdicts: stop, consensus, the Lyapunov check where LSODA resolves the state; on the
    whole run the decrease of the certified designs holds."""
    design = designs[theorem]
    ref = _run(design, THETAS[theta], **REFERENCE)
    run = _run(design, THETAS[theta], method="expm")
    assert run.info["method"].startswith("expm (exact")
    assert np.array_equal(run.t, ref.t)
    # a step per sample interval, no right-hand side, no LU decomposition
    assert (run.info["n_steps"], run.info["nfev"], run.info["nlu"]) == (run.t.size - 1, 0, 0)
    assert _agrees(run, ref)
    assert (run.stop_reason, run.consensus) == (ref.stop_reason, ref.consensus)
    t_max = _resolved_until(ref)
    assert t_max > 0.5
    assert run.check_lyapunov_decrease(t_max=t_max).ok == \
        ref.check_lyapunov_decrease(t_max=t_max).ok
    assert design.certified and run.check_lyapunov_decrease().ok


@pytest.mark.parametrize("theorem", ["Theorem 2", "Theorem 3", "Theorem 4"])
def test_eigenbasis_split_matches_dense_and_lsoda(designs, theorem, monkeypatch):
    """With the dense limit lowered, the example takes the Laplacian-eigenbasis split: it agrees
    with the dense exponential of the whole loop and with LSODA (one theta for every follower,
    the leader at rest at the origin, its observer not)."""
    design = designs[theorem]
    theta = ConstantSensitivity(1.04)
    dense = _run(design, theta, method="expm")
    ref = _run(design, theta, **REFERENCE)
    monkeypatch.setattr(exact, "EXACT_DENSE_MAX", 4)
    split = _run(design, theta, method="expm")
    assert "dense" in dense.info["method"] and "eigenbasis" in split.info["method"]
    assert _agrees(split, dense, 1e-11, 1e-9)
    assert _agrees(split, ref)


@pytest.mark.parametrize("theorem", ["Theorem 3", "Theorem 4"])
def test_the_leader_observer_error_reaches_the_followers(designs, theorem, monkeypatch):
    """A leader at the origin with its observer elsewhere: the split propagates the leader's
    observer by itself, across the change of gain at t_f too, and adds it back (compared with
    LSODA)."""
    design = designs[theorem]
    xhat0 = np.zeros_like(X0)
    xhat0[0] = [0.3, -0.2]
    plant = IntegratorChain(2, 4)
    ref = simulate(design, plant, x0=X0, xhat0=xhat0, theta=0.98, t_end=5.0, t_eval=T_EVAL,
                   **REFERENCE)
    monkeypatch.setattr(exact, "EXACT_DENSE_MAX", 4)
    run = simulate(design, plant, x0=X0, xhat0=xhat0, theta=0.98, t_end=5.0, t_eval=T_EVAL,
                   method="expm")
    assert _agrees(run, ref)


def test_eigenbasis_split_on_a_ring_with_pinning(monkeypatch):
    """A weighted ring of 12 (repeated eigenvalues of Lbar) with two pinned followers, split
    against LSODA."""
    net = Network.ring(12, pinned=(0, 6), weight=2.5, pin_weight=0.7)   # no factor of 1
    pb = ConsensusProblem(2, net, [8.0, 9.0], [2.0, 2.0], 1e-3, [1.8, 0.19], 2.0).replace(rho=0.0)
    design = design_output_feedback(pb, c1=0.9, kappa_a=0.001, strict=False)
    x0 = np.zeros((13, 2))
    x0[1:] = np.random.default_rng(1).uniform(-1, 1, size=(12, 2))
    plant = IntegratorChain(2, 12)
    kwargs = dict(x0=x0, theta=1.0 + 0.5 * pb.delta_theta[0], t_end=5.0, t_eval=T_EVAL)
    ref = simulate(design, plant, **kwargs, **REFERENCE)
    dense = simulate(design, plant, **kwargs, method="expm")
    monkeypatch.setattr(exact, "EXACT_DENSE_MAX", 4)    # 52 states: split, not dense
    run = simulate(design, plant, **kwargs, method="expm")
    assert "eigenbasis" in run.info["method"] and "dense" in dense.info["method"]
    assert _agrees(run, dense, 1e-11, 1e-9)
    assert _agrees(run, ref, 1e-8, 1e-5)   # LSODA's own error at its small states: 3e-6


def test_split_residual_is_checked(designs, monkeypatch):
    """The split is refused when the generator is not kron(I, A_theta) + kron(Lbar, C) (here: the
    check sees a generator perturbed on one follower by 1e-9 of its largest entry)."""
    design = designs["Theorem 3"]
    monkeypatch.setattr(exact, "EXACT_DENSE_MAX", 4)
    from lmi_ptc.simulation.closed_loop import ClosedLoop
    real = ClosedLoop.generator

    def perturbed(self, theta, growing):
        Z = real(self, theta, growing).tolil()
        Z[self.n * 2, self.n * 2] += 1e-9 * abs(Z).max()     # follower 2's first state
        return Z.tocsc()

    monkeypatch.setattr(ClosedLoop, "generator", perturbed)
    with pytest.raises(ModelError, match="does not split"):
        _run(design, ConstantSensitivity(1.02), method="expm")


@pytest.mark.parametrize("theta, why", [
    (AdversarialSensitivity(), "adversarial"),
    (SinusoidalSensitivity([0.0, 0.02, -0.02, 0.02, -0.02]), "not piecewise constant"),
    (lambda t: np.ones(5), "not piecewise constant"),
])
def test_refused_where_theta_is_not_piecewise_constant(designs, theta, why):
    with pytest.raises(ModelError, match=why):
        _run(designs["Theorem 3"], theta, method="expm")


def test_refused_with_a_nonlinear_plant(designs):
    plant = IntegratorChain(2, 4, F=lambda t, X: 0.1 * np.sin(X))
    with pytest.raises(ModelError, match="nonlinearity F"):
        simulate(designs["Theorem 3"], plant, x0=X0, t_end=1.0, method="expm")


def test_differing_thetas_go_sparse_and_the_split_refuses_a_moving_leader(designs, monkeypatch):
    """Above the dense limit a theta per follower takes the sparse form (against LSODA); the
    split refuses a leader away from the origin."""
    ref = _run(designs["Theorem 3"], THETAS["constant, per follower"], **REFERENCE)
    monkeypatch.setattr(exact, "EXACT_DENSE_MAX", 4)
    run = _run(designs["Theorem 3"], THETAS["constant, per follower"], method="expm")
    assert "sparse" in run.info["method"]
    assert _agrees(run, ref)
    x0 = X0.copy()
    x0[0] = [0.5, 0.0]
    with pytest.raises(ModelError, match="leader's state x_0 at the origin"):
        _run(designs["Theorem 3"], 1.02, x0=x0, method="expm")


def test_dense_propagation_takes_a_moving_leader(designs):
    """The dense exponential has no structure to keep: a leader away from the origin (with
    theta != 1, its bias) agrees with LSODA."""
    x0 = X0.copy()
    x0[0] = [0.5, -0.1]
    design, plant = designs["Theorem 3"], IntegratorChain(2, 4)
    kwargs = dict(x0=x0, theta=1.02, t_end=1.5, t_eval=T_EVAL[T_EVAL <= 1.5])  # forcing ~ r^n
    with pytest.warns(SimulationWarning, match="bias"):
        ref = simulate(design, plant, **kwargs, **REFERENCE)
    with pytest.warns(SimulationWarning, match="bias"):
        run = simulate(design, plant, **kwargs, method="expm")
    assert _agrees(run, ref)


def test_a_sample_whose_v_underflows_is_not_a_violation():
    """The exact propagation takes a ring of 8 (theta = 0.9) to states of 1e-171 just before T,
    where V underflows to 0 and dV/dtau is a subnormal: the decrease check failed there (0.286
    at t = 1.998) before such samples were left out (LYAPUNOV_SCALE_FLOOR)."""
    from lmi_ptc.tolerances import LYAPUNOV_SCALE_FLOOR
    pb = ConsensusProblem(2, Network.ring(8, pinned=(0,)), [8.0, 9.0], [2.0, 2.0], 0.1,
                          [1.8, 0.19], 2.0)
    design = design_output_feedback(pb, c1=0.9, kappa_a=0.001, strict=False)
    x0 = np.zeros((9, 2))
    x0[1:] = np.random.default_rng(8).uniform(-1.0, 1.0, size=(8, 2))
    run = simulate(design, IntegratorChain(2, 8), x0=x0, theta=0.9, t_end=2.0, method="expm")
    scale = run.dV_scale + np.abs(run.V_bound_rate * run.V)
    assert np.any((scale > 0) & (scale < LYAPUNOV_SCALE_FLOOR))     # subnormal samples exist
    check = run.check_lyapunov_decrease()
    assert check.ok and check.n_checked == int(np.sum(scale > LYAPUNOV_SCALE_FLOOR))


def test_eigenbasis_split_of_a_single_follower(monkeypatch):
    """One follower: Lbar = (p) has no edge, the coupling block is not needed (a connected
    follower graph of two or more has an edge)."""
    pb = ConsensusProblem(2, Network(np.zeros((1, 1)), [1.5]), [8.0, 9.0], [2.0, 2.0], 0.05,
                          [0.0, 0.0], 2.0)
    design = design_output_feedback(pb, c1=0.9, kappa_a=0.001, strict=False)
    x0 = np.array([[0.0, 0.0], [1.0, -0.5]])
    plant = IntegratorChain(2, 1)
    kwargs = dict(x0=x0, theta=1.03, t_end=5.0, t_eval=T_EVAL)
    ref = simulate(design, plant, **kwargs, **REFERENCE)
    monkeypatch.setattr(exact, "EXACT_DENSE_MAX", 2)
    run = simulate(design, plant, **kwargs, method="expm")
    assert "eigenbasis" in run.info["method"] and _agrees(run, ref)


@pytest.mark.slow
def test_divergence_stops_at_the_last_finite_sample():
    """An uncertified loop (theta = 10, far outside any box) diverges: the exact propagation stops
    at its last sample within DIVERGENCE_LIMIT, LSODA within the next sample interval or so, and
    the states agree until then."""
    pb = paper_problem(delta_theta=0.6).replace(rho=0.0)
    design = design_output_feedback(pb, c1=0.9, kappa_a=0.001, strict=False)
    plant = IntegratorChain(2, 4)
    kwargs = dict(x0=X0, theta=10.0, t_end=2.0, n_points=201, enforce_bounds=False)
    with pytest.warns(SimulationWarning):
        ref = simulate(design, plant, **kwargs, **REFERENCE)     # about 10 s
    with pytest.warns(SimulationWarning):
        run = simulate(design, plant, **kwargs, method="expm")
    assert run.stop_reason == ref.stop_reason == "diverged" and not run.success
    samples = ref.t[:-1]                      # LSODA's last point is where it stopped
    spacing = run.t[-1] - run.t[-2]
    assert run.t_stop <= ref.t_stop <= run.t_stop + 2 * spacing
    mine, theirs = run.x[np.isin(run.t, samples)], ref.x[:-1][np.isin(samples, run.t)]
    scale = np.abs(theirs).max(axis=(1, 2))
    early = scale < 1e20    # beyond, LSODA's relative error grows with the state (1e-4 at 1e60)
    assert early.sum() > 100
    err = np.abs(mine - theirs).max(axis=(1, 2))
    # LSODA's own error on this diverging loop: 7e-8 of the state with the numpy right-hand
    # side, 2e-6 with the compiled one (the same function to 4e-16; the steps differ)
    assert np.all(err[early] <= 1e-5 * scale[early])
    assert np.abs(run.x[-1]).max() <= lmi_ptc.tolerances.DIVERGENCE_LIMIT
    # one "step" per sample interval propagated, no LU decomposition
    assert run.info["n_steps"] == run.t.size - 1 and run.info["nlu"] == 0


@pytest.mark.parametrize("cond_max", [0.0, 30.0])
def test_blocks_with_ill_conditioned_eigenvectors_take_a_matrix_exponential(cond_max, designs,
                                                                             monkeypatch):
    """Every block (cond_max 0) or some (30: the example's blocks have condition numbers 19 to 41)
    sides) propagated by scipy's expm instead of their eigenvectors: the same states."""
    design = designs["Theorem 4"]
    monkeypatch.setattr(exact, "EXACT_DENSE_MAX", 4)
    split = _run(design, 1.04, method="expm")
    monkeypatch.setattr(exact, "EXACT_EIGVEC_COND_MAX", cond_max)
    seen = []
    real_init = exact._BlockPropagator.__init__

    def counting(self, blocks, leader):
        real_init(self, blocks, leader)
        seen.append(int(self.good.sum()))

    monkeypatch.setattr(exact._BlockPropagator, "__init__", counting)
    fallback = _run(design, 1.04, method="expm")
    assert _agrees(fallback, split, 1e-11, 1e-9)
    assert all(0 <= s < 4 for s in seen) and (cond_max > 0) == any(s > 0 for s in seen)


@pytest.mark.slow
def test_a_ring_of_200_takes_the_split_without_help():
    """800 states: the eigenbasis split by itself (no lowered limit), its generator's residual
    relative to |Z| ~ 1.6e8 (absolute 1.5e-8, so an absolute test would refuse it), against
    LSODA at rtol 1e-10 (at its default tolerances LSODA's own error is 5e-4 at small states)."""
    from lmi_ptc import design_practical
    pb = ConsensusProblem(2, Network.ring(200, pinned=(0,)), [8.0, 9.0], [2.0, 2.0], 1e-3,
                          [1.8, 0.19], 2.0)
    design = design_practical(pb, c1=0.9, kappa_a=0.001, t_f=1.98, delta=0.02, strict=False)
    x0 = np.zeros((201, 2))
    x0[1:] = np.random.default_rng(0).uniform(-1.0, 1.0, size=(200, 2))
    kwargs = dict(x0=x0, theta=1.0005, t_end=5.0, lyapunov=False,
                  t_eval=np.concatenate([np.geomspace(1e-7, 0.01, 15), np.linspace(0.1, 5, 8)]))
    run = simulate(design, IntegratorChain(2, 200), **kwargs, method="expm")
    ref = simulate(design, IntegratorChain(2, 200), **kwargs, **REFERENCE)
    assert "eigenbasis" in run.info["method"] and run.info["nfev"] == 0
    assert _agrees(run, ref, 1e-10, 1e-5)     # measured 8.9e-12 and 3.1e-7


def test_eigenbasis_split_when_the_first_followers_are_not_neighbours(monkeypatch):
    """A path relabelled so that followers 1 and 2 are not adjacent: the coupling block is read
    from an edge, not from a zero entry of Lbar."""
    net = Network.path(5, pinned=(0,)).permuted([0, 2, 4, 1, 3])
    assert net.lbar[0, 1] == 0
    pb = ConsensusProblem(2, net, [8.0, 9.0], [2.0, 2.0], 0.05, [0.0, 0.0], 2.0)
    design = design_output_feedback(pb, c1=0.9, kappa_a=0.001, strict=False)
    x0 = np.zeros((6, 2))
    x0[1:] = np.random.default_rng(2).uniform(-1.0, 1.0, size=(5, 2))
    kwargs = dict(x0=x0, theta=0.97, t_end=5.0, t_eval=T_EVAL)
    plant = IntegratorChain(2, 5)
    dense = simulate(design, plant, **kwargs, method="expm")
    monkeypatch.setattr(exact, "EXACT_DENSE_MAX", 4)
    split = simulate(design, plant, **kwargs, method="expm")
    assert "eigenbasis" in split.info["method"] and _agrees(split, dense, 1e-11, 1e-9)
