"""Argument checks and small helpers shared by the robust-LMI modules (internal).

Internal: its names may change; the other modules of :mod:`lmi_ptc.robust`
(and tests) use it.
"""

import warnings

import numpy as np

from .._validation import one_of, per_follower, sensitivity_errors
from ..error_systems import MODELS
from ..exceptions import ModelError
from ..tolerances import (CERTIFICATE_RTOL, DEFINITENESS_RTOL, FULL_FORM_MAX_SIZE, TINY,
                          VERTEX_N_LIMIT)

__all__ = ["METHODS", "MODELS", "SPECTRUM_MODES", "DEFAULT_KAPPA_A", "check_method",
           "resolve_method", "check_model", "check_vertex_count", "check_spectrum",
           "resolve_profile", "resolve_sensitivity", "is_uniform",
           "uniform_box_note", "is_strict", "positive_definite", "symmetric_value",
           "largest_eigenvalue_or_nan"]

#: Forms of the robust LMI: the vertices and the S-procedure with diagonal multipliers
#: (docs/conventions.md §5.2), and the eigenbasis method, one small LMI per eigenvalue of Lbar
#: (or per interval of its spectrum) with a full-block multiplier (docs/conventions.md §9).
METHODS = ("vertices", "s-procedure", "eigenbasis")

#: How the eigenbasis method covers the spectrum of Lbar: every distinct eigenvalue (exact) or a
#: rigorous enclosure of the whole spectrum (scalable); "auto" takes the eigenvalues up to
#: ``EXACT_SPECTRUM_MAX_N`` followers (:func:`lmi_ptc.robust.spectral.spectral_set`).
SPECTRUM_MODES = ("auto", "eigenvalues", "interval")

#: The paper's kappa_a, the default decay rate of the robust designs.
DEFAULT_KAPPA_A = 0.001


def check_method(method):
    return one_of(method, "method", METHODS + ("auto",))


def resolve_method(method, problem=None, box=None, model="paper"):
    """The form a ``method="auto"`` stands for (docs/conventions.md §5.2, §9).

    * A uniform box (every ``box_k`` equal and positive): ``"eigenbasis"``, exact for it
      against the S-procedure with one full-block multiplier, and at most one (2n + 1)-sized
      LMI per distinct eigenvalue of Lbar instead of one of size 2nN + m.
    * Any other box: the S-procedure (diagonal multipliers; one LMI of size nN + m, real loop
      2nN + m, instead of 2^m vertex LMIs: the faster of the exact-for-any-box forms at every
      size measured, docs/benchmarks.md) while that LMI is at most ``FULL_FORM_MAX_SIZE``;
      beyond it the eigenbasis method through the uniform box of the largest entry
      (sufficient; the result says so).

    Without ``problem`` and ``box`` (a study naming its form) ``"auto"`` stays ``"auto"``, to
    be resolved per problem. The vertex form is exact for quadratic stability where the
    S-procedure's multipliers may certify less; ask for ``"vertices"`` for the exact limit (up
    to ``VERTEX_N_LIMIT`` uncertain followers).
    """
    method = check_method(method)
    if method != "auto" or problem is None:
        return method
    box = np.asarray(box, dtype=float)
    if is_uniform(box) and box[0] > 0:
        return "eigenbasis"
    m = int((box > 0).sum())
    size = (2 if model == "real" else 1) * problem.nN + m
    return "s-procedure" if size <= FULL_FORM_MAX_SIZE else "eigenbasis"


def is_uniform(box):
    """Every entry of the box equal (to the last bit: the eigenbasis method is exact for it)."""
    box = np.asarray(box, dtype=float)
    return bool(box.size and np.all(box == box[0]))


def uniform_box_note(box):
    """What a certificate of the eigenbasis method covers for ``box``: "" for a uniform box, else
    a sentence saying it is certified through the uniform box of its largest entry."""
    if is_uniform(box):
        return ""
    return (f"the box is not uniform: certified through the uniform box of its largest entry, "
            f"{float(np.max(box)):.6g} (sufficient)")


def check_spectrum(spectrum):
    """How the eigenbasis method covers the spectrum of Lbar (:data:`SPECTRUM_MODES`)."""
    return one_of(spectrum, "spectrum", SPECTRUM_MODES)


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
