"""Inputs and timing rows of the simulation benchmarks (``benchmarks/bench_simulate.py``,
``benchmarks/bench_scale.py``)."""

import time

import numpy as np

from .plants import IntegratorChain
from .run import simulate
from .sensitivity import PAPER_SENSITIVITY_FREQUENCY, SinusoidalSensitivity

__all__ = ["benchmark_inputs", "benchmark_row"]


def benchmark_inputs(design, seed=0):
    """The benchmark runs' plant, initial state and sensitivity for a design's problem.

    A linear plant (:class:`~lmi_ptc.simulation.IntegratorChain` without F), the leader at
    rest at the origin, followers' initial states uniform in [-1, 1] (seeded),
    ``theta_k = 1 + kappa_k |sin(10 t)|`` with ``|kappa_k| = delta_theta_k / 2``
    of alternating signs.

    Returns
    -------
    plant : IntegratorChain
    x0 : (N + 1, n) ndarray
    theta : SinusoidalSensitivity
    """
    pb = design.problem
    N, n = pb.N, pb.n
    x0 = np.zeros((N + 1, n))
    x0[1:] = np.random.default_rng(seed).uniform(-1.0, 1.0, size=(N, n))
    signs = np.where(np.arange(N) % 2 == 0, 1.0, -1.0)
    theta = SinusoidalSensitivity(np.concatenate([[0.0], 0.5 * pb.delta_theta * signs]),
                                  frequency=PAPER_SENSITIVITY_FREQUENCY)
    return IntegratorChain(n, N), x0, theta


def benchmark_row(design, *, t_end=5.0, plant=None, x0=None, theta=None, seed=0, **kwargs):
    """Time one :func:`~lmi_ptc.simulation.simulate` run, for benchmark tables
    (``benchmarks/bench_simulate.py``, ``benchmarks/bench_scale.py``).

    Defaults for plant, x0 and theta: :func:`benchmark_inputs` (with ``seed``).

    Returns
    -------
    dict
        ``table = "simulation"``, N, n, t_end, ``time_s`` (also under
        ``"time (s)"``), ``peak_mb`` (max RSS of the process, also ``"peak MB"``),
        stop_reason, method, nfev, njev, ``integration_s`` and ``model_s``
        (``info["integration_time"]``, ``info["model_time"]``), n_samples,
        tracking errors.
    """
    import resource   # Unix only: imported where it is needed

    pb = design.problem
    default_plant, default_x0, default_theta = benchmark_inputs(design, seed)
    plant = default_plant if plant is None else plant
    x0 = default_x0 if x0 is None else x0
    theta = default_theta if theta is None else theta
    t0 = time.perf_counter()
    res = simulate(design, plant, x0=x0, theta=theta, t_end=t_end, **kwargs)
    dt = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0   # kB -> MB
    info, metrics = res.info, res.metrics
    return {"table": "simulation", "N": pb.N, "n": pb.n, "protocol": res.protocol,
            "t_end": float(t_end), "time_s": dt, "time (s)": dt, "peak_mb": peak, "peak MB": peak,
            "stop_reason": res.stop_reason, "t_stop": res.t_stop, "method": info["method"],
            "nfev": info["nfev"], "njev": info["njev"], "integration_s": info["integration_time"],
            "model_s": info["model_time"], "n_samples": int(res.t.size),
            "tracking_error_initial": metrics["tracking_error_initial"],
            "tracking_error_final": metrics["tracking_error_final"],
            "peak_abs_u": metrics["peak_abs_u"]}
