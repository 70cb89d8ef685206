"""A study of 200 configurations with the robust measures of both error models, in one journaled
run: rings and stars, N = 4..8, two c1, two margins, five T (2 x 5 x 2 x 2 x 5 = 200).

Target: every measure, both models' direct LMIs included, in at most 60 s on a 2-core machine
(the real loop's measures by the eigenbasis method for these uniform boxes; 5 minutes before
it). The two empirical limits (adversarial simulations, one per Theorem 3 design, or per
real-loop design) are timed on a sample and extrapolated, unless ``--all`` runs them in the
study too (hours).

Usage: python benchmarks/bench_study.py [--all] [--workers 2] [--skip MEASURE ...]
Saves benchmarks/results/study.{json,md} (with --all: study_all.{json,md}; with --skip:
study_without_<names>.{json,md}, no empirical sample).
"""

import argparse
import os
import tempfile
import time
from pathlib import Path

from _results import run_meta, save

#: 2 topologies x 5 N x 2 c1 x 2 margins x 5 T = 200; the network axes first, so that rows
#: sharing a network (and its robust measures) are neighbours
GRID = {"topology": ["ring", "star"], "N": [4, 5, 6, 7, 8], "T": [1.0, 1.5, 2.0, 3.0, 4.0],
        "c1": [0.7, 0.9], "margin": [0.1, 1.0]}
EMPIRICAL = ("empirical_limit", "empirical_limit_real")
#: rows on which the empirical limits are timed (serial), to extrapolate to the study
SAMPLE = [{"topology": "ring", "N": 4, "T": 2.0, "c1": 0.9, "margin": 0.1},
          {"topology": "ring", "N": 8, "T": 2.0, "c1": 0.9, "margin": 0.1}]
TARGET_S = 60
#: the target with both empirical limits in the study (--all): 15 minutes (issue #25)
TARGET_ALL_S = 900


def _study(pb, measures, workers):
    from lmi_ptc.studies import sweep
    from lmi_ptc.studies.measures import clear_problem_cache
    clear_problem_cache()
    with tempfile.TemporaryDirectory() as tmp:
        journal = Path(tmp) / "journal.jsonl"
        t0 = time.perf_counter()
        table = sweep(pb, GRID, measures, max_workers=workers, progress=False, journal=journal)
        elapsed = time.perf_counter() - t0
        journaled = journal.read_text().count("\n") - 1
    return table, elapsed, journaled


def _by_n(table):
    """Mean row time (seconds) per N."""
    out = {}
    for r in table:
        out.setdefault(r["N"], []).append(r["time"])
    return {n: sum(t) / len(t) for n, t in sorted(out.items())}


def _empirical_sample(pb):
    """The empirical limits timed alone on the SAMPLE rows, their designs built beforehand."""
    from lmi_ptc.design import design_output_feedback
    from lmi_ptc.robust import design_real_loop
    from lmi_ptc.studies import empirical_delta_theta_limit
    from lmi_ptc.studies.measures import DEFAULT_DESIGN
    from lmi_ptc.studies.rows import build_problem
    rows = []
    for config in SAMPLE:
        problem = build_problem(pb, config)
        opts = {k: config.get(k, DEFAULT_DESIGN[k]) for k in ("c1", "kappa_a", "margin")}
        designs = {"empirical_limit": design_output_feedback(
                       problem, objective=DEFAULT_DESIGN["objective"], strict=False, **opts),
                   "empirical_limit_real": design_real_loop(problem, kappa_a=opts["kappa_a"],
                                                            strict=False)}
        for name, design in designs.items():
            t0 = time.perf_counter()
            limit = empirical_delta_theta_limit(design)
            rows.append({"N": config["N"], "measure": name, "time_s": time.perf_counter() - t0,
                         "value": limit.upper, "runs": len(limit.log)})
    return rows


def _extrapolated(sample, workers):
    """The empirical limits of the whole grid at the sample's mean time per row and N (each row
    has its own: the runs simulate to the row's T with the row's design)."""
    per_row = sum(r["time_s"] for r in sample) / len({r["N"] for r in sample})
    n_rows = 1
    for values in GRID.values():
        n_rows *= len(values)
    return per_row * n_rows / workers


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--all", action="store_true", help="the empirical limits in the study")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--skip", nargs="+", default=[], help="measures left out of the study")
    args = parser.parse_args(argv)
    from lmi_ptc.examples import paper_problem
    from lmi_ptc.studies import MEASURES
    pb = paper_problem()
    measures = tuple(m for m in MEASURES
                     if (args.all or m not in EMPIRICAL) and m not in args.skip)
    load = os.getloadavg()[0]
    table, elapsed, journaled = _study(pb, measures, args.workers)
    errors = [r for r in table if r["error"]]
    uncertified = [r for r in table if not r["error"] and r["failed"]]
    sample = [] if args.all or args.skip else _empirical_sample(pb)
    target = TARGET_ALL_S if args.all else TARGET_S
    meta = run_meta(grid=GRID, measures=list(measures), workers=args.workers,
                    load_average_at_start=load, target_s=target)
    lines = [f"# A study of {len(table)} configurations ({meta['date']}, {meta['machine']})", "",
             f"Grid: {GRID}; {args.workers} workers; load average at start {load:.1f}.",
             f"Measures: {', '.join(measures)}.", "",
             "| configurations | journaled rows | time (s) | errors | not certified | target (s) |",
             "|---|---|---|---|---|---|",
             f"| {len(table)} | {journaled} | {elapsed:.1f} | {len(errors)} | {len(uncertified)} "
             f"| {target} |", "", "Mean row time by N (s): "
             + ", ".join(f"N = {n}: {t:.2f}" for n, t in _by_n(table).items())]
    rows = [{"study": "200 configurations", "configurations": len(table),
             "journaled": journaled, "time_s": elapsed, "errors": len(errors),
             "not_certified": len(uncertified), "target_s": target}]
    if args.all:
        lines += ["", "Both empirical limits in every row, by `empirical_delta_theta_limit`'s "
                  "default integrator (method=\"dopri\" where it covers the loop: "
                  "benchmarks/bench_empirical.py)."]
    if sample:
        lines += ["", "Empirical limits, timed per row (serial, the designs built beforehand):", "",
                  "| N | measure | simulations | time (s) | value |", "|---|---|---|---|---|"]
        lines += [f"| {r['N']} | {r['measure']} | {r['runs']} | {r['time_s']:.1f} "
                  f"| {r['value']} |" for r in sample]
        lines += ["", "Both empirical limits for every row, extrapolated from the sample (mean "
                  f"of its N): about {_extrapolated(sample, args.workers):.0f} s on "
                  f"{args.workers} workers."]
        rows += [dict(r, study="empirical sample") for r in sample]
    if errors:
        lines += ["", "Errors:"] + [f"* {r['topology']} N = {r['N']}: {r['error']}"
                                    for r in errors[:10]]
    text = "\n".join(lines)
    print(text)
    # --all is saved apart: bench_eigenbasis.py reads study.json for the certified measures' time
    name = "study_all" if args.all else "study"
    save(name + ("_without_" + "_".join(args.skip) if args.skip else ""), text, meta, rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
