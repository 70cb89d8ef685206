"""Quadratic Lyapunov functions of the error coordinates (29): ``V = xi' P xi``.

``xi = [etahat; eps]`` for output feedback (35) (``eta`` for state feedback, (12)). The
paper's V is block diagonal, ``P = blockdiag(Pc, c P0)``; a certificate of the real loop
needs a full P (docs/conventions.md §8), which the eigenbasis method keeps in the Laplacian
eigenbasis (:class:`~lmi_ptc.eigenbasis.EigenbasisMatrix`, docs/conventions.md §9). All are a
:class:`QuadraticLyapunov`, so that the simulation evaluates V, dV/dtau and the adversarial
sensitivity the same way for any design.
"""

import numpy as np
import scipy.linalg as sla

from ._validation import real_array
from .eigenbasis import EigenbasisMatrix
from .exceptions import ModelError

__all__ = ["QuadraticLyapunov"]


class QuadraticLyapunov:
    """``V = xi' P xi``, given by its diagonal blocks or in full.

    Parameters
    ----------
    blocks : tuple of (m, m) ndarray, optional
        ``(Pc,)`` (state feedback) or ``(Pc, c P0)``: P is block diagonal.
    P : (2m, 2m) ndarray or EigenbasisMatrix, optional
        A full P over ``[etahat; eps]``, dense or in the Laplacian eigenbasis.
    """

    def __init__(self, *, blocks=None, P=None):
        if (blocks is None) == (P is None):
            raise ModelError("QuadraticLyapunov: give either blocks= or P=, not both or neither")
        self.blocks = None if blocks is None else tuple(real_array(B, f"blocks[{i}]", copy=False)
                                                        for i, B in enumerate(blocks))
        self.P = P if P is None or isinstance(P, EigenbasisMatrix) else real_array(
            P, "P", copy=False)

    @property
    def full(self):
        return self.P is not None

    def weights(self, parts):
        """``P xi`` split like ``xi``: for rows ``parts = (etahat, eps)`` (each (M, m)), the
        rows of ``(P xi)_etahat`` and ``(P xi)_eps``; for ``parts = (eta,)``, ``P eta``."""
        if not self.full:
            return tuple(x @ B for x, B in zip(parts, self.blocks))
        if isinstance(self.P, EigenbasisMatrix):
            return self.P.weights(parts)
        w = np.concatenate(parts, axis=1) @ self.P
        m = parts[0].shape[1]
        return w[:, :m], w[:, m:]

    def value(self, parts):
        """``V = xi' P xi`` at one state, ``parts = (etahat, eps)`` (or ``(eta,)``), 1-D each."""
        rows = tuple(np.asarray(x, dtype=float)[None, :] for x in parts)
        return float(sum(float(x[0] @ w[0]) for x, w in zip(rows, self.weights(rows))))

    def matrix(self):
        """P as a full matrix."""
        if isinstance(self.P, EigenbasisMatrix):
            return self.P.toarray()
        if self.full:
            return self.P
        return sla.block_diag(*self.blocks)

    def lambda_min(self):
        """The smallest eigenvalue of P."""
        if isinstance(self.P, EigenbasisMatrix):
            return self.P.lambda_min()
        if self.full:
            return float(np.linalg.eigvalsh(self.P)[0])
        return float(min(np.linalg.eigvalsh(B)[0] for B in self.blocks))
