"""Tests of lmi_ptc.simulation: the real closed loop of (u_k_1), (observer)+(32) and (alpha0-t).

Every SDP here is small (the paper example, n N <= 9) and every run short.
"""

import dataclasses
import io
import itertools
import json
import subprocess
import sys
import warnings

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from lmi_ptc import (ConsensusProblem, Network, design_output_feedback, design_practical,
                     design_state_feedback)
from lmi_ptc.exceptions import ModelError, SensitivityError
from lmi_ptc.examples import PAPER, paper_initial_state, paper_problem
from lmi_ptc.simulation import (DEFAULT_T_MARGIN, LYAPUNOV_RTOL, AdversarialSensitivity, ConstantSensitivity,
                                IntegratorChain, LyapunovCheck, PiecewiseConstantSensitivity, SimulationResult,
                                SimulationWarning, SinusoidalSensitivity, benchmark_inputs, benchmark_row,
                                paper_sensitivity, robot_manipulators, simulate)

X0 = paper_initial_state()


# -- designs (module scope: each is a few tens of milliseconds) ------------------------

@pytest.fixture(scope="module")
def d3():
    """Theorem 3, the paper example, certified."""
    return design_output_feedback(paper_problem(), c1=0.9, kappa_a=0.001)


@pytest.fixture(scope="module")
def d4():
    """Theorem 4, the paper example; (Kp) fails for kappa_a = 0.001 (kappa_b ~ 1e6)."""
    return design_practical(paper_problem(), c1=0.9, kappa_a=0.001, t_f=1.98, delta=0.02, x0=X0, strict=False)


@pytest.fixture(scope="module")
def d2():
    """Theorem 2, state feedback, certified."""
    return design_state_feedback(paper_problem(), kappa_0=1.0)


@pytest.fixture(scope="module")
def linear_problem():
    """The paper example without nonlinearity (rho = 0, so kappa_b = 0)."""
    return paper_problem().replace(rho=0.0)


@pytest.fixture(scope="module")
def d3_linear(linear_problem):
    return design_output_feedback(linear_problem, c1=0.9, kappa_a=0.001)


@pytest.fixture(scope="module")
def d4_linear(linear_problem):
    """Theorem 4 with rho = 0: kappa_b = 0, so (Kp) holds and the design is certified."""
    return design_practical(linear_problem, c1=0.9, kappa_a=0.001, t_f=1.98, delta=0.02, x0=X0)


@pytest.fixture(scope="module")
def d3_large_dtheta():
    """delta_theta = 0.6 for every follower: far beyond the allowable bound (not certified)."""
    pb = paper_problem(delta_theta=0.6).replace(rho=0.0)
    return design_output_feedback(pb, c1=0.9, kappa_a=0.001, strict=False)


@pytest.fixture(scope="module")
def robot():
    return robot_manipulators()


@pytest.fixture(scope="module")
def linear4():
    return IntegratorChain(2, 4)


@pytest.fixture(scope="module")
def practical_run(d4, robot):
    return simulate(d4, robot, x0=X0, theta=paper_sensitivity(), t_end=4.0, n_points=801)


@pytest.fixture(scope="module")
def theorem3_run(d3, robot):
    return simulate(d3, robot, x0=X0, theta=paper_sensitivity(), t_end=2.0, n_points=801)


# -- consensus on the paper example -------------------------------------------------------

def test_design_preconditions(d3, d4, d4_linear, d3_large_dtheta):
    assert d3.certified and not d4.certified and d4.failed == ("Kp",)
    assert d4_linear.certified and d4_linear.gamma > 0 and d4_linear.omega_radius is not None
    assert not d3_large_dtheta.certified and "allowable" in d3_large_dtheta.failed


def test_practical_consensus_by_tf_and_decay_after(practical_run, d4):
    r = practical_run
    assert r.success and r.stop_reason == "t_end" and r.t_stop == pytest.approx(4.0)
    m = r.metrics
    assert m["t_f"] == pytest.approx(d4.t_f)
    assert m["tracking_error_initial"] == pytest.approx(np.linalg.norm([4.0, 4.0]))
    # not certified ((Kp) fails, no Omega): the error at t_f must still be small ...
    assert m["omega_radius"] is None and m["within_omega"] is None
    assert m["tracking_error_at_tf"] < 1e-8 * m["tracking_error_initial"]
    # ... and stay small after t_f, with the constant gain b/delta of (alpha0-t)
    after = r.t >= d4.t_f
    assert np.all(r.tracking_error[after] <= 10 * m["tracking_error_at_tf"] + 1e-11)
    assert np.all(r.alpha[after] == pytest.approx(1 / d4.delta))
    assert np.all(np.diff(r.alpha[r.t < d4.t_f]) > 0)
    # observers converge too
    assert m["observer_error_final"] < 1e-9 * m["observer_error_peak"]


def test_practical_certified_error_at_tf_within_omega(d4_linear, linear4):
    r = simulate(d4_linear, linear4, x0=X0, theta=paper_sensitivity(), t_end=2.5, n_points=301)
    m = r.metrics
    assert m["omega_radius"] == pytest.approx(d4_linear.omega_radius, rel=1e-9)  # same V(0): xhat0 = 0
    assert m["omega_radius_run"] == pytest.approx(m["omega_radius"], rel=1e-9)
    assert m["within_omega"] is True
    assert m["tracking_error_at_tf"] <= d4_linear.omega_radius
    # exact sensitivity: (75) before t_f and the constant-gain (dV-O-2) after it hold at every sample
    r1 = simulate(d4_linear, linear4, x0=X0, t_end=2.5, n_points=301)
    after = r1.check_lyapunov_decrease(t_min=d4_linear.t_f)
    assert r1.check_lyapunov_decrease().ok and after.ok and after.n_checked > 50
    assert np.all(r1.V_bound_rate[r1.t >= d4_linear.t_f] == pytest.approx(-d4_linear.kappa_a))


def test_theorem3_stops_before_T_without_overflow(theorem3_run, d3):
    r = theorem3_run
    T = d3.problem.T
    assert r.stop_reason == "prescribed_time" and r.success
    assert r.t_stop == pytest.approx(T * (1 - DEFAULT_T_MARGIN), abs=1e-15)
    assert r.t[-1] < T and "unbounded" in r.stop_message
    assert r.tau[-1] == pytest.approx(np.log(1 / DEFAULT_T_MARGIN), rel=1e-9)
    for a in (r.x, r.xhat, r.u, r.V, r.dV_dtau, r.theta):
        assert np.all(np.isfinite(a))
    assert r.metrics["tracking_error_final"] < 1e-9 * r.metrics["tracking_error_initial"]
    assert r.metrics["observer_error_final"] < 1e-9


def test_inputs_bounded_and_vanishing_near_T(theorem3_run):
    r = theorem3_run
    peak = r.metrics["peak_abs_u"]
    assert np.isfinite(peak) and peak == pytest.approx(np.abs(r.u).max())
    assert peak < 1e6
    assert np.all(r.u[:, 0] == 0)                         # the leader's u_0 = 0
    late = r.t > 1.9                                      # r has grown 20-fold (and 1e6-fold by the end)
    assert r.r[-1] / r.r[0] > 1e5
    assert np.abs(r.u[late]).max() < 1e-3 * peak


def test_tiny_margin_reaches_tau_30_finite(d3, robot):
    r = simulate(d3, robot, x0=X0, theta=paper_sensitivity(), t_end=3.0, t_margin=1e-13, n_points=101)
    assert r.stop_reason == "prescribed_time" and "t_end = 3 was not reached" in r.stop_message
    assert r.tau[-1] > 30 and r.t[-1] < 2.0
    assert np.all(np.isfinite(r.x)) and np.all(np.isfinite(r.u)) and np.all(np.isfinite(r.V))


def test_state_feedback_consensus_and_lyapunov(d2, robot):
    r = simulate(d2, robot, x0=X0, t_end=2.0, n_points=301)
    assert r.protocol == "state_feedback" and r.xhat is None and r.observer_error is None
    assert r.stop_reason == "prescribed_time"
    assert r.metrics["tracking_error_final"] < 1e-8 * r.metrics["tracking_error_initial"]
    chk = r.check_lyapunov_decrease()
    assert chk.design_certified and chk.ok and chk.n_checked > 300
    assert "(dV-2)" in chk.bound
    assert chk.worst_violation <= LYAPUNOV_RTOL


def _methods():
    """The integrators to compare: CVODE only where its optional package is installed."""
    import importlib.util
    return ("Radau", "BDF", "LSODA") + (("CVODE",) if importlib.util.find_spec("sksundae") else ())


def test_methods_agree(d4, robot):
    ts = np.array([0.0, 0.02, 0.05, 0.1])
    runs = {m: simulate(d4, robot, x0=X0, theta=paper_sensitivity(), t_end=0.1, t_eval=ts, method=m,
                        rtol=1e-8, atol=1e-10) for m in _methods()}
    ref = runs["Radau"]
    assert ref.info["method"].startswith("Radau (sparse")
    assert runs["LSODA"].info["method"].startswith("LSODA (dense")
    if "CVODE" in runs:
        assert runs["CVODE"].info["method"].startswith("CVODE (SUNDIALS via scikit-sundae; dense")
        assert runs["CVODE"].info["n_steps"] is None and runs["CVODE"].info["nfev"] > 0
    for m, r in runs.items():
        np.testing.assert_allclose(r.t, ts, atol=1e-15)
        np.testing.assert_allclose(r.x[1], ref.x[1], rtol=1e-4, atol=1e-6 * np.abs(ref.x[1]).max())
        np.testing.assert_allclose(r.xhat[2], ref.xhat[2], rtol=1e-4, atol=1e-6 * np.abs(ref.xhat[2]).max())


# -- the closed loop itself -----------------------------------------------------------

def _reference_closed_loop(design, params, theta_amp, t_end):
    """Independent, loop-by-loop implementation of (model-robot), (observer), (32), (alpha-t)."""
    pb = design.problem
    a, p = pb.network.adjacency, pb.network.pinning
    K, G, b, T, N = pb.K.ravel(), pb.G.ravel(), design.b, pb.T, pb.N
    J, B, h, m, g = (params[k] for k in ("J", "B", "h", "m", "g"))

    def f(t, z):
        x, xh = z[:10].reshape(5, 2), z[10:].reshape(5, 2)
        r = b / (T - t)
        Lam = np.array([r ** 2, r])
        u = np.zeros(5)
        for k in range(1, N + 1):
            s = p[k - 1] * (xh[k] - xh[0])
            for j in range(1, N + 1):
                s = s + a[k - 1, j - 1] * (xh[k] - xh[j])
            u[k] = -K @ (Lam * s)
        dx, dxh = np.zeros((5, 2)), np.zeros((5, 2))
        for k in range(5):
            th = 1 + theta_amp[k] * abs(np.sin(10 * t))
            dx[k] = [x[k, 1], u[k] - B[k] / J[k] * x[k, 1] - m[k] * g * h[k] * np.sin(x[k, 0] / J[k])]
            y = th * x[k, 0]
            dxh[k] = [xh[k, 1] + r * G[0] * (y - xh[k, 0]), u[k] + r ** 2 * G[1] * (y - xh[k, 0])]
        return np.concatenate([dx.ravel(), dxh.ravel()])

    z0 = np.concatenate([X0.ravel(), np.zeros(10)])
    return solve_ivp(f, (0, t_end), z0, method="LSODA", rtol=1e-10, atol=1e-12)


def test_matches_independent_reference_implementation(d4, robot):
    """Before t_f the practical gain equals (alpha-t): compare with a hand-written loop."""
    t_end = 0.06
    ref = _reference_closed_loop(d4, {**PAPER, "g": PAPER["g"]} | {k: np.array(PAPER[k]) for k in "JBhm"},
                                 PAPER["sensitivity_amplitudes"], t_end)
    assert ref.success
    r = simulate(d4, robot, x0=X0, theta=paper_sensitivity(), t_end=t_end, t_eval=[0.0, t_end], rtol=1e-10,
                 atol=1e-12)
    zr = ref.y[:, -1]
    np.testing.assert_allclose(r.x[-1].ravel(), zr[:10], rtol=1e-6, atol=1e-7 * np.abs(zr[:10]).max())
    np.testing.assert_allclose(r.xhat[-1].ravel(), zr[10:], rtol=1e-6, atol=1e-7 * np.abs(zr[10:]).max())


def test_recorded_inputs_follow_protocol_32(practical_run, d4):
    r, pb = practical_run, d4.problem
    a, p, K = pb.network.adjacency, pb.network.pinning, pb.K.ravel()
    for i in (5, 50, 400):
        rr = r.r[i]
        Lam = np.array([rr ** 2, rr])
        xh = r.xhat[i]
        for k in range(1, pb.N + 1):
            s = p[k - 1] * (xh[k] - xh[0]) + sum(a[k - 1, j - 1] * (xh[k] - xh[j]) for j in range(1, pb.N + 1))
            assert r.u[i, k] == pytest.approx(-K @ (Lam * s), rel=1e-9, abs=1e-12 * max(1.0, abs(r.u[i, k])))


def test_real_loop_unknown_sensitivity_biases_a_leader_away_from_origin(d4_linear, linear4):
    """The real loop, not the paper's (30): with constant theta_k != 1 the follower's observer locks on
    theta_k x_{k,1}, so x_{k,1} -> x_{0,1} / theta_k, not x_{0,1} (a term (30) omits)."""
    theta = np.array([1.0, 0.95, 1.05, 0.93, 1.08])
    x0 = X0.copy()
    x0[0] = [2.0, 0.0]                                  # the leader at rest at x_{0,1} = 2 (F = 0, u_0 = 0)
    with pytest.warns(SimulationWarning, match="not identically zero") as caught:
        r = simulate(d4_linear, linear4, x0=x0, theta=ConstantSensitivity(theta), t_end=4.0,
                     n_points=101)
    np.testing.assert_allclose(r.x[-1, :, 0], 2.0 / theta, rtol=1e-6)
    np.testing.assert_allclose(r.xhat[-1, :, 0], 2.0, rtol=1e-6)
    assert r.metrics["tracking_error_final"] > 0.1
    # the integration succeeded, consensus was not reached, and the bias is within its bound
    assert r.success and not r.consensus and "consensus NOT reached" in r.summary()
    from lmi_ptc.error_systems import leader_bias_bound
    bound = leader_bias_bound(np.abs(theta[1:] - 1.0), 2.0)
    assert np.all(np.abs(r.x[-1, 1:, 0] - 2.0) <= bound * (1 + 1e-6))
    assert f"{np.max(bound):.3g}" in str(caught[0].message)
    # with theta = 1 the same run reaches consensus, without a warning
    with warnings.catch_warnings():
        warnings.simplefilter("error", SimulationWarning)
        r1 = simulate(d4_linear, linear4, x0=x0, t_end=4.0, n_points=101)
    assert r1.metrics["tracking_error_final"] < 1e-9 and r1.consensus


def test_jacobian_matches_finite_differences(d3, robot):
    from lmi_ptc.simulation.closed_loop import ClosedLoop, GainSchedule

    smooth = IntegratorChain(2, 4, F=lambda t, X: np.column_stack([0 * X[:, 0], np.tanh(X[:, 0]) * X[:, 1]]))
    for plant in (robot, smooth):                   # analytic jacobian / forward differences of F
        loop = ClosedLoop(d3, plant, paper_sensitivity(), "output_feedback", GainSchedule(d3.b, 2.0), None)
        rng = np.random.default_rng(1)
        z = rng.normal(size=loop.size)
        s = 0.3
        J = loop.jac(s, z).toarray()
        f0 = loop.rhs(s, z)
        h = 1e-7
        Jfd = np.column_stack([(loop.rhs(s, z + h * e) - f0) / h for e in np.eye(loop.size)])
        np.testing.assert_allclose(J, Jfd, rtol=1e-5, atol=1e-5 * np.abs(J).max())
        np.testing.assert_allclose(loop.jac_dense(s, z), J)


def _loop_cases(d2, d3, d3_large_dtheta, robot, linear4):
    from lmi_ptc.simulation.closed_loop import ClosedLoop, GainSchedule

    ring70 = ConsensusProblem(2, Network.ring(70, pinned=(0, 35)), [8.0, 9.0], [2.0, 2.0], 1e-3, [1.8, 0.19], 2.0)
    d70 = design_practical(ring70, c1=0.9, kappa_a=0.001, t_f=1.98, delta=0.02, strict=False)
    wavy = IntegratorChain(2, 70, F=lambda t, X: np.column_stack([np.sin(X[:, 1]), np.tanh(X[:, 0]) + t]))
    theta70 = SinusoidalSensitivity(np.concatenate([[0.0], 4e-4 * np.ones(70)]), frequency=3.0)
    return {
        "Theorem 3, robots, paper sensitivity (tau axis)":
            ClosedLoop(d3, robot, paper_sensitivity(), "output_feedback", GainSchedule(d3.b, 2.0), None),
        "state feedback, robots": ClosedLoop(d2, robot, paper_sensitivity(), "state", GainSchedule(d2.b, 2.0), None),
        "adversarial sensitivity": ClosedLoop(
            d3_large_dtheta, linear4, AdversarialSensitivity(), "output_feedback", GainSchedule(d3_large_dtheta.b, 2.0),
            AdversarialSensitivity().deviation(4, d3_large_dtheta.problem.delta_theta)),
        "70 followers (sparse Laplacian), nonlinear, t axis":
            ClosedLoop(d70, wavy, theta70, "practical", GainSchedule(d70.b, 2.0, t_f=1.98, delta=0.02), None),
    }


def test_rhs_matches_evaluate_in_both_layouts(d2, d3, d3_large_dtheta, robot, linear4):
    """The single-sample right-hand side (component by component, in the agent-major and the banded
    layout) against the batched :meth:`evaluate` that the post-processing uses."""
    for name, loop in _loop_cases(d2, d3, d3_large_dtheta, robot, linear4).items():
        rng = np.random.default_rng(7)
        z = rng.normal(size=loop.size)
        for s in (0.0, 0.3, 1.99):
            f = loop.rhs(s, z)
            t, alpha, _, sigma = loop.gain.at(s)
            X, Xh = loop.split(z)
            Xd, Xhd, _, _ = loop.evaluate(np.array([t]), np.array([alpha]), X[None], Xh[None])
            ref = sigma * (np.concatenate([Xd[0].ravel(), Xhd[0].ravel()]) if loop.observer else Xd[0].ravel())
            np.testing.assert_allclose(f, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max(), err_msg=name)
            perm = loop.banded_ordering()[0]
            np.testing.assert_allclose(loop.rhs_permuted(s, z[perm]), f[perm], rtol=1e-12,
                                       atol=1e-12 * np.abs(ref).max(), err_msg=name)


# -- the Lyapunov check ----------------------------------------------------------------------

def test_lyapunov_check_passes_for_certified_design(d3_linear, linear4):
    """Exact sensitivity: the omitted terms of (30) vanish, and (dV-final) holds at every sample,
    to T - eps (also where the states are at rounding level: the check is pointwise in the state)."""
    r = simulate(d3_linear, linear4, x0=X0, t_end=2.0, n_points=401)
    chk = r.check_lyapunov_decrease()
    assert isinstance(chk, LyapunovCheck)
    assert chk.design_certified and chk.ok and chk.n_failed == 0 and chk.failure_times.size == 0
    assert chk.n_checked >= 500
    assert chk.worst_violation < 0                            # margin at every sample
    assert "(dV-final)" in chk.bound
    # kappa_b = 0 here: the bound is dV/dtau <= -kappa_a V, and V decays by many decades
    assert np.all(r.V_bound_rate == pytest.approx(-d3_linear.kappa_a))
    assert r.V[-1] < 1e-12 * r.V[0]


def test_lyapunov_check_passes_robot_exact_sensitivity(d3, robot):
    r = simulate(d3, robot, x0=X0, t_end=2.0, n_points=301)
    assert r.check_lyapunov_decrease().ok


def test_lyapunov_check_catches_adversarial_beyond_bound(d3_large_dtheta, linear4):
    d = d3_large_dtheta
    r = simulate(d, linear4, x0=X0, theta=AdversarialSensitivity(smoothing=0.01), t_end=0.15, n_points=151)
    chk = r.check_lyapunov_decrease()
    assert not chk.design_certified
    assert not chk.ok and chk.n_failed > 10
    assert chk.worst_violation > 0.5                           # dV/dtau > 0: a gross violation, not rounding
    first = chk.failure_times[0]
    assert first < 0.1
    assert r.tracking_error[r.at(first)] > 1.0                 # states far from rounding level
    # the adversary picks theta at the vertices (smoothed) of the box
    dev = np.abs(r.theta[:, 1:] - 1)
    assert np.all(dev <= 0.6 + 1e-12) and np.median(dev) > 0.5
    assert np.all(r.theta[:, 0] == 1.0)
    # the same design with exact sensitivity: the check passes
    r1 = simulate(d, linear4, x0=X0, t_end=0.15, n_points=151)
    assert r1.check_lyapunov_decrease().ok


def test_lyapunov_check_catches_out_of_bounds_on_certified_design(d3_linear, linear4):
    with pytest.warns(SimulationWarning, match="beyond its bound"):
        r = simulate(d3_linear, linear4, x0=X0, theta=AdversarialSensitivity(0.6), t_end=0.1, n_points=101,
                     enforce_bounds=False)
    chk = r.check_lyapunov_decrease()
    assert chk.design_certified and not chk.ok


def test_certified_bound_fails_for_real_loop_with_theta_not_one(d3_linear, linear4):
    """A counterexample to (dV-final) for the real loop, on a certified design with theta in its bounds.

    The paper's (30)/(33) drops ``-b G'(theta_k - 1) eta_{k,1}`` from the eps equation. With it, the
    quadratic form of dV/dtau + kappa_a V has a large positive generalized eigenvalue; without it (the
    paper's model) it is negative. Started on that eigenvector, the simulated dV/dtau at t = 0 equals the
    form's value and the check reports the violation.
    """
    import scipy.linalg as sla

    d, pb = d3_linear, d3_linear.problem
    b, c, n, N = d.b, d.c, pb.n, pb.N
    th = 1 + pb.delta_theta * np.array([-1.0, 1.0, -1.0, 1.0])
    Th, I = np.kron(np.diag(th), np.eye(n)), np.eye(n * N)
    P = sla.block_diag(d.Pc, c * d.P0)
    top = b * (pb.Ac + pb.Ag @ (Th - I)) + pb.D, b * pb.Ag @ Th
    real = np.block([[*top], [-b * pb.Ag @ (Th - I), b * (pb.A0 - pb.Ag @ (Th - I)) + pb.D]])
    paper = np.block([[*top], [0 * I, b * pb.A0 + pb.D]])
    form = lambda Acl: P @ Acl + Acl.T @ P + d.kappa_a * P
    assert sla.eigh(form(paper), P, eigvals_only=True)[-1] < 0          # (dV-final) holds for (33)
    w, vecs = sla.eigh(form(real), P)
    assert w[-1] > 100                                                  # ... but not for the real loop
    v = vecs[:, -1]
    etahat, eps = v[:n * N].reshape(N, n), v[n * N:].reshape(N, n)
    r0 = b / pb.T
    lam = r0 ** np.arange(n, 0, -1.0)
    x0, xhat0 = np.zeros((N + 1, n)), np.zeros((N + 1, n))
    xhat0[1:] = etahat / lam
    x0[1:] = (eps + etahat) / lam
    r = simulate(d, linear4, x0=x0, xhat0=xhat0, theta=ConstantSensitivity(th), t_end=1e-9, t_eval=[0.0, 1e-9])
    assert r.V[0] == pytest.approx(1.0, rel=1e-9)                      # v is P-normalized
    assert r.dV_dtau[0] == pytest.approx(w[-1] - d.kappa_a, rel=1e-7)
    chk = r.check_lyapunov_decrease()
    assert chk.design_certified and not chk.ok and chk.failure_times[0] == 0.0


def test_lyapunov_check_restriction_and_tolerance(practical_run):
    r = practical_run
    full = r.check_lyapunov_decrease()
    part = r.check_lyapunov_decrease(t_min=0.5, t_max=1.0)
    assert 0 < part.n_checked < full.n_checked
    assert "(alpha0-t)" in full.bound
    with pytest.raises(ModelError):
        r.check_lyapunov_decrease(rtol=-1.0)
    # a huge tolerance accepts everything
    assert r.check_lyapunov_decrease(rtol=1e3).ok


def test_lyapunov_check_needs_V(d4, robot):
    r = simulate(d4, robot, x0=X0, theta=paper_sensitivity(), t_end=0.5, n_points=21, lyapunov=False)
    assert np.all(np.isnan(r.V)) and r.metrics["V0"] is None
    assert r.metrics["tracking_error_final"] < r.metrics["tracking_error_initial"]
    with pytest.raises(ModelError, match="lyapunov=True"):
        r.check_lyapunov_decrease()


def test_adversarial_theta_maximizes_dV(d3, robot):
    """At t = 0 the adversarial choice gives the largest dV/dtau over all 2^N vertices."""
    rng = np.random.default_rng(3)
    xhat0 = X0 + rng.normal(scale=0.5, size=X0.shape)
    xhat0[0] = 0.0
    ts = [0.0, 1e-9]
    adv = simulate(d3, robot, x0=X0, xhat0=xhat0, theta=AdversarialSensitivity(), t_end=1e-9, t_eval=ts)
    dth = d3.problem.delta_theta
    rates = []
    for signs in itertools.product((-1.0, 1.0), repeat=4):
        th = np.concatenate([[1.0], 1 + dth * np.array(signs)])
        rr = simulate(d3, robot, x0=X0, xhat0=xhat0, theta=ConstantSensitivity(th), t_end=1e-9, t_eval=ts)
        rates.append(rr.dV_dtau[0])
    assert adv.dV_dtau[0] == pytest.approx(max(rates), rel=1e-12)
    assert max(rates) > min(rates)
    np.testing.assert_allclose(np.abs(adv.theta[0, 1:] - 1), dth)


# -- n = 1 and n = 3 ---------------------------------------------------------------------------

@pytest.mark.parametrize("n, K, G, dtheta", [(1, [2.0], [3.0], 0.05), (3, [1.0, 6.0, 6.0], [3.0, 3.0, 1.0], 0.004)])
def test_other_orders(n, K, G, dtheta):
    pb = ConsensusProblem(n=n, network=Network.path(3), K=K, G=G, delta_theta=dtheta, rho=0.0, T=1.0)
    d = design_output_feedback(pb, c1=0.9, kappa_a=0.01, strict=False)
    assert d.allowable
    x0 = np.arange(4 * n, dtype=float).reshape(4, n) / 4
    x0[0] = 0.0
    th = ConstantSensitivity(np.array([1.0, 1 - dtheta, 1 + dtheta, 1.0]))
    r = simulate(d, IntegratorChain(n, 3), x0=x0, theta=th, t_end=1.0, n_points=201)
    assert r.x.shape == (r.t.size, 4, n) and r.xhat.shape == r.x.shape and r.u.shape == (r.t.size, 4)
    assert r.stop_reason == "prescribed_time"
    assert r.metrics["tracking_error_final"] < 1e-8 * r.metrics["tracking_error_initial"]
    chk = r.check_lyapunov_decrease(t_max=0.9)                 # the resolved part of the run
    assert chk.ok, chk
    # state feedback for the same order
    d_sf = design_state_feedback(pb, kappa_0=1.0)
    rs = simulate(d_sf, IntegratorChain(n, 3), x0=x0, t_end=1.0, n_points=201)
    assert rs.metrics["tracking_error_final"] < 1e-8 * rs.metrics["tracking_error_initial"]
    assert rs.check_lyapunov_decrease().ok


# -- sensitivity models --------------------------------------------------------------------------

def test_paper_sensitivity_values():
    th = paper_sensitivity()
    for t in (0.0, 0.1, 0.37):
        np.testing.assert_allclose(th.values(t, 4), 1 + np.array(PAPER["sensitivity_amplitudes"]) * abs(np.sin(10 * t)))
    np.testing.assert_allclose(th.values_batch([0.0, 0.1], 4)[1], th.values(0.1, 4))
    np.testing.assert_allclose(th.declared_deviation(4), np.abs(PAPER["sensitivity_amplitudes"]))
    np.testing.assert_allclose(SinusoidalSensitivity([0.1, 0.2]).values(np.pi / 20, 2), [1.0, 1.1, 1.2])


def test_piecewise_constant_reproducible_and_bounded():
    m1 = PiecewiseConstantSensitivity(0.05, period=0.1, seed=7)
    m2 = PiecewiseConstantSensitivity(0.05, period=0.1, seed=7)
    m3 = PiecewiseConstantSensitivity(0.05, period=0.1, seed=8)
    ts = np.linspace(0, 5, 333)
    v1 = np.array([m1.values(t, 4) for t in ts])
    assert np.array_equal(v1, np.array([m2.values(t, 4) for t in ts]))
    assert not np.array_equal(v1, np.array([m3.values(t, 4) for t in ts]))
    assert np.all(v1[:, 0] == 1.0) and np.all(np.abs(v1[:, 1:] - 1) <= 0.05)
    assert np.array_equal(m1.values(0.31, 4), m1.values(0.39, 4))
    assert not np.array_equal(m1.values(0.31, 4), m1.values(0.41, 4))
    np.testing.assert_allclose(m1.breakpoints(0.0, 0.35), [0.1, 0.2, 0.3])
    assert m1.values(1e5, 4).shape == (5,)                     # far beyond the first block


def test_piecewise_constant_run_restarts(d4, robot):
    th = PiecewiseConstantSensitivity(d4.problem.delta_theta, period=0.25, seed=1)
    r = simulate(d4, robot, x0=X0, theta=th, t_end=1.0, n_points=101)
    assert r.success and r.info["n_restarts"] == 3
    for tb in (0.25, 0.5, 0.75):
        assert np.any(np.isclose(r.t, tb))
    assert np.all(np.abs(r.theta[:, 1:] - 1) <= d4.problem.delta_theta + 1e-15)


# -- bad inputs ---------------------------------------------------------------------------------

def test_bad_x0_shape(d3, robot):
    with pytest.raises(ModelError, match=r"x0 must have shape \(5, 2\)"):
        simulate(d3, robot, x0=np.zeros((4, 2)), t_end=1.0)
    with pytest.raises(ModelError, match="x0"):
        simulate(d3, robot, x0=np.full((5, 2), np.nan), t_end=1.0)
    with pytest.raises(ModelError, match="xhat0"):
        simulate(d3, robot, x0=X0, xhat0=np.zeros(10), t_end=1.0)


@pytest.mark.parametrize("t_end", [0.0, -1.0, np.inf, "1"])
def test_bad_t_end(d3, robot, t_end):
    with pytest.raises(ModelError, match="t_end"):
        simulate(d3, robot, x0=X0, t_end=t_end)


def test_theta_outside_bounds(d3, robot):
    with pytest.raises(SensitivityError, match="follower 2"):
        simulate(d3, robot, x0=X0, theta=ConstantSensitivity([1.0, 1.2, 1.0, 1.0]), t_end=0.1)
    with pytest.raises(SensitivityError, match="declared range"):
        simulate(d3, robot, x0=X0, theta=SinusoidalSensitivity([0.0, 0.3, 0.0, 0.0, 0.0]), t_end=0.1)
    with pytest.raises(SensitivityError, match="sampled"):
        simulate(d3, robot, x0=X0, theta=lambda t: np.array([1.0, 1.0, 1.0, 1.0, 1.0 + t]), t_end=0.5)
    with pytest.raises(SensitivityError, match="adversarial"):
        simulate(d3, robot, x0=X0, theta=AdversarialSensitivity(0.3), t_end=0.1)
    assert issubclass(SensitivityError, ValueError) and issubclass(SensitivityError, ModelError)


def test_leader_sensitivity_warns(d3, robot):
    with pytest.warns(SimulationWarning, match="leader"):
        simulate(d3, robot, x0=X0, theta=ConstantSensitivity([1.05, 1.0, 1.0, 1.0, 1.0]), t_end=0.05, n_points=11)


def test_design_plant_mismatch(d3):
    with pytest.raises(ModelError, match="N = 4 followers but the plant has n = 2, N = 3"):
        simulate(d3, IntegratorChain(2, 3), x0=np.zeros((4, 2)), t_end=1.0)
    with pytest.raises(ModelError, match="n = 3"):
        simulate(d3, IntegratorChain(3, 4), x0=np.zeros((5, 3)), t_end=1.0)
    with pytest.raises(ModelError, match="design must be"):
        simulate(d3.problem, IntegratorChain(2, 4), x0=X0, t_end=1.0)
    with pytest.raises(ModelError, match="plant must be"):
        simulate(d3, object(), x0=X0, t_end=1.0)
    with pytest.raises(ModelError, match="method"):
        simulate(d3, IntegratorChain(2, 4), x0=X0, t_end=1.0, method="RK45")


def test_bad_plant_and_models():
    with pytest.raises(ModelError):
        robot_manipulators(J=[1.0, 2.0], B=[1.0, 1.0, 1.0])
    with pytest.raises(ModelError):
        robot_manipulators(J=[1.0, -2.0])
    with pytest.raises(ModelError):
        IntegratorChain(0, 3)
    with pytest.raises(ModelError):
        IntegratorChain(2, 3, F="not callable")
    with pytest.raises(SensitivityError):
        PiecewiseConstantSensitivity(1.5)
    with pytest.raises(SensitivityError):
        SinusoidalSensitivity([0.0, 1.2])
    with pytest.raises(ModelError):
        AdversarialSensitivity(smoothing=-1)
    plant = IntegratorChain(2, 3, F=lambda t, X: np.zeros((3, 2)))
    with pytest.raises(ModelError, match="F"):
        plant.nonlinearity(0.0, np.zeros((4, 2)))


def test_state_feedback_ignores_theta_with_warning(d2, robot):
    with pytest.warns(SimulationWarning, match="does not enter"):
        r = simulate(d2, robot, x0=X0, theta=paper_sensitivity(), t_end=0.1, n_points=11)
    assert r.theta[5] == pytest.approx(paper_sensitivity().values(r.t[5], 4))


@pytest.mark.parametrize("method", _methods()[2:])
def test_divergence_is_reported(d2, method):
    blow = IntegratorChain(2, 4, F=lambda t, X: np.column_stack([X[:, 0] ** 3, np.zeros(5)]))
    x0 = X0 * 5
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = simulate(d2, blow, x0=x0, t_end=1.0, n_points=51, method=method)
    assert not r.success and r.stop_reason in ("diverged", "solver_failure")
    assert r.t_stop < 1.0 and r.stop_message
    if method == "CVODE":   # the failed CVODE segment was repeated step by step, and that is said
        assert r.stop_reason == "diverged" or "repeated step by step with scipy's BDF" in r.stop_message


# -- the result object --------------------------------------------------------------------------

def test_result_is_frozen_plain_and_serializable(practical_run):
    r = practical_run
    assert isinstance(r, SimulationResult)
    M = r.t.size
    assert r.x.shape == (M, 5, 2) and r.xhat.shape == (M, 5, 2)
    assert r.u.shape == (M, 5) and r.theta.shape == (M, 5) and r.V.shape == (M,)
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.t = None
    with pytest.raises(ValueError):
        r.x[0, 0, 0] = 1.0
    d = r.to_dict()
    text = json.dumps(d)
    back = json.loads(text)
    assert np.array_equal(np.array(back["x"]), r.x)
    assert back["stop_reason"] == "t_end" and back["metrics"]["t_f"] == pytest.approx(1.98)
    assert np.all(np.diff(r.t) > 0) and r.t[0] == 0.0
    assert np.any(np.isclose(r.t, 1.98, rtol=0, atol=1e-14))  # t_f is a sample


def test_package_function_is_the_simulation():
    import lmi_ptc
    import lmi_ptc.simulation

    assert callable(lmi_ptc.simulate) and lmi_ptc.simulate is lmi_ptc.simulation.simulate
    assert lmi_ptc.simulate is simulate and lmi_ptc.SimulationWarning is SimulationWarning


def test_result_repr_is_short_and_summary_names_the_stop(practical_run, theorem3_run):
    for r in (practical_run, theorem3_run):
        text = repr(r)
        assert len(text) < 300 and r.stop_reason in text and "SimulationResult(" in text
        summary = r.summary()
        assert isinstance(summary, str) and f"({r.stop_reason})" in summary
        assert "tracking_error_final" in summary and "Lyapunov check" in summary
    assert len(repr(practical_run.check_lyapunov_decrease())) < 300


@pytest.mark.slow
def test_plot_figure(practical_run):
    from matplotlib.figure import Figure

    fig = practical_run.plot()
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 8                     # x_1, x_2, e_1, e_2, u, theta, V, tracking error
    assert len(fig.axes[0].lines) >= 5            # every agent
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=50)
    assert buf.getvalue()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_plot_without_pyplot():
    code = ("import sys, io\n"
            "from lmi_ptc.examples import paper_problem, paper_initial_state\n"
            "from lmi_ptc import design_state_feedback\n"
            "from lmi_ptc.simulation import simulate, robot_manipulators\n"
            "d = design_state_feedback(paper_problem(), kappa_0=1.0)\n"
            "r = simulate(d, robot_manipulators(), x0=paper_initial_state(), t_end=0.5, n_points=51)\n"
            "r.plot().savefig(io.BytesIO(), format='png')\n"
            "assert 'matplotlib.pyplot' not in sys.modules\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         env={"MPLBACKEND": "", "PATH": "/usr/bin:/bin"})
    assert out.returncode == 0, out.stderr


def test_benchmark_row(d4):
    row = benchmark_row(d4, t_end=0.5, n_points=51)
    assert row["table"] == "simulation" and row["N"] == 4 and row["stop_reason"] == "t_end"
    assert row["time_s"] > 0 and row["peak_mb"] > 0
    assert row["tracking_error_final"] < row["tracking_error_initial"]
    # where the time goes: the closed loop's evaluations are part of the integration, which is part of the call
    assert 0 < row["model_s"] < row["integration_s"] < row["time_s"]


def test_per_state_atol_on_the_banded_path(monkeypatch):
    """atol per state of an agent: equal values reproduce the scalar run exactly; the rate-scaled
    tolerance (same positional accuracy for every state) stays close to it. 20 followers: the
    banded (reverse Cuthill-McKee) LSODA path, whose states are permuted."""
    pb = ConsensusProblem(2, Network.ring(20, pinned=(0,)), [8.0, 9.0], [2.0, 2.0], 1e-3, [1.8, 0.19], 2.0)
    d = design_practical(pb, c1=0.9, kappa_a=0.001, t_f=1.98, delta=0.02, strict=False)
    plant = IntegratorChain(2, 20)
    x0 = np.zeros((21, 2))
    x0[1:] = np.random.default_rng(3).uniform(-1.0, 1.0, size=(20, 2))
    t_eval = np.linspace(0.0, 0.5, 26)
    run = lambda atol: simulate(d, plant, x0=x0, t_end=0.5, t_eval=t_eval, atol=atol, lyapunov=False)
    scalar, equal = run(1e-9), run([1e-9, 1e-9])
    assert scalar.info["method"].startswith("LSODA (banded")
    np.testing.assert_array_equal(equal.x, scalar.x)
    assert equal.info["atol"] == [1e-9, 1e-9]
    from lmi_ptc.simulation import closed_loop, integrators
    seen = {}
    ordering, odeint = closed_loop.ClosedLoop.banded_ordering, integrators.odeint

    def spy_ordering(loop):
        seen["perm"] = ordering(loop)[0]
        return ordering(loop)

    def spy_odeint(*args, **kwargs):
        seen["atol"] = np.broadcast_to(kwargs["atol"], args[1].shape).copy()
        return odeint(*args, **kwargs)
    monkeypatch.setattr(closed_loop.ClosedLoop, "banded_ordering", spy_ordering)
    monkeypatch.setattr(integrators, "odeint", spy_odeint)
    per_state = 1e-9 * (d.b / pb.T) ** np.arange(2)
    scaled = run(per_state)
    assert scaled.success
    # each permuted state gets the tolerance of its own component (z = [x; xhat], agent-major)
    np.testing.assert_array_equal(seen["atol"], per_state[seen["perm"] % 2])
    np.testing.assert_allclose(scaled.x[:, :, 0], scalar.x[:, :, 0], rtol=0, atol=1e-5)


def test_cvode_banded_and_sparse_agree_with_lsoda(monkeypatch):
    """CVODE on the banded layout (20 followers, 84 states) and, with the band disallowed, on its
    sparse solver: the same trajectory as banded LSODA, per-state atol mapped through the permutation."""
    pytest.importorskip("sksundae")
    from lmi_ptc.simulation import integrators
    pb = ConsensusProblem(2, Network.ring(20, pinned=(0,)), [8.0, 9.0], [2.0, 2.0], 1e-3, [1.8, 0.19], 2.0)
    d = design_practical(pb, c1=0.9, kappa_a=0.001, t_f=1.98, delta=0.02, strict=False)
    plant, x0, theta = benchmark_inputs(d)
    t_eval = np.linspace(0.0, 2.5, 26)
    atol = 1e-10 * (d.b / pb.T) ** np.arange(2)
    run = lambda method: simulate(d, plant, x0=x0, theta=theta, t_end=2.5, t_eval=t_eval, method=method,
                                  rtol=1e-8, atol=atol, lyapunov=False)
    ref, banded = run("LSODA"), run("CVODE")
    monkeypatch.setattr(integrators, "CVODE_BAND_MAX_SIZE", 10)
    sparse = run("CVODE")
    assert banded.info["method"].startswith("CVODE (SUNDIALS via scikit-sundae; banded")
    assert sparse.info["method"] == "CVODE (SUNDIALS via scikit-sundae; sparse Jacobian)"
    scale = np.abs(ref.x).max(axis=0)
    for r in (banded, sparse):
        assert r.success and r.stop_reason == "t_end"
        np.testing.assert_allclose(r.x, ref.x, rtol=0, atol=1e-5 * scale.max())
        np.testing.assert_allclose(r.x[:, :, 0], ref.x[:, :, 0], rtol=0, atol=1e-6)
        np.testing.assert_allclose(r.xhat[:, :, 0], ref.xhat[:, :, 0], rtol=0, atol=1e-6)


def test_cvode_without_its_package(monkeypatch, d4, robot):
    import builtins
    real_import = builtins.__import__

    def no_sksundae(name, *args, **kwargs):
        if name.startswith("sksundae"):
            raise ImportError("No module named 'sksundae'")
        return real_import(name, *args, **kwargs)
    monkeypatch.setattr(builtins, "__import__", no_sksundae)
    with pytest.raises(ModelError, match=r"scikit-sundae.*lmi_ptc\[sundials\]"):
        simulate(d4, robot, x0=X0, t_end=0.1, method="CVODE")


@pytest.mark.parametrize("atol", [[1e-9], [1e-9, 0.0], [1e-9, np.nan], np.ones((2, 2)), "1e-9", 0.0])
def test_bad_atol(d4, robot, atol):
    with pytest.raises(ModelError, match="atol"):
        simulate(d4, robot, x0=X0, t_end=0.1, atol=atol)


def test_benchmark_inputs(d4):
    plant, x0, theta = benchmark_inputs(d4, seed=1)
    N, n = d4.problem.N, d4.problem.n
    assert plant.is_linear and x0.shape == (N + 1, n)
    assert np.all(x0[0] == 0) and np.all(np.abs(x0[1:]) <= 1) and np.any(x0[1:] != 0)
    np.testing.assert_array_equal(benchmark_inputs(d4, seed=1)[1], x0)
    dev = np.abs(np.array([theta.values(t, N) for t in np.linspace(0, 1, 50)]) - 1.0)
    assert np.all(dev[:, 0] == 0) and np.all(dev[:, 1:] <= d4.problem.delta_theta + 1e-15)
