"""Benchmark suite for scale (issue "Scale to a thousand agents").

Tables over N (n = 2, path and ring graphs, follower 1 pinned):

* synthesis of (58): decomposed vs the full SDP (N <= 40) vs the Lyapunov equations,
  objective values side by side;
* pencil constants (every constant and certificate, Pc and P0 given) against the floor of one raw
  ``scipy.linalg.eigh`` (eigenvalues only) of a symmetric nN x nN matrix;
* each dense pencil of the design, as full matrices through the public ``threshold`` (value and
  certificate), against one raw eigh of its own size (N >= 100);
* the whole design (synthesis, every constant, every certificate);
* the paper's way of computing sigma — symbolic ``solve(det(Q1 - s Q2))`` (sympy) — against the
  toolbox on the paper example;
* simulation time against N, with the default integrator (ODEPACK's LSODA) and, when the optional
  scikit-sundae is installed (``bench`` extra), SUNDIALS CVODE, and their accuracy against a
  tight reference run;
* peak memory (max RSS) of each row, each row run in a fresh process.

The measurements are in ``scale_rows.py``, the tables and targets in ``scale_report.py``,
the prose notes in ``docs/benchmarks_notes.md``; this script schedules the rows, journals them
and writes the report.

Usage::

    python benchmarks/bench_scale.py                 # everything, N up to 1000 (several minutes)
    python benchmarks/bench_scale.py --max-n 100     # quicker

Prints Markdown tables and saves ``benchmarks/results/scale.{json,md}`` and ``docs/benchmarks.md``.
"""

import argparse
from pathlib import Path

import scale_rows as rows_module
from lmi_ptc import from_json, to_json
from _results import RESULTS, marked_sections, run_in_fresh_process, run_meta, save
from scale_report import report

HERE = Path(__file__).resolve().parent
DOCS = HERE.parent / "docs"
NS = (4, 10, 20, 40, 100, 300, 1000)
FULL_SDP_MAX_N = 40
PENCILS_MIN_N = 100       # the target "pencil constants within 3x of one raw eigh at N >= 100"
ACCURACY_NS = (10, 100)   # simulation accuracy against a tight reference run (seconds at N = 100)


def _key(row):
    # "method" names the synthesis method; a simulation row's "method" is its integrator, not a key
    method = row.get("method") if row.get("table") == "synthesis" else None
    if row.get("table") == "simulation":
        method = (row.get("atol_mode") or "uniform", row.get("integrator") or "auto")
    return (row.get("table"), row.get("N"), row.get("graph"), method, row.get("pencil"))



def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-n", type=int, default=max(NS))
    parser.add_argument("--graphs", default="path,ring")
    parser.add_argument("--row-timeout", type=float, default=900.0,
                        help="seconds after which a row is recorded as not finished")
    parser.add_argument("--sim-timeout", type=float, default=300.0, help="the same for simulation rows")
    parser.add_argument("--symbolic-timeout", type=float, default=120.0, help="the same for each symbolic pencil")
    parser.add_argument("--resume", action="store_true",
                        help="keep the rows already in benchmarks/results/scale_rows.jsonl")
    args = parser.parse_args(argv)
    ns = [N for N in NS if N <= args.max_n]
    graphs = args.graphs.split(",")
    RESULTS.mkdir(exist_ok=True)
    journal = RESULTS / "scale_rows.jsonl"
    done = {}
    if args.resume and journal.exists():
        for line in journal.read_text().splitlines():
            row = from_json(line)
            done[_key(row)] = row
    elif journal.exists():
        journal.unlink()
    rows = []

    def run(fn, *fargs, key, timeout):
        k = _key(key)
        if k in done:
            rows.append(done[k])
            return
        row = run_in_fresh_process(fn, *fargs, timeout=timeout, key=key)
        rows.append(row)
        with journal.open("a") as fh:
            fh.write(to_json(row, indent=None) + "\n")
        print(f"  {k}: {row.get('time_s', float('nan')):.3g} s" + (f" -- {row['error']}" if "error" in row else ""),
              flush=True)

    for graph in graphs:
        for N in ns:
            for method in ("decomposed", "full", "lyapunov"):
                if method == "full" and N > FULL_SDP_MAX_N:
                    continue
                run(rows_module.row_synthesis, N, graph, method, timeout=args.row_timeout,
                    key={"table": "synthesis", "N": N, "graph": graph, "method": method})
            run(rows_module.row_constants, N, graph, timeout=args.row_timeout,
                key={"table": "constants", "N": N, "graph": graph})
            run(rows_module.row_design, N, graph, timeout=args.row_timeout, key={"table": "design", "N": N, "graph": graph})
            if N >= PENCILS_MIN_N:
                run(rows_module.row_pencils, N, graph, timeout=args.row_timeout, key={"table": "pencils", "N": N, "graph": graph})
            for integrator in rows_module.integrators():
                for mode in ("uniform", "rate-scaled"):
                    run(rows_module.row_simulation, N, graph, mode, integrator, timeout=args.sim_timeout,
                        key={"table": "simulation", "N": N, "graph": graph, "atol_mode": mode,
                             "integrator": integrator})
            if N in ACCURACY_NS:
                run(rows_module.row_accuracy, N, graph, timeout=args.sim_timeout,
                    key={"table": "accuracy", "N": N, "graph": graph})
    for name in rows_module.SYMBOLIC_PENCILS:
        run(rows_module.row_symbolic, name, timeout=args.symbolic_timeout, key={"table": "symbolic", "pencil": name})
    for r in rows:
        if r["table"] == "simulation":
            r.setdefault("atol_mode", "uniform")   # rows journaled before the rate-scaled ones
            r.setdefault("integrator", "auto")     # ... and before CVODE
            if "model_s" in r:
                r["own_us"] = 1e6 * (r["integration_s"] - r["model_s"]) / max(r["nfev"], 1)
    meta = run_meta()
    text = report(rows, graphs, ns, meta)
    print(text)
    save("scale", text, meta, rows)
    DOCS.mkdir(exist_ok=True)
    old = DOCS / "benchmarks.md"
    kept = marked_sections(old.read_text()) if old.exists() else []   # the other scripts'
    old.write_text("\n\n".join([text.rstrip(), *kept]) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
