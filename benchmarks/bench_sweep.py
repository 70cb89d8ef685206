"""Sweep throughput: 200 configurations of the paper example (design and conservatism measures,
no simulation) with the local process pool, and the same sweep on a Dask LocalCluster.

Target (issue "Conservatism studies"): at most 60 s on a 2-core machine; the Dask rows identical.

Usage: python benchmarks/bench_sweep.py [--no-dask]
Saves benchmarks/results/sweep.{json,md}.
"""

import argparse
import time

from _results import run_meta, save

MEASURES = ("c", "b", "kappa_b", "certified", "allowable_frobenius", "allowable_spectral",
            "allowable_exact", "direct_lmi", "constant_theta_limit", "solver_time")
#: 5 x 10 x 2 x 2 = 200 configurations
GRID = {"c1": [0.3, 0.5, 0.7, 0.8, 0.9],
        "margin": [0.05, 0.1, 0.2, 0.3, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0],
        "objective": ["allowable", "trace"], "kappa_a": [0.001, 1.0]}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-dask", action="store_true")
    args = parser.parse_args(argv)
    from lmi_ptc.examples import paper_problem
    from lmi_ptc.studies import sweep
    pb = paper_problem()
    configs = GRID
    rows = []
    t0 = time.perf_counter()
    local = sweep(pb, configs, MEASURES, progress=False)
    t_local = time.perf_counter() - t0
    rows.append({"executor": "local process pool (2 workers)", "configurations": len(local), "time_s": t_local,
                 "errors": sum(1 for r in local if r["error"]), "target_s": 60})
    identical = None
    if not args.no_dask:
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            pass
        else:
            with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster, \
                    Client(cluster) as client:
                client.run(lambda: None)
                t0 = time.perf_counter()
                remote = sweep(pb, configs, MEASURES, executor=client, progress=False)
                t_dask = time.perf_counter() - t0
            timing = {"time", "solver_time", "design_time"}  # wall-clock measures differ by nature
            identical = all({k: v for k, v in a.items() if k not in timing} ==
                            {k: v for k, v in b.items() if k not in timing} for a, b in zip(local, remote))
            rows.append({"executor": "Dask LocalCluster (2 workers)", "configurations": len(remote),
                         "time_s": t_dask, "errors": sum(1 for r in remote if r["error"]), "target_s": 60})
    meta = run_meta(measures=list(MEASURES), rows_identical_local_vs_dask=identical)
    lines = [f"# Sweep throughput ({meta['date']}, {meta['machine']})", "",
             f"Measures: {', '.join(MEASURES)}. Rows identical local vs Dask: {identical}.", "",
             "| executor | configurations | time (s) | errors | target (s) |", "|---|---|---|---|---|"]
    lines += [f"| {r['executor']} | {r['configurations']} | {r['time_s']:.1f} | {r['errors']} | {r['target_s']} |"
              for r in rows]
    text = "\n".join(lines)
    print(text)
    save("sweep", text, meta, rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
