"""Argument checks and small helpers shared by the robust-LMI modules (internal).

Internal: its names may change; the other modules of :mod:`lmi_ptc.robust`
(and tests) use it.
"""

import warnings

import numpy as np

from .._validation import one_of, per_follower, sensitivity_errors
from ..error_systems import MODELS
from ..exceptions import ModelError
from ..tolerances import CERTIFICATE_RTOL, DEFINITENESS_RTOL, TINY, VERTEX_N_LIMIT

__all__ = ["METHODS", "MODELS", "DEFAULT_KAPPA_A", "check_method", "resolve_method", "check_model",
           "check_vertex_count", "resolve_profile", "resolve_sensitivity", "is_strict",
           "positive_definite", "symmetric_value", "largest_eigenvalue_or_nan"]

#: Forms of the robust LMI (docs/conventions.md §5.2).
METHODS = ("vertices", "s-procedure")

#: The paper's kappa_a, the default decay rate of the robust designs.
DEFAULT_KAPPA_A = 0.001


def check_method(method):
    return one_of(method, "method", METHODS + ("auto",))


def resolve_method(method):
    """The form a ``method="auto"`` stands for: the S-procedure, for both error models and at
    every size. One LMI of size nN + m
    (real loop 2nN + m) instead of 2^m vertex LMIs: the faster certified form at every size
    measured (docs/benchmarks.md, robust LMIs: path of 4 followers 0.08 s against 0.7 s, of 8
    0.48 s against 97 s, the same certified limits), and without a follower limit. The vertex
    form is exact for quadratic stability where the S-procedure's diagonal multipliers may
    certify less; ask for ``"vertices"`` for the exact limit (up to ``VERTEX_N_LIMIT``
    uncertain followers). Studies read ``"auto"`` through this function too
    (docs/conventions.md §5.2)."""
    method = check_method(method)
    return "s-procedure" if method == "auto" else method


def check_model(model):
    """``"paper"`` (the error system (33)) or ``"real"`` (the closed loop that runs)."""
    return one_of(model, "model", MODELS)


def check_vertex_count(m, method):
    if method == "vertices" and m > VERTEX_N_LIMIT:
        raise ModelError(
            f"method='vertices' needs 2^{m} vertex LMIs ({m} followers with delta_theta > 0); "
            f"it is built for at most {VERTEX_N_LIMIT} uncertain followers — use "
            "method='s-procedure'")


def resolve_profile(problem, profile):
    """The delta_theta profile d (shape (N,), d >= 0, max > 0) and a note saying where it came
    from."""
    N = problem.N
    if profile is None:
        d = np.array(problem.delta_theta, dtype=float)
        if not np.any(d > 0):
            warnings.warn("problem.delta_theta is zero for every follower; bisecting on the scale "
                          "of a uniform profile of ones instead", UserWarning, stacklevel=3)
            return np.ones(N), "uniform profile of ones (problem.delta_theta is zero)"
        return d, "problem.delta_theta"
    if isinstance(profile, str):
        if profile != "uniform":
            raise ModelError(f"profile must be None, 'uniform' or an array of shape ({N},); "
                             f"got {profile!r}")
        return np.ones(N), "uniform profile of ones"
    d = per_follower(profile, "profile", N)
    if np.any(d < 0) or not np.any(d > 0):
        raise ModelError(f"profile must be >= 0 and not all zero; got {d.tolist()}")
    return d, "given profile"


def resolve_sensitivity(problem, delta_theta):
    """An explicit delta_theta (default the problem's), checked to lie in [0, 1)."""
    if delta_theta is None:
        return np.array(problem.delta_theta, dtype=float)
    return sensitivity_errors(delta_theta, "delta_theta", problem.N)


def is_strict(residual):
    """A residual that holds strictly (below ``-CERTIFICATE_RTOL``)."""
    return bool(np.isfinite(residual) and residual < -CERTIFICATE_RTOL)


def positive_definite(M):
    if M is None or not np.all(np.isfinite(M)):
        return False
    w = np.linalg.eigvalsh(0.5 * (M + M.T))
    return bool(w[0] > DEFINITENESS_RTOL * max(abs(w[-1]), TINY))


def symmetric_value(X):
    """The symmetrized value of a CVXPY matrix variable (None without one)."""
    if X.value is None:
        return None
    V = np.array(X.value, dtype=float)
    return 0.5 * (V + V.T)


def largest_eigenvalue_or_nan(P):
    return float(np.linalg.eigvalsh(P)[-1]) if P is not None else float("nan")
