"""Every numerical tolerance of lmi_ptc, in one place.

The values are relative unless the name says otherwise. A reader who wants to
know when a matrix counts as singular, when a certificate counts as holding or
when a solver answer counts as accurate finds the answer here and nowhere else.
"""

__all__ = [
    "CERTIFICATE_RTOL",
    "DEFINITENESS_RTOL",
    "RANK_RTOL",
    "SYMMETRY_RTOL",
    "HURWITZ_ATOL",
    "SDP_FEASIBILITY_RTOL",
    "BLOCK_RESCALE_MAX",
    "LMI_AGREEMENT_RTOL",
    "DEFAULT_MARGIN",
    "LANCZOS_RTOL",
    "LANCZOS_MAX_RESTARTS",
    "DENSE_EIGEN_MAX_SIZE",
    "SMALL_EIGEN_SIZE",
    "REPRODUCTION_HALF_UNITS",
]

#: A matrix inequality ``M <= 0`` is certified when
#: ``lambda_max(M) <= CERTIFICATE_RTOL * scale``, ``scale`` being the largest
#: Frobenius norm of the terms that make up ``M``. At a pencil threshold the
#: inequality is met with equality, so the residual is rounding error only.
CERTIFICATE_RTOL = 1e-9

#: A symmetric matrix is definite when its smallest eigenvalue in magnitude
#: exceeds ``DEFINITENESS_RTOL * ||M||``; below that it counts as singular.
DEFINITENESS_RTOL = 1e-10

#: Null space of the semidefinite side of a pencil: eigenvalues (or diagonal
#: entries) with ``|d| <= RANK_RTOL * max|d|`` are deflated as exact zeros.
RANK_RTOL = 1e-10

#: ``||M - M'||_F <= SYMMETRY_RTOL * ||M||_F`` for a user matrix to count as symmetric.
SYMMETRY_RTOL = 1e-10

#: A closed loop is Hurwitz when every eigenvalue has real part below ``-HURWITZ_ATOL``.
HURWITZ_ATOL = 1e-9

#: Clarabel's answer is rechecked with eigenvalues; a margin constraint
#: ``... <= -(k + mu) I`` counts as met when the achieved margin is at least
#: ``mu - SDP_FEASIBILITY_RTOL * (k + mu)``.
SDP_FEASIBILITY_RTOL = 1e-6

#: A decomposed block whose Clarabel solution meets ``He(P_i Acl_i) <= -q I``
#: only to the solver's accuracy is scaled by ``alpha = q / achieved`` (the
#: inequality is homogeneous in P) when ``alpha <= BLOCK_RESCALE_MAX``; a larger
#: factor is reported as an inaccurate solve.
BLOCK_RESCALE_MAX = 1.0 + 1e-3

#: Extreme eigenvalues of matrices larger than ``DENSE_EIGEN_MAX_SIZE`` come
#: from Lanczos (ARPACK) on ``M + s I``, ``s = ||M||_F``, converged to
#: ``LANCZOS_RTOL`` relative to s, i.e. an absolute accuracy of
#: ``LANCZOS_RTOL * ||M||_F`` — far inside ``CERTIFICATE_RTOL``. Smaller
#: matrices, and any Lanczos run that does not converge within
#: ``max(LANCZOS_MAX_RESTARTS, m // 100)`` restarts (about the cost of the dense
#: solver), use dense LAPACK.
LANCZOS_RTOL = 1e-13
LANCZOS_MAX_RESTARTS = 10
DENSE_EIGEN_MAX_SIZE = 600
#: Up to this size a definite pencil is reduced by one eigendecomposition of its
#: definite side (above it, for one extreme eigenvalue of a clearly definite
#: non-diagonal side, by its Cholesky factor), threshold residuals are exact
#: largest eigenvalues (above it they may be Cholesky upper bounds,
#: ``pencil.threshold_residual``) and the norm in the (c) residual comes from an
#: SVD (above it, from Lanczos); the paper example's pencils are 8x8.
SMALL_EIGEN_SIZE = 64

#: A pencil value and its LMI value (lmi_ptc.lmi, SPEC §5.1) agree when
#: ``|lmi - pencil| <= LMI_AGREEMENT_RTOL * max(|pencil|, |lmi|)``.
#: Clarabel's default accuracy (1e-8) on the normalized scalar LMI leaves two
#: orders of magnitude of headroom.
LMI_AGREEMENT_RTOL = 1e-6

#: Default strictness margin ``mu`` of the Lyapunov inequalities (58) and (17).
#: (Matrix-b) needs ``-(c1 He(Pc Ac) + 2 I)`` positive definite; with (58) met
#: with equality it is singular and no finite b exists. ``mu = 0.1`` keeps that
#: block's smallest eigenvalue at 0.1, which keeps b moderate, at the price of
#: scaling Pc up by at most ``(2 + mu) / 2`` (5 %) against the equality case.
DEFAULT_MARGIN = 0.1

#: A published value counts as reproduced when the recomputed value rounds to
#: it: ``|recomputed - published| <= REPRODUCTION_HALF_UNITS`` units of the
#: published value's last digit (0.5 is exact rounding).
REPRODUCTION_HALF_UNITS = 0.5
