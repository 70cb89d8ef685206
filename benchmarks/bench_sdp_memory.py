"""Peak memory of the toolbox's SDPs against the estimate of the memory guard.

Each row builds one SDP through the toolbox's own entry point (the real loop's and (33)'s robust
decay LMI of ``min_b_gevp``, their quadratic-stability LMI of ``certified_delta_theta``, the full
SDPs of (58) and (17), a scalar LMI of ``compare_pencil_lmi``), for paths of N followers with
n = 2, in a fresh process with an address-space limit (``--as-limit``), and records:

* the sizes that the guard was given (:func:`lmi_ptc.solver.check_sdp_memory`) against the cones
  and variables of the problem CVXPY compiles (they must match: the estimate is computed from
  sizes before anything is built);
* the growth of the peak RSS (``getrusage`` max RSS minus the RSS before the SDP is built) over
  CVXPY's compilation and Clarabel's solve. Clarabel allocates its KKT system and factor at
  setup, so one interior-point iteration (``max_iter=1``) reaches the same peak as a whole solve
  (rows with ``max_iter`` 0 are whole solves of the same SDPs, for comparison);
* the estimate :func:`lmi_ptc.solver.sdp_memory` and its ratio to the measured peak (at least 1:
  the estimate covers the peak).

Rows whose estimate exceeds ``--max-estimate`` are not run (the table says so); those beyond the
budget (16 GiB) are what the guard refuses, e.g. the path of 40 followers of the real loop.

Usage::

    python benchmarks/bench_sdp_memory.py            # every row, about 10 minutes on 2 cores
    python benchmarks/bench_sdp_memory.py --quick    # the small rows, about a minute

Prints a Markdown table and saves ``benchmarks/results/sdp_memory.{json,md}``.
"""

import argparse
import resource
import time

from _results import run_in_fresh_process, run_meta, save

#: (case, N, form, max_iter): form is the robust method, the synthesis objective, or for
#: "scalar" the block size's LMI in plain ("plain") or standard form ("slack").
ROWS = (
    [("gevp-real", N, "s-procedure", 1) for N in (2, 4, 6, 8, 10, 12, 14, 16, 18)]
    + [("gevp-real", N, "s-procedure", 0) for N in (4, 8)]
    + [("stability-real", N, "s-procedure", 1) for N in (4, 8, 12, 16, 20)]
    + [("gevp-paper", N, "s-procedure", 1) for N in (4, 8, 12, 16)]
    + [("stability-paper", N, "s-procedure", 1) for N in (8, 16, 24, 32)]
    + [("full58", N, "allowable", 1) for N in (10, 20, 30, 40)] + [("full58", 30, "trace", 1)]
    + [("full17", N, "trace", 1) for N in (10, 20, 30)]
    + [("scalar", d, "plain", 1) for d in (40, 80, 120)]
    + [("scalar", d, "slack", 1) for d in (40, 80, 120)]
    + [("gevp-real", N, "vertices", 1) for N in (4, 6)]
    + [("gevp-paper", N, "vertices", 1) for N in (4, 6)]
    + [("stability-real", N, "vertices", 1) for N in (4, 5, 6, 7, 8)]
    + [("stability-paper", 8, "vertices", 1)]
    + [("gevp-real", 40, "s-procedure", 1)]
)
QUICK_MAX_N = 8
#: Vertex forms whose estimate is above --max-estimate, or beyond the budget so that the guard
#: refuses them (its dense bound on the factor), but whose measured fill is small: run all the
#: same, the guard recording only, to show its conservatism.
MEASURED_ANYWAY = {("gevp-real", 6, "vertices"), ("gevp-paper", 6, "vertices"),
                   ("stability-real", 7, "vertices"), ("stability-real", 8, "vertices"),
                   ("stability-paper", 8, "vertices")}


class _Stop(Exception):
    """Raised by the patched solve after the measured solve: the entry point stops there."""


def _rss():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS"):
                return int(line.split()[1]) * 1024
    return 0


def _maxrss():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def _problem(N):
    from lmi_ptc import ConsensusProblem, Network
    return ConsensusProblem(2, Network.path(N), K=[8, 9], G=[2, 2], delta_theta=0.1,
                            rho=[1.8, 0.19], T=2)


def _run_case(case, N, form):
    """Call the toolbox's entry point that builds the row's SDP (stopped after its first solve)."""
    import numpy as np
    from lmi_ptc import synthesize_output_feedback, synthesize_state_feedback
    from lmi_ptc.robust import certified_delta_theta, min_b_gevp
    if case == "scalar":
        rng = np.random.default_rng(0)
        X, Y = rng.standard_normal((2, N, N))
        F0, F1 = X + X.T, -(Y @ Y.T + np.eye(N))
        name = "s (standard form)" if form == "slack" else "s"
        from lmi_ptc.robust import compare
        compare._solve_scalar(name, [(F0, F1)], False, None, None, slack=(form == "slack"))
        return
    if case.startswith("gevp"):
        min_b_gevp(_problem(N), model=case.split("-")[1], method=form)
    elif case.startswith("stability"):
        certified_delta_theta(_problem(N), model=case.split("-")[1], method=form, design=False)
    elif case == "full58":
        synthesize_output_feedback(_problem(N), c1=0.9, method="full", objective=form)
    elif case == "full17":
        synthesize_state_feedback(_problem(N), method="full", objective=form)


def _instrument(out, max_iter, refuse):
    """Patch the guard (record its sizes; refuse as the toolbox does when ``refuse``) and
    solve_sdp (measure one solve, then stop)."""
    import lmi_ptc.robust.compare as compare
    import lmi_ptc.robust.forms as forms
    import lmi_ptc.robust.memory as memory
    import lmi_ptc.synthesis as synthesis
    from lmi_ptc import solver

    def guard(what, cones, n_variables, instead):
        out.setdefault("guard", {"cones": [list(c) for c in cones], "n_variables": n_variables,
                                 "estimate": solver.sdp_memory(cones, n_variables)})
        out["base"] = _rss()
        if refuse:
            solver.check_sdp_memory(what, cones, n_variables, instead)

    def measured(prob, name, **kwargs):
        data, _, _ = prob.get_problem_data(solver=solver._recording_clarabel())
        dims = data["dims"]
        out.update(psd=list(dims.psd), zero=int(dims.zero), n_var=int(data["c"].size))
        del data
        t0 = time.perf_counter()
        opts = {"max_iter": max_iter} if max_iter else {}
        prob.solve(solver=solver._recording_clarabel(), warm_start=False, **opts)
        out["solve_s"] = time.perf_counter() - t0
        out["peak"] = _maxrss() - out["base"]
        out["status"] = (prob.solver_stats.extra_stats or {}).get("clarabel_status")
        raise _Stop

    for module in (memory, synthesis, compare):
        module.check_sdp_memory = guard
    for module in (forms, synthesis, compare):
        module.solve_sdp = measured


def row(case, N, form, max_iter, as_limit, refuse=True):
    """One row in this (fresh) process, under an address-space limit of ``as_limit`` bytes."""
    resource.setrlimit(resource.RLIMIT_AS, (int(as_limit), resource.RLIM_INFINITY))
    import warnings
    warnings.simplefilter("ignore")
    out = {"case": case, "N": N, "form": form, "max_iter": max_iter}
    _instrument(out, max_iter, refuse)
    try:
        _run_case(case, N, form)
    except _Stop:
        pass
    return out


def estimate_only(case, N, form):
    """The guard's sizes and estimate of a row, without building its SDP (the entry point stops
    at the guard)."""
    out = {"case": case, "N": N, "form": form}
    import lmi_ptc.robust.memory as memory
    import lmi_ptc.synthesis as synthesis
    import lmi_ptc.robust.compare as compare
    from lmi_ptc import solver

    def guard(what, cones, n_variables, instead):
        out["guard"] = {"cones": [list(c) for c in cones], "n_variables": n_variables,
                        "estimate": solver.sdp_memory(cones, n_variables)}
        raise _Stop

    for module in (memory, synthesis, compare):
        module.check_sdp_memory = guard
    try:
        _run_case(case, N, form)
    except _Stop:
        pass
    return out


def _matches(r):
    """The guard's cones and variables are those of the compiled problem (a slack form's
    equality rows are counted with its variables)."""
    guard_psd = sorted(d for d, count in r["guard"]["cones"] for _ in range(count))
    return guard_psd == sorted(r["psd"]) and r["guard"]["n_variables"] == r["n_var"] + r["zero"]


def _cones(cones):
    return ", ".join(f"{count} x {d}" for d, count in cones)


def _line(r):
    g = r.get("guard", {})
    est = g.get("estimate", float("nan"))
    head = (f"| {r['case']} | {r['N']} | {r['form']} | {r.get('max_iter', '-')} | "
            f"{_cones(g.get('cones', []))} | {g.get('n_variables', '-')} | ")
    if "peak" not in r:
        return head + f"- | - | {est / 2 ** 20:,.0f} | - | - | {r.get('note', r.get('error'))} |"
    return head + (f"{_matches(r)} | {r['peak'] / 2 ** 20:,.1f} | {est / 2 ** 20:,.0f} | "
                   f"{est / r['peak']:.2f} | {r['solve_s']:.1f} | {r['status']} |")


def table(rows):
    lines = ["| SDP | N | form | max_iter | PSD cones | variables | sizes match CVXPY | "
             "peak RSS growth (MiB) | estimate (MiB) | estimate / peak | solve (s) | "
             "status or note |", "|---|---:|---|---:|---|---:|---|---:|---:|---:|---:|---|"]
    return "\n".join(lines + [_line(r) for r in rows])


def main(argv=None):
    from lmi_ptc._validation import memory_limit
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help=f"rows with N <= {QUICK_MAX_N}")
    parser.add_argument("--max-estimate", type=float, default=5.5e9,
                        help="bytes: rows whose estimate is larger are not run")
    parser.add_argument("--as-limit", type=float, default=7e9,
                        help="address-space limit of each row's process, bytes")
    args = parser.parse_args(argv)
    budget = memory_limit()[0]
    rows = []
    for case, N, form, max_iter in ROWS:
        if args.quick and (N > QUICK_MAX_N if case != "scalar" else N > 40):
            continue
        est = estimate_only(case, N, form)
        estimate = est["guard"]["estimate"]
        forced = (case, N, form) in MEASURED_ANYWAY
        if not forced and (estimate > budget or estimate > args.max_estimate):
            why = ("refused by the guard (estimate beyond the budget)" if estimate > budget
                   else "not run (estimate above --max-estimate)")
            rows.append(dict(est, max_iter=max_iter, note=why))
        else:
            rows.append(run_in_fresh_process(
                row, case, N, form, max_iter, args.as_limit, not forced, timeout=1800,
                key={"case": case, "N": N, "form": form, "max_iter": max_iter,
                     "guard": est["guard"]}))
            if estimate > budget and "peak" in rows[-1]:
                rows[-1]["status"] += "; refused by the guard, measured with it recording only"
        print(_line(rows[-1]), flush=True)
    measured = [r for r in rows if "peak" in r]
    meta = run_meta(as_limit=args.as_limit, budget=budget)
    text = "\n".join([
        "# Peak memory of the SDPs against the guard's estimate", "",
        f"{meta['date']}; {meta['machine']}. `python benchmarks/bench_sdp_memory.py`: paths of N "
        "followers, n = 2, delta_theta = 0.1; peak RSS growth of CVXPY's compilation and "
        "Clarabel's setup and first iteration (max_iter 0: the whole solve), each row in a fresh "
        "process. Estimate: lmi_ptc.solver.sdp_memory, "
        "48 sum t_i^2 + 12 (n + sum t_i)^2 + 64 MiB bytes (t_i = d_i (d_i + 1) / 2).", "",
        f"Smallest estimate / peak: {min(r['guard']['estimate'] / r['peak'] for r in measured):.2f}"
        f" over {len(measured)} measured rows; sizes match CVXPY's in every row: "
        f"{all(_matches(r) for r in measured)}. The estimate bounds the LDL factor by a dense "
        "one, which AMD's ordering nearly reaches on the S-procedure's coupled cones and on the "
        "real loop's vertex LMIs for paths of 5 and 6; other vertex forms fill far less, and "
        "the guard refuses some of them that would fit (rows marked so).", "", table(rows)])
    print(text)
    save("sdp_memory", text, meta, rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
