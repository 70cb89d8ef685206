"""The robust LMIs of an error system in the Laplacian eigenbasis: one small LMI per eigenvalue
of Lbar, or per interval of its spectrum (docs/conventions.md §9).

For a uniform box ``|theta_k - 1| <= delta`` and the S-procedure with one full-block
multiplier (``w = diag(theta - 1) Fb xi`` satisfies ``w' w <= delta^2 |Fb xi|^2``), every matrix
of the robust LMI of either error system is ``kron(I_N, .)`` or ``kron(Lbar, .)``; in the
eigenbasis of Lbar the LMI splits exactly into one block per eigenvalue mu, the LMI of the
error system of a single follower pinned with weight mu
(:class:`~lmi_ptc.error_systems.EigenvalueBlock`, built by the same builders of
:mod:`lmi_ptc.inequalities` as the whole system). ``M(mu)`` is affine in mu, so one block
matrix feasible at both ends of an interval ``[mu_a, mu_b]`` certifies every eigenvalue in it;
so does a block matrix affine in mu whose change along the interval is zero on the input of the
slope of M(mu) (an *affine piece*, (9.3) of docs/conventions.md §9: the scale search's pieces),
each end with its own block.

:class:`SpectralSet`
    what must be covered: every distinct eigenvalue of Lbar, padded by the error bound of its
    computation (``"eigenvalues"``, exact), or a rigorous enclosure ``[lower, upper]`` of the
    whole spectrum (``"interval"``, scalable: only bounds on the extreme eigenvalues).
:class:`SpectralCover`
    covers it at one trial value (a box scale, or b) by pieces, each an interval certified by
    one block matrix from one small SDP; a piece that fails is split (at an eigenvalue index,
    or at its geometric midpoint) until a leaf fails, which ends the trial.
:class:`SpectralStabilityLmi`, :class:`SpectralGevpLmi`, :class:`SpectralForm`
    the interfaces of :class:`~lmi_ptc.robust.forms.QuadraticStabilityLmi`,
    :class:`~lmi_ptc.robust.forms.GevpLmi` and :class:`~lmi_ptc.robust.forms.RobustDecayForm`,
    so that the certified bisections of :mod:`lmi_ptc.robust.sensitivity` and
    :mod:`lmi_ptc.robust.gevp` drive them unchanged. Their certificate is an
    :class:`~lmi_ptc.eigenbasis.EigenbasisMatrix`, every piece's multiplier rescaled to 1 (the
    blocks are homogeneous), so that the assembled matrix is a certificate of the full-block
    S-procedure in the agent basis too.

Every piece's answer is rechecked by eigenvalues at both ends of its interval, each end with its
own block (the LMI is affine in mu along the piece, so its largest eigenvalue is convex in mu and
greatest at an end).

References
----------
Paper (33), (dV-final), (52); docs/conventions.md §9; Boyd et al., *Linear Matrix Inequalities
in System and Control Theory*, SIAM 1994, §5.1 (norm-bound uncertainty, full-block
multipliers).
"""

from dataclasses import dataclass
import threading

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from .._results import Result
from .. import inequalities as ineq
from ..eigen import inequality_residual
from ..eigenbasis import EigenbasisMatrix
from ..error_systems import EigenvalueBlock
from ..exceptions import PencilError
from ..pencil import threshold
from ..solver import ACCEPTED, FAILED, INFEASIBLE, SolveInfo, solve_sdp, worst_status
from ..tolerances import (ASSEMBLED_RECHECK_MAX_SIZE, COVER_MIN_WIDTH_RTOL,
                          EIGENVALUE_MERGE_RTOL, EIGENVALUE_PAD_FACTOR, EXACT_SPECTRUM_MAX_N,
                          MODAL_COND_MAX, VERTEX_N_LIMIT)
from .common import SPECTRUM_MODES, check_spectrum, is_strict, positive_definite
from .forms import BisectionStep, RobustDecayForm
from .memory import check_piece_memory

__all__ = ["SPECTRUM_MODES", "SpectralSet", "spectral_set", "SpectralCover",
           "eigenbasis_matrix", "SpectralStabilityLmi", "SpectralGevpLmi", "SpectralForm",
           "stability_residual", "rho_norm", "affine_pair", "is_affine_pair"]


@dataclass(frozen=True, repr=False)
class SpectralSet(Result):
    """The part of the real line a spectral certificate must cover.

    Attributes
    ----------
    mode : str
        ``"eigenvalues"``: every distinct eigenvalue of Lbar (exact); ``"interval"``: a rigorous
        enclosure of the spectrum (sufficient: it certifies every eigenvalue the enclosure could
        hold).
    atoms : (k, 2) ndarray
        ``[lo, hi]`` intervals, ascending and disjoint: each a cluster of eigenvalues equal
        within ``EIGENVALUE_MERGE_RTOL``, padded by the error bound of their computation
        (``"eigenvalues"``), or the enclosure (``"interval"``, one atom).
    counts : (k,) ndarray or None
        How many eigenvalues each atom holds (None for the enclosure).
    source : str
        How the atoms were obtained.
    N : int
        The number of followers.
    """

    mode: str
    atoms: np.ndarray
    counts: np.ndarray
    source: str
    N: int

    _repr_fields = ("mode", "N", "n_atoms", "lower", "upper")

    @property
    def n_atoms(self):
        return int(len(self.atoms))

    @property
    def lower(self):
        return float(self.atoms[0, 0])

    @property
    def upper(self):
        return float(self.atoms[-1, 1])


def spectral_set(network, mode="auto"):
    """The :class:`SpectralSet` of ``network``'s Lbar in ``mode`` (:data:`SPECTRUM_MODES`).

    ``"eigenvalues"``: the eigenvalues of Lbar (dense up to ``EXACT_SPECTRUM_MAX_N`` followers,
    else LAPACK's banded solver when Lbar is banded,
    :meth:`lmi_ptc.model.Network.banded_eigenvalues`, else dense), merged within
    ``EIGENVALUE_MERGE_RTOL`` and padded by ``EIGENVALUE_PAD_FACTOR N eps lambda_max`` on each side
    (LAPACK's symmetric eigensolvers are backward stable: each computed eigenvalue lies within
    ``p(N) eps ||Lbar||`` of an exact one, with p(N) of modest growth), clipped to the rigorous
    enclosure beyond ``EXACT_SPECTRUM_MAX_N``. ``"interval"``: that enclosure of the spectrum from
    the sparse Lbar (:attr:`lmi_ptc.model.Network.enclosure`). ``"auto"``: the eigenvalues up to
    ``EXACT_SPECTRUM_MAX_N`` followers, the enclosure beyond.

    The pad grows with N while a long path's smallest eigenvalues shrink like 1/N^2: a constant
    block matrix serves a relative width of only about ``sqrt(mu)``, an affine piece (the scale
    search's) a few times mu (docs/conventions.md §9).
    """
    mode = check_spectrum(mode)
    N = network.N
    if mode == "interval" or (mode == "auto" and N > EXACT_SPECTRUM_MAX_N):
        box = network.enclosure
        return SpectralSet("interval", np.array([[box.lower, box.upper]]), None,
                           f"enclosure of the spectrum: lower end by {box.lower_method}, upper "
                           f"end by {box.upper_method}", N)
    lam = network.banded_eigenvalues() if N > EXACT_SPECTRUM_MAX_N else None
    lam = np.asarray(network.eigenvalues if lam is None else lam, dtype=float)
    pad = EIGENVALUE_PAD_FACTOR * N * np.finfo(float).eps * float(np.abs(lam).max())
    starts = [0] + [i for i in range(1, N) if lam[i] - lam[i - 1] >
                    2 * pad + EIGENVALUE_MERGE_RTOL * max(1.0, abs(lam[i]))]
    ends = starts[1:] + [N]
    atoms = np.array([[lam[i] - pad, lam[j - 1] + pad] for i, j in zip(starts, ends)])
    if N > EXACT_SPECTRUM_MAX_N:    # no atom beyond what Lbar can hold
        box = network.enclosure
        atoms = np.clip(atoms, box.lower, box.upper)
    counts = np.array([j - i for i, j in zip(starts, ends)], dtype=float)
    return SpectralSet("eigenvalues", atoms, counts,
                       f"eigenvalues of Lbar, padded by {pad:.2g}", N)


def rho_norm(problem):
    """``||A_rho||_2`` without the dense A_rho: it is block diagonal, so the largest of its
    blocks' spectral norms (one per distinct row of rho)."""
    rows = np.unique(problem.rho, axis=0)
    if not np.any(rows):
        return 0.0
    blocks = np.tril(np.repeat(rows[:, None, :], problem.n, axis=1))
    return float(np.linalg.norm(blocks, 2, axis=(1, 2)).max())


# -- the pieces of a cover ---------------------------------------------------------------------

@dataclass(frozen=True)
class _Piece:
    """An interval ``[lo, hi]`` of the spectrum; ``first``/``last`` the atoms it holds
    (``atoms[first:last]``), or None when it is a part of the enclosure."""

    lo: float
    hi: float
    first: int = None
    last: int = None


def _hull(sset, first, last):
    return _Piece(float(sset.atoms[first, 0]), float(sset.atoms[last - 1, 1]), first, last)


def _split(piece, sset):
    """The two halves of a piece, or None for a leaf (one atom; an interval narrower than
    ``COVER_MIN_WIDTH_RTOL`` relative)."""
    if sset.mode == "eigenvalues":
        if piece.last - piece.first < 2:
            return None
        mid = (piece.first + piece.last) // 2
        return _hull(sset, piece.first, mid), _hull(sset, mid, piece.last)
    lo, hi = piece.lo, piece.hi
    if hi - lo <= COVER_MIN_WIDTH_RTOL * hi:
        return None
    mid = float(np.sqrt(lo * hi)) if 0 < lo < hi / 4.0 else 0.5 * (lo + hi)
    return _Piece(lo, mid), _Piece(mid, hi)


class SpectralCover:
    """Covers a :class:`SpectralSet` at one trial value by certified pieces.

    ``solve(piece, x)`` returns ``(block or None, SolveInfo)`` (a block rechecked at both ends);
    ``holds(piece, block, x)`` rechecks a block of an earlier trial. A trial starts from the
    pieces of the last certified one (a coarsest known-good partition) and reuses their blocks
    where they still hold; a piece whose SDP fails is split, and a failing leaf ends the trial:
    in the per-eigenvalue mode that eigenvalue's own LMI is infeasible (or not solved), so the
    trial value is not certified.
    """

    def __init__(self, sset, solve, holds):
        self.sset, self.solve, self.holds = sset, solve, holds
        self.good = [_hull(sset, 0, sset.n_atoms)]
        self.blocks = {}

    def attempt(self, x):
        """``(certified, infos, pieces, blocks)`` at x (pieces and blocks None when not)."""
        stack, done, infos = list(reversed(self.good)), [], []
        while stack:
            piece = stack.pop()
            block = self.blocks.get(piece)
            if block is None or not self.holds(piece, block, x):
                block, info = self.solve(piece, x)
                infos.append(info)
            if block is not None:
                done.append((piece, block))
                continue
            halves = _split(piece, self.sset)
            if halves is None:
                return False, infos, None, None
            stack.extend(reversed(halves))
        self.good = [p for p, _ in done]
        self.blocks = dict(done)
        return True, infos, [p for p, _ in done], np.array([blk for _, blk in done])


def eigenbasis_matrix(problem, sset, pieces, blocks):
    """The :class:`~lmi_ptc.eigenbasis.EigenbasisMatrix` of a cover: its pieces' intervals and
    blocks, with the piece of every eigenvalue when the atoms are the eigenvalues."""
    owner = None
    if sset.mode == "eigenvalues":
        per_atom = np.empty(sset.n_atoms, dtype=int)
        for k, p in enumerate(pieces):
            per_atom[p.first:p.last] = k
        owner = np.repeat(per_atom, sset.counts.astype(int))
    blocks = np.asarray(blocks)
    lo, hi = (blocks[:, 0], blocks[:, 1]) if blocks.ndim == 4 else (blocks, None)
    return EigenbasisMatrix(problem.network, problem.n, [[p.lo, p.hi] for p in pieces], lo,
                            owner, blocks_hi=hi)


def _unit_multiplier(block, lam):
    """The block with its multiplier rescaled to 1 (the block LMIs are homogeneous in
    ``(P, lam)``), so that every piece shares one multiplier; None when ``lam <= 0``."""
    lam = float(np.asarray(lam).ravel()[0])
    return block / lam if lam > 0 else None


def _solve_info(infos, what):
    """One :class:`~lmi_ptc.solver.SolveInfo` standing for the SDPs of a trial."""
    status = worst_status(infos)
    outcome = ACCEPTED if status == "Solved" else (
        INFEASIBLE if any(i.outcome == INFEASIBLE for i in infos) else FAILED)
    return SolveInfo(f"{what} ({len(infos)} SDPs)", status or "Solved", outcome,
                     float(sum(i.solve_time for i in infos)), int(sum(i.iterations for i in infos)))


# -- quadratic stability: the scale search (b -> infinity) --------------------------------------

class _StabilityBlocks:
    """The quadratic-stability LMI of an error system's eigenvalue blocks over the uniform box of
    scale s (unit profile), numpy: ``M0(mu) + s^2 N0(mu) < 0``
    (:func:`lmi_ptc.inequalities.quadratic_stability_sprocedure`)."""

    def __init__(self, problem, model, dmax):
        self.problem, self.model, self.dmax = problem, model, dmax
        self.block = EigenvalueBlock(problem, model, 1.0, 0.0)

    def terms(self, P, mu):
        A, H, F = self.block.at(mu).stability_system()
        return ineq.quadratic_stability_sprocedure(P, A, H, F, np.array([self.dmax ** 2]),
                                                   np.ones(1))

    def residual(self, s, pair, piece):
        """The largest residual at the piece's two ends, each with its own block of ``pair``
        (``(P_lo, P_hi)``); inf when the pair is not exactly affine along the piece."""
        if not is_affine_pair(pair, self.block.stability_slope()[0]):
            return float("inf")
        return max(inequality_residual(M0, s * s * N0) for M0, N0 in
                   (self.terms(B, mu) for B, mu in zip(pair, (piece.lo, piece.hi))))

    def extend(self, pair, piece):
        """The largest scale at which the pair still holds at both ends (NaN when ``M0`` is not
        negative definite or the pair is not affine)."""
        if not is_affine_pair(pair, self.block.stability_slope()[0]):
            return float("nan")
        limits = []
        for B, mu in zip(pair, (piece.lo, piece.hi)):
            M0, N0 = self.terms(B, mu)
            try:
                top = sla.eigh(N0, -M0, eigvals_only=True, subset_by_index=[len(M0) - 1] * 2)[0]
            except (np.linalg.LinAlgError, ValueError):
                return float("nan")
            limits.append(1.0 / np.sqrt(top) if top > 0 else np.inf)
        return float(min(limits))


class _ScaledEnd:
    """One end of a piece in the scaled coordinates of its SDP: the attributes of an error system
    that :mod:`lmi_ptc.inequalities` reads, as CVXPY parameters (one channel, given by its Gram
    matrix), so that the SDP compiles once (DPP) for every piece and scaling."""

    def __init__(self, size, decay):
        self.nominal = cp.Parameter((size, size))
        self.E = cp.Parameter((size, 1))
        self.gram = cp.Parameter((size, size))
        self.D2 = cp.Parameter((size, size)) if decay else None
        self.delta_theta, self.active, self.m, self.Fb = np.ones(1), np.array([True]), 1, None

    def set(self, A, H, F, T, r, D2=None):
        """The end ``(A, H, F)`` (and D2) in the coordinates ``x = T x'``, channel weight r."""
        Ti = np.linalg.inv(T)
        self.nominal.value = Ti @ A @ T
        self.E.value = Ti @ H
        FT = F @ T
        self.gram.value = r * r * (FT.T @ FT)
        if D2 is not None:
            self.D2.value = Ti @ D2 @ T


def modal_scaling(blocks):
    """The scaling of a piece's SDP: ``T = blockdiag(T_j)``, each ``T_j`` a real eigenbasis of the
    matrix ``blocks[j]`` (real and imaginary parts of complex pairs, unit columns), and the decay
    rate ``|Re lambda|`` of each column's mode (one block: the whole block of an eigenvalue;
    (33)'s GEVP: its two diagonal blocks, to keep its P block diagonal).

    In these coordinates the modes are decoupled and the SDP is normalized by the rates
    (``LMI <= -diag(rates, ...)``) instead of ``-I``: a slow mode (rate ~ mu for the small
    eigenvalues of long paths) then needs no Lyapunov matrix of size ~ 1/mu, which Clarabel
    cannot resolve in double precision next to the fast observer modes. Measured on the
    example's K, G (docs/conventions.md §9): the block limit within 1e-3 of the exact one
    (``1 / ||f (sI - M(mu))^-1 e||_inf``) down to mu = 1e-8, against 1e-5 without the scaling.
    A matrix whose eigenbasis is ill-conditioned (nearly defective) or which is not Hurwitz
    keeps its coordinates (unit rates)."""
    Ts, rates = [], []
    for X in blocks:
        T, r = _real_eigenbasis(X)
        Ts.append(T)
        rates.append(r)
    return sla.block_diag(*Ts), np.concatenate(rates)


def _real_eigenbasis(X):
    """``(T, rates)`` of one matrix for :func:`modal_scaling` (identity and unit rates when its
    eigenbasis is ill-conditioned or it is not Hurwitz)."""
    n = X.shape[0]
    w, V = np.linalg.eig(X)
    cols, rates, done = [], [], np.zeros(n, dtype=bool)
    for i in np.argsort(w.real):
        if done[i]:
            continue
        done[i] = True
        if w[i].imag != 0:
            j = int(np.argmin(np.where(done, np.inf, np.abs(w - np.conj(w[i])))))
            done[j] = True
            cols += [V[:, i].real, V[:, i].imag]
            rates += [-w[i].real] * 2
        else:
            cols.append(V[:, i].real)
            rates.append(-w[i].real)
    T = np.array(cols).T
    T = T / np.linalg.norm(T, axis=0)
    rates = np.array(rates)
    if not np.all(np.isfinite(T)) or np.linalg.cond(T) > MODAL_COND_MAX or np.any(rates <= 0):
        return np.eye(n), np.ones(n)
    return T, rates


def _normalization(rates, Q=None):
    """``diag(rates, min(rates)) / max(rates)``: the scaled SDP's ``-W`` (the last entry for the
    multiplier's row); with ``Q``, its state part in the coordinates ``x' = Q x''``."""
    W = np.diag(np.append(rates, rates.min()))
    if Q is not None:
        W[:-1, :-1] = Q.T @ W[:-1, :-1] @ Q
        W = 0.5 * (W + W.T)
    return W / rates.max()


# -- affine pieces: the block matrix linear in mu along a piece ---------------------------------

def _range_last(v):
    """An orthogonal Q whose last ``v.shape[1]`` columns span range(v): in the coordinates
    ``x = Q x''`` a symmetric change with zero last rows and columns is exactly a change ``dP``
    with ``dP v = 0``."""
    r = v.shape[1]
    Qf = np.linalg.qr(v, mode="complete")[0]
    return np.hstack([Qf[:, r:], Qf[:, :r]])


def affine_pair(P_lo, P_hi, slope_range):
    """``(P_lo, P_hi)`` with the change ``P_hi - P_lo`` projected onto ``dP slope_range = 0``
    (the solver meets that constraint only to its tolerance; for the chain of integrators
    the projector is diagonal with entries 0 and 1, so the projection is exact)."""
    Pi = np.eye(len(P_lo)) - slope_range @ np.linalg.pinv(slope_range)
    dP = Pi @ (P_hi - P_lo) @ Pi
    return np.stack([P_lo, P_lo + 0.5 * (dP + dP.T)])


def is_affine_pair(pair, slope):
    """Whether ``(P_lo, P_hi)`` makes ``P(mu) M(mu)`` exactly affine along its piece, M(mu) =
    base - mu slope: ``(P_hi - P_lo) slope == 0`` in floating point (docs/conventions.md §9,
    affine pieces). Then ``P(mu)``'s LMI at mu is the convex combination of the LMIs at the
    ends, each with its own block, and holding at both ends it holds along the piece."""
    return not np.any((pair[1] - pair[0]) @ slope)


def _input_last(T, slope_range, inputs, size=None):
    """The rotation Q of a piece's modal coordinates ``x = T x'`` (then ``x = T Q x''``) that
    puts the slope's input ``T^-1 slope_range`` on the last of the first ``size`` coordinates
    (all of them by default; (33)'s Pc block otherwise), identity on the rest."""
    if slope_range.shape[1] != inputs:
        raise ValueError(f"the slope of M(mu) has {slope_range.shape[1]} inputs; the piece SDP "
                         f"is built for {inputs}")
    v = np.linalg.solve(T, slope_range)
    size = len(v) if size is None else size
    return sla.block_diag(_range_last(v[:size]), np.eye(len(v) - size))


def _pair_value(P_lo, P_hi, T, slope_range):
    """A piece SDP's solution ``(P_lo, P_hi)`` (CVXPY expressions in the coordinates
    ``x = T x'``) in the original coordinates, its change projected exactly
    (:func:`affine_pair`); None without a solution."""
    if P_lo.value is None or P_hi.value is None:
        return None
    lo, hi = (0.5 * (X + X.T) for X in (np.asarray(P_lo.value, dtype=float),
                                         np.asarray(P_hi.value, dtype=float)))
    return affine_pair(_unscaled(lo, T), _unscaled(hi, T), slope_range)


def stability_residual(problem, model, s, P):
    """The residual of an eigenbasis quadratic-stability certificate P (multipliers 1) over the
    uniform box ``s``: the largest over its pieces, at both ends of each."""
    blocks = _StabilityBlocks(problem, model, 1.0)
    return max(blocks.residual(s, pair, _Piece(lo, hi))
               for pair, (lo, hi) in zip(P.end_blocks(), P.pieces))


def _compiled(cls, n, model, affine=True):
    """The SDP ``cls(n, model, affine)`` of this thread, built once: its data are all
    parameters, so it depends on the agents' order, the model and the piece's kind only, and
    CVXPY compiles it (DPP) on its first solve only. Per thread, because a solve writes the
    parameters' values."""
    cache = _THREAD.__dict__.setdefault("sdps", {})
    key = (cls.__name__, n, model, affine)
    if key not in cache:
        check_piece_memory(cls.kind, n, model)
        cache[key] = cls(n, model, affine)
    return cache[key]


def _piece_sdp(cls, n, model, sset, piece):
    """The SDP of a piece: constant for a piece of one atom of the eigenvalues (its padded
    eigenvalue: an affine block gains nothing there and costs a second block of variables),
    affine otherwise."""
    one_atom = sset.mode == "eigenvalues" and piece.last - piece.first == 1
    return _compiled(cls, n, model, affine=not one_atom)


_THREAD = threading.local()


class _StabilityPieceSdp:
    """The SDP of one affine piece, in its modal coordinates (:func:`modal_scaling`): block
    matrices ``P'_lo``, ``P'_hi`` and one multiplier with ``M0(mu) + s^2 N0(mu) <= -W`` at each
    end with its own block (:func:`lmi_ptc.inequalities.quadratic_stability_sprocedure` on the
    scaled ends; DPP), the change ``P'_hi - P'_lo`` zero on the range of the slope of M(mu)
    (which keeps the LMI affine along the piece, :func:`is_affine_pair`).

    The coordinates are rotated so that this range is the last axis (:func:`_range_last`):
    the change is then a free block of the first ``size - 1`` coordinates, which keeps the SDP
    free of equality constraints (with ``dP v = 0`` as an equality Clarabel fails on pieces near
    mu = 1e-7, measured on the example's gains). ``affine=False``: one block for the piece (its
    two ends equal; :func:`_piece_sdp`).
    """

    kind = "stability"
    inputs = 1      # the chain of integrators: the slope of M(mu) has rank one

    def __init__(self, n, model, affine=True):
        size = (2 if model == "real" else 1) * n
        self.ends = (_ScaledEnd(size, False), _ScaledEnd(size, False))
        self.W = cp.Parameter((size + 1, size + 1), symmetric=True)
        self.P = cp.Variable((size, size), symmetric=True)
        self.P_hi = self.P
        if affine:
            free = size - self.inputs
            grow = np.eye(size, free)
            self.P_hi = self.P + grow @ cp.Variable((free, free), symmetric=True) @ grow.T
        self.lam = cp.Variable(1)
        cons = []
        for end, P in zip(self.ends, (self.P, self.P_hi)):
            M0, N0 = ineq.quadratic_stability_sprocedure(P, end.nominal, end.E, None, None,
                                                         self.lam, gram=end.gram)
            M = M0 + N0
            cons.append(0.5 * (M + M.T) + self.W << 0)
        self.size = size + 1
        self.prob = cp.Problem(cp.Minimize(0), cons)

    def set(self, block, piece, r):
        """The piece of ``block`` (an EigenvalueBlock) with the channel weight r (the box); returns
        the scaling T (``P = T^-T P' T^-1``)."""
        T, rates = modal_scaling([block.at(_center(piece)).stability_system()[0]])
        Q = _input_last(T, block.stability_slope()[1], self.inputs)
        T = T @ Q
        for end, mu in zip(self.ends, (piece.lo, piece.hi)):
            end.set(*block.at(mu).stability_system(), T, r)
        self.W.value = _normalization(rates, Q)
        return T


def _center(piece):
    """Where a piece's scaling is taken: its geometric middle (its ends are positive)."""
    return float(np.sqrt(piece.lo * piece.hi)) if piece.lo > 0 else 0.5 * (piece.lo + piece.hi)


def _unscaled(Pp, T):
    """``P = T^-T P' T^-1``, symmetrized."""
    Ti = np.linalg.inv(T)
    P = Ti.T @ Pp @ Ti
    return 0.5 * (P + P.T)


class SpectralStabilityLmi:
    """Quadratic stability over the uniform box ``|theta_k - 1| <= s dmax`` in the eigenbasis: the
    test of the certified-scale bisection (the interface of
    :class:`~lmi_ptc.robust.forms.QuadraticStabilityLmi`; its certificate an
    :class:`~lmi_ptc.eigenbasis.EigenbasisMatrix` whose pieces' multipliers are 1).

    ``model="paper"``: (33)'s etahat block, n-sized blocks; ``"real"``: the whole real loop,
    2n-sized blocks (docs/conventions.md §9).
    """

    method = "eigenbasis"
    n_vertices = 0

    def __init__(self, problem, dmax, model, sset, time_limit=None):
        self.problem, self.model, self.sset = problem, model, sset
        self.blocks = _StabilityBlocks(problem, model, dmax)
        self.size = _compiled(_StabilityPieceSdp, problem.n, model).size
        self.time_limit = time_limit
        self.cover = SpectralCover(sset, self._solve, self._holds)

    def _holds(self, piece, P, s):
        return is_strict(self.blocks.residual(s, P, piece))

    def _solve(self, piece, s):
        sdp = _piece_sdp(_StabilityPieceSdp, self.problem.n, self.model, self.sset, piece)
        block = self.blocks.block
        T = sdp.set(block, piece, s * self.blocks.dmax)
        what = f"{self.model} eigenbasis block on [{piece.lo:.6g}, {piece.hi:.6g}]"
        info = solve_sdp(sdp.prob, f"{what} (scale {s:.6g})", time_limit=self.time_limit,
                         raise_on_failure=False)
        if info.outcome != ACCEPTED:
            return None, info
        pair = _pair_value(sdp.P, sdp.P_hi, T, block.stability_slope()[1])
        pair = None if pair is None else _unit_multiplier(pair, sdp.lam.value)
        if (pair is None or not all(positive_definite(B) for B in pair)
                or not self._holds(piece, pair, s)):
            return None, info
        return pair, info

    def step(self, s, time_limit=None):
        """The cover at scale s: ``(BisectionStep, SolveInfos, EigenbasisMatrix or None,
        multipliers or None)``."""
        self.time_limit = time_limit if time_limit is not None else self.time_limit
        ok, infos, pieces, blocks = self.cover.attempt(s)
        info = _solve_info(infos, f"{self.model} eigenbasis cover")
        P = lam = None
        residual = float("nan")
        if ok:
            P = eigenbasis_matrix(self.problem, self.sset, pieces, blocks)
            lam = np.ones(len(pieces))
            residual = self.residual(s, P, lam)
        step = BisectionStep("scale", float(s), float(s * self.blocks.dmax), ok, info.status,
                             info.outcome, P.lambda_max() if ok else float("nan"), residual,
                             info.solve_time, info.iterations)
        return step, tuple(infos), P, lam

    def _pieces(self, P):
        return [_Piece(lo, hi) for lo, hi in P.pieces]

    def residual(self, s, P, lam):
        """The largest residual over the pieces, at both ends of each."""
        return max(self.blocks.residual(s, pair, piece) for pair, piece in
                   zip(P.end_blocks(), self._pieces(P)))

    def extend(self, P, lam):
        """The largest scale at which every piece's blocks still hold."""
        return min(self.blocks.extend(pair, piece) for pair, piece in
                   zip(P.end_blocks(), self._pieces(P)))

    def analytic_start(self):
        """No analytic certificate: the search starts from scale 0."""
        return None, None


# -- the robust decay LMI at a fixed box: its rechecks, thresholds and GEVP ---------------------

class SpectralForm:
    """The robust decay LMI of an error system over the uniform box ``delta`` in the eigenbasis,
    numpy (the interface of :class:`~lmi_ptc.robust.forms.RobustDecayForm`): rechecks and
    pencil thresholds of an :class:`~lmi_ptc.eigenbasis.EigenbasisMatrix`, piece by piece at
    both ends of each piece's interval (``method`` is always ``"eigenbasis"``).

    The block of eigenvalue mu, for ``P_mu`` and the multiplier ``b lam`` of the LMI not divided
    by b (:func:`lmi_ptc.inequalities.robust_decay_sprocedure` on the
    :class:`~lmi_ptc.error_systems.EigenvalueBlock`):
    ``b (U(mu) + K_lam(lam)) + K_decay <= 0``.
    """

    method = "eigenbasis"

    def __init__(self, problem, delta, kappa_a, model, sset):
        self.problem, self.kappa_a, self.model, self.sset = problem, kappa_a, model, sset
        self.delta = float(delta)
        self.delta_theta = np.full(problem.N, self.delta)
        self.m = problem.N
        self.system = EigenvalueBlock(problem, model, self.delta, 0.0)
        self.D2 = self.system.D2

    def constant_gain_D2(self):
        """D2 after t_f (the constant gain of (alpha0-t): no D terms)."""
        return np.zeros_like(self.D2)

    def n_vertices(self, method):
        return 0

    def piece_counts(self, P):
        """The number of eigenvalues of each piece of P (None for an enclosure's pieces): the
        multiplicities of the blocks, so that a residual is that of the assembled matrix."""
        if self.sset.mode != "eigenvalues":
            return None
        return np.bincount(P.eigenvalue_piece(), minlength=len(P.pieces)).astype(float)

    def recheck(self, ledger, method, b, P, lam_hat):
        """Record the independent rechecks of a certified P, on the assembled dense P in the agent
        basis while ``2nN + N <= ASSEMBLED_RECHECK_MAX_SIZE``: the full-block S-procedure LMI of
        the whole network (``robust_decay_assembled``; every piece's multiplier is the same, b),
        and its vertex form up to ``VERTEX_N_LIMIT`` followers (``robust_decay_vertices``)."""
        pb = self.problem
        if 2 * pb.nN + pb.N > ASSEMBLED_RECHECK_MAX_SIZE:
            return
        full = RobustDecayForm(pb, self.delta_theta, self.kappa_a, model=self.model)
        dense = P.toarray()
        ledger.record("robust_decay_assembled", full.residual(
            "s-procedure", b, dense, np.full(full.m, float(lam_hat[0]))),
            "the assembled P in the agent basis")
        if 0 < full.m <= VERTEX_N_LIMIT:
            ledger.record("robust_decay_vertices", full.residual("vertices", b, dense, None))

    def block_terms(self, P, mu, lam, D2=None):
        """``(U, K_decay, K_lam)`` of one eigenvalue's block."""
        return ineq.robust_decay_sprocedure(P, self.system.at(mu), self.kappa_a, np.array([lam]),
                                            self.D2 if D2 is None else D2)

    def _ends(self, P, lam):
        """``(block, mu, multiplier)`` at both ends of every piece, each end with its own block
        (the LMI is affine along a piece, constant or affine, docs/conventions.md §9)."""
        for k, ((lo, hi), pair) in enumerate(zip(P.pieces, P.end_blocks())):
            for B, mu in zip(pair, (lo, hi)):
                yield B, mu, float(lam[k])

    def affine(self, P):
        """Whether every piece of P is exactly affine along its interval (:func:`is_affine_pair`):
        else its ends say nothing of its inside, and it certifies nothing."""
        return all(is_affine_pair(pair, self.system.slope) for pair in P.end_blocks())

    def residual(self, method, b, P, lam_hat, D2=None):
        """The largest residual over the pieces and their ends at b (multipliers ``lam_hat``, of
        the LMI not divided by b)."""
        if not self.affine(P):
            return float("inf")
        out = []
        for B, mu, lam in self._ends(P, lam_hat):
            U, K_decay, K_lam = self.block_terms(B, mu, lam, D2)
            out.append(inequality_residual(b * U, K_decay + K_lam))
        return float(max(out))

    def threshold_b(self, method, P, lam, D2=None):
        """The least b for P (multipliers ``b lam``): the largest pencil threshold over the pieces
        and their ends; inf when one is not defined."""
        if not self.affine(P):
            return np.inf
        vals = []
        for B, mu, lam_k in self._ends(P, lam):
            U, K_decay, K_lam = self.block_terms(B, mu, lam_k, D2)
            try:
                t = threshold(K_decay, -(U + K_lam))
            except PencilError:
                return np.inf
            if not t.certified:
                return np.inf
            vals.append(t.value)
        return float(max(vals))


class _DecayPieceSdp:
    """The GEVP step of one affine piece at fixed b, divided by b (beta = 1/b), in its modal
    coordinates: at each end, with its own block, ``U + beta K_decay + K_lam <= -W`` and
    ``U + K_lam <= 0`` (:func:`lmi_ptc.inequalities.robust_decay_sprocedure` on the scaled ends,
    ``beta D2`` and ``beta kappa_a`` as parameters: DPP), and ``P' >= W`` at both ends (the real
    loop) or ``P' = blockdiag(Pc', P0t')`` with both ``>= W`` ((33), as (35); the scaling is
    block diagonal, so it keeps that form). The change between the ends is zero on the slope's
    input, as for :class:`_StabilityPieceSdp` ((9.3) of docs/conventions.md §9): the input is
    rotated to the last coordinate of the block that holds it (the whole block for the real
    loop, Pc's for (33); P0t's change is free, the slope not acting on eps). ``affine=False``:
    one block for the piece."""

    kind = "decay"
    inputs = 1

    def __init__(self, n, model, affine=True):
        s = 2 * n
        self.ends = (_ScaledEnd(s, True), _ScaledEnd(s, True))
        self.beta_kappa = cp.Parameter(nonneg=True)
        self.W = cp.Parameter((s + 1, s + 1), symmetric=True)
        if model == "paper":
            self.Pc = cp.Variable((n, n), symmetric=True)
            self.P0t = cp.Variable((n, n), symmetric=True)
            Z = np.zeros((n, n))
            P = self.P_hi = cp.bmat([[self.Pc, Z], [Z, self.P0t]])
            cons = [self.Pc >> self.W[:n, :n], self.P0t >> self.W[n:s, n:s]]
            if affine:
                grow = np.eye(n, n - self.inputs)
                dPc = cp.Variable((n - self.inputs,) * 2, symmetric=True)
                self.P_hi = cp.bmat([[self.Pc + grow @ dPc @ grow.T, Z],
                                     [Z, self.P0t + cp.Variable((n, n), symmetric=True)]])
                cons += [self.P_hi[:n, :n] >> self.W[:n, :n],
                         self.P_hi[n:, n:] >> self.W[n:s, n:s]]
        else:
            P = self.P_hi = self.Pc = cp.Variable((s, s), symmetric=True)
            self.P0t = None
            cons = [P >> self.W[:s, :s]]
            if affine:
                grow = np.eye(s, s - self.inputs)
                dP = cp.Variable((s - self.inputs,) * 2, symmetric=True)
                self.P_hi = P + grow @ dP @ grow.T
                cons.append(self.P_hi >> self.W[:s, :s])
        self.P = P
        self.lam = cp.Variable(1)
        for end, P_end in zip(self.ends, (P, self.P_hi)):
            U, K_decay, K_lam = ineq.robust_decay_sprocedure(P_end, end, self.beta_kappa,
                                                             self.lam, end.D2)
            M1, M0 = U + K_decay + K_lam, U + K_lam
            cons += [0.5 * (M1 + M1.T) + self.W << 0, 0.5 * (M0 + M0.T) << 0]
        self.size = s + 1
        self.prob = cp.Problem(cp.Minimize(0), cons)

    def set(self, form, piece, b):
        """The piece of ``form`` (a SpectralForm) at b; returns the scaling T."""
        n, block = form.problem.n, form.system
        M = block.at(_center(piece)).nominal
        # (33)'s P is block diagonal (as (35)): a block-diagonal scaling keeps it so
        T, rates = modal_scaling([M[:n, :n], M[n:, n:]] if form.model == "paper" else [M])
        # the input lies in (33)'s etahat block: rotate that block only
        Q = _input_last(T, block.slope_range, self.inputs, n if form.model == "paper" else None)
        T = T @ Q
        for end, mu in zip(self.ends, (piece.lo, piece.hi)):
            end_block = block.at(mu)
            end.set(end_block.nominal, end_block.E, end_block.Fb, T, form.delta, form.D2 / b)
        self.beta_kappa.value = form.kappa_a / b
        self.W.value = _normalization(rates, Q)
        return T


class SpectralGevpLmi:
    """The robust decay LMI at fixed b in the eigenbasis, every piece's block from its own small
    SDP (the interface of :class:`~lmi_ptc.robust.forms.GevpLmi`): a cover of the spectrum at b.
    """

    method = "eigenbasis"
    n_vertices = 0

    def __init__(self, form):
        self.form = form
        self.size = _compiled(_DecayPieceSdp, form.problem.n, form.model).size
        self.time_limit = None
        self.cover = SpectralCover(form.sset, self._solve, self._holds)

    def _piece_residual(self, piece, pair, b):
        """The largest residual at the piece's two ends, each with its own block of ``pair``;
        inf when the pair is not exactly affine along the piece."""
        if not is_affine_pair(pair, self.form.system.slope):
            return float("inf")
        return max(inequality_residual(b * U, K_decay + K_lam) for U, K_decay, K_lam in
                   (self.form.block_terms(B, mu, b) for B, mu in zip(pair, (piece.lo, piece.hi))))

    def _holds(self, piece, pair, b):
        return is_strict(self._piece_residual(piece, pair, b))

    def _solve(self, piece, b):
        form = self.form
        sdp = _piece_sdp(_DecayPieceSdp, form.problem.n, form.model, form.sset, piece)
        T = sdp.set(self.form, piece, b)
        what = f"{self.form.model} eigenbasis decay block on [{piece.lo:.6g}, {piece.hi:.6g}]"
        info = solve_sdp(sdp.prob, f"{what} (b = {b:.6g})", time_limit=self.time_limit,
                         raise_on_failure=False)
        if info.outcome != ACCEPTED:
            return None, info
        # the LMI not divided by b has the multiplier b lam: rescaled so that it is b
        pair = _pair_value(sdp.P, sdp.P_hi, T, self.form.system.slope_range)
        pair = None if pair is None else _unit_multiplier(pair, sdp.lam.value)
        if (pair is None or not all(positive_definite(B) for B in pair)
                or not self._holds(piece, pair, b)):
            return None, info
        return pair, info

    def step(self, b, time_limit=None):
        """The cover at b: ``(BisectionStep, SolveInfos, EigenbasisMatrix or None, b lam or
        None)``."""
        self.time_limit = time_limit
        ok, infos, pieces, blocks = self.cover.attempt(b)
        info = _solve_info(infos, f"{self.form.model} eigenbasis decay cover")
        P = lam_hat = None
        residual = float("nan")
        if ok:
            P = eigenbasis_matrix(self.form.problem, self.form.sset, pieces, blocks)
            lam_hat = np.full(len(pieces), float(b))
            residual = self.form.residual(self.method, b, P, lam_hat)
        step = BisectionStep("b", float(b), float("nan"), ok, info.status, info.outcome,
                             P.lambda_max() if ok else float("nan"), residual, info.solve_time,
                             info.iterations)
        return step, tuple(infos), P, lam_hat

