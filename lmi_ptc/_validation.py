"""Argument checks shared by every module (internal).

Each check returns the value in its canonical form or raises a typed error
(:class:`~lmi_ptc.exceptions.ModelError` unless told otherwise) that names the
argument and says what was wrong. Nothing is coerced silently: ``2.5`` is not
an integer, ``True`` is not a number, a complex value is not a real one.
"""

import numbers

import numpy as np

from .exceptions import ModelError, SensitivityError
from .tolerances import DEFINITENESS_RTOL, SYMMETRY_RTOL, T_MATCH_RTOL, TINY

__all__ = [
    "finite_array",
    "per_follower",
    "sensitivity_errors",
    "prescribed_time_split",
    "positive_int",
    "positive_real",
    "nonnegative_real",
    "relative_tolerance",
    "one_of",
    "check_problem",
    "check_c1",
    "check_symmetric",
    "given_spd_matrix",
    "readonly",
]


def finite_array(value, name, *, ndim=None, shape=None, writable=False):
    """A float array of ``value``, checked numeric and real, of the given ndim or shape, and finite.

    Read-only unless ``writable`` (then a copy the caller owns).
    """
    if np.iscomplexobj(value):
        raise ModelError(f"{name} must be real; got a complex value")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{name} must be numeric; got {value!r}") from exc
    if ndim is not None and arr.ndim != ndim:
        raise ModelError(f"{name} must be a {ndim}-d array; got shape {arr.shape}")
    if shape is not None and arr.shape != shape:
        raise ModelError(f"{name} must have shape {shape}; got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"{name} must be finite; it contains NaN or inf")
    if not writable:
        arr.setflags(write=False)
    return arr


def per_follower(value, name, N):
    """A writable float array of shape (N,), one value per follower; a scalar is broadcast."""
    arr = finite_array(value, name, writable=True)
    if arr.ndim == 0:
        arr = np.full(N, float(arr))
    if arr.shape != (N,):
        raise ModelError(f"{name} must be a scalar or have shape ({N},), one value per follower; "
                         f"got {arr.shape}")
    return arr


def sensitivity_errors(value, name="delta_theta", N=None):
    """Sensor-sensitivity errors ``delta_theta_k`` in [0, 1) (Assumption 2): one per follower
    (shape (N,), a scalar broadcast) when ``N`` is given, any shape otherwise.

    Raises
    ------
    SensitivityError
        A value outside [0, 1) (naming the first one).
    """
    d = finite_array(value, name) if N is None else per_follower(value, name, N)
    bad = np.flatnonzero((d < 0) | (d >= 1))
    if bad.size:
        k = int(bad[0])
        where = f"{name}[{k}]" if d.ndim else name
        raise SensitivityError(f"{name} must lie in [0, 1) for every follower; "
                               f"{where} = {d.ravel()[k]:g}")
    return d


def prescribed_time_split(problem, t_f, delta):
    """``(t_f, delta)``, both > 0, with ``problem.T = t_f + delta`` (Theorem 4's saturated gain
    (alpha0-t)), to ``T_MATCH_RTOL``."""
    t_f, delta = positive_real(t_f, "t_f"), positive_real(delta, "delta")
    if abs(problem.T - (t_f + delta)) > T_MATCH_RTOL * max(1.0, problem.T):
        raise ModelError(f"problem.T = {problem.T:g} must equal t_f + delta = {t_f + delta:g} "
                         "(Theorem 4)")
    return t_f, delta


def _is_real_number(value):
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def positive_int(value, name, minimum=1):
    """An ``int >= minimum`` (a bool or a float such as 2.0 is refused)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ModelError(f"{name} must be an integer >= {minimum}; got {value!r}")
    return int(value)


def positive_real(value, name):
    """A finite real number ``> 0`` as a float."""
    if not _is_real_number(value) or not np.isfinite(value) or value <= 0:
        raise ModelError(f"{name} must be a finite number > 0; got {value!r}")
    return float(value)


def nonnegative_real(value, name):
    """A finite real number ``>= 0`` as a float."""
    if not _is_real_number(value) or not np.isfinite(value) or value < 0:
        raise ModelError(f"{name} must be a finite number >= 0; got {value!r}")
    return float(value)


def relative_tolerance(value, name):
    """A relative tolerance in (0, 1)."""
    value = positive_real(value, name)
    if value >= 1:
        raise ModelError(f"{name} must be a relative tolerance in (0, 1); got {value!r}")
    return value


def one_of(value, name, choices):
    """``value`` if it is one of ``choices`` (compared with ==, strings only)."""
    if not isinstance(value, str) or value not in choices:
        raise ModelError(f"{name} must be one of {tuple(choices)}; got {value!r}")
    return value


def check_problem(problem, name="problem"):
    """``problem`` if it is a :class:`~lmi_ptc.model.ConsensusProblem`."""
    from .model import ConsensusProblem
    if not isinstance(problem, ConsensusProblem):
        raise ModelError(f"{name} must be a lmi_ptc.ConsensusProblem; got {type(problem).__name__}")
    return problem


def check_c1(c1):
    """``c1`` in (0, 1) of (58)."""
    if not _is_real_number(c1) or not (0 < c1 < 1):
        raise ModelError(f"c1 must be a number in (0, 1) (it splits He(Pc Ac) in (42) and (47)); "
                         f"got {c1!r}")
    return float(c1)


def check_symmetric(M, name, error=ModelError):
    """Raise ``error`` naming the most asymmetric entry unless ``||M - M'||_F`` is within
    ``SYMMETRY_RTOL`` of ``max(||M||_F, 1)``."""
    scale = max(np.linalg.norm(M), 1.0)
    if np.linalg.norm(M - M.T) > SYMMETRY_RTOL * scale:
        i, j = np.unravel_index(np.argmax(np.abs(M - M.T)), M.shape)
        raise error(f"{name} must be symmetric; entry [{i}, {j}] = {M[i, j]:g} but "
                    f"[{j}, {i}] = {M[j, i]:g}")


def given_spd_matrix(M, name, size):
    """A user's symmetric positive definite ``(size, size)`` matrix, symmetrized."""
    M = finite_array(M, name, writable=True)
    if M.shape != (size, size):
        raise ModelError(f"{name} must have shape ({size}, {size}) (nN for this problem); "
                         f"got {M.shape}")
    asym = np.linalg.norm(M - M.T)
    if asym > SYMMETRY_RTOL * max(np.linalg.norm(M), TINY):
        raise ModelError(f"{name} must be symmetric; ||{name} - {name}'||_F = {asym:.3g}")
    M = 0.5 * (M + M.T)
    lmin = np.linalg.eigvalsh(M)[0]
    if lmin <= DEFINITENESS_RTOL * np.linalg.norm(M, 2):
        raise ModelError(f"{name} must be positive definite; its smallest eigenvalue is {lmin:.3g}")
    return M


def readonly(a):
    """``a`` made read-only when it is an array (returned as is otherwise)."""
    if isinstance(a, np.ndarray):
        a.setflags(write=False)
    return a
