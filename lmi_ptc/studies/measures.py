"""The measures of a sweep: named functions of a configuration's context.

A context holds the configuration's problem and design options and, computed
once on demand, its Theorem 3 design; a measure maps it to one value. The
measures that do not depend on Theorem 3's options are cached per process, keyed on what they
read: the direct LMI and the constant-theta limit on the network, K, G, the profile, the model
and the LMI's form (not T or rho); the real loop's least b on the network, K, G, the profile
and kappa_a (searched once for every T >= ``REAL_B_FLOOR``: :func:`_m_b_real`); the real-loop
design's empirical limit on the same and T (its runs read no rho). A grid over c1, the margin
or rho computes them once, a grid over T the least b once.
"""

import json
import time

import numpy as np

from .._validation import one_of
from ..design.certificates import holds
from ..tolerances import REAL_B_FLOOR
from .empirical import default_x0, empirical_delta_theta_limit

__all__ = ["MEASURES", "MEASURE_INFO", "CAPPED", "capped_column", "DEFAULT_DESIGN",
           "ROBUST_METHODS", "robust_method_for", "clear_problem_cache"]

#: The options of a row that no axis sets: the Theorem 3 design's and the direct LMI's form.
DEFAULT_DESIGN = {"c1": 0.9, "kappa_a": 0.001, "margin": 0.1, "objective": "allowable",
                  "method": "decomposed", "robust_method": "auto"}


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


#: The forms of the direct robust LMI a study may ask for (``robust_method``); ``"auto"`` is
#: :func:`robust_method_for`'s choice.
ROBUST_METHODS = ("auto", "vertices", "s-procedure", "eigenbasis")


def robust_method_for(method):
    """The form of the direct robust LMI a study's ``robust_method`` stands for, checked:
    ``"auto"`` is passed on to the library, which resolves it per problem
    (:func:`lmi_ptc.robust.common.resolve_method`): the eigenbasis method for a uniform box
    (one small LMI per eigenvalue of Lbar, exact for it), the S-procedure for another box while
    its LMI is small, the eigenbasis method through the uniform box of the largest entry beyond.
    The vertices are exact for quadratic stability; a study that needs the exact limit of a box
    that is not uniform asks for ``"vertices"`` (``VERTEX_N_LIMIT`` bounds them).
    """
    from ..robust.common import resolve_method
    return resolve_method(one_of(method, "robust_method", ROBUST_METHODS))


#: Per-process cache of the measures that depend on part of the problem only (not on the
#: design options): a grid over c1 or the margin computes them once.
_PROBLEM_CACHE = {}

#: The problem fields the direct LMI and the constant-theta limit read: Ac (n, the network, K),
#: Ag and the uncertainty factors (G) and the box's direction (delta_theta); neither T nor rho
#: enters the quadratic-stability test or the vertex matrices.
_ROBUST_FIELDS = ("n", "network", "K", "G", "delta_theta")


def clear_problem_cache():
    """Forget the cached problem-only measures."""
    _PROBLEM_CACHE.clear()


def _robust_key(problem):
    fields = problem.to_dict()
    return json.dumps({k: fields[k] for k in _ROBUST_FIELDS}, sort_keys=True)


def _cached(key, compute):
    if key not in _PROBLEM_CACHE:
        _PROBLEM_CACHE[key] = compute()
    return _PROBLEM_CACHE[key]


def _direct_lmi(ctx, model):
    """The CertifiedSensitivity of the direct LMI (its max_delta_theta is the measure)."""
    from ..robust import certified_delta_theta
    pb = ctx["problem"]
    method = robust_method_for(ctx["options"]["robust_method"])
    # design=False: the certified scale does not depend on the design built at it (nor on T)
    return _cached(("direct_lmi", model, method, _robust_key(pb)),
                   lambda: certified_delta_theta(pb, method=method, model=model, design=False))


def _constant_theta(ctx, model):
    """The ConstantThetaLimit (its max_delta_theta is the measure)."""
    from ..robust import constant_theta_limit
    pb = ctx["problem"]
    return _cached(("constant_theta_limit", model, _robust_key(pb)),
                   lambda: constant_theta_limit(pb, model=model))


def _m_direct_lmi(ctx):
    return float(_direct_lmi(ctx, "paper").max_delta_theta)


def _m_constant_theta(ctx):
    return float(_constant_theta(ctx, "paper").max_delta_theta)


def _m_direct_lmi_real(ctx):
    return float(_direct_lmi(ctx, "real").max_delta_theta)


def _m_constant_theta_real(ctx):
    return float(_constant_theta(ctx, "real").max_delta_theta)


def _real_design(ctx):
    if "real_design" not in ctx:
        from ..robust import design_real_loop
        ctx["real_design"] = design_real_loop(ctx["problem"], kappa_a=ctx["options"]["kappa_a"],
                                              strict=False)
    return ctx["real_design"]


def _real_b_search(ctx):
    """The real-loop design searched from ``b >= floor = min(T, REAL_B_FLOOR)``, one per
    process for all the rows that differ in T (at or above the floor), rho or Theorem 3's
    options only: the real loop's robust decay LMI contains neither T nor rho."""
    from ..robust import design_real_loop
    pb, kappa_a = ctx["problem"], ctx["options"]["kappa_a"]
    floor = min(pb.T, REAL_B_FLOOR)
    return _cached(("b_real_search", floor, kappa_a, _robust_key(pb)), lambda: design_real_loop(
        pb.replace(T=floor), kappa_a=kappa_a, strict=False))


def _m_b_real(ctx):
    """The least b >= T of the real loop's robust decay LMI: the shared search's b when it is at
    least T; otherwise T, rechecked on the search's P at b = T (the certified b form an interval
    [b_min, inf)), with the row's own search as the fallback should that recheck fail."""
    search, T = _real_b_search(ctx), ctx["problem"].T
    if search.P is None or search.b >= T:
        return float(search.b)   # NaN: no b in [floor, B_MAX] is certified, so none in [T, B_MAX]
    if holds("robust_decay", search.residual_at(T)):
        return float(T)
    return float(_real_design(ctx).b)


def _m_real_loop_residual(ctx):
    return float(_design(ctx).real_loop_check().residual)


def _empirical(ctx):
    if "empirical" not in ctx:
        ctx["empirical"] = empirical_delta_theta_limit(_design(ctx))
    return ctx["empirical"]


def _empirical_real(ctx):
    """The real-loop design's empirical limit: its runs (linear chains, the design's b and P, T)
    read neither rho nor Theorem 3's options."""
    pb = ctx["problem"]
    key = ("empirical_limit_real", pb.T, ctx["options"]["kappa_a"], _robust_key(pb))
    return _cached(key, lambda: empirical_delta_theta_limit(_real_design(ctx)))


def _m_empirical(ctx):
    return float(_empirical(ctx).upper)


def _m_empirical_real(ctx):
    return float(_empirical_real(ctx).upper)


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




def capped_column(name):
    """The table column that says whether measure ``name`` is capped (:data:`CAPPED`)."""
    return f"{name}_capped"


#: name -> function(context) -> bool for the measures whose value can be the end of their search
#: range rather than a limit: the row's column ``capped_column(name)`` (figures mark those
#: points). The direct LMIs and the constant-theta limits are capped as their results say
#: (``capped``: no failure before ``delta_theta -> 1``, the end of the allowed range); the
#: empirical limits (inf) when the first trial, at ``upper_start``, converged.
CAPPED = {
    "direct_lmi": lambda ctx: bool(_direct_lmi(ctx, "paper").capped),
    "direct_lmi_real": lambda ctx: bool(_direct_lmi(ctx, "real").capped),
    "constant_theta_limit": lambda ctx: bool(_constant_theta(ctx, "paper").capped),
    "constant_theta_limit_real": lambda ctx: bool(_constant_theta(ctx, "real").capped),
    "empirical_limit": lambda ctx: not np.isfinite(_empirical(ctx).upper),
    "empirical_limit_real": lambda ctx: not np.isfinite(_empirical_real(ctx).upper),
}


#: name -> (label, unit, description) of every measure: readable names for plots and docs. The
#: label is short enough for an axis; the unit is "" for a dimensionless value.
MEASURE_INFO = {
    "c": ("c", "", "Theorem 3's constant c, (c)"),
    "b": ("gain b", "", "Theorem 3's gain b = max(b_pencil, T), (b)"),
    "kappa_b": ("kappa_b", "", "the decay rate kappa_b of (kappa-1)"),
    "delta_Ac": ("delta_Ac", "", "(59-A) for Pc"),
    "delta_A0": ("delta_A0", "", "(59-A) for P0"),
    "certified": ("certified", "", "every certificate of the Theorem 3 design holds"),
    "allowable_frobenius": ("allowable delta_theta (Frobenius)", "",
                            "the paper's bound 1 / |Pc Ag|_F, (allowable)"),
    "allowable_spectral": ("allowable delta_theta (spectral)", "", "1 / ||Pc Ag||_2"),
    "allowable_exact": ("allowable delta_theta (exact)", "",
                        "max_k delta_theta_k allowed by the exact condition of (49-2) along the "
                        "profile"),
    "direct_lmi": ("certified delta_theta (direct LMI)", "",
                   "largest max_k delta_theta_k certified by the direct robust LMI of (33)"),
    "constant_theta_limit": ("constant-theta limit", "",
                             "largest max_k delta_theta_k with every vertex of (33)'s etahat "
                             "block Hurwitz (necessary)"),
    "empirical_limit": ("empirical delta_theta limit", "",
                        "least max_k delta_theta_k at which an adversarial simulation of the "
                        "design diverges (upper end)"),
    "direct_lmi_real": ("certified delta_theta (direct LMI, real loop)", "",
                        "largest max_k delta_theta_k certified by the direct robust LMI of the "
                        "real loop"),
    "constant_theta_limit_real": ("constant-theta limit (real loop)", "",
                                  "largest max_k delta_theta_k with every vertex of the real "
                                  "loop Hurwitz (necessary)"),
    "b_real": ("gain b (real loop)", "", "the least b of the certified real-loop design"),
    "empirical_limit_real": ("empirical delta_theta limit (real loop)", "",
                             "the real-loop design's empirical limit (upper end)"),
    "real_loop_residual": ("real-loop residual", "",
                           "the Theorem 3 design's V along the real loop (<= 0: it decreases)"),
    "error_tf": ("tracking error at T", "",
                 "tracking error at the end of the Theorem 3 run (linear plant)"),
    "solver_time": ("solver time", "s", "Clarabel's time for the Theorem 3 synthesis"),
    "design_time": ("design time", "s", "wall time of the Theorem 3 design"),
}

#: name -> the model a measure is of (figure titles name it): a certificate or limit of the
#: paper's error system (33), of the real loop (docs/conventions.md §8), a simulation of the
#: real loop, or no model (times).
MEASURE_MODEL = {
    **{m: "of (33)" for m in ("c", "b", "kappa_b", "delta_Ac", "delta_A0", "certified",
                              "allowable_frobenius", "allowable_spectral", "allowable_exact",
                              "direct_lmi", "constant_theta_limit")},
    **{m: "of the real loop" for m in ("direct_lmi_real", "constant_theta_limit_real", "b_real",
                                       "real_loop_residual")},
    "empirical_limit": "simulated (real loop, (33)'s design)",
    "empirical_limit_real": "simulated (real loop, its design)",
    "error_tf": "simulated (real loop, (33)'s design)",
    "solver_time": "time", "design_time": "time",
}
