"""The empirical sensitivity limits (bisections of adversarial runs) with the right-hand side
compiled by numba against the numpy path.

Issue "Validation by simulation at study scale", item 1 and its target: Theorem 3's empirical
limit within 3 s per row at N = 8, the real-loop design's within 1 s, with the same verdict at
every bisection step as today's integrator on a reference set of 20 rows. The reference set:
rings and stars of N = 4..8 followers (follower 1 pinned, the study's base problem: the
example's K, G, rho, T = 2, a uniform box at its largest delta_theta), each with the Theorem 3
design and the real-loop design of bench_study.py's study (c1 = 0.9, margin 0.1). Each row runs
``empirical_delta_theta_limit`` in a fresh process per path: compiled (``method="LSODA"``, with
the right-hand side compiled by numba; its compilation, cached on disk by numba, is not timed:
a warm-up run precedes, timed apart as ``warmup_s``), numpy
(``lmi_ptc.simulation.compiled.ENABLED = False``) and dopri (``method="dopri"``: the explicit
Dormand-Prince pair whose whole step loop is compiled with the right-hand side,
lmi_ptc.simulation.dopri; warm-up as for compiled; the limit's default since it matched) and
dopri2 (dopri with ``workers=2``: item 2's batched runs, the bisection's next run started in a
second thread). The verdicts of each bisection step are compared with the numpy path's and, for
dopri, with the compiled path's; dopri2's runs and error ratios with dopri's.

Usage: python benchmarks/bench_empirical.py [--resume] [--row-timeout 1800]
       [--paths compiled,numpy,dopri,dopri2] [--rerun dopri] [--repeat 3]
Prints the table, saves benchmarks/results/empirical.{json,md} and its section of
docs/benchmarks.md; rows are journaled to benchmarks/results/empirical_rows.jsonl.
"""

import argparse
import time
import warnings
from pathlib import Path

from lmi_ptc._results import format_table

from _results import (RESULTS, find_row, read_rows, replace_docs_section, run_in_fresh_process,
                      run_meta, save, write_rows)

SCRIPT = Path(__file__).name
SECTION = "empirical limits"
JOURNAL = RESULTS / "empirical_rows.jsonl"
ROWS = [(graph, N, design) for graph in ("ring", "star") for N in (4, 5, 6, 7, 8)
        for design in ("Theorem 3", "real loop")]
TARGETS_S = {"Theorem 3": 3.0, "real loop": 1.0}
PATHS = ("compiled", "numpy", "dopri", "dopri2")


def _design(graph, N, which):
    from lmi_ptc.design import design_output_feedback
    from lmi_ptc.examples import paper_problem
    from lmi_ptc.robust import design_real_loop
    from lmi_ptc.studies.measures import DEFAULT_DESIGN
    from lmi_ptc.studies.rows import build_problem
    pb = build_problem(paper_problem(), {"topology": graph, "N": N})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if which == "Theorem 3":
            return design_output_feedback(pb, objective=DEFAULT_DESIGN["objective"],
                                          strict=False, c1=0.9, kappa_a=DEFAULT_DESIGN["kappa_a"],
                                          margin=0.1)
        return design_real_loop(pb, kappa_a=DEFAULT_DESIGN["kappa_a"], strict=False)


def row(graph, N, which, path, repeat=1):
    """One design's empirical limit on one path ("compiled", "numpy", "dopri" or "dopri2":
    dopri with ``workers=2``), in a fresh process: the least time of ``repeat`` bisections (the
    machine's speed varies by some 30 % between minutes; the others are kept in times_s)."""
    from lmi_ptc.simulation import compiled
    from lmi_ptc.studies import empirical_delta_theta_limit
    design = _design(graph, N, which)
    method = "dopri" if path.startswith("dopri") else "LSODA"  # the limit's "auto" is dopri now
    workers = 2 if path == "dopri2" else 1
    warmup = None
    if path != "numpy":
        if not compiled.available():
            return {"b": float(design.b), "error": "numba is not installed"}
        t0 = time.perf_counter()
        empirical_delta_theta_limit(design, max_runs=1, method=method)   # compiles or loads
        warmup = time.perf_counter() - t0
    else:
        compiled.ENABLED = False
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        limit = empirical_delta_theta_limit(design, method=method, workers=workers)
        times.append(time.perf_counter() - t0)
    return {"b": float(design.b), "time_s": min(times), "times_s": times, "warmup_s": warmup,
            "upper": limit.upper, "runs": len(limit.log),
            "verdicts": [r["converged"] for r in limit.log],
            "ratios": [r["error_ratio"] for r in limit.log]}


def _merged(rows):
    """One dict per (graph, N, design): the compiled and numpy rows side by side."""
    out = {}
    for r in rows:
        key = (r["graph"], r["N"], r["design"])
        m = out.setdefault(key, {"graph": key[0], "N": key[1], "design": key[2]})
        m["b"] = r.get("b", m.get("b"))
        for k in ("time_s", "warmup_s", "upper", "runs", "verdicts", "ratios", "error"):
            if k in r:
                m[f"{r['path']}_{k}"] = r[k]
    for m in out.values():
        if "compiled_verdicts" in m and "numpy_verdicts" in m:
            m["same_verdicts"] = m["compiled_verdicts"] == m["numpy_verdicts"]
        if "dopri_verdicts" in m and "compiled_verdicts" in m:
            m["dopri_same_verdicts"] = m["dopri_verdicts"] == m["compiled_verdicts"]
        if "dopri2_ratios" in m and "dopri_ratios" in m:
            m["dopri2_same_runs"] = m["dopri2_ratios"] == m["dopri_ratios"]
    return list(out.values())


def _table(rows):
    cols = ["graph", "N", "design", "b", "runs", "numpy (s)", "compiled (s)", "speed-up",
            "same verdicts", "dopri (s)", "dopri warm-up (s)", "dopri same verdicts as compiled",
            "dopri, 2 workers (s)", "2 workers: the same runs", "upper (numpy)",
            "upper (compiled)", "upper (dopri)", "error"]

    def seconds(value):
        return f"{value:.2f}" if value else ""

    body = []
    for r in _merged(rows):
        fast, slow = r.get("compiled_time_s"), r.get("numpy_time_s")
        errors = "; ".join(f"{p}: {r[p + '_error']}" for p in PATHS if r.get(p + "_error"))
        body.append([r["graph"], r["N"], r["design"], f"{r.get('b', float('nan')):.4g}",
                     r.get("numpy_runs", r.get("compiled_runs", "")),
                     f"{slow:.1f}" if slow else "", f"{fast:.1f}" if fast else "",
                     f"{slow / fast:.1f}" if fast and slow else "", r.get("same_verdicts", ""),
                     seconds(r.get("dopri_time_s")), seconds(r.get("dopri_warmup_s")),
                     r.get("dopri_same_verdicts", ""), seconds(r.get("dopri2_time_s")),
                     r.get("dopri2_same_runs", "")]
                    + [f"{r[p + '_upper']:.4g}" if p + "_upper" in r else ""
                       for p in ("numpy", "compiled", "dopri")]
                    + [errors])
    return format_table(cols, body, markdown=True)


def _targets(rows):
    merged = _merged(rows)
    lines = []
    for path in ("compiled", "dopri", "dopri2"):
        for which, target in TARGETS_S.items():
            at8 = [r for r in merged if r["design"] == which and r["N"] == 8
                   and f"{path}_time_s" in r]
            if not at8:
                continue
            worst = max(r[f"{path}_time_s"] for r in at8)
            label = "dopri, 2 workers" if path == "dopri2" else path
            lines.append(f"- {which}, N = 8: {label} {worst:.1f} s per row at worst (target "
                         f"{target:g} s): {'met' if worst <= target else 'not met'}")
    for key, what in (("same_verdicts", "compiled against numpy"),
                      ("dopri_same_verdicts", "dopri against compiled"),
                      ("dopri2_same_runs", "dopri with 2 workers against 1 (every error ratio)")):
        done = [r for r in merged if key in r]
        same = sum(bool(r[key]) for r in done)
        lines.append(f"- the same verdict at every bisection step, {what}: {same} of "
                     f"{len(done)} rows compared (of {len(ROWS)} in the reference set)")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resume", action="store_true")
    parser.add_argument("--row-timeout", type=float, default=1800.0)
    parser.add_argument("--paths", default=",".join(PATHS),
                        help="the paths to run, comma-separated (rows journaled are kept)")
    parser.add_argument("--repeat", type=int, default=1,
                        help="bisections per row, the least time reported")
    parser.add_argument("--rerun", default="",
                        help="paths whose journaled rows are run again, comma-separated")
    args = parser.parse_args(argv)
    paths = [p for p in args.paths.split(",") if p]
    rerun = [p for p in args.rerun.split(",") if p]
    unknown = sorted(set(paths + rerun) - set(PATHS))
    if unknown:
        parser.error(f"unknown paths {unknown}; choose from {PATHS}")
    rows = [r for r in read_rows(JOURNAL, args.resume) if r["path"] not in rerun]
    for graph, N, which in ROWS:
        for path in paths:
            key = {"graph": graph, "N": N, "design": which, "path": path}
            if find_row(rows, key):
                continue
            r = dict(key, **run_in_fresh_process(row, graph, N, which, path, args.repeat,
                                                 timeout=args.row_timeout * args.repeat))
            rows.append(r)
            write_rows(JOURNAL, rows)
            print(f"  {key}: {r.get('time_s')} s, upper {r.get('upper')} {r.get('error', '')}",
                  flush=True)
    meta = run_meta()
    section = "\n".join([
        "## Empirical limits: the compiled right-hand side", "",
        f"{meta['date']}; {meta['machine']}. `python benchmarks/{SCRIPT}`: "
        "`empirical_delta_theta_limit` (bisection of runs under the continuous adversary, LSODA) "
        "with the right-hand side compiled by numba (the extra `lmi_ptc[fast]`) and with the "
        "numpy path, on rings and stars of 4 to 8 followers; and `method=\"dopri\"`, the "
        "explicit Dormand-Prince pair whose whole step loop runs compiled with the right-hand "
        "side (`lmi_ptc.simulation.dopri`), its verdicts compared step by step with the "
        "compiled LSODA path's; and dopri with `workers=2` (each bisection step also starts, "
        "in a second thread, the run the next step needs if this one converges; its runs and "
        "their error ratios compared with one worker's). Times are wall seconds of the "
        "bisection after a warm-up run (numba's compilation or the load of its disk cache: "
        "`dopri warm-up`), the least of `--repeat` bisections where the row has `times_s` in "
        "the journal; the machine is shared, and its speed varies by some 30 % between "
        "minutes. With the same verdicts on every row, dopri is the "
        "empirical limit's default (`method=\"auto\"`) where it covers the loop (numba "
        "installed, no plant F, at most COMPILED_RHS_MAX states).", "", "### Targets", "",
        _targets(rows), "", _table(rows)])
    print(section)
    save("empirical", section, meta, rows)
    replace_docs_section(SECTION, SCRIPT, section)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
