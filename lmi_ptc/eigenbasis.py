"""The Laplacian eigenbasis: the structure that makes large designs cheap (docs/conventions.md §6).

With ``Lbar = U diag(lambda) U'`` (U orthogonal) and ``W = kron(U, I_n)``,
``W' Ac W = blockdiag(A - lambda_i B K)`` while ``W' kron(I_N, X) W = kron(I_N, X)``
(so ``D``, ``Ag`` and ``A0`` keep their form). A Lyapunov matrix of the form
``Pc = W blockdiag(P_i) W'`` (what the decomposed synthesis returns) therefore
turns every inequality built only from Pc, Ac, D and I into n x n blocks, and
``P0 = kron(I_N, p0)`` turns those built from P0 into N copies of one block.
:class:`EigenbasisMatrix` is a Lyapunov matrix over ``[etahat; eps]`` kept in that form, one
block per interval of the spectrum (the eigenbasis method of the robust LMIs,
docs/conventions.md §9).
"""

import numpy as np

from ._validation import dense_memory
from .model import he
from .tolerances import EIGENBASIS_DENSE_APPLY_MAX, EXACT_SPECTRUM_MAX_N, SYMMETRY_RTOL

__all__ = ["assemble_from_eigenbasis", "he_blocks", "Eigenbasis", "EigenbasisMatrix"]


def assemble_from_eigenbasis(U, blocks):
    """``W blockdiag(blocks) W'`` with ``W = kron(U, I_n)`` (docs/conventions.md §6).

    Parameters
    ----------
    U : (N, N) ndarray, orthogonal
    blocks : (N, n, n) ndarray

    Returns
    -------
    (nN, nN) ndarray, agent-major.
    """
    N, n, _ = blocks.shape
    out = np.empty((N, n, N, n))
    for a in range(n):
        for b in range(a, n):
            # entry (a, b) of every agent pair: U diag(P_i[a, b]) U'
            M = (U * blocks[:, a, b]) @ U.T
            out[:, a, :, b] = M
            out[:, b, :, a] = M.T
    out = out.reshape(N * n, N * n)
    return 0.5 * (out + out.T)


def he_blocks(X):
    """``He`` of every block of a stack (m, k, k)."""
    return X + X.transpose(0, 2, 1)


class Eigenbasis:
    """``Pc = W blockdiag(P_i) W'``, ``W = kron(U, I_n)``, and ``P0 = kron(I_N, p0)``.

    In this basis ``W' He(Pc Ac) W = blockdiag(He(P_i (A - lambda_i B K)))`` and,
    since ``W' D W = D``, ``W' He(Pc D) W = blockdiag(He(P_i Dc))``.

    Attributes
    ----------
    U : (N, N) ndarray
        The eigenvectors of Lbar.
    N, n : int
    Pc_blocks : (N, n, n) ndarray
    p0 : (n, n) ndarray
    HcA_blocks : (N, n, n) ndarray
        ``He(P_i (A - lambda_i B K))``.
    H0A_block : (n, n) ndarray
        ``He(p0 (A - G' C))``.
    """

    def __init__(self, problem, Pc_blocks, p0):
        self.U = problem.network.eigenvectors
        self.N, self.n = problem.N, problem.n
        self.Pc_blocks = np.asarray(Pc_blocks, dtype=float)
        self.p0 = np.asarray(p0, dtype=float)
        self.HcA_blocks = he_blocks(self.Pc_blocks @ problem.block_closed_loops())
        self.H0A_block = he(self.p0 @ problem.observer_block)

    @classmethod
    def of(cls, problem, synthesis):
        """The eigenbasis of a synthesis that kept its blocks, else None.

        The blocks are used only if they reproduce the synthesis' own Pc and P0 in
        *this* problem's eigenbasis (checked on random probes), so that a synthesis
        of another network of the same size falls back to the dense certificates.
        """
        if synthesis is None or synthesis.Pc_blocks is None or synthesis.P0_block is None:
            return None
        U, N, n = problem.network.eigenvectors, problem.N, problem.n
        blocks, p0 = np.asarray(synthesis.Pc_blocks), np.asarray(synthesis.P0_block)
        if blocks.shape != (N, n, n) or p0.shape != (n, n):
            return None
        V = np.random.default_rng(0).standard_normal((N, n, 2))
        W_V = np.einsum("ki,kbj->ibj", U, V)
        Pc_V = np.einsum("ki,iaj->kaj", U, np.einsum("iab,ibj->iaj", blocks, W_V))
        P0_V = np.einsum("ab,kbj->kaj", p0, V)
        for M, MV in ((synthesis.Pc, Pc_V), (synthesis.P0, P0_V)):
            miss = np.linalg.norm(M @ V.reshape(N * n, 2) - MV.reshape(N * n, 2))
            if miss > SYMMETRY_RTOL * np.linalg.norm(M) * np.linalg.norm(V):
                return None
        return cls(problem, blocks, p0)

    def lambda_min(self, c=1.0):
        """``min(lambda_min(Pc), c lambda_min(P0))``: W is orthogonal, so the eigenvalues of Pc
        are those of its blocks."""
        return min(np.linalg.eigvalsh(self.Pc_blocks).min(), c * np.linalg.eigvalsh(self.p0)[0])


class EigenbasisMatrix:
    """A symmetric matrix over ``q`` stacked state vectors of N agents (``[etahat; eps]``,
    ``q = 2``, or ``etahat``, ``q = 1``) given in the Laplacian eigenbasis (docs/conventions.md
    §9): ``P = T' blockdiag(B_p(i)) T``, where ``T`` maps each state vector ``x`` to its
    eigen-coordinates ``(U' kron I_n) x`` and groups them by eigenvalue (block i holds the q
    n-vectors of eigenvalue ``lambda_i``), and ``p(i)`` is the piece (an interval of the
    spectrum) that contains ``lambda_i``.

    A piece's block may be **affine in the eigenvalue**: given at both ends of its interval
    (``blocks`` at ``lo``, ``blocks_hi`` at ``hi``), the block of an eigenvalue mu inside is the
    linear interpolation ``B(mu) = B_lo + (mu - lo) / (hi - lo) (B_hi - B_lo)``
    (docs/conventions.md §9, affine pieces). Without ``blocks_hi`` every piece is constant.

    Its eigenvalues are those of the blocks of the eigenvalues; applying P needs the
    eigenvectors of Lbar unless there is a single piece: then ``P = kron(I_N, B)`` (constant) or
    ``P = kron(I_N, C0) + kron(Lbar, C1)`` (affine, ``B(mu) = C0 + mu C1``) in the agent-major
    order of each agent's q n-vectors, and nothing of size N x N is formed. Up to
    ``EIGENBASIS_DENSE_APPLY_MAX`` rows P is applied as its dense form, built once (one product
    instead of the transforms' overhead at every call).

    Parameters
    ----------
    network : Network
        The network whose Lbar defines the basis.
    n : int
        The agents' order.
    pieces : (k, 2) array_like
        ``[lo, hi]`` of each piece, ascending and disjoint.
    blocks : (k, q n, q n) array_like
        The block of each piece (at its lower end when ``blocks_hi`` is given).
    eigenvalue_piece : (N,) array_like of int, optional
        The piece of each eigenvalue of Lbar, in the order of ``network.eigenvalues``; found
        from the eigenvalues when first needed (not needed for a single piece).
    blocks_hi : (k, q n, q n) array_like, optional
        The block of each piece at its upper end (affine pieces).

    Attributes
    ----------
    N, n, q : int
    pieces, blocks : ndarray
    blocks_hi : ndarray or None
    shape : tuple
        ``(q n N, q n N)``.
    """

    def __init__(self, network, n, pieces, blocks, eigenvalue_piece=None, blocks_hi=None):
        self.network, self.n = network, int(n)
        self.pieces = np.array(pieces, dtype=float).reshape(-1, 2)
        self.blocks = np.array(blocks, dtype=float)
        self.blocks_hi = None if blocks_hi is None else np.array(blocks_hi, dtype=float)
        if self.blocks_hi is not None and self.blocks_hi.shape != self.blocks.shape:
            raise ValueError(f"blocks_hi has shape {self.blocks_hi.shape}; blocks have "
                             f"{self.blocks.shape}")
        self.N = network.N
        self.q = self.blocks.shape[-1] // self.n
        size = self.q * self.n * self.N
        self.shape = (size, size)
        self._eigenvalue_piece = (None if eigenvalue_piece is None
                                  else np.asarray(eigenvalue_piece, dtype=int))

    def __repr__(self):
        affine = ", affine" if self.affine else ""
        return (f"EigenbasisMatrix(N={self.N}, n={self.n}, q={self.q}, "
                f"pieces={len(self.pieces)}{affine})")

    @property
    def affine(self):
        """Whether the pieces' blocks are given at both ends (affine in the eigenvalue)."""
        return self.blocks_hi is not None

    @property
    def single(self):
        """One piece: ``P = kron(I_N, B)`` or ``kron(I_N, C0) + kron(Lbar, C1)`` (per agent),
        without the eigenvectors."""
        return len(self.blocks) == 1

    def end_blocks(self):
        """``(k, 2, q n, q n)``: every piece's block at its lower and at its upper end (equal for
        a constant piece). Each inequality of the eigenbasis method that is convex in the block
        and affine in mu along a piece is checked at these ends."""
        hi = self.blocks if self.blocks_hi is None else self.blocks_hi
        return np.stack([self.blocks, hi], axis=1)

    def _affine_terms(self, k=0):
        """``(C0, C1)`` with piece k's block ``B(mu) = C0 + mu C1``."""
        lo, hi = self.pieces[k]
        if self.blocks_hi is None or hi == lo:
            return self.blocks[k], np.zeros_like(self.blocks[k])
        C1 = (self.blocks_hi[k] - self.blocks[k]) / (hi - lo)
        return self.blocks[k] - lo * C1, C1

    def eigenvalue_blocks(self):
        """``(N, q n, q n)``: the block of each eigenvalue of Lbar (ascending)."""
        k = self.eigenvalue_piece()
        if self.blocks_hi is None:
            return self.blocks[k]
        lo, hi = self.pieces[k, 0], self.pieces[k, 1]
        width = np.where(hi > lo, hi - lo, 1.0)
        t = np.clip((self.network.eigenvalues - lo) / width, 0.0, 1.0)[:, None, None]
        return (1.0 - t) * self.blocks[k] + t * self.blocks_hi[k]

    def eigenvalue_piece(self):
        """The piece of each eigenvalue of Lbar (ascending), from ``network.eigenvalues``."""
        if self._eigenvalue_piece is None:
            lam = self.network.eigenvalues
            k = np.searchsorted(self.pieces[:, 0], lam, side="right") - 1
            k = np.clip(k, 0, len(self.pieces) - 1)
            if np.any(lam < self.pieces[k, 0]) or np.any(lam > self.pieces[k, 1]):
                raise ValueError("an eigenvalue of Lbar lies outside every piece of the matrix")
            self._eigenvalue_piece = k
        return self._eigenvalue_piece

    def _spectrum_of_blocks(self):
        """The eigenvalues of the blocks that decide P's: every eigenvalue's own block when the
        pieces are affine and Lbar's eigenvalues are at hand (``N <= EXACT_SPECTRUM_MAX_N``), else
        the pieces' blocks at their ends."""
        if self.affine and self.N <= EXACT_SPECTRUM_MAX_N:
            return np.linalg.eigvalsh(self.eigenvalue_blocks())
        return np.linalg.eigvalsh(self.end_blocks())

    def lambda_min(self):
        """The smallest eigenvalue of P: exact when every piece holds an eigenvalue (as the
        searches' pieces do in the per-eigenvalue mode) and either is constant or the eigenvalues
        of Lbar are at hand; otherwise the least over the pieces' blocks at their ends, a lower
        bound (lambda_min is concave along an affine piece)."""
        return float(self._spectrum_of_blocks()[..., 0].min())

    def lambda_max(self):
        """The largest eigenvalue of P (exact or an upper bound as for :meth:`lambda_min`,
        lambda_max being convex along a piece)."""
        return float(self._spectrum_of_blocks()[..., -1].max())

    def weights(self, parts):
        """``P xi`` split like ``xi``: for rows ``parts`` (q arrays of shape (M, nN), agent-major),
        the q arrays of rows of ``P xi``."""
        M, N, n, q = parts[0].shape[0], self.N, self.n, self.q
        if not self.single and q * n * N <= EIGENBASIS_DENSE_APPLY_MAX:
            W = np.concatenate(parts, axis=1) @ self._dense()   # one product: the adversary's
            return tuple(W[:, j * n * N:(j + 1) * n * N] for j in range(q))
        X = np.concatenate([np.asarray(p, dtype=float).reshape(M, N, 1, n) for p in parts],
                           axis=2).reshape(M, N, q * n)
        if self.single:
            C0, C1 = self._affine_terms()
            W = X @ C0
            if self.affine:     # + kron(Lbar, C1): Lbar acts on the agent index
                LX = self.network.lbar_sparse @ X.transpose(1, 0, 2).reshape(N, M * q * n)
                W = W + LX.reshape(N, M, q * n).transpose(1, 0, 2) @ C1
        else:
            U, C = self._basis()
            Z = np.matmul(U.T, X)                              # (M, N, q n) eigen-coordinates
            Z = np.matmul(C, Z.transpose(1, 2, 0))             # (N, q n, M): block i on row i
            W = np.matmul(U, Z.transpose(2, 0, 1))
        W = W.reshape(M, N, q, n)
        return tuple(W[:, :, j, :].reshape(M, N * n) for j in range(q))

    def _dense(self):
        """The dense P, cached (applied at every right-hand side of an adversarial run)."""
        if getattr(self, "_cached_dense", None) is None:
            self._cached_dense = self.toarray()
        return self._cached_dense

    def _basis(self):
        """The eigenvectors of Lbar and the block of each eigenvalue (cached: the simulation's
        adversary applies P at every right-hand side)."""
        if getattr(self, "_cached_basis", None) is None:
            self._cached_basis = (self.network.eigenvectors, self.eigenvalue_blocks())
        return self._cached_basis

    def __matmul__(self, x):
        """``P @ x`` for a vector of length ``q n N`` (or rows of such vectors)."""
        x = np.asarray(x, dtype=float)
        rows = np.atleast_2d(x)
        m = self.n * self.N
        out = np.concatenate(self.weights(tuple(rows[:, j * m:(j + 1) * m]
                                                for j in range(self.q))), axis=1)
        return out[0] if x.ndim == 1 else out

    def toarray(self):
        """P as a dense ``(q n N, q n N)`` array (memory-checked before it is built)."""
        N, n, q = self.N, self.n, self.q
        dense_memory(2, q * n * N, f"the dense eigenbasis matrix of N = {N} followers",
                     "P and a workspace")
        if self.single:
            C0, C1 = (C.reshape(q, n, q, n) for C in self._affine_terms())   # [part, state, ..]
            out = np.einsum("jakb,xy->jxakyb", C0, np.eye(N))
            if self.affine:
                out = out + np.einsum("jakb,xy->jxakyb", C1, self.network.lbar)
            return out.reshape(self.shape)
        U, C = self._basis()                              # C: (N, q n, q n), eigen index first
        out = np.empty((q, N, n, q, N, n))
        for a in range(q * n):
            for c in range(q * n):
                out[a // n, :, a % n, c // n, :, c % n] = (U * C[:, a, c]) @ U.T
        out = out.reshape(self.shape)
        return 0.5 * (out + out.T)

    @classmethod
    def from_dict(cls, data, network):
        """The matrix of a :meth:`to_dict` dict over ``network`` (which the dict does not hold:
        a saved result holds it in its problem)."""
        if network is None or data.get("N") != network.N:
            raise ValueError(f"an eigenbasis matrix of N = {data.get('N')} followers needs its "
                             f"network; got {network!r}")
        return cls(network, data["n"], data["pieces"], data["blocks"],
                   blocks_hi=data.get("blocks_hi"))

    def to_dict(self):
        out = {"N": self.N, "n": self.n, "pieces": self.pieces.tolist(),
               "blocks": self.blocks.tolist()}
        if self.affine:
            out["blocks_hi"] = self.blocks_hi.tolist()
        return out
