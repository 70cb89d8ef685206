"""Designs from threads: 16 Theorem 3 designs (weighted paths, N = 3..18) serially and on 2 and
8 threads, each result compared with the serial one bit for bit.

The compiled per-block SDPs are shared behind one lock (lmi_ptc.synthesis): threads are safe,
and they do not speed designs up, because Clarabel and CVXPY hold the GIL.

Usage: python benchmarks/bench_threads.py [--repeat 5]
Prints a table and saves benchmarks/results/threads.{json,md}.
"""

import argparse
import concurrent.futures as cf
import time

import numpy as np

from _results import run_meta, save
from lmi_ptc import ConsensusProblem, Network, design_output_feedback


def _problems():
    return [ConsensusProblem(n=2, network=Network.path(N), K=[8, 9], G=[2, 2],
                             delta_theta=0.001, rho=0.1, T=1.0) for N in range(3, 19)]


def _design(problem):
    return design_output_feedback(problem, c1=0.9, kappa_a=0.001, strict=False)


def _same(a, b):
    return a.b == b.b and np.array_equal(a.Pc, b.Pc) and np.array_equal(a.P0, b.P0)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    problems = _problems()
    serial = [_design(p) for p in problems]  # also the warm-up (compiles the block SDPs)
    rows = []
    for threads in (1, 2, 8):
        samples, equal = [], True
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            with cf.ThreadPoolExecutor(threads) as pool:
                results = list(pool.map(_design, problems))
            samples.append(time.perf_counter() - t0)
            equal = equal and all(_same(r, s) for r, s in zip(results, serial))
        rows.append({"threads": threads, "designs": len(problems),
                     "median_s": float(np.median(samples)), "best_s": float(min(samples)),
                     "equal_to_serial": equal})
    lines = ["| threads | designs | median (s) | best (s) | equal to serial |", "|---|---|---|---|---|"]
    lines += [f"| {r['threads']} | {r['designs']} | {r['median_s']:.3f} | {r['best_s']:.3f} | "
              f"{r['equal_to_serial']} |" for r in rows]
    text = "# Designs from threads\n\n" + "\n".join(lines)
    print(text)
    save("threads", text, run_meta(repeat=args.repeat), rows)


if __name__ == "__main__":
    main()
