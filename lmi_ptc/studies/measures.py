"""The measures of a sweep: named functions of a configuration's context.

A context holds the configuration's problem and design options and, computed
once on demand, its Theorem 3 design; a measure maps it to one value. The
measures that depend on the problem only (direct LMI, constant-theta limit) are
cached per process, so a grid over design options computes them once.
"""

import json
import time

import numpy as np

from .empirical import default_x0, empirical_delta_theta_limit

__all__ = ["MEASURES", "DEFAULT_DESIGN", "clear_problem_cache"]

DEFAULT_DESIGN = {"c1": 0.9, "kappa_a": 0.001, "margin": 0.1, "objective": "allowable",
                  "method": "decomposed"}


def _design(ctx):
    if "design" not in ctx:
        from ..design import design_output_feedback
        opts = ctx["options"]
        t0 = time.perf_counter()
        ctx["design"] = design_output_feedback(ctx["problem"], c1=opts["c1"],
                                               kappa_a=opts["kappa_a"],
                                               margin=opts["margin"], objective=opts["objective"],
                                               method=opts["method"], strict=False)
        ctx["design_time"] = time.perf_counter() - t0
    return ctx["design"]


def _m_attr(name):
    def measure(ctx):
        return getattr(_design(ctx), name)
    measure.__name__ = name
    return measure


def _m_allowable_exact(ctx):
    """``max_k delta_theta_k`` allowed by the exact condition along the problem's profile; a
    profile of zeros has no direction, so the uniform profile is used (as the robust measures
    do), along which the exact bound is the spectral one, ``1/||Pc Ag||_2``."""
    d = _design(ctx)
    dmax = float(d.problem.delta_theta.max())
    if dmax == 0.0:  # the scale of a zero profile is unbounded (inf); inf * 0 means nothing
        return float(d.delta_theta_bound_spectral)
    return float(d.delta_theta_scale_exact * dmax)


def _m_solver_time(ctx):
    d = _design(ctx)
    return d.synthesis.solve_time if d.synthesis is not None else 0.0


def _m_design_time(ctx):
    _design(ctx)
    return ctx["design_time"]


#: Per-process cache of the measures that depend on the problem only (not on
#: the design options): a grid over c1 or the margin computes them once.
_PROBLEM_CACHE = {}


def clear_problem_cache():
    """Forget the cached problem-only measures."""
    _PROBLEM_CACHE.clear()


def _problem_key(problem):
    return json.dumps(problem.to_dict(), sort_keys=True)


def _cached(name, problem, compute):
    key = (name, _problem_key(problem))
    if key not in _PROBLEM_CACHE:
        _PROBLEM_CACHE[key] = compute()
    return _PROBLEM_CACHE[key]


def _m_direct_lmi(ctx):
    from ..robust import certified_delta_theta
    pb = ctx["problem"]
    return _cached("direct_lmi", pb, lambda: float(certified_delta_theta(pb).max_delta_theta))


def _m_constant_theta(ctx):
    from ..robust import constant_theta_limit
    pb = ctx["problem"]
    return _cached("constant_theta_limit", pb,
                   lambda: float(constant_theta_limit(pb).max_delta_theta))


def _m_direct_lmi_real(ctx):
    from ..robust import certified_delta_theta
    pb = ctx["problem"]
    return _cached("direct_lmi_real", pb, lambda: float(
        certified_delta_theta(pb, model="real", design=False).max_delta_theta))


def _m_constant_theta_real(ctx):
    from ..robust import constant_theta_limit
    pb = ctx["problem"]
    return _cached("constant_theta_limit_real", pb,
                   lambda: float(constant_theta_limit(pb, model="real").max_delta_theta))


def _real_design(ctx):
    if "real_design" not in ctx:
        from ..robust import design_real_loop
        ctx["real_design"] = design_real_loop(ctx["problem"], kappa_a=ctx["options"]["kappa_a"],
                                              strict=False)
    return ctx["real_design"]


def _m_b_real(ctx):
    return float(_real_design(ctx).b)


def _m_real_loop_residual(ctx):
    return float(_design(ctx).real_loop_check().residual)


def _m_empirical(ctx):
    return float(empirical_delta_theta_limit(_design(ctx)).upper)


def _m_empirical_real(ctx):
    return float(empirical_delta_theta_limit(_real_design(ctx)).upper)


def _m_error_tf(ctx):
    """Tracking error at the end of the Theorem 3 run (paper sensitivity model, linear plant)."""
    from ..simulation import IntegratorChain, SinusoidalSensitivity, simulate
    d = _design(ctx)
    pb = d.problem
    amplitudes = np.concatenate([[0.0], pb.delta_theta
                                 * np.where(np.arange(pb.N) % 2 == 0, 1.0, -1.0)])
    r = simulate(d, IntegratorChain(pb.n, pb.N), x0=default_x0(pb),
                 theta=SinusoidalSensitivity(amplitudes), t_end=pb.T, lyapunov=False,
                 n_points=101)
    return float(r.metrics["tracking_error_final"])


#: name -> function(context) -> value. The context holds the problem, the
#: design options and (computed once, on demand) the Theorem 3 design and the real-loop
#: design. Every measure is of the paper's error system (33) unless its name ends in
#: ``_real`` (the closed loop that runs); the empirical limits simulate the real loop.
#: The bounds "along the profile" (allowable_exact, direct_lmi, constant_theta_limit and their
#: _real forms) take the uniform profile when delta_theta is zero for every follower; for
#: allowable_exact that is ``allowable_spectral``.
MEASURES = {
    "c": _m_attr("c"),
    "b": _m_attr("b"),
    "kappa_b": _m_attr("kappa_b"),
    "delta_Ac": _m_attr("delta_Ac"),
    "delta_A0": _m_attr("delta_A0"),
    "certified": _m_attr("certified"),
    "allowable_frobenius": _m_attr("delta_theta_bound"),
    "allowable_spectral": _m_attr("delta_theta_bound_spectral"),
    "allowable_exact": _m_allowable_exact,
    "direct_lmi": _m_direct_lmi,
    "constant_theta_limit": _m_constant_theta,
    "empirical_limit": _m_empirical,
    # the real closed loop (docs/conventions.md §8): its certified box and necessary limit, the
    # least b of its certified design, that design's empirical limit (the adversary against its
    # V), and whether the Theorem 3 design's own V decreases along it (residual <= 0)
    "direct_lmi_real": _m_direct_lmi_real,
    "constant_theta_limit_real": _m_constant_theta_real,
    "b_real": _m_b_real,
    "empirical_limit_real": _m_empirical_real,
    "real_loop_residual": _m_real_loop_residual,
    "error_tf": _m_error_tf,
    "solver_time": _m_solver_time,
    "design_time": _m_design_time,
}


