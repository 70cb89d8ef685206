"""Tests of the real closed loop as an error system and of its certificates.

The real loop (lmi_ptc.error_systems.RealErrorSystem) against the simulator's closed loop; its
certificates (lmi_ptc.design_real_loop, model="real") rechecked by eigenvalues on the returned
matrices, independently of the code that produced them; the runs of a real-loop design; the
leader assumption; the model labels. Every SDP here is small (the paper example, nN = 8).
"""

import warnings

import numpy as np
import pytest

import lmi_ptc
from lmi_ptc import design_output_feedback, design_real_loop
from lmi_ptc.error_systems import (LEADER_ASSUMPTION, PaperErrorSystem, RealErrorSystem,
                                   error_system, leader_bias_bound, vertex_deviations)
from lmi_ptc.examples import paper_initial_state, paper_problem
from lmi_ptc.exceptions import ModelError, SensitivityError
from lmi_ptc.lyapunov import QuadraticLyapunov
from lmi_ptc.model import he
from lmi_ptc.robust import certified_delta_theta, constant_theta_limit
from lmi_ptc.simulation import (AdversarialSensitivity, ConstantSensitivity, IntegratorChain,
                                PiecewiseConstantSensitivity, paper_sensitivity,
                                robot_manipulators, simulate)
from lmi_ptc.tolerances import CERTIFICATE_RTOL

PB = paper_problem()
X0 = paper_initial_state()


@pytest.fixture(scope="module")
def d3():
    return design_output_feedback(PB, c1=0.9, kappa_a=0.001)


@pytest.fixture(scope="module")
def real():
    return design_real_loop(PB, kappa_a=0.001)


def _tau_dynamics(design, theta, xi_probe, tau=0.7):
    """d xi / d tau of the simulator's closed loop (F = 0, constant theta, leader at rest at the
    origin) at the state whose error coordinates (29) are ``xi_probe``."""
    from lmi_ptc.simulation.closed_loop import ClosedLoop, GainSchedule
    pb = design.problem
    N, n, nN = pb.N, pb.n, pb.nN
    gain = GainSchedule(design.b, pb.T)
    loop = ClosedLoop(design, IntegratorChain(n, N), ConstantSensitivity(theta), "output_feedback",
                      gain, None)
    r = design.b * gain.at(tau)[1]
    lam = np.tile(r ** np.arange(n, 0, -1, dtype=float), N)
    etahat, eps = xi_probe[:nN], xi_probe[nN:]
    x = np.zeros((N + 1, n))
    xh = np.zeros((N + 1, n))
    xh[1:] = (etahat / lam).reshape(N, n)
    x[1:] = ((etahat + eps) / lam).reshape(N, n)
    zdot = loop.rhs(tau, np.concatenate([x.ravel(), xh.ravel()]))   # d z / d tau
    m = (N + 1) * n
    xd, xhd = zdot[:m].reshape(N + 1, n)[1:].ravel(), zdot[m:].reshape(N + 1, n)[1:].ravel()
    D = pb.D
    etahat_dot = D @ etahat + lam * xhd                # d Lambda_r / d tau = D_c Lambda_r
    eps_dot = D @ eps + lam * xd - lam * xhd
    return np.concatenate([etahat_dot, eps_dot])


@pytest.mark.parametrize("theta", [[1.08, 0.91, 1.0, 1.05], [0.92, 1.09, 1.08, 0.95]])
def test_simulator_is_the_real_error_system_and_33_omits_two_terms(d3, theta):
    """With F = 0 and constant theta the simulator's tau-dynamics are b M(Theta) + D2 of the real
    error system, to rounding; (33) differs by exactly b [0; -Ag Dl (etahat + eps)]."""
    theta = np.array(theta)
    dev = theta - 1.0
    real = RealErrorSystem(PB, np.abs(dev))
    paper = PaperErrorSystem(PB, np.abs(dev))
    rng = np.random.default_rng(3)
    for _ in range(3):
        xi = rng.standard_normal(2 * PB.nN)
        measured = _tau_dynamics(d3, np.concatenate([[1.0], theta]), xi)
        expected = d3.b * real.matrix(dev) @ xi + real.D2 @ xi
        np.testing.assert_allclose(measured, expected, rtol=1e-10,
                                   atol=1e-12 * np.abs(expected).max())
        omitted = paper.matrix(dev) @ xi - real.matrix(dev) @ xi
        Ag_Dl = PB.Ag * np.repeat(dev, PB.n)[None, :]
        nN = PB.nN
        np.testing.assert_allclose(omitted[:nN], 0.0, atol=0.0)
        np.testing.assert_allclose(omitted[nN:], Ag_Dl @ (xi[:nN] + xi[nN:]), rtol=1e-12,
                                   atol=1e-14)


def test_error_systems_are_affine_in_theta():
    rng = np.random.default_rng(0)
    for cls in (PaperErrorSystem, RealErrorSystem):
        s = cls(PB, PB.delta_theta)
        dev = rng.uniform(-1, 1, PB.N) * PB.delta_theta
        np.testing.assert_allclose(s.matrix(dev), s.nominal + s.E @ np.diag(dev) @ s.Fb,
                                   atol=1e-14)
    assert error_system(PB, PB.delta_theta, "real").model == "real"
    with pytest.raises(ModelError, match="model"):
        error_system(PB, PB.delta_theta, "nope")


def _vertex_residuals(design, P, b, kappa_a, constant_gain=False):
    """The real loop's robust decay LMI at every vertex, rebuilt here from M(Theta)."""
    system = RealErrorSystem(design.problem, design.delta_theta)
    D2 = 0 * system.D2 if constant_gain else system.D2
    out = []
    for dev in vertex_deviations(design.delta_theta):
        M = system.matrix(dev)
        L = b * he(P @ M) + he(P @ D2) + kappa_a * P
        out.append(np.linalg.eigvalsh(L)[-1] / max(np.linalg.norm(b * he(P @ M)),
                                                     np.linalg.norm(he(P @ D2) + kappa_a * P)))
    return np.array(out)


@pytest.mark.slow
def test_real_loop_design_rechecked_by_eigenvalues(real):
    """Every certificate of the real-loop design holds on the returned P and b (vertex form,
    eigenvalues, independent of the code that computed them), and kappa_b bounds the Phi term."""
    assert real.model == "real" and real.certified and real.method == "s-procedure"
    assert real.P.shape == (2 * PB.nN, 2 * PB.nN) and np.linalg.eigvalsh(real.P)[0] > 0
    assert np.all(_vertex_residuals(real, real.P, real.b, real.kappa_a) <= CERTIFICATE_RTOL)
    assert real.b >= PB.T
    # below its b the same P fails somewhere (b is the S-procedure threshold, not loose by far)
    assert np.max(_vertex_residuals(real, real.P, 0.5 * real.b, real.kappa_a)) > 0
    # kappa_b: Young's bound at the design's weight, checked as a generalized eigenvalue
    w = real.phi_weight
    nN = PB.nN
    E = np.vstack([np.zeros((nN, nN)), np.eye(nN)])
    J = np.kron(np.ones((2, 2)), np.eye(nN))
    Q = w * real.P @ E @ E.T @ real.P + np.linalg.norm(PB.A_rho, 2) ** 2 / w * J
    import scipy.linalg as sla
    assert sla.eigh(Q, real.P, eigvals_only=True)[-1] <= real.kappa_b * (1 + 1e-9)
    assert "real closed loop" in real.assumption and LEADER_ASSUMPTION in real.assumption
    assert "certified: yes" in real.summary() and len(repr(real)) < 300


def test_certified_sensitivity_of_the_real_loop_exceeds_33s():
    """The real loop's certified box (uniform profile) lies between (33)'s and the real loop's
    constant-theta limit, and its design is certified (the full S-procedure; the eigenbasis
    method, which "auto" takes for a uniform box, is tested in test_eigenbasis.py)."""
    real = certified_delta_theta(PB, profile="uniform", model="real", method="s-procedure")
    paper = certified_delta_theta(PB, profile="uniform", model="paper", design=False)
    limit = constant_theta_limit(PB, profile="uniform", model="real")
    assert real.model == "real" and real.method == "s-procedure" and real.converged
    assert real.max_delta_theta >= 0.48 > paper.max_delta_theta
    assert real.max_delta_theta <= limit.max_delta_theta
    assert real.design.certified and real.design.construction == "direct"
    design = real.design
    assert np.all(_vertex_residuals(design, design.P, design.b, design.kappa_a)
                  <= CERTIFICATE_RTOL)


def test_constant_theta_limits_by_model():
    """(33)'s etahat block loses stability at 0.2313; every vertex of the real loop stays
    Hurwitz up to delta_theta -> 1 (theta = 0 cuts the observers off)."""
    paper = constant_theta_limit(PB, profile="uniform")
    real = constant_theta_limit(PB, profile="uniform", model="real")
    assert paper.max_delta_theta == pytest.approx(0.2313, abs=1e-4) and paper.model == "paper"
    assert real.max_delta_theta > 0.99 and real.model == "real"


@pytest.mark.slow
@pytest.mark.parametrize("theta", ["corner+", "corner-", "paper", "random", "adversarial"])
def test_real_loop_design_runs_converge_and_pass_the_lyapunov_check(real, theta):
    """The real-loop design at the example's profile and kappa_a = 0.001 on the manipulators:
    corners, the paper's sinusoid, random piecewise and the adversary against its own V."""
    model = {"corner+": ConstantSensitivity(1 + PB.delta_theta),
             "corner-": ConstantSensitivity(1 - PB.delta_theta),
             "paper": paper_sensitivity(),
             "random": PiecewiseConstantSensitivity(PB.delta_theta, period=0.05, seed=1),
             "adversarial": AdversarialSensitivity()}[theta]
    with warnings.catch_warnings():
        warnings.simplefilter("error", lmi_ptc.SimulationWarning)
        r = simulate(real, robot_manipulators(), x0=X0, theta=model, t_end=PB.T, n_points=401)
    check = r.check_lyapunov_decrease()
    assert r.success and r.consensus and r.model == "real"
    assert check.ok and check.design_certified and "xi' P xi" in check.bound


def test_paper_design_does_not_decrease_along_the_real_loop(d3):
    """The pencil design certifies (33); its own V does not decrease along the real loop."""
    check = d3.real_loop_check()
    assert d3.model == "paper" and not check.holds and check.residual > 0.1
    assert check.n_vertices == 16 and "does NOT decrease" in d3.summary()


@pytest.mark.slow
def test_practical_real_loop_design():
    """Theorem 4 for the real loop: b meets both stages, (Kp) decides, the run reaches the
    neighbourhood at t_f and converges after it."""
    bad = design_real_loop(PB, kappa_a=0.001, t_f=1.98, delta=0.02, x0=X0, strict=False)
    assert not bad.certified and "Kp" in bad.failed and bad.gamma < 0
    good = design_real_loop(PB, kappa_a=100.0, t_f=1.98, delta=0.02, x0=X0)
    assert good.certified and good.gamma > 0 and good.b >= good.b_star
    assert np.all(_vertex_residuals(good, good.P, good.b, good.kappa_a) <= CERTIFICATE_RTOL)
    assert np.all(_vertex_residuals(good, good.P, good.b, good.kappa_a, constant_gain=True)
                  <= CERTIFICATE_RTOL)
    r = simulate(good, robot_manipulators(), x0=X0, theta=AdversarialSensitivity(), t_end=3.0,
                 n_points=401)
    assert r.protocol == "practical" and r.consensus and r.check_lyapunov_decrease().ok


@pytest.mark.slow
def test_practical_real_loop_constants_pinned_and_kp_decided_with_t():
    """Theorem 4 for the real loop, its numbers recomputed here: gamma = kappa_a - kappa_b T and
    kappa_a_min = kappa_b T with T = t_f + delta (not t_f), b = max(b_before, b_star) with the
    constant-gain stage holding at b_star on every vertex, V(0) = xi0' P xi0 from the initial
    states and (omega) with lambda_min(P) by numpy, for gamma in (0, 1) too (kappa_a = 68).
    kappa_a = 66 lies between kappa_b t_f and kappa_b T, so (Kp) checked with t_f would pass
    where it fails. Without initial states there is no V(0) and no radius."""
    t_f, delta = 1.98, 0.02
    for kappa_a in (66.0, 68.0, 100.0):
        d = design_real_loop(PB, kappa_a=kappa_a, t_f=t_f, delta=delta, x0=X0, strict=False)
        T = t_f + delta
        assert d.kappa_a_min == pytest.approx(d.kappa_b * T, rel=1e-12)
        assert d.gamma == pytest.approx(kappa_a - d.kappa_b * T, rel=1e-12)
        assert ("Kp" in d.failed) == (kappa_a <= d.kappa_b * T)
        assert d.b == max(d.b_before, d.b_star) and d.b_star >= T
        assert np.all(_vertex_residuals(d, d.P, d.b_star, kappa_a, constant_gain=True)
                      <= CERTIFICATE_RTOL)
        lam = (d.b / T) ** np.arange(PB.n, 0, -1, dtype=float)
        etahat = np.zeros(PB.nN)      # the observers start at zero
        xi0 = np.concatenate([etahat, ((X0[1:] - X0[0]) * lam).ravel() - etahat])
        assert d.V0 == pytest.approx(xi0 @ d.P @ xi0, rel=1e-10)
        if kappa_a == 66.0:
            assert d.kappa_b * t_f < kappa_a < d.kappa_b * T and "Kp" in d.failed
        else:
            lmin = np.linalg.eigvalsh(d.P)[0]
            radius = 2 * delta * np.sqrt(d.V0) * (delta / T) ** (d.gamma / 2) / (
                d.b * np.sqrt(lmin))
            assert d.certified and d.omega_radius == pytest.approx(radius, rel=1e-9)
            assert kappa_a == 100.0 or 0 < d.gamma < 1     # a small gamma has its radius too
    no_state = design_real_loop(PB, kappa_a=100.0, t_f=t_f, delta=delta)   # V(0) not given
    assert no_state.certified and no_state.V0 is None and no_state.omega_radius is None


def test_leader_bias_bound_and_its_warning():
    assert leader_bias_bound(0.05, 1.0) == pytest.approx(0.05 / 0.95)
    np.testing.assert_allclose(leader_bias_bound([0.0, 0.5], -2.0), [0.0, 2.0])
    with pytest.raises(SensitivityError, match="delta_theta"):
        leader_bias_bound(1.0, 1.0)


@pytest.mark.slow
def test_bad_inputs_of_the_real_loop():
    with pytest.raises(ModelError, match="model"):
        certified_delta_theta(PB, model="nope")
    with pytest.raises(ModelError, match="delta_theta"):
        design_real_loop(PB, delta_theta=1.0)
    with pytest.raises(ModelError, match="t_f and delta"):
        design_real_loop(PB, t_f=1.98)
    with pytest.raises(ModelError, match="x0"):
        design_real_loop(PB, kappa_a=100.0, t_f=1.98, delta=0.02, x0=np.zeros((4, 2)))
    with pytest.raises(ModelError, match="blocks= or P="):
        QuadraticLyapunov(blocks=(np.eye(2),), P=np.eye(2))


def test_simulator_jacobian_in_error_coordinates_is_b_M(d3):
    """The simulator's analytic Jacobian, restricted to the followers and carried into the
    error coordinates (29), is b M(Theta) of the real loop (the D2 part comes from the time
    scaling of Lambda_r, not from the Jacobian)."""
    from lmi_ptc.simulation.closed_loop import ClosedLoop, GainSchedule
    theta = np.array([1.0, 1.08, 0.91, 1.0, 1.05])
    N, n, nN = PB.N, PB.n, PB.nN
    gain = GainSchedule(d3.b, PB.T)
    loop = ClosedLoop(d3, IntegratorChain(n, N), ConstantSensitivity(theta), "output_feedback",
                      gain, None)
    tau = 0.4
    J = loop.jac_dense(tau, np.zeros(loop.size))
    m = (N + 1) * n
    followers = np.r_[n:m, m + n:2 * m]                       # x_1..x_N, then xhat_1..xhat_N
    Jf = J[np.ix_(followers, followers)]
    lam = np.tile((d3.b * gain.at(tau)[1]) ** np.arange(n, 0, -1, dtype=float), N)
    L, Z = np.diag(lam), np.zeros((nN, nN))
    T = np.block([[Z, L], [L, -L]])                           # [etahat; eps] = T [x; xhat]
    expected = d3.b * RealErrorSystem(PB, np.abs(theta[1:] - 1)).matrix(theta[1:] - 1)
    np.testing.assert_allclose(T @ Jf @ np.linalg.inv(T), expected, rtol=1e-9,
                               atol=1e-9 * np.abs(expected).max())


@pytest.mark.slow
def test_real_loop_design_without_nonlinearity_has_kappa_b_zero():
    """rho = 0: Phi vanishes, kappa_b = 0 and no Young certificate is needed; the run's V decays
    at the rate kappa_a along the real loop."""
    linear = PB.replace(rho=0.0)
    d = design_real_loop(linear, kappa_a=0.5)
    assert d.certified and d.kappa_b == 0.0 and "kappa_b_young" not in d.certificates
    r = simulate(d, IntegratorChain(PB.n, PB.N), x0=X0, theta=AdversarialSensitivity(),
                 t_end=PB.T, n_points=301)
    assert r.consensus and r.check_lyapunov_decrease().ok


@pytest.mark.slow
def test_practical_run_metrics_recomputed_from_the_arrays():
    """The post-run metrics of a practical real-loop run, recomputed from the run's own arrays:
    the tracking and observer errors at the sample t = t_f, the (omega) radius with this run's
    V(0) (numpy's lambda_min of P) and whether the error at t_f is within it."""
    d = design_real_loop(PB, kappa_a=68.0, t_f=1.98, delta=0.02, x0=X0, strict=False)
    run = simulate(d, IntegratorChain(2, 4), x0=X0, theta=1.02, t_end=3.0, method="expm")
    m = run.metrics
    (j,) = np.flatnonzero(run.t == d.t_f)                    # t_f is a sample of every run
    tracking = np.linalg.norm(run.x[j, 1:] - run.x[j, :1], axis=1).max()
    observer = np.linalg.norm(run.x[j] - run.xhat[j], axis=1).max()
    assert m["tracking_error_at_tf"] == pytest.approx(tracking, rel=1e-12)
    assert m["observer_error_at_tf"] == pytest.approx(observer, rel=1e-12)
    lmin = np.linalg.eigvalsh(d.P)[0]
    radius = 2 * d.delta * np.sqrt(run.V[0]) * (d.delta / PB.T) ** (d.gamma / 2) / (
        d.b * np.sqrt(lmin))
    assert 0 < d.gamma < 1 and m["omega_radius_run"] == pytest.approx(radius, rel=1e-9)
    assert m["omega_radius"] == d.omega_radius and m["within_omega"] == (tracking <= radius)
    assert m["V0"] == run.V[0] and m["t_f"] == d.t_f
