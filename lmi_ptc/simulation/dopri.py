"""An explicit Runge-Kutta integrator compiled by numba: ``simulate(method="dopri")`` (internal;
its names may change; tests and benchmarks may use it).

The adversarial runs of :func:`~lmi_ptc.studies.empirical_delta_theta_limit` chatter: the
continuous adversary's theta is bang-bang in the state, so LSODA calls the right-hand side some
10^5 times a run and, through ODEPACK's Python callback, spends most of its time in that call
(about 10 us, against about 1 us for the compiled kernel itself). Here the whole step loop runs
in compiled code and calls a compiled kernel: Dormand and Prince's embedded pairs with Hairer's
error estimators and step-size control, as in :mod:`scipy.integrate` (whose coefficients it
takes: :data:`TABLEAU` names the pair, ``"DOP853"``, order 8 with the 5th- and 3rd-order
estimators, or ``"RK45"``, DOPRI5), the states at the samples by the pair's dense output.

The kernel (:func:`_rhs`) is the arithmetic of :func:`~lmi_ptc.simulation.compiled._rhs_kernel`
(the same formulas in the same order of summation over an agent's states), allocation-free: the
gain powers ``r^k`` by repeated products instead of ``r ** pw``; the Laplacian, and the design's
V (block diagonal: ``blockdiag(Pc, c P0)``, or the real loop's P) by its diagonal blocks (for a
ring of 8 followers a 16 x 16 block and eight 2 x 2 ones: 288 of its 1024 entries), applied
column by column. The results agree with the numpy path to rounding (tests/test_dopri.py). Its
data are three flat arrays passed as they are, and the adversary and theta are inlined: every
array taken out of a tuple or passed to a call that is not inlined costs an atomic reference
count, and these were about a fifth of a call; the products run on slices local to the kernel
(whose counts the compiler drops), which it vectorizes. A call takes about 0.7 us on a ring of 8
followers, against 1.1 us before.

An explicit pair's steps are bounded by stability: on a smooth run (constant theta) it takes
some 20 times LSODA's steps whatever the tolerance, and is slower than LSODA; on the chattering
adversarial runs it is several times faster (docs/benchmarks.md). Within a segment the run's
progress is not reported (the right-hand side does not go through Python).

It applies where the compiled right-hand side does (:meth:`CompiledRHS.for_loop
<lmi_ptc.simulation.compiled.CompiledRHS.for_loop>`: numba installed, no plant F, a dense
Laplacian, at most COMPILED_RHS_MAX states) with a theta that is the continuous adversary's or
constant between restarts (constant, piecewise constant, sampled adversary); a time-varying
theta (sinusoid, callable) is refused. A segment stops at a divergence (a state beyond
DIVERGENCE_LIMIT or not finite: the segment so far, status "diverged"); a segment that fails (a
step below the resolution of s, a right-hand side that is not finite at the start, more than
``max_steps`` steps) is repeated step by step with scipy's LSODA, as LSODA's compiled path is.
"""

from functools import lru_cache
import threading
import time

import numpy as np

from ..exceptions import ModelError
from ..tolerances import (DIVERGENCE_LIMIT, DOPRI_MAX_FACTOR, DOPRI_MIN_FACTOR,
                          DOPRI_MIN_STEP_ULPS, DOPRI_SAFETY)
from . import compiled
from .compiled import theta_of_weights

__all__ = ["TABLEAU", "available", "check_dopri", "dopri_segment", "DopriUnsupported"]

#: The embedded pair: "DOP853" (Dormand-Prince 8(5,3), 12 stages, 3 more for dense output) or
#: "RK45" (Dormand-Prince 5(4), 6 stages, FSAL). Chosen by measurement on the empirical limits
#: (benchmarks/bench_empirical.py): RK45 was about 1.3 times as fast, but at the default rtol 1e-6
#: it changed a verdict of the star of 8 followers (Theorem 3 design, max delta_theta 0.890625:
#: error ratio 0.17 where LSODA and both pairs at tighter tolerances give 7.05e-4); DOP853 did not.
TABLEAU = "DOP853"

# the status of a compiled run
_FINISHED, _DIVERGED, _MAX_STEPS, _TOO_SMALL, _BAD_START = 0, 1, 2, 3, 4
_FAILED = {_MAX_STEPS: "more than max_steps = {} steps in the segment",
           _TOO_SMALL: "the step size fell below the resolution of s",
           _BAD_START: "the right-hand side is not finite at the segment's start"}
_JIT = {}
_COMPILING = threading.Lock()   # the runs of an empirical limit may start together


class DopriUnsupported(ModelError):
    """``method="dopri"`` cannot run this closed loop (numba absent, or the loop is outside what
    the compiled right-hand side covers)."""


def available():
    """Whether numba is installed and the compiled paths are enabled."""
    return compiled.available() and compiled.ENABLED


@lru_cache(maxsize=None)
def _tableau(name):
    """The pair's coefficients as a tuple of arrays (A padded to square, B as a row) and its
    flags."""
    from scipy.integrate import RK45
    from scipy.integrate._ivp import dop853_coefficients as d8
    if name == "RK45":
        ns = RK45.n_stages
        A = np.zeros((ns, ns))
        A[:, :RK45.A.shape[1]] = RK45.A
        return (0, ns, RK45.error_estimator_order, A, np.asarray(RK45.B, float)[None, :],
                np.asarray(RK45.C, float), np.asarray(RK45.E, float), np.zeros(1), np.zeros(1),
                np.asarray(RK45.P, float), np.zeros((1, 1)), np.zeros((1, 1)), np.zeros(1))
    ns = d8.N_STAGES
    return (1, ns, 7, np.ascontiguousarray(d8.A[:ns, :ns]),
            np.ascontiguousarray(d8.A[ns, :ns])[None, :],
            np.ascontiguousarray(d8.C[:ns]), np.zeros(1), np.asarray(d8.E3, float),
            np.asarray(d8.E5, float), np.zeros((1, 1)), np.ascontiguousarray(d8.D),
            np.ascontiguousarray(d8.A[ns + 1:]), np.ascontiguousarray(d8.C[ns + 1:]))


# -- the compiled kernel ------------------------------------------------------------------------
# The loop's data is three flat arrays, passed as they are (every array taken out of a tuple
# costs an atomic reference count at each call: the module's docstring): the integers
# ``ip`` = [n, na, observer, adversarial, axis_tau, blocks | block starts | block offsets], the
# constants ``fp`` = [b, T, t_f, delta, smoothing | mK | G | dev | Lfull' | the blocks of V, each
# transposed] and the scratch ``work`` = [theta | s | u | xi | V xi | r^k]; _offsets gives where
# each starts. The products run column by column on slices (contiguous loops the compiler
# vectorizes); each sum keeps the order of the row-by-row sum over the nonzeros (a zero adds
# nothing), so the results are the same as summing over the nonzeros.

_HEAD = 6   # ip[:6] = n, na, observer, adversarial, axis_tau, blocks; fp[:5] = b, T, t_f, delta,
            # smoothing


def _offsets(n, na):
    """Where mK, G, dev, Lfull' and the blocks start in fp; s, u, xi, V xi and r^k in work
    (theta at 0)."""
    dim = 2 * (na - 1) * n
    mK = 5
    return (mK, mK + n, mK + 2 * n, mK + 2 * n + na, mK + 2 * n + na + na * na,
            na, 2 * na, 3 * na, 3 * na + dim, 3 * na + 2 * dim)


def _rhs(s, z, out, o, ip, fp, work):
    """``dz/ds`` of the closed loop into ``out[o:o + z.size]`` (agent-major z); ip, fp, work
    from :func:`_data`."""
    n, na, observer, adversarial, axis_tau = ip[0], ip[1], ip[2], ip[3], ip[4]
    o_mK, o_G, o_dev, o_lt, o_V, o_s, o_u, o_xi, o_w, o_r = _offsets(n, na)
    # the gain schedule (GainSchedule.at): alpha and dt/ds
    if axis_tau:
        alpha = np.exp(s) / fp[1]
        sigma = 1.0 / alpha
    elif s < fp[2]:
        alpha, sigma = 1.0 / (fp[1] - s), 1.0
    else:
        alpha, sigma = 1.0 / fp[3], 1.0
    r = fp[0] * alpha
    work[o_r] = 1.0
    for k in range(1, n + 2):
        work[o_r + k] = work[o_r + k - 1] * r
    m = na * n
    xh0 = m if observer else 0
    for a in range(na):                       # s = Xh (-K Lambda_r), pw[j] = n - j
        acc = 0.0
        for j in range(n):
            acc += z[xh0 + a * n + j] * fp[o_mK + j] * work[o_r + n - j]
        work[o_s + a] = acc
    u = work[o_u:o_u + na]                    # u = Lfull s, column by column
    u[:] = 0.0
    for q in range(na):
        sq, col = work[o_s + q], fp[o_lt + q * na:o_lt + (q + 1) * na]
        for a in range(na):
            u[a] += col[a] * sq
    for a in range(na):
        for j in range(n - 1):
            out[o + a * n + j] = z[a * n + j + 1]
        out[o + a * n + n - 1] = work[o_u + a]
    if observer:
        if adversarial:
            _adversary(z, ip, fp, work)
        for a in range(na):                   # pw_obs[j] = j + 1
            innovation = work[a] * z[a * n] - z[m + a * n]
            for j in range(n):
                out[o + m + a * n + j] = innovation * work[o_r + j + 1] * fp[o_G + j]
                if j < n - 1:
                    out[o + m + a * n + j] += z[m + a * n + j + 1]
            out[o + m + a * n + n - 1] += work[o_u + a]
    if sigma != 1.0:
        for i in range(z.size):
            out[o + i] *= sigma


def _adversary(z, ip, fp, work):
    """The continuous adversary's theta (compiled._adversary_into) into work[:na], the design's
    V applied block by block (its diagonal blocks, from :func:`_diagonal_blocks`)."""
    n, na, blocks = ip[0], ip[1], ip[5]
    o_mK, o_G, o_dev, o_lt, o_V, o_s, o_u, o_xi, o_w, o_r = _offsets(n, na)
    m, N = na * n, na - 1
    for k in range(N):
        for j in range(n):
            lam = work[o_r + n - j]
            eh = (z[m + (k + 1) * n + j] - z[m + j]) * lam
            work[o_xi + k * n + j] = eh
            work[o_xi + N * n + k * n + j] = (z[(k + 1) * n + j] - z[j]) * lam - eh
    for i in range(2 * N * n):
        work[o_w + i] = 0.0
    for blk in range(blocks):                 # V xi, column by column of each block
        b0, size = ip[_HEAD + blk], ip[_HEAD + blk + 1] - ip[_HEAD + blk]
        ob = o_V + ip[_HEAD + blocks + 1 + blk]
        wk = work[o_w + b0:o_w + b0 + size]
        for j in range(size):
            xj, col = work[o_xi + b0 + j], fp[ob + j * size:ob + (j + 1) * size]
            for i in range(size):
                wk[i] += col[i] * xj
    theta_of_weights(z, n, na, fp, o_G, fp, o_dev, fp[4], work, o_w, work, 0)


# -- the compiled integrator --------------------------------------------------------------------


# K holds the stages one after the other (stage j at j * size): a row of a 2-D K passed to the
# kernel would be a view, with its reference count, at every call.

def _combine(y, h, K, coefficients, row, count, out):
    """``out = y + h sum_{j < count} coefficients[row, j] K_j`` (stage by stage: contiguous
    loops)."""
    size = y.size
    for i in range(size):
        out[i] = 0.0
    for j in range(count):
        a = coefficients[row, j]
        if a != 0.0:
            for i in range(size):
                out[i] += a * K[j * size + i]
    for i in range(size):
        out[i] = y[i] + h * out[i]


def _stages(t, y, h, K, ytmp, A, C, first, last, ip, fp, work):
    """Stages ``first..last-1`` of a step into K (K_0 = f(t, y) already there)."""
    for st in range(first, last):
        _combine(y, h, K, A, st, st, ytmp)
        _rhs(t + C[st] * h, ytmp, K, st * y.size, ip, fp, work)


def _error_norm(tab, K, h, y, y_new, rtol, atol, work):
    """Hairer's error norm of the step (scipy's RK45 / DOP853 estimators); ``work`` (2, size)."""
    kind, ns, E, E3, E5 = tab[0], tab[1], tab[6], tab[7], tab[8]
    size = y.size
    for i in range(size):
        work[0, i] = 0.0
        work[1, i] = 0.0
    for j in range(ns + 1):
        a5 = E[j] if kind == 0 else E5[j]
        a3 = 0.0 if kind == 0 else E3[j]
        for i in range(size):
            work[0, i] += a5 * K[j * size + i]
            work[1, i] += a3 * K[j * size + i]
    e5, e3 = 0.0, 0.0
    for i in range(size):
        scale = atol[i] + max(abs(y[i]), abs(y_new[i])) * rtol
        e5 += (work[0, i] / scale) ** 2
        e3 += (work[1, i] / scale) ** 2
    if kind == 0:
        return abs(h) * np.sqrt(e5 / size)
    if e5 == 0.0 and e3 == 0.0:
        return 0.0
    return abs(h) * e5 / np.sqrt((e5 + 0.01 * e3) * size)


def _dense(tab, t_old, h, y_old, y_new, f_old, f_new, K, F, ytmp, ip, fp, work):
    """The step's dense-output coefficients into F (extra stages for DOP853)."""
    kind, ns, P, D, Ax, Cx = tab[0], tab[1], tab[9], tab[10], tab[11], tab[12]
    size = y_old.size
    if kind == 0:                               # y = y_old + h Q [x, x^2, x^3, x^4]
        for p in range(P.shape[1]):
            for i in range(size):
                acc = 0.0
                for j in range(ns + 1):
                    acc += K[j * size + i] * P[j, p]
                F[p, i] = acc
        return
    for e in range(Ax.shape[0]):                # DOP853's three extra stages
        st = ns + 1 + e
        for i in range(size):
            acc = 0.0
            for j in range(st):
                a = Ax[e, j]
                if a != 0.0:
                    acc += a * K[j * size + i]
            ytmp[i] = y_old[i] + h * acc
        _rhs(t_old + Cx[e] * h, ytmp, K, st * size, ip, fp, work)
    for i in range(size):
        dy = y_new[i] - y_old[i]
        F[0, i] = dy
        F[1, i] = h * f_old[i] - dy
        F[2, i] = 2.0 * dy - h * (f_new[i] + f_old[i])
    for p in range(D.shape[0]):
        for i in range(size):
            acc = 0.0
            for j in range(K.size // size):
                acc += D[p, j] * K[j * size + i]
            F[3 + p, i] = h * acc


def _interpolate(tab, x, h, y_old, F, out):
    """The dense output at the fraction x of the step into ``out``."""
    size = y_old.size
    if tab[0] == 0:
        for i in range(size):
            acc, xp = 0.0, 1.0
            for p in range(F.shape[0]):
                xp *= x
                acc += F[p, i] * xp
            out[i] = y_old[i] + h * acc
        return
    nf = F.shape[0]
    for i in range(size):
        acc = 0.0
        for q in range(nf):                      # scipy's Dop853DenseOutput: reversed F
            acc += F[nf - 1 - q, i]
            acc *= x if q % 2 == 0 else 1.0 - x
        out[i] = y_old[i] + acc


def _attempt(tab, ip, fp, work, t, h, y, f, y_new, f_new, K, ytmp, rtol, atol, norm_work):
    """One step of size h from (t, y, f = f(t, y)): y_new, f_new and the error norm."""
    ns = tab[1]
    size = y.size
    for i in range(size):
        K[i] = f[i]
    _stages(t, y, h, K, ytmp, tab[3], tab[5], 1, ns, ip, fp, work)
    _combine(y, h, K, tab[4], 0, ns, y_new)
    _rhs(t + h, y_new, f_new, 0, ip, fp, work)
    for i in range(size):
        K[ns * size + i] = f_new[i]
    return _error_norm(tab, K, h, y, y_new, rtol, atol, norm_work)


def _write_samples(tab, ip, fp, work, samples, k, t, h, y, y_new, f, f_new, K, F, ytmp, ys):
    """The states at the samples in (t, t + h] into ys from row k: the next row and the
    right-hand side calls made (DOP853's dense output takes three)."""
    t_new, calls, ready = t + h, 0, False
    while k < samples.size and samples[k] <= t_new:
        if samples[k] == t_new:
            for i in range(y.size):
                ys[k, i] = y_new[i]
        else:
            if not ready:
                _dense(tab, t, h, y, y_new, f, f_new, K, F, ytmp, ip, fp, work)
                calls, ready = (K.size // y.size - tab[1] - 1 if tab[0] == 1 else 0), True
            _interpolate(tab, (samples[k] - t) / h, h, y, F, ys[k])
        k += 1
    return k, calls


def _diverged(y):
    for i in range(y.size):
        if not np.isfinite(y[i]) or abs(y[i]) > DIVERGENCE_LIMIT:
            return True
    return False


def _integrate(tab, ip, fp, work, s0, s1, y0, samples, rtol, atol, max_step, max_steps, h_abs,
               ys):
    """Integrate dz/ds from s0 to s1, writing the states at ``samples`` (in (s0, s1], sorted)
    into the rows of ``ys``; see :func:`dopri_segment`.

    Returns ``(status, samples written, s and state of the last accepted step, steps, calls)``.
    """
    kind, ns, order = tab[0], tab[1], tab[2]
    size = y0.size
    K = np.zeros((ns + 1 + (tab[11].shape[0] if kind == 1 else 0)) * size)
    F = np.zeros((tab[9].shape[1] if kind == 0 else 3 + tab[10].shape[0], size))
    ytmp, norm_work = np.empty(size), np.empty((2, size))
    y, y_new = y0.copy(), np.empty(size)
    f, f_new = np.empty(size), np.empty(size)
    exponent = -1.0 / (order + 1)
    t = s0
    _rhs(t, y, f, 0, ip, fp, work)
    nfev, steps, k = 1, 0, 0
    for i in range(size):
        if not np.isfinite(f[i]):
            return _BAD_START, k, t, y, steps, nfev
    while t < s1:
        if steps >= max_steps:
            return _MAX_STEPS, k, t, y, steps, nfev
        min_step = DOPRI_MIN_STEP_ULPS * (np.nextafter(t, np.inf) - t)
        h_abs = min(max(h_abs, min_step), max_step)
        rejected = False
        while True:
            if h_abs < min_step:
                return _TOO_SMALL, k, t, y, steps, nfev
            t_new = min(t + h_abs, s1)
            h = t_new - t
            h_abs = abs(h)
            err = _attempt(tab, ip, fp, work, t, h, y, f, y_new, f_new, K, ytmp, rtol, atol,
                           norm_work)
            nfev += ns
            if err < 1.0:                          # False for a NaN error: rejected
                factor = (DOPRI_MAX_FACTOR if err == 0.0
                          else min(DOPRI_MAX_FACTOR, DOPRI_SAFETY * err ** exponent))
                h_abs *= min(1.0, factor) if rejected else factor
                break
            factor = DOPRI_SAFETY * err ** exponent if np.isfinite(err) else DOPRI_MIN_FACTOR
            h_abs *= max(DOPRI_MIN_FACTOR, factor)
            rejected = True
        steps += 1
        if _diverged(y_new):
            return _DIVERGED, k, t, y, steps, nfev
        k, calls = _write_samples(tab, ip, fp, work, samples, k, t, h, y, y_new, f, f_new, K, F,
                                  ytmp, ys)
        nfev += calls
        t = t_new
        y, y_new = y_new, y
        f, f_new = f_new, f
    return _FINISHED, k, t, y, steps, nfev


def _jit():
    """The compiled kernel and integrator (numba imported when first needed, cached on disk).
    The module's functions are replaced by their compiled versions so that they call one
    another compiled, by their global names; the entry point, _integrate, releases the GIL
    (the runs of an empirical limit with ``workers=2`` go side by side)."""
    global theta_of_weights, _rhs, _adversary, _combine, _stages, _error_norm, _dense
    global _interpolate, _attempt, _write_samples, _diverged, _integrate, _offsets
    with _COMPILING:
        if _JIT:
            return _JIT
        import numba
        jit = numba.njit(cache=True, nogil=True, error_model="numpy")
        inline = numba.njit(cache=True, error_model="numpy", inline="always")  # no call, no counts
        theta_of_weights = inline(getattr(compiled.theta_of_weights, "py_func",
                                          compiled.theta_of_weights))
        _offsets, _adversary = inline(_offsets), inline(_adversary)
        _rhs = jit(_rhs)
        _combine = jit(_combine)
        _stages, _error_norm = jit(_stages), jit(_error_norm)
        _dense, _interpolate, _diverged = jit(_dense), jit(_interpolate), jit(_diverged)
        _attempt, _write_samples = jit(_attempt), jit(_write_samples)
        _integrate = jit(_integrate)
        _JIT.update(rhs=_rhs, integrate=_integrate)
    return _JIT


# -- the Python side ----------------------------------------------------------------------------

def check_dopri(loop):
    """Raise :class:`DopriUnsupported` when ``method="dopri"`` cannot run ``loop``."""
    if not available():
        raise DopriUnsupported("method='dopri' needs numba (the optional extra lmi_ptc[fast]) and "
                               "lmi_ptc.simulation.compiled.ENABLED")
    if loop._compiled is None:
        raise DopriUnsupported("method='dopri' runs the compiled right-hand side only: a loop "
                               "without the plant's F, with a dense Laplacian and at most "
                               "COMPILED_RHS_MAX states")
    if loop.observer and not loop.adversarial and not getattr(loop.model, "piecewise_constant",
                                                              False):
        raise DopriUnsupported("method='dopri' needs a theta that is the continuous adversary's "
                               "or constant between restarts; this one varies in time")


def _diagonal_blocks(M):
    """The finest partition of range(len(M)) into consecutive blocks outside of which M is zero:
    the block starts and the blocks' entries (each column by column, one after the other)."""
    M = np.asarray(M, dtype=float)
    nz = (M != 0) | (M != 0).T
    reach = np.array([np.flatnonzero(row).max(initial=i) for i, row in enumerate(nz)], dtype=int)
    starts, far = [0], 0
    for i in range(len(M)):
        far = max(far, reach[i])
        if far == i and i + 1 < len(M):
            starts.append(i + 1)
    starts.append(len(M))
    entries = [M[a:b, a:b].T.ravel() for a, b in zip(starts[:-1], starts[1:])]
    return np.array(starts), entries


def _data(loop):
    """The kernel's arrays ``(ip, fp, work)`` for ``loop`` (the layout above the kernel), cached
    on it; a theta that is not the adversary's is still to set (:func:`_set_theta`)."""
    cached = getattr(loop, "_dopri_data", None)
    if cached is not None:
        return cached
    cr, gain = loop._compiled, loop.gain
    practical = gain.axis != "tau"
    starts, blocks = _diagonal_blocks(cr.W) if cr.adversarial else ([0], [])
    offsets = np.cumsum([0] + [b.size for b in blocks])
    ip = np.concatenate([[loop.n, loop.na, int(loop.observer), int(cr.adversarial),
                          int(not practical), len(blocks)], starts, offsets]).astype(np.int64)
    fp = np.concatenate([[gain.b, gain.T, gain.t_f if practical else 0.0,
                          gain.delta if practical else 1.0, cr.smoothing],
                         loop._mK, loop.G, cr.dev, np.asarray(loop._lfull, dtype=float).T.ravel(),
                         *blocks]).astype(float)
    o_r = getattr(_offsets, "py_func", _offsets)(loop.n, loop.na)[-1]
    work = np.zeros(o_r + loop.n + 2)          # ... | r^0 .. r^(n+1)
    work[:loop.na] = 1.0
    loop._dopri_data = (ip, fp, work)
    return loop._dopri_data


def _set_theta(data, theta):
    """Set the kernel's theta (a theta that is not the adversary's)."""
    data[2][:theta.size] = theta


def _initial_step(tab, data, s0, s1, y0, control, atol):
    """Hairer's initial step (scipy's ``select_initial_step``) with the compiled kernel."""
    from scipy.integrate._ivp.common import select_initial_step
    rhs = _JIT["rhs"]

    def fun(s, y):
        out = np.empty(y.size)
        rhs(s, np.ascontiguousarray(y, dtype=float), out, 0, *data)
        return out
    f0 = fun(s0, y0)
    if not np.all(np.isfinite(f0)):
        return 0.0
    with np.errstate(all="ignore"):
        return float(select_initial_step(fun, s0, y0, s1, control.max_step, f0, 1, tab[2],
                                         control.rtol, atol))


def dopri_segment(plan, s0, s1, y0, samples, control, max_steps):
    """The ``"dopri"`` path: one segment in compiled code (the :data:`INTEGRATORS
    <lmi_ptc.simulation.integrators.INTEGRATORS>` signature).

    Parameters
    ----------
    plan : Plan
        Of ``method="dopri"`` (agent-major layout).
    s0, s1 : float
        The segment in the integration variable.
    y0 : (size,) ndarray
        The state at s0.
    samples : ndarray
        Sorted sample points in (s0, s1], s1 the last.
    control : StepControl
        rtol, atol (one value or one per state), max_step.
    max_steps : int
        The segment's budget of steps.

    Returns
    -------
    Segment or None
        None when the segment failed (the caller repeats it step by step).
    note : str
        Why it failed ("" otherwise).
    """
    from .integrators import Segment
    loop = plan.loop   # checked by check_dopri when its plan was chosen
    jit = _jit()
    tab = _tableau(TABLEAU)
    data = _data(loop)
    if loop.observer and not loop._compiled.adversarial:
        # constant between restarts: theta at the segment's midpoint (a jump is a restart)
        _set_theta(data, loop.theta_at(float(loop.gain.t_of(0.5 * (s0 + s1)))))
    size = loop.size
    y0 = np.ascontiguousarray(y0, dtype=float)
    atol = np.ascontiguousarray(np.broadcast_to(np.asarray(control.atol, dtype=float), (size,)))
    samples = np.ascontiguousarray(samples, dtype=float)
    max_step = float(control.max_step)
    h0 = _initial_step(tab, data, s0, s1, y0, control, atol)
    ys = np.empty((samples.size, size))
    started = time.perf_counter()
    status, k, s_last, y_last, steps, nfev = jit["integrate"](
        tab, *data, float(s0), float(s1), y0, samples, float(control.rtol), atol, max_step,
        int(min(max_steps, np.iinfo(np.int64).max)), h0, ys)
    loop.nfev += nfev + 2
    loop.model_time += time.perf_counter() - started
    if status == _FINISHED:
        return Segment(samples, ys, "finished", float(s1), "", int(steps), 0), ""
    if status == _DIVERGED:
        s_out, y_out = samples[:k], ys[:k]
        if s_last > (s_out[-1] if k else s0):     # end with the last valid state
            s_out = np.append(s_out, s_last)
            y_out = np.vstack([y_out, y_last[None, :]])
        return Segment(s_out, y_out, "diverged", float(s_last), "", int(steps), 0), ""
    return None, _FAILED[status].format(max_steps) + f" (at s = {s_last:.17g})"
