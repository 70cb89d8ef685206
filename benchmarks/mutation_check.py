"""Mutation check of the formulas, certificates and caches: does the test suite catch wrong math?

Each *mutant* is one plausible single-site change of one target function (the table
``TARGETS`` below): a comparison's boundary moved (``<`` <-> ``<=``, ``>`` <-> ``>=``,
``==`` <-> ``!=``), ``+`` <-> ``-``, ``*`` <-> ``/``, a factor or a divisor dropped, a sign
dropped, ``min`` <-> ``max`` (and numpy's ``maximum``/``minimum``, ``argmax``/``argmin``,
``any``/``all``), ``and`` <-> ``or``, ``not`` dropped, a numeric constant changed (``n -> n + 1``
for integers, ``0.0 -> 1.0`` and ``x -> 2 x`` for floats), ``True`` <-> ``False``, a tolerance of
:mod:`lmi_ptc.tolerances` loosened 1000-fold at its point of use, and an element dropped from a
tuple assigned to a name containing ``key`` (a cache key without the problem). A target may
also name a module-level tuple of the fields a cache key is built from (``_ROBUST_FIELDS``):
its mutants drop one element each, rebinding the module's name (the functions read it when
called).

The mutants are applied to the function's code object in place (``func.__code__``), in a
process forked from one that has imported the package and the test dependencies once, so
every reference to the function (``from .eigen import ...`` included) runs the mutant, no
file is touched, and each mutant starts from freshly imported modules (nothing computed by
another mutant's tests is cached). Each runs the target's test files with ``pytest -x -q``
under a timeout: a failing test *kills* it, a timeout counts as killed (reported apart), a
green run means it *survived*. The unmutated code is run first on every test selection (a
selection that fails unmutated would kill everything).

Run from the repository root (a dev tool, not part of CI)::

    PYTHONPATH=$PWD MPLBACKEND=Agg python benchmarks/mutation_check.py            # all
    python benchmarks/mutation_check.py --list                                   # count only
    python benchmarks/mutation_check.py --target certificates --only 3,17        # a subset
    python benchmarks/mutation_check.py --survivors benchmarks/results/mutation.json

Results go to ``benchmarks/results/mutation.json`` and ``mutation.md`` (``--out`` to change);
``--survivors FILE`` reruns only the mutants that survived in an earlier results file.
The mutant ids are stable while the target functions' code does not change.
"""

import argparse
import ast
import copy
import importlib
import inspect
import json
import os
import signal
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# test files per area; -x stops at the first failure, so the fastest, most pointed come first
_FIRST = ["tests/test_boundaries.py", "tests/test_bad_inputs.py"]
_T_CERT = _FIRST + ["tests/test_pencil.py", "tests/test_design.py", "tests/test_properties.py",
                    "tests/test_lmi.py"]
_T_SYNTH = _FIRST + ["tests/test_synthesis.py", "tests/test_design.py"]
_T_ROBUST = _FIRST + ["tests/test_model.py", "tests/test_lmi.py"]
_T_STUDIES = _FIRST + ["tests/test_studies.py"]
_T_SIM = _FIRST + ["tests/test_simulate.py", "tests/test_real_loop.py"]
# the journal's tests (the sweep reliability tests that start no process pool come first)
_T_JOURNAL = _FIRST + [f"tests/test_sweep_reliability.py::{name}" for name in (
    "test_journal_that_is_not_one_is_refused", "test_a_journal_line_of_the_wrong_shape_is_a_"
    "journal_error", "test_a_journal_error_names_the_line_it_is_on",
    "test_a_row_line_without_lost_counts_as_done",
    "test_a_journal_in_folders_that_do_not_exist_yet_creates_them",
    "test_the_fingerprint_does_not_depend_on_the_order_of_a_configuration_s_keys",
    "test_a_journal_edited_against_its_grid_is_refused",
    "test_a_lost_row_is_rerun_on_resume_and_its_later_line_clears_it",
    "test_a_resumed_journal_is_appended_to", "test_resume_of_a_journal_that_does_not_exist_is_"
    "refused", "test_a_journal_that_is_no_regular_file_is_refused_at_once",
    "test_a_second_writer_of_a_journal_is_refused_until_the_first_closes",
    "test_journal_is_strict_json_and_keeps_non_finite_values",
    "test_interrupt_keeps_the_journal_and_resume_finishes_it",
    "test_a_full_disk_names_the_journal_and_the_study_resumes")] + [
    "tests/test_network_axis.py::test_the_journal_holds_the_graph_and_resumes"]
# the rechecks (issue #26): the pointed tests first, then the designs that run through them
_T_RECHECK = _FIRST + ["tests/test_rechecks.py", "tests/test_real_loop.py", "tests/test_lmi.py"]

#: (label, module, function qualnames, test files)
TARGETS = [
    ("certificates", "lmi_ptc.design.certificates",
     ["holds", "Ledger.__init__", "Ledger.record", "Ledger.recheck", "Ledger.fail",
      "Ledger.fields", "finish", "solve_threshold", "certify_on_returned"], _T_CERT),
    ("eigen", "lmi_ptc.eigen",
     ["lambda_max", "_equilibrate", "_equilibrated", "inequality_residual", "threshold_residual",
      "cholesky_upper_bound", "block_inequality_residual"], _T_CERT),
    ("pencil", "lmi_ptc.pencil", ["_q2_sign", "_certify", "threshold", "block_threshold"],
     _T_CERT),
    ("synthesis", "lmi_ptc.synthesis", ["_roundoff", "_recheck"], _T_SYNTH),
    ("constants", "lmi_ptc.design.constants",
     ["c_constant", "sensitivity_bounds", "_kappa_constants", "_kappa_b_eta",
      "_lyapunov_and_delta_A0"], _T_CERT),
    ("inequalities", "lmi_ptc.inequalities",
     ["lyapunov_58", "delta_59A", "matrix_c_parts", "matrix_c", "_matrix_b_blocks", "matrix_b",
      "kappa_tilde", "matrix_k", "sensitivity_norms", "kp_residual", "omega_radius",
      "PencilBlock.residual", "PencilBlock.threshold_residual", "ThresholdInequality.combine",
      "ThresholdInequality.residual", "ThresholdInequality.threshold_residual"], _T_CERT),
    ("hurwitz", "lmi_ptc.robust.hurwitz", ["_worst_abscissa", "hurwitz_limit", "_vertex_signs"],
     _T_ROBUST),
    ("model", "lmi_ptc.model", ["ConsensusProblem._check_hurwitz"], _T_ROBUST),
    ("measures", "lmi_ptc.studies.measures", ["_robust_key", "_cached", "_direct_lmi",
                                              "_constant_theta", "_real_b_search", "_m_b_real",
                                              "_m_empirical_real"],
     _FIRST + ["tests/test_study_measures.py", "tests/test_studies.py"]),
    ("sweep", "lmi_ptc.studies.rows", ["_random_connected"], _T_STUDIES),
    ("empirical", "lmi_ptc.studies.empirical", ["empirical_delta_theta_limit"], _T_STUDIES),
    ("lyapunov_check", "lmi_ptc.simulation.result",
     ["SimulationResult.check_lyapunov_decrease"], _T_SIM),
    ("gain", "lmi_ptc.simulation.closed_loop", ["GainSchedule.at", "GainSchedule.tau_of"],
     _T_SIM),
    ("run", "lmi_ptc.simulation.run", ["_result"], _T_SIM),
    ("metrics", "lmi_ptc.simulation.metrics", ["consensus", "decay_bound"], _T_SIM),
    ("exact", "lmi_ptc.simulation.exact",
     ["check_exact", "exact_segment", "_dense", "_runs", "_Eigenbasis._coupling",
      "_Eigenbasis.blocks", "_Eigenbasis.run", "_BlockPropagator.__init__",
      "_BlockPropagator.modes"], _FIRST + ["tests/test_simulate_exact.py"]),
    ("real_loop_practical", "lmi_ptc.robust.real_loop", ["_after_tf", "_practical"],
     _FIRST + ["tests/test_real_loop.py"]),
    # issue #26: the rechecks that matter only when a solver's answer is bad, the real-loop
    # check's outputs and the fields of the measures' cache key
    ("recheck_real_loop", "lmi_ptc.design.real_loop", ["real_loop_check"], _T_RECHECK),
    ("recheck_common", "lmi_ptc.robust.common",
     ["is_strict", "positive_definite", "symmetric_value", "largest_eigenvalue_or_nan"],
     _T_RECHECK),
    ("recheck_forms", "lmi_ptc.robust.forms",
     ["RobustDecayForm.recheck", "RobustDecayForm.residual", "RobustDecayForm.threshold_b",
      "GevpLmi.__init__", "GevpLmi.step", "QuadraticStabilityLmi.residual",
      "QuadraticStabilityLmi.step"],
     _T_RECHECK),
    ("recheck_design", "lmi_ptc.robust.sensitivity", ["_design_near_limit"], _T_RECHECK),
    ("recheck_key", "lmi_ptc.studies.measures", ["_ROBUST_FIELDS", "_empirical_real"],
     _FIRST + ["tests/test_rechecks.py", "tests/test_study_measures.py"]),
    # issue #26: the journal's lost-row path and resume checks, and the post-run metrics
    ("journal", "lmi_ptc.studies.journal",
     ["fingerprint", "read_journal", "_row_entry", "Journal.keep", "Journal.append",
      "open_journal", "_check_resumed", "finished_rows"], _T_JOURNAL),
    ("post_run_metrics", "lmi_ptc.simulation.metrics",
     ["check_leader", "omega_radius_of_run", "_optional", "run_metrics"],
     _FIRST + ["tests/test_post_run_metrics.py"] + _T_SIM[len(_FIRST):]),
]

#: the slow tests that check nothing the mutated formulas reach beyond what others check
DESELECT = ["tests/test_studies.py::test_dask_local_cluster_gives_identical_rows",
            "tests/test_studies.py::test_process_pool_gives_the_same_rows"]

TIMEOUT = 120.0   # seconds per mutant (the slowest selection runs about 40 s unmutated)

#: why a surviving mutant is harmless: (module, function, site) -> reason (the sites are those of
#: the code when it was last run; a survivor without a reason is listed as unexplained)
HARMLESS = {
    ("lmi_ptc.simulation.metrics", "check_leader", 8):
        "equivalent: the largest deviation per time instead of per follower; the bound and the "
        "message use only the largest deviation overall, the same either way",
    ("lmi_ptc.simulation.metrics", "check_leader", 17):
        "equivalent: a deviation exactly at SENSITIVITY_ATOL has measure zero",
    ("lmi_ptc.simulation.metrics", "run_metrics", 7):
        "unreachable: a run has at least its first sample, so its inputs u are never empty",
    ("lmi_ptc.simulation.metrics", "run_metrics", 22):
        "equivalent: gamma exactly 0 has measure zero",
    ("lmi_ptc.simulation.metrics", "run_metrics", 25):
        "equivalent: an (omega) radius exactly at the run's largest atol has measure zero",
    ("lmi_ptc.simulation.metrics", "run_metrics", 29):
        "equivalent: an error at t_f exactly on the (omega) radius has measure zero",
    ("lmi_ptc.simulation.exact", "check_exact", 2):
        "equivalent: SensitivityModel defines state_dependent, so getattr's default is unused",
    ("lmi_ptc.simulation.exact", "check_exact", 5):
        "equivalent: SensitivityModel defines piecewise_constant, so getattr's default is unused",
    ("lmi_ptc.simulation.exact", "_Eigenbasis._coupling", 2):
        "equivalent: Lbar is square, shape[1] == shape[0]",
    ("lmi_ptc.simulation.exact", "_Eigenbasis._coupling", 4):
        "equivalent: every edge gives the same C (block / Lbar entry), up to rounding",
    ("lmi_ptc.simulation.exact", "_Eigenbasis.blocks", 14):
        "equivalent: max |Z| >= b |K| is far above 1000 TINY",
    ("lmi_ptc.simulation.exact", "_Eigenbasis.run", 20):
        "equivalent: numpy's reshape takes any negative size (-2 as -1) as the unknown one",
    ("lmi_ptc.simulation.exact", "_Eigenbasis.run", 26):
        "equivalent: numpy's reshape takes any negative size (-2 as -1) as the unknown one",
    ("lmi_ptc.simulation.exact", "_BlockPropagator.__init__", 0):
        "equivalent: a condition number exactly at EXACT_EIGVEC_COND_MAX has measure zero, and "
        "both paths are exact",
    ("lmi_ptc.robust.real_loop", "_practical", 3):
        "equivalent: gamma exactly 0 has measure zero",
    ("lmi_ptc.eigen", "lambda_max", 1):
        "equivalent: the matrix is square, shape[1] == shape[0]",
    ("lmi_ptc.eigen", "_equilibrate", 6):
        "equivalent: at d = 0 both branches of the outer where give 1",
    ("lmi_ptc.eigen", "_equilibrate", 11):
        "equivalent: the inner where's value at d = 0 is discarded by the outer where",
    ("lmi_ptc.eigen", "_equilibrate", 13):
        "equivalent: the inner where's value at d = 0 is discarded by the outer where",
    ("lmi_ptc.eigen", "_equilibrated", 1):
        "unreachable: every residual has at least one term",
    ("lmi_ptc.eigen", "_equilibrated", 4):
        "equivalent: the scale is replaced only when every term is zero, and then lambda_max "
        "is 0",
    ("lmi_ptc.eigen", "threshold_residual", 0):
        "equivalent: the matrix is square, shape[1] == shape[0]",
    ("lmi_ptc.eigen", "threshold_residual", 7):
        "route at exactly m = 600: Lanczos's value instead of the Cholesky bound; both "
        "certify",
    ("lmi_ptc.eigen", "threshold_residual", 9):
        "equivalent: max(1, budget // ncv) is the same integer",
    ("lmi_ptc.eigen", "threshold_residual", 10):
        "budget: m/17 instead of m/16 Lanczos products; without convergence the Cholesky "
        "bound follows",
    ("lmi_ptc.eigen", "threshold_residual", 19):
        "route: the fallback for a violated inequality takes Lanczos (itself falling back to "
        "LAPACK) instead of LAPACK above 600; same value to LANCZOS_RTOL",
    ("lmi_ptc.eigen", "cholesky_upper_bound", 0):
        "equivalent: the matrix is square, shape[1] == shape[0]",
    ("lmi_ptc.eigen", "cholesky_upper_bound", 20):
        "rounding: 1 - 2(m-1)u instead of 1 - 2(m+1)u changes the bound by 4u relative",
    ("lmi_ptc.eigen", "cholesky_upper_bound", 21):
        "rounding: 1 - 2(m+2)u instead of 1 - 2(m+1)u changes the bound by 2u relative",
    ("lmi_ptc.eigen", "block_inequality_residual", 22):
        "equivalent: the scale is replaced only when every block is zero, and then lambda_max "
        "is 0",
    ("lmi_ptc.pencil", "_q2_sign", 5):
        "equivalent for every scale above 1e-297: TINY only floors a zero scale",
    ("lmi_ptc.pencil", "_q2_sign", 6):
        "equivalent: a zero scale means every d is 0, which |d| <= RANK_RTOL TINY already "
        "makes a zero",
    ("lmi_ptc.pencil", "_q2_sign", 8):
        "equivalent: the zeros are removed by & ~zero",
    ("lmi_ptc.pencil", "_q2_sign", 10):
        "equivalent: the zeros are removed by & ~zero",
    ("lmi_ptc.pencil", "threshold", 3):
        "equivalent: sign is +1 or -1",
    ("lmi_ptc.pencil", "threshold", 4):
        "equivalent: the 'threshold' spectrum holds one value, so w[0] is w[-1]",
    ("lmi_ptc.pencil", "block_threshold", 4):
        "route at the exact boundary: the batched Cholesky path or the exact deflation, same "
        "threshold",
    ("lmi_ptc.pencil", "block_threshold", 7):
        "route: which blocks count as clearly definite (batched Cholesky or exact deflation), "
        "same threshold",
    ("lmi_ptc.pencil", "block_threshold", 8):
        "route: which blocks count as clearly definite (batched Cholesky or exact deflation), "
        "same threshold",
    ("lmi_ptc.pencil", "block_threshold", 9):
        "route: which blocks count as clearly definite (batched Cholesky or exact deflation), "
        "same threshold",
    ("lmi_ptc.pencil", "block_threshold", 10):
        "route: which blocks count as clearly definite (batched Cholesky or exact deflation), "
        "same threshold",
    ("lmi_ptc.pencil", "block_threshold", 11):
        "route: which blocks count as clearly definite (batched Cholesky or exact deflation), "
        "same threshold",
    ("lmi_ptc.pencil", "block_threshold", 12):
        "route: which blocks count as clearly definite (batched Cholesky or exact deflation), "
        "same threshold",
    ("lmi_ptc.pencil", "block_threshold", 30):
        "equivalent: sign is +1 or -1",
    ("lmi_ptc.pencil", "block_threshold", 37):
        "equivalent: sign is +1 or -1",
    ("lmi_ptc.pencil", "block_threshold", 42):
        "equivalent: sign is +1 or -1",
    ("lmi_ptc.pencil", "block_threshold", 43):
        "equivalent: a spectrum computed with which= holds one value, so finite[0] is "
        "finite[-1]",
    ("lmi_ptc.pencil", "block_threshold", 49):
        "equivalent: sign is +1 or -1",
    ("lmi_ptc.synthesis", "_roundoff", 0):
        "equivalent: the matrix is square, shape[1] == shape[0]",
    ("lmi_ptc.design.constants", "c_constant", 16):
        "route: c <= 1 goes to the general pencil, which gives the same least c",
    ("lmi_ptc.design.constants", "c_constant", 29):
        "equivalent: without a lower bound the constant is the pencil's value",
    ("lmi_ptc.design.constants", "_kappa_constants", 7):
        "route: Lanczos for the recheck of kappa_b's eta block (only above nN = 600; it "
        "stalls there and falls back to the bound)",
    ("lmi_ptc.design.constants", "_kappa_b_eta", 12):
        "NOT TESTED: the shift-invert Lanczos route above nN = 600 (no design that large in "
        "the suite; benchmarks/bench_scale.py runs them); a failure there would raise",
    ("lmi_ptc.design.constants", "_kappa_b_eta", 3):
        "route: a diagonal in (0, 1] goes to the general pencil, which gives the same least "
        "kappa_b",
    ("lmi_ptc.design.constants", "_kappa_b_eta", 9):
        "route at exactly nN = 600: shift-invert Lanczos instead of LAPACK, same value "
        "(rechecked)",
    ("lmi_ptc.design.constants", "_kappa_b_eta", 10):
        "equivalent: the matrix is square, shape[1] == shape[0]",
    ("lmi_ptc.design.constants", "_kappa_b_eta", 11):
        "route: LAPACK instead of shift-invert Lanczos above 600, same value (rechecked)",
    ("lmi_ptc.inequalities", "_matrix_b_blocks", 10):
        "null-space scale of the etahat block's side, which is clearly definite in every "
        "design (its eigenvalues are those of -(c1 He(Pc Ac) + 2 I))",
    ("lmi_ptc.robust.hurwitz", "hurwitz_limit", 9):
        "grid: the scan starts at 2/64 instead of 1/64 of 1/max d; the bisection from 0 still "
        "brackets a loss before it (only a loss narrower than a grid step, regained before "
        "the next point, is missed, as at every grid step)",
    ("lmi_ptc.robust.hurwitz", "hurwitz_limit", 18):
        "stop rule at the exact width: one bisection step more",
    ("lmi_ptc.studies.measures", "_robust_key", 0):
        "equivalent: the key is used within one process, where to_dict's order is fixed",
    ("lmi_ptc.studies.measures", "_m_b_real", 2):
        "equivalent: at search.b == T both branches give T (the recheck at b = T on the "
        "search's P holds, its b being certified)",
    ("lmi_ptc.studies.measures", "_m_empirical_real", 0):
        "equivalent: without its tag the key (T, kappa_a, network key) equals no other "
        "measure's key (each other starts with its measure's name)",
    ("lmi_ptc.studies.measures", "_direct_lmi", 0):
        "equivalent in value: design=True also builds the design at the certified scale "
        "(slower); max_delta_theta is the same",
    ("lmi_ptc.studies.rows", "_random_connected", 3):
        "equivalent but for random() returning exactly p (probability 2^-53 per pair)",
    ("lmi_ptc.studies.empirical", "empirical_delta_theta_limit", 20):
        "lyapunov=True computes V along the trial runs, which the verdict does not use",
    ("lmi_ptc.studies.empirical", "empirical_delta_theta_limit", 21):
        "sampling: 202 instead of 201 output points; the verdict reads the final error",
    ("lmi_ptc.studies.empirical", "empirical_delta_theta_limit", 33):
        "stop rule at the exact width: one bisection run more",
    ("lmi_ptc.simulation.result", "SimulationResult.check_lyapunov_decrease", 14):
        "equivalent: the samples with scale 0 are not selected, so their quotient is never "
        "read",
    ("lmi_ptc.simulation.result", "SimulationResult.check_lyapunov_decrease", 16):
        "equivalent: the samples with scale 0 are not selected, so their quotient is never "
        "read",
    ("lmi_ptc.simulation.result", "SimulationResult.check_lyapunov_decrease", 23):
        "unreachable: every run's info records design_certified",
    ("lmi_ptc.robust.common", "positive_definite", 7):
        "equivalent: M + M' instead of its half doubles both sides of the comparison (exact in "
        "binary), but for a matrix below the TINY floor",
    ("lmi_ptc.robust.common", "positive_definite", 17):
        "equivalent for every matrix above 1e-297 in norm: TINY only floors a zero matrix's "
        "scale",
    ("lmi_ptc.studies.measures", "_ROBUST_FIELDS", 0):
        "equivalent: n is the length of K and G, which stay in the key",
    ("lmi_ptc.studies.measures", "_empirical_real", 0):
        "equivalent: without its tag the key (T, kappa_a, problem key) equals no other "
        "measure's key (each other starts with its measure's name)",
    ("lmi_ptc.robust.forms", "GevpLmi.__init__", 0):
        "equivalent: CVXPY's PSD constraint Pc >> I holds for a symmetric Pc only (the "
        "solution's Pc is symmetric to the last bit without symmetric=True)",
    ("lmi_ptc.robust.forms", "GevpLmi.__init__", 22):
        "not binding: the vertex form's positivity He(P M_v) <= 0 loosened to <= I; Clarabel's "
        "P has He(P M_v) <= -20 I at every vertex of the example (the first LMI, <= -I with "
        "P >= I, keeps it inactive), and the recheck at b does not read it",
    ("lmi_ptc.robust.forms", "GevpLmi.__init__", 50):
        "equivalent: Minimize(1) instead of Minimize(0), a constant objective: the same "
        "feasibility problem",
}

# -- the mutation operators ----------------------------------------------------------------

_CMP_BOUNDARY = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt,
                 ast.Eq: ast.NotEq, ast.NotEq: ast.Eq, ast.In: ast.NotIn, ast.NotIn: ast.In,
                 ast.Is: ast.IsNot, ast.IsNot: ast.Is}
_BINOP_SWAP = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult,
               ast.Pow: ast.Mult, ast.FloorDiv: ast.Div}
_CALL_SWAP = {"min": "max", "max": "min", "maximum": "minimum", "minimum": "maximum",
              "argmax": "argmin", "argmin": "argmax", "any": "all", "all": "any",
              "amax": "amin", "amin": "amax", "nanmax": "nanmin", "nanmin": "nanmax"}


def _tolerance_names():
    from lmi_ptc import tolerances
    return set(tolerances.__all__)


def _mutations(node, parent_field, tolerances):
    """The mutations of one node: ``(description, replacement node)`` pairs."""
    out = []
    if isinstance(node, ast.Compare) and len(node.ops) == 1:
        new = _CMP_BOUNDARY.get(type(node.ops[0]))
        if new is not None:
            m = copy.deepcopy(node)
            m.ops = [new()]
            out.append(m)
    elif isinstance(node, ast.BinOp):
        new = _BINOP_SWAP.get(type(node.op))
        if new is not None:
            m = copy.deepcopy(node)
            m.op = new()
            out.append(m)
        if isinstance(node.op, (ast.Mult, ast.Div)):   # drop a factor or a divisor (the right
            out.append(copy.deepcopy(node.left))       # one: a chain a * b * c drops each once)
    elif isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.Not)):
        out.append(copy.deepcopy(node.operand))
    elif isinstance(node, ast.BoolOp):
        m = copy.deepcopy(node)
        m.op = ast.Or() if isinstance(node.op, ast.And) else ast.And()
        out.append(m)
    elif isinstance(node, ast.Call):
        f = node.func
        name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else None
        if name in _CALL_SWAP and not (isinstance(f, ast.Attribute) and name in ("any", "all")
                                       and isinstance(f.value, ast.Name) and f.value.id == "re"):
            m = copy.deepcopy(node)
            if isinstance(m.func, ast.Name):
                m.func.id = _CALL_SWAP[name]
            else:
                m.func.attr = _CALL_SWAP[name]
            out.append(m)
    elif isinstance(node, ast.Constant):
        v = node.value
        if isinstance(v, bool):
            out.append(ast.Constant(not v))
        elif isinstance(v, int):
            out.append(ast.Constant(v + 1))
        elif isinstance(v, float):
            out.append(ast.Constant(1.0 if v == 0 else 2.0 * v))
    elif (isinstance(node, ast.Name) and isinstance(node.ctx, ast.Load)
          and node.id in tolerances):
        out.append(ast.BinOp(ast.Name(node.id, ast.Load()), ast.Mult(), ast.Constant(1e3)))
    elif (isinstance(node, ast.Assign) and isinstance(node.value, ast.Tuple)
          and len(node.value.elts) >= 2
          and any(isinstance(t, ast.Name) and "key" in t.id for t in node.targets)):
        for i in range(len(node.value.elts)):
            m = copy.deepcopy(node)
            del m.value.elts[i]
            out.append(m)
    return out


def _skip(node):
    """Subtrees not mutated: messages (f-strings, docstrings)."""
    return isinstance(node, ast.JoinedStr)


def _constant_node(tree, name):
    """The module-level ``name = (...)`` tuple assignment, or None."""
    for n in tree.body:
        if (isinstance(n, ast.Assign) and isinstance(n.value, ast.Tuple)
                and any(isinstance(t, ast.Name) and t.id == name for t in n.targets)):
            return n
    return None


def _constant_sites(node):
    """The mutants of a module-level tuple: each element dropped."""
    sites = []
    for i in range(len(node.value.elts)):
        rep = copy.deepcopy(node.value)
        del rep.elts[i]
        sites.append((node, "value", None, node.value, rep))
    return sites


def _function_node(tree, qualname):
    parts = qualname.split(".")
    body = tree.body
    node = None
    for p in parts:
        node = next(n for n in body if isinstance(n, (ast.FunctionDef, ast.ClassDef))
                    and n.name == p)
        body = node.body
    return node


def _sites(func_node, tolerances):
    """Every (node, field, index, replacement) mutation site in the function's body, in a
    deterministic order."""
    sites = []

    def visit(parent):
        for fieldname, value in ast.iter_fields(parent):
            items = value if isinstance(value, list) else [value]
            for i, child in enumerate(items):
                if not isinstance(child, ast.AST) or _skip(child):
                    continue
                if isinstance(child, ast.Expr) and isinstance(child.value, ast.Constant):
                    continue                           # docstring
                for rep in _mutations(child, fieldname, tolerances):
                    sites.append((parent, fieldname, i if isinstance(value, list) else None,
                                  child, rep))
                visit(child)

    body_only = ast.Module(body=func_node.body, type_ignores=[])   # not the defaults
    visit(body_only)
    return sites


def _resolve(module, qualname):
    obj = module
    for p in qualname.split("."):
        obj = inspect.getattr_static(obj, p)
        if isinstance(obj, (staticmethod, classmethod)):
            obj = obj.__func__
        elif isinstance(obj, property):
            obj = obj.fget
    return obj


def _code_of(code, qualname):
    for const in code.co_consts:
        if isinstance(const, type(code)):
            if const.co_qualname == qualname:
                return const
            found = _code_of(const, qualname)
            if found is not None:
                return found
    return None


def enumerate_mutants():
    """Every mutant: dicts with id, target, function, line, original and mutated source."""
    tolerances = _tolerance_names()
    mutants = []
    for label, modname, qualnames, tests in TARGETS:
        path = ROOT / (modname.replace(".", "/") + ".py")
        tree = ast.parse(path.read_text(), str(path))
        for qn in qualnames:
            const = _constant_node(tree, qn)
            sites = (_constant_sites(const) if const is not None
                     else _sites(_function_node(tree, qn), tolerances))
            for k, (parent, fieldname, i, child, rep) in enumerate(sites):
                mutants.append({"target": label, "module": modname, "function": qn,
                                "site": k, "line": child.lineno,
                                "original": ast.unparse(child).split("\n")[0][:90],
                                "mutated": ast.unparse(rep).split("\n")[0][:90],
                                "tests": tests})
    for i, m in enumerate(mutants):
        m["id"] = i
    return mutants


def _mutated_code(mutant):
    """The code object of the mutated function."""
    path = ROOT / (mutant["module"].replace(".", "/") + ".py")
    tree = ast.parse(path.read_text(), str(path))
    fn = _function_node(tree, mutant["function"])
    parent, fieldname, i, child, rep = _sites(fn, _tolerance_names())[mutant["site"]]
    ast.copy_location(rep, child)
    if i is None:
        setattr(parent, fieldname, rep)
    else:
        getattr(parent, fieldname)[i] = rep
    ast.fix_missing_locations(tree)
    code = compile(tree, str(path), "exec")
    return _code_of(code, mutant["function"])


def _apply(mutant):
    module = importlib.import_module(mutant["module"])
    path = ROOT / (mutant["module"].replace(".", "/") + ".py")
    const = _constant_node(ast.parse(path.read_text(), str(path)), mutant["function"])
    if const is not None:                 # a module-level tuple: rebind the name
        rep = _constant_sites(const)[mutant["site"]][4]
        setattr(module, mutant["function"], ast.literal_eval(rep))
        return
    func = _resolve(module, mutant["function"])
    new = _mutated_code(mutant)
    if new.co_freevars != func.__code__.co_freevars:
        raise RuntimeError(f"{mutant['function']}: closure variables differ")
    func.__code__ = new


def _run_tests(tests, timeout, mutant=None):
    """Fork, (apply the mutant,) run pytest; returns (status, seconds, pytest exit code)."""
    t0 = time.perf_counter()
    pid = os.fork()
    if pid == 0:                                    # child
        os.setpgid(0, 0)
        code = 3
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)
            os.dup2(devnull, 2)
            if mutant is not None:
                _apply(mutant)
            import pytest
            args = ["-x", "-q", "-p", "no:cacheprovider", "--no-header", "-W", "ignore"]
            args += [a for d in DESELECT for a in ("--deselect", d)]
            code = int(pytest.main(args + list(tests)))
        except BaseException:
            code = 4
        finally:
            os._exit(code)
    deadline = t0 + timeout

    def stop(signum, frame):            # take the running mutant's tests down with this run
        os.killpg(pid, signal.SIGKILL)
        sys.exit(1)
    signal.signal(signal.SIGTERM, stop)
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        if time.perf_counter() > deadline:
            os.killpg(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            return "timeout", time.perf_counter() - t0, None
        time.sleep(0.05)
    code = os.waitstatus_to_exitcode(status)
    seconds = time.perf_counter() - t0
    if code == 0:
        return "survived", seconds, code
    if code == 1:
        return "killed", seconds, code
    return "error", seconds, code


def _preimport():
    """Import once, before forking, what every run needs (the fork inherits it)."""
    os.environ.setdefault("MPLBACKEND", "Agg")
    for name in ("numpy", "scipy.linalg", "scipy.sparse.linalg", "scipy.integrate", "cvxpy",
                 "clarabel", "matplotlib", "matplotlib.pyplot", "pytest", "hypothesis",
                 "lmi_ptc", "lmi_ptc.cli", "lmi_ptc.robust", "lmi_ptc.simulation",
                 "lmi_ptc.studies", "lmi_ptc.design"):
        try:
            importlib.import_module(name)
        except ImportError:
            pass


def _write(results, out, total_seconds, baseline):
    killed = [r for r in results if r["status"] in ("killed", "timeout")]
    survived = [r for r in results if r["status"] == "survived"]
    errors = [r for r in results if r["status"] == "error"]
    judged = len(killed) + len(survived)
    rate = 100.0 * len(killed) / judged if judged else float("nan")
    equivalent = [r for r in survived if HARMLESS.get((r["module"], r["function"], r["site"]),
                                                      "").startswith(("equivalent", "unreachable"))]
    rate_eq = (100.0 * len(killed) / (judged - len(equivalent))
               if judged > len(equivalent) else float("nan"))
    summary = {"mutants": len(results), "killed": len(killed),
               "timeout": sum(r["status"] == "timeout" for r in results),
               "survived": len(survived), "errors": len(errors), "kill_rate_percent": rate,
               "equivalent": len(equivalent), "kill_rate_non_equivalent_percent": rate_eq,
               "wall_seconds": total_seconds, "baseline": baseline}
    out.with_suffix(".json").write_text(json.dumps({"summary": summary, "mutants": results},
                                                   indent=1))
    lines = ["# Mutation check", "",
             "Generated by `benchmarks/mutation_check.py` (see its docstring).", "",
             f"{len(results)} mutants, {len(killed)} killed ({summary['timeout']} by timeout), "
             f"{len(survived)} survived, {len(errors)} errors: kill rate {rate:.1f} %; "
             f"{len(equivalent)} survivors are equivalent or unreachable, so "
             f"{rate_eq:.1f} % of the other mutants are killed; "
             f"run time {total_seconds / 60:.1f} min (the first pass and the reruns of its "
             "survivors after tests were added; 2 cores shared).", "",
             "| target | mutants | killed | survived |", "| --- | --- | --- | --- |"]
    for label, *_ in TARGETS:
        rs = [r for r in results if r["target"] == label]
        if rs:
            lines.append(f"| {label} | {len(rs)} | "
                         f"{sum(r['status'] in ('killed', 'timeout') for r in rs)} | "
                         f"{sum(r['status'] == 'survived' for r in rs)} |")
    lines += ["", "## Survivors", "", "| id | where | original | mutated | why harmless |",
              "| --- | --- | --- | --- | --- |"]
    for r in survived + errors:
        why = HARMLESS.get((r["module"], r["function"], r["site"]), "**unexplained**")
        why = why.replace("|", "\\|")
        code = [c.replace("|", "\\|") for c in (r["original"], r["mutated"])]
        lines.append(f"| {r['id']} | {r['module']}.{r['function']}:{r['line']} | "
                     f"`{code[0]}` | `{code[1]}`" + (" (error)" if r["status"] == "error" else "")
                     + f" | {why} |")
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    return summary


def _load(path):
    """A results file, or a journal (``.jsonl``) of an interrupted run."""
    if not path.endswith(".jsonl"):
        return json.loads(Path(path).read_text())
    rows = [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
    return {"mutants": rows, "summary": {"baseline": {},
                                         "wall_seconds": sum(r["seconds"] for r in rows)}}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--target", action="append", help="only these targets (labels)")
    ap.add_argument("--only", help="comma-separated mutant ids")
    ap.add_argument("--survivors", help="rerun the survivors of this results file")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    ap.add_argument("--merge", nargs="+", help="write the results of these files as one")
    ap.add_argument("--timeout", type=float, default=TIMEOUT)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "mutation"))
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    os.chdir(ROOT)
    mutants = enumerate_mutants()
    if args.target:
        mutants = [m for m in mutants if m["target"] in args.target]
    if args.only:
        ids = {int(x) for x in args.only.split(",")}
        mutants = [m for m in mutants if m["id"] in ids]
    if args.survivors:
        old = json.loads(Path(args.survivors).read_text())["mutants"]
        keep = {(r["module"], r["function"], r["site"]) for r in old if r["status"] == "survived"}
        mutants = [m for m in mutants if (m["module"], m["function"], m["site"]) in keep]
    if args.merge:
        parts = [_load(f) for f in args.merge]
        results = sorted((r for p in parts for r in p["mutants"]), key=lambda r: r["id"])
        baseline = {k: v for p in parts for k, v in p["summary"]["baseline"].items()}
        seconds = max(p["summary"]["wall_seconds"] for p in parts)   # the runs were parallel
        print(json.dumps(_write(results, Path(args.out), seconds, baseline)))
        return 0
    if args.list:
        for m in mutants:
            print(f"{m['id']:4d} {m['target']:14s} {m['function']}:{m['line']}  "
                  f"{m['original']}  ->  {m['mutated']}")
        print(f"{len(mutants)} mutants")
        return 0
    _preimport()
    t0 = time.perf_counter()
    baseline = {}
    for tests in {tuple(m["tests"]) for m in mutants}:
        status, seconds, code = _run_tests(tests, args.timeout * 2)
        baseline[" ".join(tests)] = {"exit_code": code, "seconds": round(seconds, 1)}
        if code != 0:
            print(f"the unmutated tests fail ({status}, exit {code}): {' '.join(tests)}",
                  file=sys.stderr)
            return 2
    results = []
    journal = Path(args.out).with_suffix(".jsonl").open("a")   # one line per mutant, as it ends
    for m in mutants:
        status, seconds, code = _run_tests(m["tests"], args.timeout, m)
        r = {k: v for k, v in m.items() if k != "tests"}
        r.update(status=status, seconds=round(seconds, 2), exit_code=code)
        results.append(r)
        journal.write(json.dumps(r) + "\n")
        journal.flush()
        print(f"{m['id']:4d} {status:8s} {seconds:6.1f}s {m['function']}:{m['line']} "
              f"{m['original']} -> {m['mutated']}", flush=True)
    seconds = time.perf_counter() - t0
    if args.survivors:                      # the earlier results, with these mutants rerun
        earlier = json.loads(Path(args.survivors).read_text())
        rerun = {(r["module"], r["function"], r["site"]): r for r in results}
        results = [rerun.get((r["module"], r["function"], r["site"]), r)
                   for r in earlier["mutants"]]
        seconds += earlier["summary"]["wall_seconds"]
    summary = _write(results, Path(args.out), seconds, baseline)
    print(json.dumps({k: v for k, v in summary.items() if k != "baseline"}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
