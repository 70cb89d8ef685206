"""What a run tells after it ends: its metrics, the decay bound it is checked against, whether
the agents reached consensus, and whether the leader left the case the certificates cover
(internal: the run driver's post-run phases)."""

import warnings

import numpy as np

from ..design import OutputFeedbackDesign
from ..error_systems import leader_bias_bound
from ..exceptions import SimulationWarning
from ..inequalities import omega_radius
from ..tolerances import CONSENSUS_RTOL, LEADER_REST_RTOL, SENSITIVITY_ATOL

__all__ = ["check_leader", "consensus", "decay_bound", "omega_radius_of_run", "run_metrics"]


def check_leader(inputs, traj, stacklevel):
    """Warn when the leader's first state is not identically zero while some theta_k != 1:
    exact consensus is then impossible (docs/conventions.md §8)."""
    if not inputs.observer:
        return
    x01 = float(np.abs(traj.X[:, 0, 0]).max())
    deviation = np.abs(traj.theta[:, 1:] - 1.0).max(axis=0)
    at_rest = x01 <= LEADER_REST_RTOL * float(np.abs(traj.X).max())
    if at_rest or not np.any(deviation > SENSITIVITY_ATOL):
        return
    below_one = deviation[deviation < 1.0]
    bound = (np.max(leader_bias_bound(below_one, float(traj.X[-1, 0, 0])))
             if below_one.size == deviation.size else np.inf)
    warnings.warn(
        f"the leader's first state is not identically zero (|x_0,1| up to {x01:.3g}) while "
        f"theta_k != 1 (|theta_k - 1| up to {deviation.max():.3g}): exact consensus is "
        "impossible, the followers settle near x_0,1 / theta_k, and the certificates (of the "
        "leader at rest at the origin) do not cover this run; for constant theta the bias at "
        f"the end is bounded by |x_0,1| dtheta_k / (1 - dtheta_k) = {bound:.3g} "
        "(docs/conventions.md §8, lmi_ptc.error_systems.leader_bias_bound)",
        SimulationWarning, stacklevel=stacklevel)


def consensus(traj):
    """(reached, tolerance): the final tracking error against CONSENSUS_RTOL times the initial."""
    e0, e1 = float(traj.tracking[0]), float(traj.tracking[-1])
    tol = CONSENSUS_RTOL * (e0 if e0 > 0 else 1.0)
    return bool(np.isfinite(e1) and e1 <= tol), tol


def decay_bound(inputs):
    """(kappa decay, kappa growth, label) of the bound dV/dtau <= -(ka - kb/alpha) V checked."""
    design = inputs.design
    if inputs.kind == "state_feedback":
        return (float(design.kappa_0), float(design.kappa_1),
                "(dV-2): dV_c/dtau <= -(kappa_0 - kappa_1/alpha) V_c, V_c = eta' Pc eta (12)")
    V = "V of (35)" if not design.lyapunov.full else "V = xi' P xi (a real-loop certificate)"
    if inputs.kind == "output_feedback":
        label = f"(dV-final): dV/dtau <= -(kappa_a - kappa_b/alpha) V, {V}"
    else:
        label = ("(75)/(dV-O-2): dV/dtau <= -(kappa_a - kappa_b/alpha_0) V, alpha_0 of "
                 f"(alpha0-t), {V}")
    return float(design.kappa_a), float(design.kappa_b), label


def omega_radius_of_run(design, V0):
    """The radius of Omega, (omega), with this run's ``V(0)`` (Theorem 4)."""
    if isinstance(design, OutputFeedbackDesign):   # min(lambda_min(Pc), c lambda_min(P0))
        lmin = min(np.linalg.eigvalsh(design.Pc)[0],
                   float(design.c) * np.linalg.eigvalsh(design.P0)[0])
    else:
        lmin = design.lyapunov.lambda_min()
    return omega_radius(design.delta, design.problem.T, float(design.gamma), float(design.b),
                        V0, lmin)


def _optional(values, i):
    """``float(values[i])``, or None without values."""
    return None if values is None else float(values[i])


def run_metrics(inputs, traj, lyapunov):
    """SimulationResult.metrics."""
    design, practical = inputs.design, inputs.kind == "practical"
    tracking, obs_err = traj.tracking, traj.observer_error
    tf = float(design.t_f) if practical else None
    t_final = float(traj.t[-1])
    V = traj.V if lyapunov else None
    metrics = {"T": inputs.problem.T, "t_f": tf, "t_final": t_final,
               "tracking_error_initial": float(tracking[0]),
               "tracking_error_final": float(tracking[-1]),
               "tracking_error_at_tf": None,
               "peak_abs_u": float(np.max(np.abs(traj.u))) if traj.u.size else 0.0,
               "observer_error_peak": None if obs_err is None else float(obs_err.max()),
               "observer_error_final": _optional(obs_err, -1),
               "observer_error_at_tf": None,
               "V0": _optional(V, 0), "V_final": _optional(V, -1),
               "omega_radius": None, "omega_radius_run": None, "within_omega": None}
    if tf is not None and t_final >= tf:
        j = int(np.argmin(np.abs(traj.t - tf)))
        metrics["tracking_error_at_tf"] = float(tracking[j])
        metrics["observer_error_at_tf"] = float(obs_err[j])
    if practical:
        radius = design.omega_radius
        metrics["omega_radius"] = None if radius is None else float(radius)
        gamma = float(design.gamma)
        if lyapunov and np.isfinite(gamma) and gamma > 0:
            metrics["omega_radius_run"] = omega_radius_of_run(design, traj.V[0])
            # a radius below the integrator's absolute accuracy cannot be checked by this run
            resolvable = metrics["omega_radius_run"] > float(np.max(inputs.atol))
            if metrics["tracking_error_at_tf"] is not None and resolvable:
                metrics["within_omega"] = bool(metrics["tracking_error_at_tf"]
                                               <= metrics["omega_radius_run"])
    return metrics
