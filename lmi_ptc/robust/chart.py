"""The design chart of the eigenbasis method: the certified box and the least b of one eigenvalue
block against the eigenvalue mu (docs/conventions.md §9).

For a uniform box the robust LMI of an error system splits into one block per eigenvalue mu of
Lbar, the LMI of a single follower pinned to the leader with weight mu
(:class:`~lmi_ptc.error_systems.EigenvalueBlock`). A network is certified where every one of its
eigenvalues' blocks is, so the chart of ``delta*(mu)`` (the largest certified box of the block)
and ``b*(mu)`` (the least b of the block at a given box) for given n, K, G and kappa_a tells the
certified box and b of *any* network from its spectrum: the least ``delta*`` and the greatest
``b*`` over its eigenvalues. Each chart point is certified (its block's certificate rechecked by
eigenvalues); reading a network off the chart between grid points is not (certify the network
with :func:`lmi_ptc.robust.certified_delta_theta` or :func:`lmi_ptc.robust.min_b_gevp`).

References
----------
Paper (dV-final); docs/conventions.md §9.
"""

from dataclasses import dataclass
import time

import numpy as np

from .._progress import reporter
from .._results import Result, format_table, format_value
from .._validation import check_problem, finite_array, positive_int, positive_real
from ..exceptions import ModelError, NotHurwitzError
from ..model import Network
from ..tolerances import B_RTOL, EXACT_SPECTRUM_MAX_N, SCALE_RTOL
from .common import DEFAULT_KAPPA_A, check_model

__all__ = ["DesignChart", "design_chart"]


@dataclass(frozen=True, repr=False)
class DesignChart(Result):
    """The eigenvalue blocks' certified box and least b against the eigenvalue mu.

    Attributes
    ----------
    problem : ConsensusProblem
        Its n, K, G (and T, the least b allowed) define the blocks; its network's eigenvalues
        are drawn on the chart.
    model : str
        The error system: ``"real"`` (the closed loop that runs) or ``"paper"`` ((33)).
    mu : (k,) ndarray
        The eigenvalues charted, ascending.
    delta_star : (k,) ndarray
        The largest certified uniform box of each block (b -> infinity: quadratic stability);
        0 where the block is not Hurwitz.
    delta_residual : (k,) ndarray
        The residual of each block's certificate at ``delta_star`` (< 0: it holds strictly).
    box : float
        The uniform box at which ``b_star`` is charted (NaN: not charted).
    kappa_a : float
    b_star : (k,) ndarray
        The least certified b (at least T) of each block at ``box``; NaN where no b up to
        ``B_MAX`` is certified (``box >= delta_star``).
    b_residual : (k,) ndarray
        The residual of each block's robust decay LMI at ``b_star``.
    network_eigenvalues : (N,) ndarray or None
        The eigenvalues of the problem's network (the chart's rug).
    n_sdps : int
    wall_time : float
    """

    problem: object
    model: str
    mu: np.ndarray
    delta_star: np.ndarray
    delta_residual: np.ndarray
    box: float
    kappa_a: float
    b_star: np.ndarray
    b_residual: np.ndarray
    network_eigenvalues: np.ndarray
    n_sdps: int
    wall_time: float

    _repr_fields = ("model", "box", "kappa_a", "n_sdps")

    def read(self, eigenvalues=None):
        """What the chart says of a network with these eigenvalues (default the problem's):
        ``(delta, b)``, the least ``delta_star`` and the greatest ``b_star`` over them,
        interpolated linearly in log mu between the grid points. A reading, not a certificate.
        """
        lam = self.network_eigenvalues if eigenvalues is None else finite_array(
            eigenvalues, "eigenvalues")
        if lam is None:
            raise ModelError("eigenvalues: the chart's problem has no computed spectrum; give "
                             "the eigenvalues of Lbar")
        lam = np.asarray(lam, dtype=float).ravel()
        if np.any(lam < self.mu[0]) or np.any(lam > self.mu[-1]):
            raise ModelError(f"eigenvalues must lie within the chart's range [{self.mu[0]:.3g}, "
                             f"{self.mu[-1]:.3g}]; got [{lam.min():.3g}, {lam.max():.3g}]")
        x = np.log(self.mu)
        delta = float(np.interp(np.log(lam), x, self.delta_star).min())
        b = float(np.interp(np.log(lam), x, self.b_star).max()) if np.isfinite(self.box) \
            else float("nan")
        return delta, b

    def summary(self):
        rows = [[format_value(m), format_value(d), format_value(b)]
                for m, d, b in zip(self.mu, self.delta_star, self.b_star)]
        head = (f"Design chart of the {self.model} error system (eigenbasis blocks; n = "
                f"{self.problem.n}, K = {self.problem.K.ravel().tolist()}, G = "
                f"{self.problem.G.ravel().tolist()}, kappa_a = {format_value(self.kappa_a)}): "
                f"{self.mu.size} eigenvalues, {self.n_sdps} SDPs, {self.wall_time:.2f} s")
        lines = [head, format_table(["mu", "delta*", f"b* (box {format_value(self.box)})"],
                                    rows)]
        if self.network_eigenvalues is not None:
            delta, b = self.read()
            lines.append(f"the problem's network read off the chart (not a certificate): "
                         f"delta_theta {format_value(delta)}, b {format_value(b)}")
        return "\n".join(lines)

    def plot(self, ax=None, eigenvalues=None):
        """``delta*(mu)`` and, when charted, ``b*(mu)`` on log axes, a network's eigenvalues (by
        default the problem's) drawn as a rug on both.

        Returns
        -------
        matplotlib.figure.Figure
        """
        import matplotlib.pyplot as plt
        from .._plotting import set_log_axis
        charted_b = np.isfinite(self.box)
        if ax is None:
            fig, axes = plt.subplots(2 if charted_b else 1, 1, sharex=True,
                                     figsize=(6.4, 6.0 if charted_b else 3.6), squeeze=False)
            axes = axes[:, 0]
        else:
            axes, fig = np.atleast_1d(ax), np.atleast_1d(ax)[0].figure
        lam = self.network_eigenvalues if eigenvalues is None else np.ravel(eigenvalues)
        series = [(self.delta_star, "certified delta_theta, delta*(mu)")]
        if charted_b:
            series.append((self.b_star, f"least b at delta_theta = {self.box:g}, b*(mu)"))
        for axis, (values, label) in zip(axes, series):
            axis.plot(self.mu, values, "o-", ms=3, label=label)
            if lam is not None:
                axis.plot(lam, np.zeros_like(lam), "|", color="k", ms=12,
                          transform=axis.get_xaxis_transform(), label="eigenvalues of Lbar")
            axis.set_ylabel(label.split(",")[0])
            set_log_axis(axis, "x")
            axis.legend(loc="best", fontsize="small")
        if charted_b:
            set_log_axis(axes[1], "y")
        axes[-1].set_xlabel("eigenvalue mu of Lbar")
        axes[0].set_title(f"{'real loop' if self.model == 'real' else '(33)'}: one block per "
                          "eigenvalue (certified at each point)", fontsize="medium")
        return fig


def _single_follower(problem, mu):
    """The block of eigenvalue mu as a problem: one follower pinned with weight mu (None when its
    closed loop is not Hurwitz)."""
    try:
        return problem.replace(network=Network(np.zeros((1, 1)), [mu]),
                               delta_theta=float(problem.delta_theta.max()),
                               rho=problem.rho.max(axis=0))
    except NotHurwitzError:
        return None


def _default_grid(problem, n_points):
    """A geometric grid one decade beyond the problem's spectrum on either side (its dense
    eigenvalues up to ``EXACT_SPECTRUM_MAX_N`` followers, else its enclosure)."""
    if problem.N <= EXACT_SPECTRUM_MAX_N:
        lam = problem.network.eigenvalues
        lo, hi, rug = float(lam[0]), float(lam[-1]), np.array(lam)
    else:
        enclosure = problem.network.enclosure
        lo, hi, rug = enclosure.lower, enclosure.upper, None
    return np.geomspace(lo / 10.0, hi * 10.0, n_points), rug


def _chart_point(problem, mu, model, box, kappa_a, rtol, b_rtol):
    """``(delta*, its residual, b*, its residual, SDPs)`` of the block of mu."""
    from .gevp import min_b_gevp
    from .sensitivity import certified_delta_theta
    from .spectral import stability_residual
    single = _single_follower(problem, mu)
    if single is None:
        return 0.0, float("nan"), float("nan"), float("nan"), 0
    r = certified_delta_theta(single, method="eigenbasis", profile="uniform", model=model,
                              design=False, rtol=rtol)
    residual = (stability_residual(single, model, r.scale, r.Pc_stability)
                if r.Pc_stability is not None else float("nan"))
    b, b_res, n = float("nan"), float("nan"), len(r.statuses)
    if np.isfinite(box) and box < r.max_delta_theta:
        d = min_b_gevp(single, delta_theta=box, kappa_a=kappa_a, method="eigenbasis",
                       model=model, b_rtol=b_rtol, strict=False)
        b, b_res, n = d.b, d.certificates.get("robust_decay", float("nan")), n + len(d.solves)
    return r.max_delta_theta, residual, b, b_res, n


def design_chart(problem, *, mu=None, box=None, kappa_a=DEFAULT_KAPPA_A, model="real",
                 n_points=25, rtol=SCALE_RTOL, b_rtol=B_RTOL, progress=None):
    """The eigenbasis method's design chart: ``delta*(mu)`` and ``b*(mu)`` of the eigenvalue
    blocks of ``problem``'s n, K, G (docs/conventions.md §9).

    Each point is the certified result of the block of eigenvalue mu, the problem of one
    follower pinned with weight mu: :func:`lmi_ptc.robust.certified_delta_theta` (uniform
    profile, b -> infinity) and, at the uniform ``box``, :func:`lmi_ptc.robust.min_b_gevp`
    (b at least the problem's T), both with ``method="eigenbasis"``. A network's certified
    values are the least ``delta*`` and the greatest ``b*`` over its eigenvalues.

    Parameters
    ----------
    problem : ConsensusProblem
        n, K, G, T; its network's eigenvalues set the default grid and are drawn on the chart.
    mu : array_like, optional
        The eigenvalues to chart (positive); default ``n_points`` geometric points from a decade
        below the network's smallest eigenvalue to a decade above its largest.
    box : float, optional
        The uniform box of ``b*``; default the problem's largest ``delta_theta`` (0: b is not
        charted).
    kappa_a : float
    model : {"real", "paper"}
    n_points : int
    rtol, b_rtol : float
        The bisections' relative widths (as :func:`~lmi_ptc.robust.certified_delta_theta` and
        :func:`~lmi_ptc.robust.min_b_gevp`).
    progress : None, bool or callable
        A report per eigenvalue charted (as the other long calls).

    Returns
    -------
    DesignChart

    Examples
    --------
    >>> from lmi_ptc.examples import paper_problem
    >>> chart = design_chart(paper_problem(), mu=[0.1206, 1.0], box=0.1)
    >>> [round(float(d), 3) for d in chart.delta_star]
    [0.509, 0.676]
    """
    t0 = time.perf_counter()
    check_problem(problem)
    model = check_model(model)
    kappa_a = positive_real(kappa_a, "kappa_a")
    n_points = positive_int(n_points, "n_points")
    box = float(problem.delta_theta.max()) if box is None else float(
        finite_array(box, "box"))
    if not 0.0 <= box < 1.0:
        raise ModelError(f"box must lie in [0, 1); got {box:g}")
    box = box if box > 0 else float("nan")
    if mu is None:
        grid, rug = _default_grid(problem, n_points)
    else:
        grid = np.sort(finite_array(mu, "mu").ravel())
        if grid.size == 0 or np.any(grid <= 0):
            raise ModelError("mu must hold at least one eigenvalue, all positive")
        rug = problem.network.eigenvalues if problem.N <= EXACT_SPECTRUM_MAX_N else None
    points = []
    with reporter(progress, grid.size, "design chart") as report:
        for m in grid:
            points.append(_chart_point(problem, float(m), model, box, kappa_a, rtol, b_rtol))
            report.step(f"mu {m:.4g}: delta* {points[-1][0]:.4g}")
        report.finish(f"{grid.size} eigenvalues charted")
    cols = np.array(points, dtype=float).T
    return DesignChart(problem=problem, model=model, mu=grid, delta_star=cols[0],
                       delta_residual=cols[1], box=box, kappa_a=kappa_a, b_star=cols[2],
                       b_residual=cols[3], network_eigenvalues=rug, n_sdps=int(cols[4].sum()),
                       wall_time=time.perf_counter() - t0)

