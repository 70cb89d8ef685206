"""Argument checks shared by every module (internal).

Each check returns the value in its canonical form or raises a typed error
(:class:`~lmi_ptc.exceptions.ModelError` unless told otherwise) that names the
argument and says what was wrong. Nothing is coerced silently: ``2.5`` is not
an integer, ``True`` is not a number, a complex value is not a real one.
"""

import numbers

import numpy as np

from .exceptions import MemoryBudgetError, ModelError, SensitivityError
from .tolerances import (DEFINITENESS_RTOL, DENSE_MEMORY_MAX_BYTES, MAGNITUDE_MAX,
                         SYMMETRY_RTOL, T_MATCH_RTOL, TINY)

__all__ = [
    "real_array",
    "finite_array",
    "per_follower",
    "sensitivity_errors",
    "prescribed_time_split",
    "integer",
    "positive_int",
    "real_number",
    "positive_real",
    "nonnegative_real",
    "optional_time_limit",
    "flag",
    "progress_option",
    "follower_indices",
    "dense_memory",
    "memory_budget",
    "memory_limit",
    "magnitude",
    "fraction",
    "probability",
    "relative_tolerance",
    "one_of",
    "check_problem",
    "check_c1",
    "check_symmetric",
    "given_spd_matrix",
    "readonly",
]


def _refusal(kind, name):
    """Why an array of numpy dtype kind ``kind`` is not an array of real numbers (or None)."""
    if kind == "c":
        return f"{name} must be real; got a complex value"
    if kind == "b":
        return f"{name} must be numeric; got a bool (True/False is not a number)"
    if kind in "USO":
        return f"{name} must be numeric; got text or other objects"
    if kind not in "iuf":
        return f"{name} must be numeric; got an array of dtype kind {kind!r}"
    return None


def _element_kind(types):
    """The dtype kind that the Python types of a nested sequence's elements stand for."""
    for kind, test in (("c", lambda t: issubclass(t, numbers.Complex)
                        and not issubclass(t, numbers.Real)),
                       ("b", lambda t: issubclass(t, (bool, np.bool_))),
                       ("O", lambda t: not issubclass(t, numbers.Real))):
        if any(test(t) for t in types):
            return kind
    return "f"


def real_array(value, name, error=ModelError, *, copy=True):
    """A float array of ``value``, whose entries are real numbers (NaN and inf allowed).

    Refused with ``error`` naming ``name``: complex values, bools (also inside a list of
    numbers, which numpy would turn into 0/1), strings (numpy would parse ``'8'``), other objects.
    With ``copy=False`` a float array is returned as it is (the checks on the simulation's
    right-hand side and on internal matrices copy nothing); the caller must not modify it.
    """
    if isinstance(value, np.ndarray) and value.dtype.kind != "O":
        kind = value.dtype.kind
        if not copy and kind == "f":
            return np.asarray(value, dtype=float)
    else:
        try:
            obj = np.array(value, dtype=object)
        except (TypeError, ValueError) as exc:
            raise error(f"{name} must be a numeric array; got {value!r}") from exc
        kind = _element_kind({type(x) for x in obj.flat})
    why = _refusal(kind, name)
    if why:
        raise error(why)
    try:
        return np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise error(f"{name} must be a numeric array of one shape; got {value!r}") from exc


def finite_array(value, name, *, ndim=None, shape=None, writable=False):
    """A float array of ``value`` (:func:`real_array`), of the given ndim or shape, and finite.

    Read-only unless ``writable`` (then a copy the caller owns).
    """
    arr = real_array(value, name)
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
    """int, float, a numpy integer or floating scalar, a 0-d real array; not a bool."""
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf":
        return True
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def integer(value, name, minimum=None, error=ModelError):
    """An ``int`` (a Python or numpy integer; not a bool, not a float such as 2.0 or 2.5)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        bound = "" if minimum is None else f" >= {minimum}"
        raise error(f"{name} must be an integer{bound}; got {value!r}")
    if minimum is not None and value < minimum:
        raise error(f"{name} must be an integer >= {minimum}; got {value!r}")
    return int(value)


def positive_int(value, name, minimum=1):
    """An ``int >= minimum`` (a bool or a float such as 2.0 is refused)."""
    return integer(value, name, minimum)


def real_number(value, name, *, allow_inf=False, error=ModelError):
    """A real number as a float: int, float or a numpy real scalar; finite unless ``allow_inf``
    (NaN never). A bool, a string or a complex number is refused."""
    if not _is_real_number(value):
        raise error(f"{name} must be a real number; got {value!r} ({type(value).__name__})")
    x = float(value)
    if np.isnan(x) or (np.isinf(x) and not allow_inf):
        raise error(f"{name} must be a finite number; got {value!r}")
    return x


def _as_float(value):
    """A real number (:func:`_is_real_number`) as a float, NaN for anything else; a Python
    integer beyond the floats (``10**400``) becomes +-inf, so that it is refused as not finite
    rather than failing inside numpy."""
    if not _is_real_number(value):
        return float("nan")
    try:
        return float(value)
    except OverflowError:
        return float("inf") if value > 0 else float("-inf")


def positive_real(value, name, *, allow_inf=False):
    """A real number ``> 0`` as a float (finite unless ``allow_inf``)."""
    x = _as_float(value)
    if np.isnan(x) or x <= 0 or (np.isinf(x) and not allow_inf):
        what = "a number > 0 (inf allowed)" if allow_inf else "a finite number > 0"
        raise ModelError(f"{name} must be {what}; got {value!r}")
    return x


def nonnegative_real(value, name):
    """A finite real number ``>= 0`` as a float."""
    x = _as_float(value)
    if not np.isfinite(x) or x < 0:
        raise ModelError(f"{name} must be a finite number >= 0; got {value!r}")
    return x


def optional_time_limit(value, name="time_limit"):
    """None (no limit) or a solver time limit in seconds, a finite number > 0."""
    return None if value is None else positive_real(value, name)


def flag(value, name):
    """``value`` as a bool if it is one (``True``/``False`` or a numpy bool); nothing else
    (1, ``"no"``, None) stands for a flag."""
    if not isinstance(value, (bool, np.bool_)):
        raise ModelError(f"{name} must be True or False; got {value!r}")
    return bool(value)


def progress_option(value, name="progress"):
    """A progress argument: None or a bool (as a bool, None as False) or a callable
    ``value(done, total, message)``; nothing else (1, ``"yes"``) is one."""
    if value is None:
        return False
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if callable(value):
        return value
    raise ModelError(f"{name} must be True, False, None or a callable progress(done, total, "
                     f"message); got {value!r}")


def follower_indices(value, name, N, *, permutation=False, error=ModelError):
    """A 1-d int array of follower indices in ``0..N-1`` (a scalar is one index); with
    ``permutation`` it must list each of them exactly once."""
    idx = np.atleast_1d(np.asarray(value, dtype=object if isinstance(value, (list, tuple))
                                   else None))
    if idx.size == 0:
        idx = idx.astype(int)
    ok_types = all(isinstance(k, numbers.Integral) and not isinstance(k, (bool, np.bool_))
                   for k in idx.flat)
    if idx.ndim != 1 or not ok_types or np.any(idx < 0) or np.any(idx >= N):
        raise error(f"{name} must list follower indices (integers) in 0..{N - 1}; "
                    f"got {value!r}")
    idx = idx.astype(int)
    if permutation and (idx.size != N or np.unique(idx).size != N):
        raise error(f"{name} must be a permutation of 0..{N - 1} (each follower once); "
                    f"got {idx.tolist()}")
    return idx


def dense_memory(count, size, who, which):
    """Refuse (MemoryBudgetError quoting the estimate) ``count`` dense float ``(size, size)``
    matrices beyond the budget (:func:`memory_budget`), before they are built; ``who`` is what
    needs them (e.g. ``"N = 1000000 followers"``), ``which`` names them."""
    what = (f"{who}: {which}, a dense ({size} x {size}) matrix, would" if count == 1 else
            f"{who}: the {count} dense ({size} x {size}) matrices ({which})")
    memory_budget(8.0 * count * float(size) ** 2, what)


def memory_budget(need, what, instead=None):
    """Refuse (:class:`~lmi_ptc.exceptions.MemoryBudgetError`, a ModelError, quoting the
    estimate) ``need`` bytes beyond the budget of :func:`memory_limit`; ``what`` says what asks
    for them, ``instead`` (optional) what would fit."""
    budget, source = memory_limit()
    if need > budget:
        hint = f"; {instead}" if instead else ""
        raise MemoryBudgetError(f"{what} need ~{_bytes(need)}, beyond the {_bytes(budget)} "
                                f"budget ({source}){hint}", need=float(need), budget=float(budget))


def memory_limit():
    """``(bytes, source)``: the memory budget in force, ``DENSE_MEMORY_MAX_BYTES``, or what the
    process's address-space limit (``ulimit -v``, RLIMIT_AS) leaves when that is less: beyond it
    an allocation fails, and in Clarabel's Rust code that aborts the process (SIGABRT) instead
    of raising. The memory the machine has free is not consulted (it changes with what else
    runs; docs/conventions.md §6)."""
    left = _address_space_left()
    if left is not None and left < DENSE_MEMORY_MAX_BYTES:
        return left, "what the process's address-space limit, ulimit -v, leaves"
    return DENSE_MEMORY_MAX_BYTES, "lmi_ptc.tolerances.DENSE_MEMORY_MAX_BYTES"


def _address_space_left():
    """Bytes that the soft RLIMIT_AS leaves above the process's address space (Linux's
    /proc/self/statm; 0 used elsewhere); None without a limit or a resource module."""
    try:
        import resource
        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
    except (ImportError, AttributeError, OSError, ValueError):
        return None
    if soft == resource.RLIM_INFINITY or soft < 0:
        return None
    try:
        with open("/proc/self/statm") as f:
            used = int(f.read().split()[0]) * resource.getpagesize()
    except (OSError, ValueError, IndexError):
        used = 0
    return max(soft - used, 0)


def _bytes(n):
    for unit, size in (("TiB", 2 ** 40), ("GiB", 2 ** 30), ("MiB", 2 ** 20)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n:.0f} B"


def magnitude(arr, name, error=ModelError):
    """Refuse an array whose largest entry in magnitude exceeds ``MAGNITUDE_MAX`` (its products
    would overflow)."""
    top = float(np.max(np.abs(arr))) if arr.size else 0.0
    if top > MAGNITUDE_MAX:
        raise error(f"{name} has an entry of magnitude {top:.3g}, beyond {MAGNITUDE_MAX:.0e} "
                    "(lmi_ptc.tolerances.MAGNITUDE_MAX): products of it overflow; rescale it")


def fraction(value, name):
    """A real number in the open interval (0, 1), as a float."""
    x = real_number(value, name)
    if not 0 < x < 1:
        raise ModelError(f"{name} must lie in (0, 1); got {value!r}")
    return x


def probability(value, name):
    """A real number in the closed interval [0, 1], as a float."""
    x = real_number(value, name)
    if not 0 <= x <= 1:
        raise ModelError(f"{name} must lie in [0, 1]; got {x!r}")
    return x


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
    if not _is_real_number(c1) or not (0 < float(c1) < 1):
        raise ModelError(f"c1 must be a number in (0, 1) (it splits He(Pc Ac) in (42) and (47)); "
                         f"got {c1!r}")
    return float(c1)


def check_symmetric(M, name, error=ModelError):
    """Raise ``error`` naming the most asymmetric entry unless ``||M - M'||_F`` is within
    ``SYMMETRY_RTOL`` of ``max(||M||_F, 1)``. ``M`` is a dense array or a scipy sparse matrix in
    canonical CSR form (checked without densifying; the entry named is the same)."""
    if _is_sparse(M):
        diff = (M - M.T).tocsr()
        diff.sort_indices()
        norm, asym = np.linalg.norm(M.data), np.linalg.norm(diff.data)
    else:
        diff = M - M.T
        norm, asym = np.linalg.norm(M), np.linalg.norm(diff)
    if asym > SYMMETRY_RTOL * max(norm, 1.0):
        i, j = _most_asymmetric(diff)
        raise error(f"{name} must be symmetric; entry [{i}, {j}] = {M[i, j]:g} but "
                    f"[{j}, {i}] = {M[j, i]:g}")


def _is_sparse(M):
    # scipy.sparse is imported only where sparse matrices exist (``import lmi_ptc`` stays light)
    import sys
    sparse = sys.modules.get("scipy.sparse")
    return sparse is not None and sparse.issparse(M)


def _most_asymmetric(diff):
    """The (row, column) of the first largest ``|M - M'|`` entry, in row-major order."""
    if not _is_sparse(diff):
        return np.unravel_index(np.argmax(np.abs(diff)), diff.shape)
    k = int(np.argmax(np.abs(diff.data)))
    return int(np.searchsorted(diff.indptr, k, side="right") - 1), int(diff.indices[k])


def given_spd_matrix(M, name, size):
    """A user's symmetric positive definite ``(size, size)`` matrix, symmetrized."""
    M = finite_array(M, name, writable=True)
    if M.shape != (size, size):
        raise ModelError(f"{name} must have shape ({size}, {size}) (nN for this problem); "
                         f"got {M.shape}")
    top = float(np.max(np.abs(M)))
    if not (1.0 / MAGNITUDE_MAX <= top <= MAGNITUDE_MAX):
        raise ModelError(f"{name}'s largest entry is {top:.3g}, outside [{1 / MAGNITUDE_MAX:.0e}, "
                         f"{MAGNITUDE_MAX:.0e}] (lmi_ptc.tolerances.MAGNITUDE_MAX): products of "
                         "it under- or overflow; rescale it")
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
