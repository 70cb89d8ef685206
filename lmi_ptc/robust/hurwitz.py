"""The constant-theta limit: every vertex of an error system Hurwitz (eigenvalues only).

For the box ``theta_k in [1 - s d_k, 1 + s d_k]`` the etahat block of (33) at
a constant vertex theta is ``Ac + Ag kron(Theta - I, I_n)``; the limit is the
largest s at which every vertex is Hurwitz. Being Hurwitz at the vertices is
necessary for the quadratic stability the direct LMI certifies, so every
certified scale is at most this limit (docs/conventions.md §5.2).

References
----------
Paper (33), (Ag).
"""

from dataclasses import dataclass

import numpy as np

from .._progress import reporter
from .._results import Result
from .._validation import check_problem, positive_int, relative_tolerance
from ..error_systems import error_system, sign_vertices, vertex_deviations
from ..exceptions import ModelError
from ..tolerances import (HURWITZ_ATOL, HURWITZ_END_THETA, HURWITZ_GRID, HURWITZ_RTOL,
                          VERTEX_N_LIMIT)
from .common import check_model, resolve_profile

__all__ = ["ConstantThetaLimit", "constant_theta_limit", "hurwitz_limit"]


@dataclass(frozen=True, repr=False)
class ConstantThetaLimit(Result):
    """Largest scale at which every vertex matrix is Hurwitz: ``Ac + Ag kron(Theta - I, I_n)``
    of (33), or the real loop's ``M(Theta)`` (``model``).

    Attributes
    ----------
    profile : (N,) ndarray
        The delta_theta profile d; the box is ``|theta_k - 1| <= s d_k``.
    profile_note : str
    scale : float
        Largest scale found Hurwitz at every vertex (lower end of the final bracket).
    scale_upper : float
        Smallest scale found non-Hurwitz at some vertex (``inf`` when none below
        ``1 / max d`` is).
    max_delta_theta, max_delta_theta_upper : float
        ``scale * max(d)`` and ``scale_upper * max(d)``.
    critical_theta : (N,) ndarray or None
        The vertex ``theta`` that loses stability first (at ``scale_upper``).
    capped : bool
        True when no vertex loses stability before the end of the allowed range: every vertex
        stays Hurwitz up to ``delta_theta = 1`` (``scale = 1 / max d``), or the first lost
        vertex has a ``theta_k`` below ``HURWITZ_END_THETA`` (as ``theta_k -> 0``, outside
        Assumption 2's ``theta_k > 0``, the abscissa tends to 0 and crosses ``-HURWITZ_ATOL``
        just below the end).
    n_vertices : int
        Vertices tested.
    exhaustive : bool
        False when a random sample of vertices was used (then ``scale`` is an
        upper bound of the exhaustive limit).
    model : str
        The error system: ``"paper"``, (33), or ``"real"``.
    """

    profile: np.ndarray
    profile_note: str
    scale: float
    scale_upper: float
    max_delta_theta: float
    max_delta_theta_upper: float
    critical_theta: np.ndarray
    capped: bool
    n_vertices: int
    exhaustive: bool
    model: str = "paper"

    _repr_fields = ("max_delta_theta", "max_delta_theta_upper", "capped", "exhaustive", "model")


def _worst_abscissa(Ac, E, s):
    """Spectral abscissa of each ``Ac + s E_v`` (E of shape (m, nN, nN)); returns (max, argmax)."""
    ab = np.linalg.eigvals(Ac[None] + s * E).real.max(axis=1)
    k = int(np.argmax(ab))
    return float(ab[k]), k


def _vertex_perturbations(problem, d, delta, model):
    """``(A, [E_v])``: the nominal matrix and the vertex perturbations ``A + s E_v`` of the
    etahat block of (33) (``model="paper"``) or of the whole real loop."""
    system = error_system(problem, d, model)
    return system.stability_system()[0], [system.stability_perturbation(row) for row in delta]


def hurwitz_budget(rtol):
    """Steps of :func:`hurwitz_limit` to report: the grid, then the bisection of one grid
    interval to ``rtol`` (more when the first grid point already fails)."""
    return HURWITZ_GRID + int(np.ceil(np.log2(1.0 / rtol)))


def _verdict(s, d, ab):
    return f"max delta_theta {s * float(d.max()):.6g}: " + (
        "not Hurwitz" if ab >= -HURWITZ_ATOL else "Hurwitz")


def hurwitz_limit(problem, d, signs, rtol, model="paper", report=None):
    """Grid scan and bisection of the worst spectral abscissa over the given vertices (rows of
    ``signs`` over the followers with ``d_k > 0``); returns ``(lo, hi, critical theta)``.

    The scan evaluates the worst spectral abscissa on ``HURWITZ_GRID`` scales in
    ``(0, 1 / max d]`` and bisects between the last Hurwitz and the first non-Hurwitz grid point
    (a loss of stability narrower than the grid spacing that is regained before the next grid
    point would be missed). ``report`` (a :class:`lmi_ptc._progress.Reporter`) hears of every
    scale evaluated.
    """
    delta = vertex_deviations(d, signs)
    Ac, E = _vertex_perturbations(problem, d, delta, model)
    E = np.stack(E)
    lo, hi, k_hi = 0.0, np.inf, None
    for s in (1.0 / d.max()) * np.arange(1, HURWITZ_GRID + 1) / HURWITZ_GRID:
        ab, k = _worst_abscissa(Ac, E, s)
        if report is not None:
            report.step(_verdict(s, d, ab))
        if ab >= -HURWITZ_ATOL:
            hi, k_hi = float(s), k
            break
        lo = float(s)
    while np.isfinite(hi) and hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        ab, k = _worst_abscissa(Ac, E, mid)
        if report is not None:
            report.step(_verdict(mid, d, ab))
        if ab >= -HURWITZ_ATOL:
            hi, k_hi = mid, k
        else:
            lo = mid
    crit = None if k_hi is None else 1.0 + hi * delta[k_hi]
    return lo, hi, crit


def _vertex_signs(m, n_samples, seed):
    """Every sign vertex, or (beyond ``VERTEX_N_LIMIT`` uncertain followers) a random sample plus
    the two uniform ones; returns ``(signs, exhaustive)``."""
    if m <= VERTEX_N_LIMIT:
        return sign_vertices(m), True
    if n_samples is None:
        raise ModelError(f"{m} uncertain followers give 2^{m} vertices; pass n_samples= to test a "
                         f"random sample (an upper bound) or reduce the problem (limit "
                         f"{VERTEX_N_LIMIT})")
    n_samples = positive_int(n_samples, "n_samples")
    rng = np.random.default_rng(seed)
    signs = np.vstack([np.ones((1, m)), -np.ones((1, m)),
                       rng.choice((-1.0, 1.0), size=(n_samples, m))])
    return signs, False


def constant_theta_limit(problem, *, profile=None, rtol=HURWITZ_RTOL, n_samples=None, seed=0,
                         model="paper", progress=None):
    """The constant-theta vertex limit: every vertex matrix Hurwitz (no SDP).

    ``model="paper"``: the etahat block ``Ac + Ag kron(Theta - I, I_n)`` of (33);
    ``model="real"``: the whole matrix ``M(Theta)`` of the real loop (docs/conventions.md §8),
    whose eps block depends on theta.

    Parameters
    ----------
    problem : ConsensusProblem
    profile : None, "uniform" or (N,) array_like
        The direction d. Default ``problem.delta_theta`` (ones, with a
        warning, when it is all zero).
    rtol : float
        Relative width of the final bracket.
    n_samples : int, optional
        Required when more than ``VERTEX_N_LIMIT`` followers are uncertain:
        test this many random vertices plus the two uniform ones; the result is
        then an upper bound of the exhaustive limit (``exhaustive=False``).
    seed : int
        Seed of the vertex sample.
    model : {"paper", "real"}
    progress : None, bool or callable
        Progress of the scan (the library never prints): None or False (default) silent; True
        a tqdm bar when tqdm is installed (silent without it); a callable
        ``progress(done, total, message)`` is called after each scale evaluated on every
        vertex (``total`` the ``HURWITZ_GRID`` grid points plus the bisection's
        ``ceil(log2(1 / rtol))`` steps; the message the max delta_theta and whether every
        vertex matrix is Hurwitz there) and once more with ``done == total`` at the end.

    Returns
    -------
    ConstantThetaLimit

    Raises
    ------
    ModelError
        Bad arguments, or more than ``VERTEX_N_LIMIT`` uncertain followers
        without ``n_samples``.

    References
    ----------
    Paper (33), (Ag); docs/conventions.md §5.2.

    Examples
    --------
    >>> from lmi_ptc.examples import paper_problem
    >>> round(constant_theta_limit(paper_problem(), profile="uniform").max_delta_theta, 4)
    0.2313
    """
    check_problem(problem)
    rtol = relative_tolerance(rtol, "rtol")
    model = check_model(model)
    d, note = resolve_profile(problem, profile)
    signs, exhaustive = _vertex_signs(int((d > 0).sum()), n_samples, seed)
    with reporter(progress, hurwitz_budget(rtol), "constant-theta limit") as report:
        lo, hi, crit = hurwitz_limit(problem, d, signs, rtol, model, report)
        report.finish(f"Hurwitz up to max delta_theta {lo * float(d.max()):.6g}")
    dmax = float(d.max())
    return ConstantThetaLimit(profile=d, profile_note=note, scale=lo, scale_upper=hi,
                              max_delta_theta=lo * dmax, max_delta_theta_upper=hi * dmax,
                              critical_theta=crit,
                              capped=bool(crit is None or crit.min() < HURWITZ_END_THETA),
                              n_vertices=int(signs.shape[0]), exhaustive=exhaustive, model=model)
