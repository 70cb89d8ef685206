"""Every numerical tolerance, numeric guard and search budget of lmi_ptc, in one place.

The values are relative unless the name says otherwise. A reader who wants to
know when a matrix counts as singular, when a certificate counts as holding,
when a solver answer counts as accurate, or how far a search goes, finds the
answer here and nowhere else. The modules import these names; some re-export
them for convenience (``lmi_ptc.simulation.LYAPUNOV_RTOL`` is this module's).
"""

import numpy as np

__all__ = [
    # input budgets
    "DENSE_MEMORY_MAX_BYTES", "SDP_CONE_BYTES", "SDP_FACTOR_BYTES", "SDP_BASE_BYTES",
    "MAGNITUDE_MAX", "MAX_RESTARTS",
    # networks and the spectrum of Lbar
    "SPARSE_NETWORK_MAX_FOLLOWERS", "SMALL_NETWORK_MAX", "NETWORK_DICT_DENSE_MAX",
    "BANDED_EIGEN_MAX_BANDWIDTH", "SPECTRUM_INVERSE_STEPS", "SPECTRUM_RTOL",
    "SPECTRUM_LANCZOS_TOL", "SPECTRUM_LANCZOS_MAXITER", "SPECTRUM_POLISH_STEPS",
    "SPECTRUM_POWER_STEPS",
    "HURWITZ_ROOT_RTOL",
    # certificates and definiteness
    "CERTIFICATE_RTOL", "DEFINITENESS_RTOL", "RANK_RTOL", "SYMMETRY_RTOL", "HURWITZ_ATOL", "TINY",
    # pencils and eigenvalues
    "CLEARLY_DEFINITE_FACTOR", "CHOLESKY_ROUTE_FLOOR", "CHOLESKY_ROUTE_SHIFT", "LANCZOS_RTOL",
    "LANCZOS_MAX_RESTARTS", "DENSE_EIGEN_MAX_SIZE", "SMALL_EIGEN_SIZE",
    # synthesis
    "SDP_FEASIBILITY_RTOL", "BLOCK_RESCALE_MAX", "DEFAULT_MARGIN", "EIGENVALUE_MERGE_RTOL",
    "NEAR_EQUALITY_MARGIN", "T_MATCH_RTOL",
    # robust LMIs and their searches
    "LMI_AGREEMENT_RTOL", "BALANCE_RATIO", "VERTEX_N_LIMIT", "SCALE_RTOL", "B_RTOL", "B_MAX",
    "B_GROWTH", "MAX_B_STEPS", "REAL_B_FLOOR", "HURWITZ_GRID", "HURWITZ_RTOL",
    "HURWITZ_END_THETA",
    "HURWITZ_BRACKET_RTOL",
    "GAMMA_B_SLACK", "GAMMA_DECADES", "DESIGN_ATTEMPTS", "EXTEND_BACKOFFS", "GAIN_FACTOR",
    "GAIN_MIN_RTOL",
    "ANALYTIC_START_BACKOFF", "CONSTANT_THETA_SAMPLES", "PHI_WEIGHT_DECADES", "PHI_WEIGHT_STEPS",
    "SUMMARY_VERTEX_LIMIT", "EXACT_SPECTRUM_MAX_N", "EIGENVALUE_PAD_FACTOR",
    "COVER_MIN_WIDTH_RTOL",
    "FULL_FORM_MAX_SIZE", "ASSEMBLED_RECHECK_MAX_SIZE", "MODAL_COND_MAX",
    "EIGENBASIS_DENSE_APPLY_MAX",
    # gain co-design
    "CODESIGN_DECADES", "CODESIGN_SAMPLES", "CODESIGN_MAX_EVALUATIONS", "CODESIGN_RTOL",
    "CODESIGN_XATOL", "CODESIGN_KEY_DECIMALS",
    # simulation
    "LYAPUNOV_RTOL", "LYAPUNOV_SCALE_FLOOR", "DEFAULT_T_MARGIN", "DIVERGENCE_LIMIT",
    "SENSITIVITY_ATOL", "CONSENSUS_RTOL", "LEADER_REST_RTOL",
    "GAIN_OVERFLOW_CAP", "THETA_PROBE_POINTS", "INITIAL_LAYER_START", "INITIAL_LAYER_WIDTHS",
    "DENSE_LAPLACIAN_MAX", "FINITE_DIFFERENCE_STEP",
    "DENSE_JACOBIAN_MAX", "BAND_MAX", "CVODE_BAND_MAX_SIZE", "STALL_CALLS", "CVODE_STALL_CALLS",
    "CVODE_STEP_RESOLUTION", "ODEPACK_SAME_T_ULPS",
    "EXACT_DENSE_MAX", "EXACT_SPLIT_RTOL", "EXACT_EIGVEC_COND_MAX", "EXACT_TAYLOR_TOL",
    "GENERATOR_CACHE_MAX", "COMPILED_RHS_MAX",
    "DOPRI_SAFETY", "DOPRI_MIN_FACTOR", "DOPRI_MAX_FACTOR", "DOPRI_MIN_STEP_ULPS",
    # progress reports
    "SIMULATION_PROGRESS_STEPS", "PROGRESS_LINE_SECONDS",
    # studies and reproduction
    "EMPIRICAL_CONTRACTION", "REPRODUCTION_HALF_UNITS", "REPORT_ROUNDING_FLOOR",
    "SWEEP_WORKER_RETRIES", "SWEEP_MAX_ROWS", "ORPHAN_POLL_SECONDS",
    # provenance
    "GIT_TIMEOUT_SECONDS", "DASK_CONNECT_SECONDS",
]

# -- input budgets ----------------------------------------------------------------------------

#: Largest memory, in bytes, that the dense matrices of one request may need: a network's
#: (N x N) matrices, a problem's and its design's (nN x nN) ones, a simulation's samples, and
#: Clarabel's solve of one SDP (its estimate :func:`lmi_ptc.solver.sdp_memory`). A larger request
#: is refused before anything is allocated, with the estimate (numpy would raise MemoryError,
#: Clarabel aborts the process or the kernel kills it); 16 GiB, raise it here on a larger
#: machine. A smaller address-space limit of the process (``ulimit -v``) takes its place.
DENSE_MEMORY_MAX_BYTES = 16 * 2 ** 30

#: Clarabel's memory for an SDP with PSD cones of sizes d_i (svec dimensions
#: ``t_i = d_i (d_i + 1) / 2``) and n scalar variables is estimated, before it is built, as
#: ``SDP_CONE_BYTES sum_i t_i^2 + SDP_FACTOR_BYTES (n + sum_i t_i)^2 + SDP_BASE_BYTES``
#: (:func:`lmi_ptc.solver.sdp_memory`). Each cone keeps dense (t_i x t_i) blocks: its
#: Nesterov-Todd scaling, the KKT matrix's triangle of it with row indices, QDLDL's permuted copy
#: and the maps between them; 44 bytes per t_i^2 measured on one dense cone besides its factor
#: (benchmarks/results/sdp_memory.md), 48 here ...
SDP_CONE_BYTES = 48.0
#: ... the LDL factor of the KKT matrix has at most ``(n + sum t_i)^2 / 2`` entries of 16 bytes
#: (value, row index), and AMD's ordering fills it almost completely for the S-procedure's
#: coupled cones and for some vertex forms (a path of 5 or 6 followers, real loop); 8 bytes per
#: ``(n + sum t_i)^2`` is that bound, 12 here, so that the estimate covers every measured peak by
#: a factor of 1.1 at least ...
SDP_FACTOR_BYTES = 12.0
#: ... and a fixed part for the workspaces of CVXPY and Clarabel (2 to 10 MB measured on the
#: smallest SDPs, where the other terms are below it).
SDP_BASE_BYTES = 64 * 2 ** 20

#: Largest magnitude of an entry of Lbar (graph weights) and of a given Lyapunov matrix (whose
#: largest entry must also be at least the inverse), and the range [1/MAGNITUDE_MAX,
#: MAGNITUDE_MAX] of the prescribed time T (b >= T scales every certificate): products of a few
#: such factors stay far inside the range of doubles (1e+-308), outside which eigenvalue
#: routines fail or divide by 0.
MAGNITUDE_MAX = 1e100

#: Largest number of integrator restarts (jumps of a piecewise-constant sensitivity) in one run.
MAX_RESTARTS = 100_000

# -- networks and the spectrum of Lbar --------------------------------------------------------

#: Largest network stated from its sparse Lbar alone (lmi_ptc.model.Network): up to this many
#: followers its dense matrices are built only on request, each checked against
#: ``DENSE_MEMORY_MAX_BYTES``. Beyond it the former up-front rule applies (the network's five
#: dense N x N matrices must fit the budget), which refuses any such size. The sparse route is
#: tested and measured up to 10^5 followers (tests/test_sparse_network.py; a path of 10^6 states
#: in about 3 s and 0.7 GB, untested); tests/test_bad_inputs.py and tests/test_network_inputs.py
#: pin the refusal of 10^6 followers.
SPARSE_NETWORK_MAX_FOLLOWERS = 2 * 10 ** 5

#: A network of at most this many followers is small: a problem on it is refused up front when
#: the eight dense (nN x nN) matrices its designs build do not fit the memory budget (one message
#: naming them all), and its Hurwitz check uses the exact eigenvalues of Lbar (dense LAPACK,
#: about a second at 1000). On a larger network each dense matrix is checked when it is first
#: built, and the Hurwitz check goes through the enclosure of lmi_ptc.spectrum.
SMALL_NETWORK_MAX = 1000

#: ``Network.to_dict()`` writes the dense adjacency (an N x N list) up to this many followers, as
#: it always did, and the edge list ``{"N", "edges", "pinning"}`` above (10^5 followers would be
#: a 10^10-entry list).
NETWORK_DICT_DENSE_MAX = 1000

#: ``Network.eigenvalues`` beyond the dense eigendecomposition's memory comes from the banded
#: LAPACK solver (``scipy.linalg.eigvals_banded``, backward stable like the dense one) when Lbar,
#: in reverse Cuthill-McKee order, has at most this many nonzero superdiagonals (1 for a path, 2
#: for a ring); its cost grows as N^2 times the bandwidth.
BANDED_EIGEN_MAX_BANDWIDTH = 16

#: The enclosure's lower end (lmi_ptc.spectrum): at most this many inverse-iteration steps
#: ``x <- Lbar^-1 x`` for a positive vector near the Perron vector of ``Lbar^-1`` ...
SPECTRUM_INVERSE_STEPS = 30
#: ... stopped once the Collatz-Wielandt ratios ``x_k / (Lbar^-1 x)_k`` agree to this (relative);
#: the rigorous bound's own rounding floor is near ``1e-15 ||Lbar|| / lambda_min`` relative.
SPECTRUM_RTOL = 1e-12
#: When inverse iteration has not converged (``lambda_2`` close to ``lambda_1``), Lanczos (ARPACK,
#: shift-invert) for the Perron vector of ``Lbar^-1``: its tolerance and most iterations. Only
#: the tightness depends on them; any positive vector gives a rigorous bound.
SPECTRUM_LANCZOS_TOL = 1e-10
SPECTRUM_LANCZOS_MAXITER = 30   #: Most Lanczos iterations: :data:`SPECTRUM_LANCZOS_TOL`.
#: Steps of inverse (lower end) or power (upper end) iteration applied to a Lanczos or dense
#: eigenvector: they make it positive (its absolute value is used) and can only improve its
#: Collatz-Wielandt bound.
SPECTRUM_POLISH_STEPS = 2
#: The upper end above ``DENSE_EIGEN_MAX_SIZE`` followers: power-iteration steps ``x <- |Lbar| x``
#: from ``x = 1`` (which is Gershgorin's bound). 50 steps take a ring of 10^5 from 5 to 4.24
#: (``rho(|Lbar|) = 4.236``) and cost a few sparse products.
SPECTRUM_POWER_STEPS = 50

#: ``lmi_ptc.spectrum.hurwitz_gains``: a root ``nu`` of the crossing polynomial counts as real
#: (a gain where a closed-loop root meets the line ``Re s = -margin``) when
#: ``|Im nu| <= HURWITZ_ROOT_RTOL (1 + |nu|)``. A spurious boundary only splits an interval (each
#: piece is tested); a missed one would not, hence the generous value.
HURWITZ_ROOT_RTOL = 1e-6

# -- certificates and definiteness --------------------------------------------------------------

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

#: Floor of the scale in a relative test (``x <= rtol * max(scale, TINY)``), so that a zero
#: matrix is compared with a positive number instead of dividing by zero.
TINY = 1e-300

# -- pencils and eigenvalues ------------------------------------------------------------------

#: A block of a block-diagonal pencil goes through the batched Cholesky route when its definite
#: side's smallest eigenvalue magnitude exceeds ``CLEARLY_DEFINITE_FACTOR * RANK_RTOL`` times its
#: largest; the other blocks take the exact deflation one by one.
CLEARLY_DEFINITE_FACTOR = 1e3

#: One extreme eigenvalue of a pencil with a non-diagonal definite side takes the Cholesky route
#: only when that side's smallest eigenvalue clears ``CHOLESKY_ROUTE_FLOOR * RANK_RTOL`` times its
#: Frobenius norm (20 % over the exact path's deflation threshold) ...
CHOLESKY_ROUTE_FLOOR = 1.2
#: ... checked, when the free trace bound is too weak, by a Cholesky factorization of the side
#: shifted by ``CHOLESKY_ROUTE_SHIFT`` times that floor.
CHOLESKY_ROUTE_SHIFT = 1.25

#: Extreme eigenvalues of matrices larger than ``DENSE_EIGEN_MAX_SIZE`` come
#: from Lanczos (ARPACK) on ``M + s I``, ``s = ||M||_F``, converged to
#: ``LANCZOS_RTOL`` relative to s, i.e. an absolute accuracy of
#: ``LANCZOS_RTOL * ||M||_F`` — far inside ``CERTIFICATE_RTOL``. Smaller
#: matrices, and any Lanczos run that does not converge within
#: ``max(LANCZOS_MAX_RESTARTS, m // 100)`` restarts (about the cost of the dense
#: solver), use dense LAPACK.
LANCZOS_RTOL = 1e-13
LANCZOS_MAX_RESTARTS = 10     #: Least Lanczos restarts before dense LAPACK: :data:`LANCZOS_RTOL`.
#: Largest matrix whose extreme eigenvalues are dense LAPACK's (and largest Lbar whose
#: enclosure, lmi_ptc.spectrum, takes its vectors from dense LAPACK).
DENSE_EIGEN_MAX_SIZE = 600
#: Up to this size a definite pencil is reduced by one eigendecomposition of its
#: definite side (above it, for one extreme eigenvalue of a clearly definite
#: non-diagonal side, by its Cholesky factor), threshold residuals are exact
#: largest eigenvalues (above it they may be Cholesky upper bounds,
#: ``pencil.threshold_residual``) and the norm in the (c) residual comes from an
#: SVD (above it, from Lanczos); the paper example's pencils are 8x8.
SMALL_EIGEN_SIZE = 64

# -- synthesis --------------------------------------------------------------------------------

#: Clarabel's answer is rechecked with eigenvalues; a margin constraint
#: ``... <= -(k + mu) I`` counts as met when the achieved margin is at least
#: ``mu - SDP_FEASIBILITY_RTOL * (k + mu)``.
SDP_FEASIBILITY_RTOL = 1e-6

#: A decomposed block whose Clarabel solution meets ``He(P_i Acl_i) <= -q I``
#: only to the solver's accuracy is scaled by ``alpha = q / achieved`` (the
#: inequality is homogeneous in P) when ``alpha <= BLOCK_RESCALE_MAX``; a larger
#: factor is reported as an inaccurate solve.
BLOCK_RESCALE_MAX = 1.0 + 1e-3

#: Default strictness margin ``mu`` of the Lyapunov inequalities (58) and (17).
#: (Matrix-b) needs ``-(c1 He(Pc Ac) + 2 I)`` positive definite; with (58) met
#: with equality it is singular and no finite b exists. ``mu = 0.1`` keeps that
#: block's smallest eigenvalue at 0.1, which keeps b moderate, at the price of
#: scaling Pc up by at most ``(2 + mu) / 2`` (5 %) against the equality case.
DEFAULT_MARGIN = 0.1

#: Two eigenvalues of Lbar within ``EIGENVALUE_MERGE_RTOL * max(1, |lambda|)`` share one block
#: SDP of the decomposed synthesis (their blocks are the same matrix).
EIGENVALUE_MERGE_RTOL = 1e-12

#: The margin that stands for "(58) met with equality" where an SDP needs a positive one (the
#: reproduction's optimum of max ``1/|Pc Ag|`` under (58)).
NEAR_EQUALITY_MARGIN = 1e-9

#: Theorem 4's ``T = t_f + delta`` holds when ``|T - (t_f + delta)| <= T_MATCH_RTOL max(1, T)``.
T_MATCH_RTOL = 1e-12

# -- robust LMIs and their searches -----------------------------------------------------------

#: A pencil value and its LMI value (:func:`lmi_ptc.robust.compare_pencil_lmi`) agree when
#: ``|lmi - pencil| <= LMI_AGREEMENT_RTOL * max(|pencil|, |lmi|)``.
#: Clarabel's default accuracy (1e-8) on the normalized scalar LMI leaves two
#: orders of magnitude of headroom.
LMI_AGREEMENT_RTOL = 1e-6

#: A scalar LMI whose null vector at the optimum is unbalanced between its two block rows by more
#: than this factor (either way) is solved again after a balancing congruence.
BALANCE_RATIO = 10.0

#: Largest number of uncertain followers (``delta_theta_k > 0``) for which the
#: vertex form (2^m LMIs) is built; beyond it use ``method="s-procedure"``.
VERTEX_N_LIMIT = 12

#: Default relative width of the final bracket of the certified-scale bisection.
SCALE_RTOL = 1e-4
#: Default relative width of the final bracket of the least-b bisection (GEVP) ...
B_RTOL = 1e-3
#: ... the largest b it tries, the factor by which it grows b until one is certified, and the
#: most bisection steps it takes.
B_MAX = 1e8
B_GROWTH = 10.0         #: The factor by which the least-b search grows b.
MAX_B_STEPS = 60        #: The most bisection steps of the least-b search.
#: A study's least b of the real loop is searched once for every T >= REAL_B_FLOOR, from
#: ``b >= REAL_B_FLOOR``: the robust decay LMI contains neither T nor rho, so the least b at T is
#: the larger of T and that search's (``lmi_ptc.studies.measures``).
REAL_B_FLOOR = 1.0

#: Grid points of the constant-theta scan before its bisection, the default relative width of
#: that bisection, and the (looser) width used for the upper end of the certified-scale search.
HURWITZ_GRID = 64
HURWITZ_RTOL = 1e-10            #: Default relative width of the constant-theta bisection.
#: A constant-theta limit whose first lost vertex has a sensitivity below this is the end of the
#: allowed range, not a limit (capped): as theta_k -> 0 the loop's abscissa tends to 0 and
#: crosses -HURWITZ_ATOL there (at theta_k ~ 3e-9 on the example's real loop).
HURWITZ_END_THETA = 1e-6
HURWITZ_BRACKET_RTOL = 1e-6     #: The same, for the upper end of the certified-scale search.

#: Schur design: the smallest ``P0t = gamma P0`` whose b is within ``GAMMA_B_SLACK`` (relative)
#: of the least b on the gamma grid; the grid spans these decades (quarter decades) times
#: ``||Pc|| / ||P0||``.
GAMMA_B_SLACK = 1e-2
GAMMA_DECADES = (-3.0, 12.0)    #: Decades of the gamma grid: :data:`GAMMA_B_SLACK`.
#: Schur design: certified bisection points tried, the largest first.
DESIGN_ATTEMPTS = 8

#: A certificate is moved to (1 -/+ the first of these that rechecks strictly) times its own
#: pencil limit (both certified searches).
EXTEND_BACKOFFS = (1e-6, 1e-4, 1e-3, 1e-2)
#: Certified-scale search: the next trial is the lower end plus this times the last extension ...
GAIN_FACTOR = 2.0
#: ... when that extension moved the lower end by at least this much (relative); a smaller one
#: says nothing of where the limit is (a cover of the spectrum whose tightest piece is fresh at
#: every trial crept by 1e-4 a step), so the search bisects instead.
GAIN_MIN_RTOL = 1e-2
#: The analytic (Lyapunov-equation) certificate enters the design attempts this far (relative)
#: inside its own limit.
ANALYTIC_START_BACKOFF = 1e-3

#: Golden-section search for the weight of Young's inequality behind the real loop's kappa_b:
#: over ``||A_rho||_2`` times 10^(+-PHI_WEIGHT_DECADES), in PHI_WEIGHT_STEPS steps (the weight
#: to about 1e-15 relative).
PHI_WEIGHT_DECADES = 8
PHI_WEIGHT_STEPS = 80       #: Steps of that search: :data:`PHI_WEIGHT_DECADES`.

#: A design's summary checks its V along the real loop (2^m vertex inequalities) up to this
#: many uncertain followers; beyond, ``design.real_loop_check()`` does on request.
SUMMARY_VERTEX_LIMIT = 8

#: The eigenbasis method of the robust LMIs (docs/conventions.md §9): ``spectrum="auto"`` covers
#: every distinct eigenvalue of Lbar (dense eigenvalues, about a second at 2000 followers) up to
#: this many followers, and beyond it a rigorous enclosure of the spectrum (sparse).
EXACT_SPECTRUM_MAX_N = 2000
#: The computed eigenvalues of Lbar are taken to lie within ``EIGENVALUE_PAD_FACTOR * N * eps *
#: lambda_max`` of the exact ones (LAPACK's symmetric eigensolvers are backward stable, with an
#: error bound ``p(N) eps ||Lbar||_2`` of modest p(N)); every eigenvalue is certified on that
#: interval around it.
EIGENVALUE_PAD_FACTOR = 8.0
#: The interval cover of an enclosure splits a failing piece until it is narrower than this
#: (relative to its upper end); a failing piece that narrow is not certified.
COVER_MIN_WIDTH_RTOL = 1e-9
#: An EigenbasisMatrix with at most this many rows (2nN) is applied as its dense form, built once
#: (32 MB at 2000): a simulation's adversary applies it at every right-hand side.
EIGENBASIS_DENSE_APPLY_MAX = 2000
#: The eigenbasis SDPs are solved in the modal coordinates of their block unless its real
#: eigenbasis has a condition number above this (a nearly defective block keeps its coordinates).
MODAL_COND_MAX = 1e8
#: ``method="auto"`` of the robust LMIs takes the full S-procedure (exact for any box, diagonal
#: multipliers) for a box that is not uniform while its LMI is at most this size (2nN + m for the
#: real loop, nN + m for (33)'s etahat block: a path of 12 followers' real loop, size 60, takes
#: about 30 s), and the eigenbasis method (through the box of the largest entry) beyond.
FULL_FORM_MAX_SIZE = 64
#: An eigenbasis design is also rechecked on its assembled (dense) P in the agent basis, as the
#: full-block S-procedure LMI, while that LMI (2nN + N) is at most this size.
ASSEMBLED_RECHECK_MAX_SIZE = 1200

#: Random vertices sampled (besides the two uniform ones) for the constant-theta limit of a
#: conservatism table with more than ``VERTEX_N_LIMIT`` uncertain followers.
CONSTANT_THETA_SAMPLES = 512

# -- gain co-design ---------------------------------------------------------------------------

#: The co-design searches the gains' entries on ``[bound 10^-CODESIGN_DECADES, bound]`` in log
#: coordinates (a chain of integrators with its first state measured needs positive entries for
#: ``A - mu B K`` and ``A - G' C`` to be Hurwitz).
CODESIGN_DECADES = 4.0
#: Points of the co-design's global start (a Latin hypercube in those log coordinates), besides
#: the problem's own gains.
CODESIGN_SAMPLES = 16
#: Certified evaluations the co-design may spend (start, samples and local polish together).
CODESIGN_MAX_EVALUATIONS = 300
#: The relative width of each evaluation's bisection during the search (the result is certified
#: again at the searches' own defaults, ``SCALE_RTOL`` and ``B_RTOL``).
CODESIGN_RTOL = 1e-3
#: The local polish stops when its simplex is this small in the log coordinates of the gains.
CODESIGN_XATOL = 1e-3
#: Gains whose log10 coordinates agree to this many decimals are one point of the search (one
#: certified evaluation, cached); the problem's own gains, whose coordinates round-trip only to
#: that accuracy, are kept exact when the search's best is that point.
CODESIGN_KEY_DECIMALS = 9

# -- simulation -------------------------------------------------------------------------------

#: Relative tolerance of :meth:`lmi_ptc.simulation.SimulationResult.check_lyapunov_decrease`.
#: A sample violates ``dV/dtau <= -(kappa_a - kappa_b/alpha) V`` when
#: ``dV/dtau - bound > LYAPUNOV_RTOL * scale``, where ``scale`` is the sum of
#: the magnitudes of the terms that make up ``dV/dtau`` (``2 |P w|_e' |dw/dtau|_e``
#: summed over both quadratic forms) plus ``|bound|``. The check is pointwise in
#: the state (the inequality of the theorems holds for every state, not only on
#: the true trajectory), so integration error does not enter; ``scale`` absorbs
#: the rounding of the right-hand side, which is ~1e-16 relative to it.
LYAPUNOV_RTOL = 1e-6
#: ... and a sample whose ``scale`` is below this is not checked: its products are subnormal
#: (fewer than 53 bits), as where an exact propagation (``method="expm"``) takes the state to
#: 1e-170 just before T and V underflows to 0.
LYAPUNOV_SCALE_FLOOR = np.finfo(float).tiny / np.finfo(float).eps

#: Default stop of the runs with the unbounded gain of (alpha-t): ``T - t`` is
#: at least ``DEFAULT_T_MARGIN * T`` (``tau <= ln(1e6) = 13.8``). By then
#: ``r = b/(T - t)`` is 1e6 times its initial value and the tracking error in
#: original coordinates is far below any integration tolerance; going further
#: only integrates rounding noise scaled by ``r^n``.
DEFAULT_T_MARGIN = 1e-6

#: A run stops with ``stop_reason = "diverged"`` when a state exceeds this in magnitude.
DIVERGENCE_LIMIT = 1e100

#: Slack of the sensitivity bound check ``|theta_k - 1| <= delta_theta_k``.
SENSITIVITY_ATOL = 1e-12

#: A run reached consensus when its final tracking error is at most ``CONSENSUS_RTOL`` times
#: its initial one (or ``CONSENSUS_RTOL`` when it starts in consensus): the contraction the
#: empirical limit asks for too. Certified runs stopped at ``T (1 - DEFAULT_T_MARGIN)`` end
#: around 1e-6 to 1e-8 of their initial error, a leader-biased run at a few percent.
CONSENSUS_RTOL = 1e-3

#: The leader counts as at rest at the origin (the case the certificates cover) when its first
#: state stays within ``LEADER_REST_RTOL`` times the largest state of the run (the integrator's
#: rounding moves it by ~1e-20).
LEADER_REST_RTOL = 1e-9

#: Runs with the unbounded gain stop before ``r^(n+1)`` exceeds this (far from overflow).
GAIN_OVERFLOW_CAP = 1e250

#: A sensitivity model without a declared range is sampled at this many times before a run.
THETA_PROBE_POINTS = 257

#: The log-spaced samples of the initial layer (where the observers converge, width ``~ T / b``)
#: start at this fraction of its width and reach this many widths.
INITIAL_LAYER_START = 1e-3
INITIAL_LAYER_WIDTHS = 100.0    #: Widths of the initial layer the samples reach.

#: The closed loop applies Lbar as a dense matrix up to this many followers, sparse above.
DENSE_LAPLACIAN_MAX = 64

#: Relative step of the forward differences of a plant's nonlinearity (sqrt of machine epsilon).
FINITE_DIFFERENCE_STEP = float(np.sqrt(np.finfo(float).eps))

#: LSODA and CVODE use a dense Jacobian up to this many states ...
DENSE_JACOBIAN_MAX = 64
#: ... and above it a banded one (reverse Cuthill-McKee agent ordering) when its total bandwidth
#: is at most this; otherwise "auto" picks BDF with the sparse Jacobian and CVODE its sparse
#: (SuperLU_MT) solver.
BAND_MAX = 96
#: scikit-sundae hands CVODE's band Jacobian over as a dense (size x size) array; above this many
#: states CVODE uses its sparse solver instead (memory).
CVODE_BAND_MAX_SIZE = 8192

#: ODEPACK right-hand-side calls at one t before the run counts as stalled; calls within
#: ``ODEPACK_SAME_T_ULPS`` units in the last place count as one t.
STALL_CALLS = 200
ODEPACK_SAME_T_ULPS = 4     #: Units in the last place within which two t count as one.
#: The same for CVODE, whose Newton iterations make at most about 7 calls at one t
#: (3 per attempt, one retry with a fresh Jacobian) ...
CVODE_STALL_CALLS = 20
#: ... and a CVODE step shorter than this times ``|t|`` counts as stalled too (CVODE
#: cuts a step by at most 10x per retry, so this is reached before t + h == t).
CVODE_STEP_RESOLUTION = 128 * np.finfo(float).eps

#: ``simulate(method="expm")``, the exact propagation of the linear loop under piecewise-constant
#: theta: a dense matrix exponential of the whole loop per sample interval up to this many
#: states; above it the Laplacian-eigenbasis split (uniform theta, leader at the origin).
EXACT_DENSE_MAX = 128
#: The split is taken only if the loop's generator equals ``kron(I, D) + kron(Lbar, C)`` on the
#: followers to this relative accuracy (the check runs on the generator the integrators use).
EXACT_SPLIT_RTOL = 1e-12
#: An eigenbasis block is propagated through its eigenvectors when their condition number is
#: at most this; a block above it (near-defective) takes a matrix exponential per interval.
EXACT_EIGVEC_COND_MAX = 1e6
#: The sparse exact propagation's Taylor series stops adding terms when two consecutive terms
#: are below this relative to the sum (the unit roundoff, for which its degrees are tabled).
EXACT_TAYLOR_TOL = 2.0 ** -53
#: Generators (one per theta and phase) a closed loop keeps for the exact propagation; the
#: cache starts afresh when full.
GENERATOR_CACHE_MAX = 1024
#: With numba (the extra lmi_ptc[fast]) the right-hand side of a linear loop of at most this many
#: states with a dense Laplacian is compiled (lmi_ptc.simulation.compiled).
COMPILED_RHS_MAX = 256
#: ``simulate(method="dopri")`` (lmi_ptc.simulation.dopri), the explicit Runge-Kutta pair compiled
#: by numba, controls its step as scipy's RK45/DOP853 do (Hairer): the next step is the optimal
#: one times this safety factor ...
DOPRI_SAFETY = 0.9
DOPRI_MIN_FACTOR = 0.2      #: ... cut by at most this factor after a rejected step ...
DOPRI_MAX_FACTOR = 10.0     #: ... and grown by at most this factor after an accepted one.
#: A step shorter than this many units in the last place of s fails the segment (scipy's
#: ``min_step``; the segment is then repeated step by step with scipy's LSODA).
DOPRI_MIN_STEP_ULPS = 10

# -- progress reports -------------------------------------------------------------------------

#: ``simulate(progress=...)`` reports the run in this many steps, equal shares of its output
#: samples (the initial layer's log-spaced ones resolve where the integrator works hardest): one
#: report a percent at most, so a callback costs nothing next to the right-hand sides.
SIMULATION_PROGRESS_STEPS = 100

#: ``lmi-ptc design|simulate --progress`` without tqdm writes one line per step on stderr, but at
#: most one every this many seconds (the first step and the end are always written): a search of
#: fast SDPs or a simulation's 100 steps would otherwise flood the terminal or a log.
PROGRESS_LINE_SECONDS = 1.0

# -- studies and reproduction -----------------------------------------------------------------

#: An empirical-limit run converges when its final tracking error is at most this times the
#: initial one.
EMPIRICAL_CONTRACTION = 1e-3

#: A published value counts as reproduced when the recomputed value rounds to
#: it: ``|recomputed - published| <= REPRODUCTION_HALF_UNITS`` units of the
#: published value's last digit (0.5 is exact rounding).
REPRODUCTION_HALF_UNITS = 0.5

#: Reports give relative errors below this as "below" it: their digits are rounding, and vary
#: with the BLAS threads' summation order.
REPORT_ROUNDING_FLOOR = 1e-9

#: Search budget of a sweep on the local process pool: a row that was running when a worker died
#: (the pool then stops every worker) is rerun on a rebuilt pool at most this many times before it
#: is recorded as failed; rows that had not started are rerun without counting. Rounds in which
#: the workers die before starting any row count against the same budget, then the sweep stops
#: with an ExecutorError (most often a script without the ``__main__`` guard).
SWEEP_WORKER_RETRIES = 2

#: Most configurations of one sweep (counted from the grid's axes before any is built): a million
#: rows hold about 0.3 GB of configurations and take days at the measures' seconds per row, and
#: a larger grid is refused before it fills the memory (split it, or sweep its parts).
SWEEP_MAX_ROWS = 1_000_000

#: A local-pool worker checks every this many seconds that the process that started it is alive,
#: and exits when it is gone (a parent killed by SIGKILL leaves no worker computing).
ORPHAN_POLL_SECONDS = 0.2

#: Budget of each ``git`` call that records a result's commit (lmi_ptc.provenance): a slow or
#: hung git (a network file system, a lock) gives ``git_commit = None``, never a delay.
GIT_TIMEOUT_SECONDS = 2.0

#: Budget of ``lmi-ptc sweep --executor dask://HOST:PORT`` to reach the Dask scheduler: beyond
#: it the command ends with one line (exit status 2) instead of Dask's 30 s default wait.
DASK_CONNECT_SECONDS = 10.0

# -- figures ----------------------------------------------------------------------------------

#: Sweep plots (lmi_ptc.studies.plots): ``logy=None`` (or ``logx=None``) picks a log axis when
#: the finite positive values span more than this ratio (two decades) and none is <= 0.
LOG_SPAN = 100.0
#: Two plotted measures whose values agree to this relative tolerance on every row where both
#: are finite are reported as coinciding (one hides the other).
COINCIDE_RTOL = 1e-9
#: Run figures (lmi_ptc.simulation.plot): the linear stretch of the log time axis, as a fraction
#: of the run's last time.
SYMLOG_LINEAR = 1e-3
