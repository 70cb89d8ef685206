"""The exact propagation of the linear loop (``simulate(method="expm")``) against the integrators.

Issue "Validation by simulation at study scale", item 1: with theta piecewise constant and no
plant nonlinearity the real loop is linear and time-invariant in the scaled states and tau
(docs/conventions.md §8), so ``lmi_ptc.simulation.exact`` propagates it by matrix exponentials.
Tables:

* **speed**: the paper's example and rings / paths of 40 to 1000 followers (K = (8, 9),
  follower 1 pinned), Theorem 3 over [0, T) and Theorem 4 over 0..5 s, a uniform corner
  ``theta = 1 + delta_theta``: expm against simulate's default (LSODA) where that finishes in
  reasonable time, and the largest state error of each against a tight LSODA reference
  (rtol 1e-10, atol 1e-13) where one is run;
* **verdicts**: rings and stars of 4 to 8 followers, theta at both uniform corners: the
  consensus verdict and the Lyapunov check of expm and of LSODA side by side.

The plant is the chain of integrators without F (the fast path's scope), the leader at rest at
the origin, followers uniform in [-1, 1] (seeded). Each row runs in a fresh process.

Usage::

    python benchmarks/bench_exact.py            # every row (~5 min on 2 cores)
    python benchmarks/bench_exact.py --resume   # keep the rows an interrupted run journaled

Prints Markdown tables and saves ``benchmarks/results/exact.{json,md}`` and its section of
``docs/benchmarks.md``.
"""

import argparse
import time
import warnings
from pathlib import Path

import numpy as np

from lmi_ptc._results import format_table

from _results import (RESULTS, find_row, read_rows, replace_docs_section, run_in_fresh_process,
                      run_meta, save, write_rows)

SCRIPT = Path(__file__).name
SECTION = "exact propagation"
JOURNAL = RESULTS / "exact_rows.jsonl"
REFERENCE = dict(method="LSODA", rtol=1e-10, atol=1e-13)
#: (graph, N, theorem, integrators timed besides expm, reference run)
SPEED_ROWS = [("example", 4, 3, True, True), ("example", 4, 4, True, True),
              ("ring", 40, 3, True, True), ("ring", 40, 4, True, True),
              ("ring", 200, 4, True, False), ("path", 200, 4, True, False),
              ("ring", 1000, 3, False, False), ("ring", 1000, 4, False, False),
              ("path", 1000, 3, False, False), ("path", 1000, 4, False, False)]
VERDICT_NS = (4, 6, 8)


def _problem(graph, N):
    from lmi_ptc import ConsensusProblem, Network
    from lmi_ptc.examples import paper_problem
    if graph == "example":
        return paper_problem()
    net = getattr(Network, graph)(N, pinned=(0,))
    return ConsensusProblem(2, net, [8.0, 9.0], [2.0, 2.0], 1e-3, [1.8, 0.19], 2.0)


def _design(pb, theorem):
    from lmi_ptc import design_output_feedback, design_practical
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if theorem == 3:
            return design_output_feedback(pb, c1=0.9, kappa_a=0.001, strict=False)
        return design_practical(pb, c1=0.9, kappa_a=0.001, t_f=1.98, delta=0.02, strict=False)


def _inputs(pb, seed=0):
    from lmi_ptc.simulation import IntegratorChain
    x0 = np.zeros((pb.N + 1, pb.n))
    x0[1:] = np.random.default_rng(seed).uniform(-1.0, 1.0, size=(pb.N, pb.n))
    return IntegratorChain(pb.n, pb.N), x0


def _timed(design, plant, x0, theta, **kwargs):
    from lmi_ptc.simulation import simulate
    t_end = 5.0 if hasattr(design, "t_f") else design.problem.T
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = simulate(design, plant, x0=x0, theta=theta, t_end=t_end, **kwargs)
    return res, time.perf_counter() - t0


def _error(run, reference):
    """The largest state error over the samples, relative to the reference's largest state."""
    def states(r):
        return r.x if r.xhat is None else np.concatenate([r.x, r.xhat], axis=2)
    return float(np.abs(states(run) - states(reference)).max() / np.abs(states(reference)).max())


def speed_row(graph, N, theorem, integrators, reference):
    from lmi_ptc.simulation import ConstantSensitivity
    pb = _problem(graph, N)
    design = _design(pb, theorem)
    plant, x0 = _inputs(pb)
    theta = ConstantSensitivity(1.0 + float(np.min(pb.delta_theta)))   # in every bound
    row = {"table": "speed", "graph": graph, "N": N, "theorem": theorem, "b": float(design.b)}
    exact, row["expm_s"] = _timed(design, plant, x0, theta, method="expm")
    row.update(form=exact.info["method"], n_samples=int(exact.t.size), stop=exact.stop_reason,
               consensus=bool(exact.consensus),
               lyapunov_ok=bool(exact.check_lyapunov_decrease().ok))
    if integrators:
        lsoda, row["lsoda_s"] = _timed(design, plant, x0, theta, t_eval=exact.t[exact.t > 0])
        row["lsoda_vs_expm"] = _error(lsoda, exact)
    if reference:
        ref, row["reference_s"] = _timed(design, plant, x0, theta, t_eval=exact.t[exact.t > 0],
                                         **REFERENCE)
        row["expm_error"] = _error(exact, ref)
        if integrators:
            row["lsoda_error"] = _error(lsoda, ref)
    return row


def verdict_row(graph, N, corner):
    from lmi_ptc.simulation import ConstantSensitivity
    pb = _problem(graph, N).replace(delta_theta=0.1)
    design = _design(pb, 3)
    plant, x0 = _inputs(pb, seed=N)
    theta = ConstantSensitivity(1.0 + corner * 0.1)
    row = {"table": "verdicts", "graph": graph, "N": N, "corner": corner,
           "certified": bool(design.certified)}
    for name, kw in (("expm", dict(method="expm")), ("lsoda", {})):
        res, row[f"{name}_s"] = _timed(design, plant, x0, theta, **kw)
        check = res.check_lyapunov_decrease()
        row.update({f"{name}_consensus": bool(res.consensus), f"{name}_lyapunov": bool(check.ok),
                    f"{name}_worst": float(check.worst_violation),
                    f"{name}_worst_t": float(check.worst_time)})
    return row


def _speed_table(rows):
    head = ["graph", "N", "theorem", "b", "samples", "expm (s)", "LSODA (s)",
            "expm error", "LSODA error", "LSODA vs expm", "consensus", "Lyapunov check"]
    body = [[r["graph"], r["N"], r["theorem"], f"{r['b']:.3g}", r["n_samples"],
             f"{r['expm_s']:.2f}", _opt(r, "lsoda_s", "{:.2f}"), _opt(r, "expm_error", "{:.1e}"),
             _opt(r, "lsoda_error", "{:.1e}"), _opt(r, "lsoda_vs_expm", "{:.1e}"),
             r["consensus"], r["lyapunov_ok"]] if "error" not in r else
            [r["graph"], r["N"], r["theorem"], r["error"]] + [""] * 8 for r in rows]
    return format_table(head, body)


def _verdict_table(rows):
    head = ["graph", "N", "theta", "certified", "consensus expm / LSODA",
            "Lyapunov check expm / LSODA", "worst (t) expm", "worst (t) LSODA", "expm / LSODA (s)"]
    body = [[r["graph"], r["N"], f"1 {'+' if r['corner'] > 0 else '-'} 0.1", r["certified"],
             f"{r['expm_consensus']} / {r['lsoda_consensus']}",
             f"{r['expm_lyapunov']} / {r['lsoda_lyapunov']}",
             f"{r['expm_worst']:.3g} ({r['expm_worst_t']:.4g})",
             f"{r['lsoda_worst']:.3g} ({r['lsoda_worst_t']:.4g})",
             f"{r['expm_s']:.2f} / {r['lsoda_s']:.2f}"] for r in rows if "error" not in r]
    return format_table(head, body)


def _opt(row, key, fmt):
    return fmt.format(row[key]) if key in row else "not run"


def _run_rows(rows, keys_and_calls, timeout):
    for key, fn, args in keys_and_calls:
        if find_row(rows, key):
            continue
        t0 = time.perf_counter()
        rows.append(dict(key, **run_in_fresh_process(fn, *args, timeout=timeout, key=key)))
        write_rows(JOURNAL, rows)
        print(f"  {key}: {time.perf_counter() - t0:.1f} s {rows[-1].get('error', '')}", flush=True)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resume", action="store_true")
    parser.add_argument("--row-timeout", type=float, default=900.0)
    args = parser.parse_args(argv)
    rows = read_rows(JOURNAL, args.resume)
    calls = [({"table": "speed", "graph": g, "N": N, "theorem": th}, speed_row, (g, N, th, i, ref))
             for g, N, th, i, ref in SPEED_ROWS]
    calls += [({"table": "verdicts", "graph": g, "N": N, "corner": c}, verdict_row, (g, N, c))
              for g in ("ring", "star") for N in VERDICT_NS for c in (1, -1)]
    _run_rows(rows, calls, args.row_timeout)
    meta = run_meta()
    section = "\n".join([
        "## Exact propagation of the linear loop", "",
        f"{meta['date']}; {meta['machine']}. `python benchmarks/{SCRIPT}`: "
        "`simulate(method=\"expm\")` (lmi_ptc.simulation.exact), the chain of integrators "
        "without F, theta uniform at the smallest follower bound (a corner for uniform "
        "bounds). Errors are the largest state error over the samples relative to the "
        "largest state; \"LSODA\" is simulate's default method at its default tolerances "
        "(rtol 1e-6, atol 1e-9), the reference LSODA at rtol 1e-10, atol 1e-13 on the same "
        "samples.", "",
        "### Speed and accuracy", "", _speed_table([r for r in rows if r["table"] == "speed"]),
        "", "### Verdicts (Theorem 3, delta_theta = 0.1)", "",
        _verdict_table([r for r in rows if r["table"] == "verdicts"])])
    print(section)
    save("exact", section, meta, rows)
    replace_docs_section(SECTION, SCRIPT, section)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
