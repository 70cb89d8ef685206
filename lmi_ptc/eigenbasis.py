"""The Laplacian eigenbasis: the structure that makes large designs cheap (docs/conventions.md §6).

With ``Lbar = U diag(lambda) U'`` (U orthogonal) and ``W = kron(U, I_n)``,
``W' Ac W = blockdiag(A - lambda_i B K)`` while ``W' kron(I_N, X) W = kron(I_N, X)``
(so ``D``, ``Ag`` and ``A0`` keep their form). A Lyapunov matrix of the form
``Pc = W blockdiag(P_i) W'`` (what the decomposed synthesis returns) therefore
turns every inequality built only from Pc, Ac, D and I into n x n blocks, and
``P0 = kron(I_N, p0)`` turns those built from P0 into N copies of one block.
"""

import numpy as np

from .model import he
from .tolerances import SYMMETRY_RTOL

__all__ = ["assemble_from_eigenbasis", "he_blocks", "Eigenbasis"]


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
