"""The post-run phases of a simulation, pinned on hand-made trajectories: the warning of a leader
that leaves the case the certificates cover (check_leader: when it fires, the bias bound and
the numbers it names) and the (omega) radius of a run (omega_radius_of_run), against values
computed here by hand or with numpy."""

import dataclasses
from types import SimpleNamespace
import warnings

import numpy as np
import pytest
import scipy.linalg as sla

from lmi_ptc import design_practical
from lmi_ptc.error_systems import leader_bias_bound
from lmi_ptc.examples import paper_problem
from lmi_ptc.exceptions import SimulationWarning
from lmi_ptc.inequalities import omega_radius
from lmi_ptc.simulation.metrics import check_leader, omega_radius_of_run
from lmi_ptc.tolerances import LEADER_REST_RTOL, SENSITIVITY_ATOL

# three samples of a leader and three followers (n = 2): the leader's first state moves
# 0 -> 0.5 -> 2; the followers' deviations |theta_k - 1| peak at different samples:
# follower 1 at 0.3 (first sample only), follower 2 at 0.1, follower 3 at 0.05 (last only)
LEADER = np.array([0.0, 0.5, 2.0])
DEVIATIONS = np.array([[0.3, 0.1, 0.0], [0.0, 0.1, 0.0], [0.0, 0.1, 0.05]])


def _trajectory(leader=LEADER, deviations=DEVIATIONS, followers=1.0):
    M = len(leader)
    X = np.full((M, 4, 2), float(followers))
    X[:, 0, 0], X[:, 0, 1] = leader, 0.0
    theta = np.ones((M, 4))
    theta[:, 1:] = 1.0 + np.asarray(deviations, dtype=float)
    return SimpleNamespace(X=X, theta=theta)


def _leader_warning(traj, observer=True):
    """The message of check_leader's warning, or None."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_leader(SimpleNamespace(observer=observer), traj, stacklevel=2)
    messages = [str(w.message) for w in caught if issubclass(w.category, SimulationWarning)]
    assert len(messages) <= 1
    return messages[0] if messages else None


def test_a_moving_leader_warns_with_the_bias_bound_of_each_follower_s_largest_deviation():
    message = _leader_warning(_trajectory())
    # by hand: the largest deviation of each follower (0.3, 0.1, 0.05), at the last x_0,1 = 2
    bound = max(2.0 * d / (1.0 - d) for d in (0.3, 0.1, 0.05))
    assert bound == pytest.approx(max(leader_bias_bound([0.3, 0.1, 0.05], 2.0)))
    assert f"= {bound:.3g} " in message
    assert "|x_0,1| up to 2)" in message and "|theta_k - 1| up to 0.3)" in message
    assert _leader_warning(_trajectory(), observer=False) is None   # state feedback: no theta


def test_no_warning_for_a_leader_at_rest_or_exact_sensors():
    assert _leader_warning(_trajectory(leader=np.zeros(3))) is None
    assert _leader_warning(_trajectory(deviations=np.zeros((3, 3)))) is None
    # everything zero: at rest (0 <= LEADER_REST_RTOL * 0)
    assert _leader_warning(_trajectory(leader=np.zeros(3), followers=0.0)) is None
    # one follower off is enough
    one_off = np.zeros((3, 3))
    one_off[1, 0] = 10 * SENSITIVITY_ATOL
    assert _leader_warning(_trajectory(deviations=one_off)) is not None
    assert _leader_warning(_trajectory(deviations=one_off / 100)) is None   # 0.1 SENSITIVITY_ATOL


def test_at_rest_is_relative_to_the_run_s_largest_state():
    largest = 2.0                                   # the followers' states
    at_rest = _trajectory(leader=np.full(3, 0.5 * LEADER_REST_RTOL * largest), followers=largest)
    moving = _trajectory(leader=np.full(3, 10 * LEADER_REST_RTOL * largest), followers=largest)
    assert _leader_warning(at_rest) is None and _leader_warning(moving) is not None
    tiny = _trajectory(leader=1e-12 * LEADER, followers=1e-12)   # the same run scaled by 1e-12
    assert _leader_warning(tiny) is not None


def test_a_deviation_of_one_makes_the_bias_unbounded():
    deviations = DEVIATIONS.copy()
    deviations[2, 0] = 1.0                          # theta_1 = 2 at the last sample
    message = _leader_warning(_trajectory(deviations=deviations))
    assert "= inf " in message and "|theta_k - 1| up to 1)" in message


@pytest.fixture(scope="module")
def practical():
    """A Theorem 4 design with gamma = 4 (kappa_a 4 above kappa_b T), whose (omega) radius does
    not underflow (at kappa_a = 2e6, gamma = 2.4e5 and the radius is 0.0)."""
    options = dict(c1=0.9, t_f=1.98, delta=0.02)
    far = design_practical(paper_problem(), kappa_a=2e6, **options)
    return design_practical(paper_problem(), kappa_a=far.kappa_a - far.gamma + 4.0, **options)


@pytest.mark.parametrize("c_scale", [1.0, 1e-9], ids=["Pc's end", "c P0's end"])
def test_the_omega_radius_of_a_run_uses_the_smallest_eigenvalue_of_blockdiag_pc_c_p0(
        practical, c_scale):
    # P0 scaled so that lambda_min(P0) is far from 1 (c lambda_min and c / lambda_min differ),
    # its smallest eigenvalue halved so that it is simple (P0's blocks repeat it N times)
    w, U = np.linalg.eigh(14.0 * practical.P0)
    P0 = 14.0 * practical.P0 - 0.5 * w[0] * np.outer(U[:, 0], U[:, 0])
    design = dataclasses.replace(practical, c=practical.c * c_scale, P0=P0)
    lam = np.linalg.eigvalsh(design.P0)
    assert abs(lam[0] - 1.0) > 0.5 and lam[1] > 1.5 * lam[0]
    lmin = np.linalg.eigvalsh(sla.block_diag(design.Pc, design.c * design.P0))[0]
    which = (np.linalg.eigvalsh(design.Pc)[0] < design.c * np.linalg.eigvalsh(design.P0)[0])
    assert which == (c_scale == 1.0)                # each end is the smaller one once
    V0 = 3.7
    by_hand = (2 * design.delta * np.sqrt(V0) * (design.delta / design.problem.T)
               ** (design.gamma / 2) / (design.b * np.sqrt(lmin)))
    assert by_hand > 0 and omega_radius_of_run(design, V0) == pytest.approx(by_hand, rel=1e-9)
    assert by_hand == pytest.approx(omega_radius(design.delta, design.problem.T, design.gamma,
                                                 design.b, V0, lmin), rel=1e-12)


def test_the_metrics_of_a_run_are_its_arrays_first_and_last_samples(paper_design, paper):
    from lmi_ptc.examples import paper_initial_state
    from lmi_ptc.simulation import IntegratorChain, simulate
    run = simulate(paper_design, IntegratorChain(paper.n, paper.N), x0=paper_initial_state(),
                   t_end=0.5, n_points=21)
    m = run.metrics
    assert m["t_final"] == run.t[-1] == pytest.approx(0.5) and run.t[-2] < 0.49
    assert m["tracking_error_initial"] == run.tracking_error[0]
    assert m["tracking_error_final"] == run.tracking_error[-1] != run.tracking_error[-2]
    assert m["observer_error_final"] == run.observer_error[-1] != run.observer_error[-2]
    assert m["observer_error_peak"] == run.observer_error.max()
    assert m["V0"] == run.V[0] and m["V_final"] == run.V[-1] != run.V[-2]
    assert m["peak_abs_u"] == np.abs(run.u).max() > 0
    assert m["t_f"] is None and m["tracking_error_at_tf"] is None   # Theorem 3: no t_f


@pytest.fixture(scope="module")
def near_kp():
    """A real-loop practical design just above its (Kp) boundary (kappa_b T = 68.8): small gamma,
    so its (omega) radius is large enough for a run to resolve."""
    import lmi_ptc
    return lmi_ptc.design_real_loop(paper_problem(), kappa_a=72.0, t_f=1.98, delta=0.02)


def test_the_omega_check_needs_a_radius_the_run_s_atol_resolves(near_kp):
    from lmi_ptc.examples import paper_initial_state
    from lmi_ptc.simulation import IntegratorChain, simulate
    run = [simulate(near_kp, IntegratorChain(2, 4), x0=paper_initial_state(), t_end=near_kp.t_f,
                    n_points=41, atol=atol) for atol in (1e-9, [1e-9, 1e-2])]
    fine, coarse = (r.metrics for r in run)
    assert run[0].t[-1] == near_kp.t_f and fine["tracking_error_at_tf"] is not None  # ends at t_f
    radius = fine["omega_radius_run"]
    assert 1e-6 < radius < 1e-2                     # between the coarse run's two atol
    assert fine["within_omega"] is (fine["tracking_error_at_tf"] <= radius) is True
    assert coarse["omega_radius_run"] == pytest.approx(radius)
    assert coarse["within_omega"] is None           # its largest atol (1e-2) cannot resolve it
