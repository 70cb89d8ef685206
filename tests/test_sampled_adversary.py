"""The sampled adversary (SampledAdversarialSensitivity) and the sparse exact propagation.

The adversary's theta is chosen at hold times uniform in tau and kept between them, so the
integrators (restarted at every hold, theta frozen) and ``method="expm"`` (dense, or the sparse
Taylor action above EXACT_DENSE_MAX states) run the same loop: they are checked against each
other, and the sparse action against scipy's dense exponential, never against themselves.
"""

import numpy as np
import pytest
import scipy.linalg as la
import scipy.sparse as sp

from lmi_ptc import ConsensusProblem, Network, design_output_feedback, design_practical
from lmi_ptc.examples import paper_initial_state, paper_problem
from lmi_ptc.exceptions import SensitivityError
from lmi_ptc.simulation import (ConstantSensitivity, IntegratorChain,
                                SampledAdversarialSensitivity, simulate)
from lmi_ptc.simulation.closed_loop import GainSchedule
import lmi_ptc.simulation.exact as exact

X0 = np.asarray(paper_initial_state(), dtype=float)
REFERENCE = dict(method="LSODA", rtol=1e-10, atol=1e-13)


@pytest.fixture(scope="module")
def designs():
    pb = paper_problem().replace(rho=0.0)
    return {"Theorem 3": design_output_feedback(pb, c1=0.9, kappa_a=0.001),
            "Theorem 4": design_practical(pb, c1=0.9, kappa_a=0.001, t_f=0.05, delta=1.95,
                                          x0=X0, strict=False)}


def _run(design, theta, t_end=1.0, **kwargs):
    plant = IntegratorChain(design.problem.n, design.problem.N)
    return simulate(design, plant, x0=X0, theta=theta, t_end=t_end, n_points=101, **kwargs)


def _hold_times(design, hold, t_end):
    gain = GainSchedule(design.b, design.problem.T, getattr(design, "t_f", None),
                        getattr(design, "delta", None))
    tau_stop = float(gain.tau_of(t_end))
    return gain.t_of_tau(hold * np.arange(1, int(tau_stop / hold) + 1))


@pytest.mark.parametrize("theorem", ["Theorem 3", "Theorem 4"])
def test_gain_schedule_inverts_its_tau(designs, theorem):
    d = designs[theorem]
    gain = GainSchedule(d.b, d.problem.T, getattr(d, "t_f", None), getattr(d, "delta", None))
    t = np.array([0.0, 1e-6, 0.03, 0.05, 0.07, 1.0, 1.9])
    assert np.allclose(gain.t_of_tau(gain.tau_of(t)), t, rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize("theorem", ["Theorem 3", "Theorem 4"])
def test_theta_is_held_between_hold_times_at_the_box_corners(designs, theorem):
    """theta_k in {1 - d, 1 + d} for every follower (the leader 1), constant between two hold
    times."""
    d = designs[theorem]
    hold = 0.2
    run = _run(d, SampledAdversarialSensitivity(hold=hold), method="expm")
    dev = d.problem.delta_theta
    th = run.theta[:, 1:]
    assert np.all(run.theta[:, 0] == 1.0)
    assert np.all(np.isclose(np.abs(th - 1.0), dev[None], rtol=1e-12) | (th == 1.0))
    holds = np.concatenate([[0.0], _hold_times(d, hold, run.t[-1])])
    piece = np.searchsorted(holds, run.t, side="right") - 1
    for j in np.unique(piece):
        assert np.all(th[piece == j] == th[piece == j][0])


@pytest.mark.parametrize("theorem", ["Theorem 3", "Theorem 4"])
def test_expm_matches_lsoda_restarted_at_every_hold(designs, theorem):
    """The same held adversary, propagated exactly and integrated by LSODA: the same theta at
    every sample, states within 1e-8 of the largest, the same verdicts."""
    d = designs[theorem]
    theta = SampledAdversarialSensitivity(hold=0.1)
    run = _run(d, theta, method="expm")
    ref = _run(d, theta, **REFERENCE)
    assert np.array_equal(run.t, ref.t)
    assert np.array_equal(run.theta, ref.theta)
    err = np.abs(run.x - ref.x).max() / np.abs(ref.x).max()
    assert err < 1e-8
    assert (run.stop_reason, run.consensus) == (ref.stop_reason, ref.consensus)
    # the paper's V (35) along the real loop: the verdict, whichever it is, is the same
    assert run.check_lyapunov_decrease().ok == ref.check_lyapunov_decrease().ok


def test_the_held_theta_maximizes_dv_at_each_hold(designs):
    """At every hold time the chosen theta makes dV/dtau at least that of any single follower's
    theta flipped to the other corner (the run's own V rates, recomputed by the loop's
    derivative with theta frozen)."""
    from lmi_ptc.simulation.closed_loop import lyapunov_rates
    d = designs["Theorem 3"]
    run = _run(d, SampledAdversarialSensitivity(hold=0.3), method="expm")
    holds = _hold_times(d, 0.3, run.t[-1])
    idx = np.abs(run.t[:, None] - holds[None]).argmin(axis=0)
    assert np.allclose(run.t[idx], holds, rtol=1e-12)
    pb, n = d.problem, d.problem.n
    G = pb.G.ravel()

    def rate(i, theta):
        X, Xh = run.x[i][None], run.xhat[i][None]
        r = d.b * run.alpha[i]
        Xd = np.zeros_like(X)
        Xd[:, :, :-1] = X[:, :, 1:]
        lam = r ** np.arange(n, 0, -1)
        S = np.asarray(pb.network.lbar) @ (Xh[0, 1:] - Xh[0, :1])
        u = -(S * lam) @ pb.K.ravel()
        Xd[0, 1:, -1] = u
        Xhd = ((theta * X[0, :, 0] - Xh[0, :, 0])[:, None] * (r ** np.arange(1, n + 1) * G))[None]
        Xhd[:, :, :-1] += Xh[:, :, 1:]
        Xhd[0, 1:, -1] += u
        return lyapunov_rates(d, True, run.alpha[i:i + 1], run.alpha[i:i + 1], X, Xd, Xh,
                              Xhd)[1][0]

    for i in idx[:5]:
        chosen = run.theta[i]
        best = rate(i, chosen)
        for k in range(1, pb.N + 1):
            flipped = chosen.copy()
            flipped[k] = 2.0 - flipped[k]
            assert rate(i, flipped) <= best + 1e-9 * abs(best)


def test_sparse_action_matches_the_dense_exponential(designs):
    """The Taylor action against scipy.linalg.expm on the loop's own generator and on a random
    sparse matrix, at short and long times."""
    rng = np.random.default_rng(0)
    d = designs["Theorem 3"]
    from lmi_ptc.simulation.closed_loop import ClosedLoop
    loop = ClosedLoop(d, IntegratorChain(2, 4), ConstantSensitivity(1.0), "output_feedback",
                      GainSchedule(d.b, d.problem.T), None)
    theta = np.array([1.0, 1.05, 0.95, 1.05, 0.95])
    A = sp.random(60, 60, density=0.05, random_state=2, format="csc") * 30 - 20 * sp.identity(60)
    for Z in (loop.generator(theta, True), A):
        v = rng.standard_normal(Z.shape[0])
        for h in (1e-5, 1e-2, 0.3):
            ref = la.expm(Z.toarray() * h) @ v
            out = exact._TaylorAction(Z)(v, h)
            assert np.abs(out - ref).max() <= 1e-12 * np.abs(ref).max()


def test_sparse_form_matches_lsoda_on_a_ring(monkeypatch):
    """A ring of 12 with a theta per follower (52 states, the dense limit lowered): the sparse
    form against LSODA, and against the dense exponential."""
    net = Network.ring(12, pinned=(0,))
    pb = ConsensusProblem(2, net, [8.0, 9.0], [2.0, 2.0], 1e-3, [1.8, 0.19], 2.0).replace(rho=0.0)
    design = design_output_feedback(pb, c1=0.9, kappa_a=0.001, strict=False)
    x0 = np.zeros((13, 2))
    x0[1:] = np.random.default_rng(1).uniform(-1, 1, size=(12, 2))
    theta = ConstantSensitivity(1.0 + 0.5 * pb.delta_theta * np.tile([1.0, -1.0], 6))
    kwargs = dict(x0=x0, theta=theta, t_end=1.5, n_points=101)
    plant = IntegratorChain(2, 12)
    ref = simulate(design, plant, **kwargs, **REFERENCE)
    dense = simulate(design, plant, **kwargs, method="expm")
    monkeypatch.setattr(exact, "EXACT_DENSE_MAX", 4)
    run = simulate(design, plant, **kwargs, method="expm")
    assert "sparse" in run.info["method"] and "dense" in dense.info["method"]
    scale = np.abs(ref.x).max()
    assert np.abs(run.x - dense.x).max() < 1e-11 * scale
    assert np.abs(run.x - ref.x).max() < 1e-8 * scale


def test_too_many_holds_are_refused(designs):
    with pytest.raises(SensitivityError, match="hold = 1e-07"):
        _run(designs["Theorem 3"], SampledAdversarialSensitivity(hold=1e-7), method="expm")


@pytest.mark.parametrize("hold", [0.0, -0.1, float("nan"), "0.1", True])
def test_a_bad_hold_is_refused(hold):
    with pytest.raises((TypeError, ValueError), match="hold"):
        SampledAdversarialSensitivity(hold=hold)


def test_the_default_hold_is_documented_and_described():
    from lmi_ptc.simulation.sensitivity import ADVERSARY_HOLD
    model = SampledAdversarialSensitivity()
    assert model.hold == ADVERSARY_HOLD
    assert f"tau steps of {ADVERSARY_HOLD:g}" in model.describe()


def test_a_configuration_runs_the_sampled_adversary(tmp_path, designs):
    """[simulation] sensitivity = "sampled_adversarial" with its hold, propagated exactly; the
    schema's documented default is the model's."""
    from lmi_ptc.config import SCHEMA, load_config, simulation_from_config
    from lmi_ptc.simulation.sensitivity import ADVERSARY_HOLD
    assert SCHEMA["simulation"]["hold"].default == f"{ADVERSARY_HOLD:g}"
    path = tmp_path / "run.toml"
    path.write_text('[simulation]\nsensitivity = "sampled_adversarial"\nhold = 0.25\n'
                    'plant = "linear"\nmethod = "expm"\nt_end = 1.0\n')
    run = simulation_from_config(load_config(path), designs["Theorem 3"])
    assert "held over tau steps of 0.25" in run.info["sensitivity"]
    assert "expm" in run.info["method"]
    path.write_text('[simulation]\nsensitivity = "sampled_adversarial"\nhold = 0\n')
    from lmi_ptc.exceptions import ConfigError
    with pytest.raises(ConfigError, match="hold"):
        load_config(path)
