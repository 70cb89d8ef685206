"""Does a design of the paper's model also decrease its own V along the real loop?

The pencil designs certify the paper's error system (33). Their V (35) with their b decreases
as (dV-final) says along the real loop too exactly when
``b He(P M_real(Theta_v)) + He(P D2) + kappa_a P <= 0`` at every vertex of the box, with
``P = blockdiag(Pc, c P0)`` and ``M_real`` the real loop's matrix (docs/conventions.md §8);
the Phi term is bounded as in (52)-(58-1) in both models (it enters the eps block only).
"""

from dataclasses import dataclass

import numpy as np

from .._results import Result
from .. import inequalities as ineq
from ..error_systems import error_system, vertex_deviations
from ..exceptions import ModelError
from ..tolerances import CERTIFICATE_RTOL, VERTEX_N_LIMIT

__all__ = ["RealLoopCheck", "real_loop_check"]


@dataclass(frozen=True, repr=False)
class RealLoopCheck(Result):
    """The paper-model design's V along the real loop, vertex by vertex.

    Attributes
    ----------
    residual : float
        The largest residual over the vertices (:func:`lmi_ptc.eigen.inequality_residual`).
    holds : bool
        ``residual <= CERTIFICATE_RTOL``: the design's V also decreases along the real loop.
    worst_theta : (N,) ndarray
        The vertex theta of the largest residual.
    n_vertices : int
    model : str
        ``"real"``: the error system checked.
    """

    residual: float
    holds: bool
    worst_theta: np.ndarray
    n_vertices: int
    model: str = "real"

    _repr_fields = ("residual", "holds", "n_vertices", "model")


def real_loop_check(design):
    """Check a Theorem 3 (or 4) design's own V (35) and b against the real loop's robust decay
    LMI at every vertex of its box (``design.problem.delta_theta``).

    Returns
    -------
    RealLoopCheck

    Raises
    ------
    ModelError
        More than ``VERTEX_N_LIMIT`` uncertain followers (2^m vertices).
    """
    pb = design.problem
    dtheta = pb.delta_theta
    m = int((dtheta > 0).sum())
    if m > VERTEX_N_LIMIT:
        raise ModelError(f"{m} uncertain followers give 2^{m} vertices; the real-loop check is "
                         f"built for at most {VERTEX_N_LIMIT}")
    system = error_system(pb, dtheta, "real")
    residuals = ineq.robust_decay_residuals(design.lyapunov.matrix(), system.vertex_matrices(),
                                            system.D2, design.kappa_a, design.b)
    k = int(np.argmax(residuals))
    return RealLoopCheck(residual=float(residuals[k]),
                         holds=bool(residuals[k] <= CERTIFICATE_RTOL),
                         worst_theta=1.0 + vertex_deviations(dtheta)[k],
                         n_vertices=len(residuals))
