"""Time the paper example's full Theorem 3 design (synthesis and every constant).

Target (issue 2): at most 0.2 s warm on a 2-core machine.

Usage: python benchmarks/bench_design.py [--repeat 20]
Prints a table and saves benchmarks/results/design.{json,md}.
"""

import argparse
import time

import numpy as np

from _results import run_meta, save
from lmi_ptc import design_output_feedback
from lmi_ptc.examples import PAPER, paper_problem


def _time(fn, repeat):
    fn()  # warm-up: CVXPY compiles the parametrized block SDPs once
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return float(np.median(samples)), float(np.min(samples))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20)
    args = parser.parse_args(argv)
    pb = paper_problem()
    rows = []
    for method in ("decomposed", "full", "lyapunov"):
        fn = lambda: design_output_feedback(pb, c1=PAPER["c1"], kappa_a=PAPER["kappa_a"], method=method)
        median, best = _time(fn, args.repeat)
        d = fn()
        rows.append({"case": f"paper example, Theorem 3, method={method}", "median_s": median, "best_s": best,
                     "target_s": 0.2 if method == "decomposed" else None, "certified": d.certified,
                     "b": d.b, "c": d.c})
    meta = run_meta()
    lines = [f"# Design timing ({meta['date']}, {meta['machine']}, Python {meta['python']})", "",
             "| case | median (s) | best (s) | target (s) | certified |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['case']} | {r['median_s']:.4f} | {r['best_s']:.4f} | "
                     f"{r['target_s'] if r['target_s'] else '-'} | {r['certified']} |")
    table = "\n".join(lines)
    print(table)
    save("design", table, meta, rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
