"""The closed loop's right-hand side compiled by numba, for small linear loops (internal; its
names may change; tests and benchmarks may use it).

The optional extra ``lmi_ptc[fast]`` installs numba. With it, :class:`ClosedLoop` evaluates
``dz/ds`` of a loop without the plant's F, in the agent-major layout, with a dense Laplacian
(at most :data:`~lmi_ptc.tolerances.COMPILED_RHS_MAX` states), by ``_rhs_kernel`` instead
of numpy: the same arithmetic as :meth:`ClosedLoop.rhs_into` (protocols (u_k_1)/(32), the
observers (observer), the continuous adversary's ``theta_k = 1 + dtheta_k sign(g_k)`` of
:class:`~lmi_ptc.simulation.AdversarialSensitivity` against the design's V), in one call of a
few microseconds instead of about 60. That is what an adversarial run spends its time on: its
right-hand side is discontinuous in the state and LSODA evaluates it some 10^5 times.
Without numba nothing changes (the numpy path runs; tests compare the two).
"""

from importlib.util import find_spec
import threading
import warnings

import numpy as np

from ..exceptions import SimulationWarning
from ..tolerances import COMPILED_RHS_MAX

__all__ = ["ENABLED", "available", "CompiledRHS"]

#: Whether :class:`ClosedLoop` takes the compiled path where it applies (True when numba, the
#: optional extra lmi_ptc[fast], is installed; set it to False to run the numpy path, as the
#: tests and benchmarks do to compare).
ENABLED = find_spec("numba") is not None
_KERNELS = {}
_COMPILING = threading.Lock()   # the first runs of an empirical limit may start together


def available():
    """Whether numba is installed."""
    return find_spec("numba") is not None


def theta_of_weights(z, n, na, G, o_G, dev, o_dev, smoothing, w, o_w, theta, o_theta):
    """The adversary's theta from ``w = V xi`` (both kernels' last phase: this module's and
    :mod:`~lmi_ptc.simulation.dopri`'s): ``theta_k = 1 + dtheta_k sign(g_k)``, or tanh of
    ``g_k`` over ``smoothing`` times its scale. Each array comes with the offset where its
    values start (dopri's kernel passes its flat arrays whole: a slice costs a reference
    count)."""
    N = na - 1
    theta[o_theta] = 1.0
    for k in range(N):
        g, scale = 0.0, 0.0
        for j in range(n):
            wh, we = w[o_w + k * n + j], w[o_w + N * n + k * n + j]
            g += (wh - we) * G[o_G + j]
            scale += (abs(wh) + abs(we)) * abs(G[o_G + j])
        x1 = z[(k + 1) * n]
        g *= x1
        scale *= abs(x1)
        if smoothing > 0:
            theta[o_theta + k + 1] = 1.0 + dev[o_dev + k + 1] * (
                np.tanh(g / (smoothing * scale)) if scale > 0 else 0.0)
        else:
            theta[o_theta + k + 1] = 1.0 + dev[o_dev + k + 1] * np.sign(g)


def compiled_kernel(name):
    """The numba-compiled kernel ``name`` (numba imported, 0.6 s, only when a loop needs it;
    compiled once and cached on disk). The module's functions are replaced by their compiled
    versions, so that the right-hand side calls the compiled adversary by its global name."""
    global theta_of_weights, _adversary_into, _rhs_kernel
    with _COMPILING:
        if not _KERNELS:
            import numba
            jit = numba.njit(cache=True)
            theta_of_weights = _KERNELS["theta"] = jit(theta_of_weights)
            _adversary_into = _KERNELS["adversary"] = jit(_adversary_into)
            _rhs_kernel = _KERNELS["rhs"] = jit(_rhs_kernel)
    return _KERNELS[name]


def _rhs_kernel(z, out, r, sigma, n, na, mK, G, pw, pw_obs, lfull, observer, theta, adversarial,
                W, dev, smoothing):
    """``dz/ds`` into ``out`` (agent-major z = [x; xhat]); theta (na,) is read, or written by
    the adversary's choice when ``adversarial``."""
    m = na * n
    xh0 = m if observer else 0
    s = np.zeros(na)
    for a in range(na):
        for j in range(n):
            s[a] += z[xh0 + a * n + j] * mK[j] * r ** pw[j]
    u = lfull @ s
    for a in range(na):
        for j in range(n - 1):
            out[a * n + j] = z[a * n + j + 1]
        out[a * n + n - 1] = u[a]
    if observer:
        if adversarial:
            _adversary_into(z, r, n, na, G, pw, W, dev, smoothing, theta)
        for a in range(na):
            innovation = theta[a] * z[a * n] - z[m + a * n]
            for j in range(n):
                out[m + a * n + j] = innovation * r ** pw_obs[j] * G[j]
                if j < n - 1:
                    out[m + a * n + j] += z[m + a * n + j + 1]
            out[m + a * n + n - 1] += u[a]
    if sigma != 1.0:
        for i in range(out.size):
            out[i] *= sigma


def _adversary_into(z, r, n, na, G, pw, W, dev, smoothing, theta):
    """The continuous adversary's theta (ClosedLoop._adversary, one state) into ``theta``."""
    m, N = na * n, na - 1
    xi = np.empty(2 * N * n)
    for k in range(N):
        for j in range(n):
            lam = r ** pw[j]
            eh = (z[m + (k + 1) * n + j] - z[m + j]) * lam
            xi[k * n + j] = eh
            xi[N * n + k * n + j] = (z[(k + 1) * n + j] - z[j]) * lam - eh
    theta_of_weights(z, n, na, G, 0, dev, 0, smoothing, W @ xi, 0, theta, 0)


class CompiledRHS:
    """The compiled right-hand side of one closed loop (:func:`for_loop` says whether it
    applies)."""

    def __init__(self, loop):
        self.loop = loop
        self.args = (loop.n, loop.na, loop._mK, loop.G, loop.pw, loop.pw_obs,
                     np.ascontiguousarray(loop._lfull, dtype=float), loop.observer)
        self.adversarial = bool(loop.adversarial and not loop.sampled)
        if self.adversarial:
            self.W = np.ascontiguousarray(loop.lyapunov.matrix(), dtype=float)
            self.dev = np.asarray(loop.dev, dtype=float)
            self.smoothing = float(loop.model.smoothing)
        else:
            self.W, self.dev, self.smoothing = np.zeros((1, 1)), np.zeros(loop.na), 0.0
        self.theta = np.ones(loop.na)
        self.rhs_kernel = compiled_kernel("rhs")
        self.adversary_kernel = compiled_kernel("adversary")

    @staticmethod
    def for_loop(loop):
        """A CompiledRHS for ``loop``, or None (numba absent or :data:`ENABLED` False, the plant's
        F, a sparse Laplacian, more than COMPILED_RHS_MAX states)."""
        global ENABLED
        if (not ENABLED or loop.plant.F is not None or loop.size > COMPILED_RHS_MAX
                or not isinstance(loop._lfull, np.ndarray)):
            return None
        try:
            compiled = CompiledRHS(loop)
            compiled._evaluate(np.zeros(loop.size), np.empty(loop.size), 1.0, 1.0)   # compiles
        except Exception as exc:   # numba present but unable to compile: the numpy path
            ENABLED = False
            warnings.warn(f"numba could not compile the closed loop's right-hand side "
                          f"({type(exc).__name__}: {exc}); the numpy path runs instead",
                          SimulationWarning, stacklevel=2)
            return None
        return compiled

    def adversary_theta(self, r, z):
        """The continuous adversary's theta (na,) at gain r and agent-major state z."""
        theta = np.empty(self.loop.na)
        n, na, G, pw = self.loop.n, self.loop.na, self.loop.G, self.loop.pw
        self.adversary_kernel(z, r, n, na, G, pw, self.W, self.dev, self.smoothing, theta)
        return theta

    def __call__(self, t, r, sigma, z, out):
        if self.loop.observer and not self.adversarial:
            self.theta[:] = self.loop.theta_at(t)
        return self._evaluate(z, out, r, sigma)

    def _evaluate(self, z, out, r, sigma):
        """The kernel at the current theta (the adversary's, when adversarial, chosen in it)."""
        self.rhs_kernel(z, out, r, sigma, *self.args, self.theta, self.adversarial, self.W,
                        self.dev, self.smoothing)
        return out
