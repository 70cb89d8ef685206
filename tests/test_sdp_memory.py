"""The memory guard of the SDPs: every SDP the toolbox builds is estimated from its sizes and
refused, before anything is built, when the estimate exceeds the budget
(lmi_ptc.solver.sdp_memory, check_sdp_memory; docs/conventions.md §6)."""

import json
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import lmi_ptc
from lmi_ptc import ConsensusProblem, MemoryBudgetError, ModelError, Network
from lmi_ptc._validation import _bytes, memory_limit
from lmi_ptc.robust import certified_delta_theta, compare_pencil_lmi, design_real_loop, min_b_gevp
from lmi_ptc.robust import compare, forms, memory
from lmi_ptc.robust.compare import scalar_lmi
from lmi_ptc.solver import _recording_clarabel, sdp_memory, svec_size
from lmi_ptc import synthesis
from lmi_ptc.tolerances import DENSE_MEMORY_MAX_BYTES

RESULTS = Path(__file__).resolve().parents[1] / "benchmarks" / "results" / "sdp_memory.json"
#: A refusal comes before anything large is built: seconds and megabytes at most.
REFUSAL_SECONDS = 10.0
REFUSAL_PYTHON_BYTES = 64 * 2 ** 20


def _path(N, n_delta=None):
    """The brief's problem on a path of N followers (delta_theta 0.1 on the first n_delta)."""
    dt = 0.1 if n_delta is None else [0.1] * n_delta + [0.0] * (N - n_delta)
    return ConsensusProblem(2, Network.path(N), K=[8, 9], G=[2, 2], delta_theta=dt,
                            rho=[1.8, 0.19], T=2)


def _refused(call):
    """``call()`` raises MemoryBudgetError quickly and small: ``(error, seconds)``."""
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        with pytest.raises(MemoryBudgetError) as info:
            call()
        seconds = time.perf_counter() - t0
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert seconds < REFUSAL_SECONDS
    assert peak < REFUSAL_PYTHON_BYTES
    err = info.value
    assert isinstance(err, ModelError) and isinstance(err, MemoryError)
    assert DENSE_MEMORY_MAX_BYTES >= err.budget
    assert err.need > err.budget
    assert f"need ~{_bytes(err.need)}, beyond the {_bytes(err.budget)} budget" in str(err)
    return err


def test_real_loop_path_of_40_is_refused_before_building():
    """The full S-procedure of a path of 40 (it aborted the process in Clarabel); "auto" takes
    the eigenbasis method for this uniform box and certifies it."""
    problem = _path(40)
    err = _refused(lambda: design_real_loop(problem, method="s-procedure"))
    cones, n_var = memory.gevp_cones(problem.nN, problem.N, "s-procedure", "real")
    assert err.need == sdp_memory(cones, n_var)
    text = str(err)
    assert "the real loop's robust decay LMI" in text
    assert f"size 2nN + m = {2 * problem.nN + problem.N}" in text
    assert f"{n_var} variables" in text
    assert 'method="eigenbasis"' in text
    auto = design_real_loop(problem, kappa_a=0.001, strict=False)
    assert auto.method == "eigenbasis" and auto.spectrum.mode == "eigenvalues"


def test_min_b_gevp_and_certified_delta_theta_beyond_the_budget():
    problem = _path(40)
    for call, what in [(lambda: min_b_gevp(problem, model="paper", method="s-procedure"),
                        "robust decay LMI of (33)"),
                       (lambda: certified_delta_theta(problem, model="real",
                                                      method="s-procedure"),
                        "the real loop's quadratic-stability LMI")]:
        text = str(_refused(call))
        assert what in text and 'method="eigenbasis"' in text


def test_vertex_form_beyond_the_budget_names_the_s_procedure_when_it_fits():
    problem = _path(8)
    assert sdp_memory(*memory.stability_cones(2 * problem.nN, problem.N, "s-procedure")) \
        <= memory_limit()[0]
    err = _refused(lambda: certified_delta_theta(problem, model="real", method="vertices"))
    assert f"vertices: 2^{problem.N} LMIs of size 2nN = {2 * problem.nN}" in str(err)
    assert 'method="s-procedure"' in str(err)


def test_full_synthesis_beyond_the_budget_names_the_decomposed_method():
    problem = _path(100)
    for call, what in [
            (lambda: lmi_ptc.synthesize_output_feedback(problem, c1=0.9, method="full"), "(58)"),
            (lambda: lmi_ptc.synthesize_state_feedback(problem, method="full"), "(17)")]:
        text = str(_refused(call))
        assert f"{what}'s full SDP" in text and f"size nN = {problem.nN}" in text
        assert 'method="decomposed"' in text


def test_block_sdp_beyond_the_budget_names_the_lyapunov_method():
    n = 400
    assert sdp_memory(((n, 1),), svec_size(n)) > memory_limit()[0]
    with synthesis._BLOCK_LOCK:
        err = _refused(lambda: synthesis._block_problem(n, "58", "trace"))
    assert f"size n = {n}" in str(err) and 'method="lyapunov"' in str(err)
    assert (n, "58", "trace") not in synthesis._BLOCK_PROBLEMS


def test_scalar_lmi_beyond_the_budget():
    d = 400
    err = _refused(lambda: scalar_lmi("s", [(np.eye(d), -np.eye(d))]))
    assert f"blocks of sizes [{d}]" in str(err) and "lmi_ptc.pencil.threshold" in str(err)


def test_compare_pencil_lmi_refuses_before_its_first_solve(monkeypatch):
    design = lmi_ptc.design_output_feedback(_path(50), c1=0.9, kappa_a=0.001, strict=False)

    def no_solve(*args, **kwargs):
        raise AssertionError("an SDP was solved before the refusal")

    monkeypatch.setattr(compare, "solve_sdp", no_solve)
    err = _refused(lambda: compare_pencil_lmi(design))
    assert "the scalar LMI" in str(err)


# -- the sizes the guard is given are the compiled problem's ----------------------------------

def _compiled(prob):
    data, _, _ = prob.get_problem_data(solver=_recording_clarabel())
    dims = data["dims"]
    return sorted(dims.psd), int(data["c"].size) + int(dims.zero)


def _guarded(cones, n_var):
    return sorted(d for d, count in cones for _ in range(count)), n_var


class _Recorder:
    """check_sdp_memory replaced by a recorder of its sizes (then the real guard)."""

    def __init__(self, monkeypatch, modules):
        self.calls = []
        from lmi_ptc import solver

        def record(what, cones, n_variables, instead):
            self.calls.append(_guarded(tuple(cones), n_variables))
            solver.check_sdp_memory(what, cones, n_variables, instead)

        for module in modules:
            monkeypatch.setattr(module, "check_sdp_memory", record)


@pytest.mark.parametrize("model", ["paper", "real"])
@pytest.mark.parametrize("method", ["vertices", "s-procedure"])
def test_guard_sizes_are_the_robust_lmis_sizes(monkeypatch, model, method):
    recorder = _Recorder(monkeypatch, [memory])
    problem = _path(4, n_delta=3)
    lmi = forms.QuadraticStabilityLmi(problem, problem.delta_theta, method, model)
    form = forms.RobustDecayForm(problem, problem.delta_theta, 0.001, model=model)
    gevp = forms.GevpLmi(form, method)
    assert recorder.calls == [_compiled(lmi.prob), _compiled(gevp.prob)]


class _Stop(Exception):
    pass


@pytest.mark.parametrize("objective", ["allowable", "trace", "feasibility"])
def test_guard_sizes_are_the_synthesis_sdps_sizes(monkeypatch, objective):
    recorder = _Recorder(monkeypatch, [synthesis])
    compiled = []

    def capture(prob, name, **kwargs):
        compiled.append(_compiled(prob))
        raise _Stop

    monkeypatch.setattr(synthesis, "solve_sdp", capture)
    problem = _path(3)
    for call in (lambda: synthesis.synthesize_output_feedback(problem, c1=0.9, method="full",
                                                              objective=objective),
                 lambda: synthesis.synthesize_state_feedback(problem, method="full",
                                                             objective=objective)):
        with pytest.raises(_Stop):
            call()
    synthesis.clear_cache()
    with pytest.raises(_Stop):
        synthesis.synthesize_state_feedback(problem, objective=objective)
    synthesis.clear_cache()
    assert recorder.calls == compiled and len(compiled) == 3


@pytest.mark.parametrize("slack", [False, True])
def test_guard_sizes_are_the_scalar_lmis_sizes(monkeypatch, slack):
    recorder = _Recorder(monkeypatch, [compare])
    compiled = []

    def capture(prob, name, **kwargs):
        compiled.append(_compiled(prob))
        raise _Stop

    monkeypatch.setattr(compare, "solve_sdp", capture)
    blocks = [(np.eye(5), -np.eye(5)), (np.ones((3, 3)), -np.eye(3))]
    with pytest.raises(_Stop):
        compare._solve_scalar("s", blocks, False, 1.0, None, slack=slack)
    assert recorder.calls == compiled


# -- the estimate ----------------------------------------------------------------------------

_CONES = st.lists(st.tuples(st.integers(1, 500), st.integers(1, 64)), min_size=1, max_size=4)


@settings(max_examples=40, deadline=None)
@given(_CONES, st.integers(0, 10 ** 6), st.integers(0, 3), st.sampled_from(["d", "count", "n"]))
def test_estimate_is_monotone(cones, n_var, which, what):
    base = sdp_memory(cones, n_var)
    i = which % len(cones)
    d, count = cones[i]
    if what == "n":
        assert sdp_memory(cones, n_var + 1) > base
        return
    grown = list(cones)
    grown[i] = (d + 1, count) if what == "d" else (d, count + 1)
    assert sdp_memory(grown, n_var) > base
    assert sdp_memory(cones + [(1, 1)], n_var) > base


def test_estimate_grows_with_the_network():
    for method, model in [("s-procedure", "real"), ("s-procedure", "paper"),
                          ("vertices", "real"), ("vertices", "paper")]:
        values = [sdp_memory(*memory.gevp_cones(2 * N, N, method, model)) for N in range(1, 12)]
        assert all(a < b for a, b in zip(values, values[1:]))


def test_estimate_covers_the_benchmarks_measured_peaks():
    """benchmarks/bench_sdp_memory.py's rows: the estimate, recomputed from the sizes recorded,
    is at least each measured peak RSS growth, and those sizes were the compiled problem's."""
    rows = [r for r in json.loads(RESULTS.read_text())["rows"] if r.get("peak")]
    assert rows
    for r in rows:
        cones, n_var = r["guard"]["cones"], r["guard"]["n_variables"]
        assert sdp_memory(cones, n_var) >= r["peak"], r
        assert _guarded(cones, n_var) == (sorted(r["psd"]), r["n_var"] + r["zero"]), r


def test_budget_is_the_setting_without_an_address_space_limit():
    import resource
    if resource.getrlimit(resource.RLIMIT_AS)[0] != resource.RLIM_INFINITY:
        pytest.skip("this process has an address-space limit")
    assert memory_limit()[0] == DENSE_MEMORY_MAX_BYTES


_UNDER_LIMIT = """
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, ({limit}, resource.RLIM_INFINITY))
from lmi_ptc import ConsensusProblem, MemoryBudgetError, Network, design_real_loop
from lmi_ptc._validation import memory_limit
pb = ConsensusProblem(2, Network.path({N}), K=[8, 9], G=[2, 2], delta_theta=0.1,
                      rho=[1.8, 0.19], T=2)
try:
    design_real_loop(pb, method="s-procedure")
except MemoryBudgetError as err:
    print(err.budget, memory_limit()[0] < {limit}, str(err))
    sys.exit(0)
sys.exit(3)
"""


@pytest.mark.slow
def test_address_space_limit_lowers_the_budget():
    """Under ``ulimit -v`` an SDP within the setting but beyond what the limit leaves is refused
    with the typed error (Clarabel would abort the process with SIGABRT)."""
    N, limit = 16, 2_500_000_000
    cones, n_var = memory.gevp_cones(2 * N, N, "s-procedure", "real")
    assert limit < sdp_memory(cones, n_var) <= DENSE_MEMORY_MAX_BYTES
    proc = subprocess.run([sys.executable, "-c", _UNDER_LIMIT.format(limit=limit, N=N)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    budget, below, text = proc.stdout.split(" ", 2)
    assert below == "True" and float(budget) < limit
    assert "address-space limit" in text and 'method="eigenbasis"' in text
