"""Checks shared by the tests and independent of the library's own code paths: the small-gain
limit of one scalar uncertainty channel by a frequency sweep (and of an eigenvalue block), and the real loop's robust decay LMI
rebuilt at every vertex of a box on a dense P."""

import itertools

import numpy as np
from scipy.optimize import minimize_scalar

from lmi_ptc.error_systems import EigenvalueBlock, RealErrorSystem
from lmi_ptc.model import he


def hinf_limit(M, e, f):
    """``1 / ||f (sI - M)^-1 e||_inf`` by a frequency sweep refined by a bounded search (the
    small-gain limit of one scalar uncertainty channel; infinite gain when M is not Hurwitz)."""
    if np.linalg.eigvals(M).real.max() >= 0:
        return 0.0
    eye = np.eye(len(M))

    def gain(w):
        return abs((f @ np.linalg.solve(1j * w * eye - M, e)).item())
    ws = np.logspace(-6, 4, 3000)
    g = np.array([gain(w) for w in ws])
    k = int(g.argmax())
    lo, hi = np.log(ws[max(k - 1, 0)]), np.log(ws[min(k + 1, ws.size - 1)])
    r = minimize_scalar(lambda lw: -gain(np.exp(lw)), bounds=(lo, hi), method="bounded",
                        options={"xatol": 1e-12})
    return 1.0 / max(g.max(), -r.fun, gain(0.0))


def block_limit(problem, model, mu):
    """The small-gain limit of the eigenvalue block mu of ``model`` (b -> infinity): the largest
    uniform box the block's quadratic stability can certify."""
    A, H, F = EigenvalueBlock(problem, model, 1.0, mu).stability_system()
    return hinf_limit(A, H, F)


def vertex_residuals(problem, P, b, kappa_a, box, D2_factor=1.0):
    """The real loop's robust decay LMI at every vertex of the box, rebuilt here from M(Theta)
    on a dense P."""
    system = RealErrorSystem(problem, box)
    out = []
    for signs in itertools.product((-1.0, 1.0), repeat=problem.N):
        M = system.matrix(np.array(signs) * box)
        L = b * he(P @ M) + D2_factor * he(P @ system.D2) + kappa_a * P
        scale = max(np.linalg.norm(b * he(P @ M)), np.linalg.norm(L - b * he(P @ M)))
        out.append(np.linalg.eigvalsh(L)[-1] / scale)
    return np.array(out)
