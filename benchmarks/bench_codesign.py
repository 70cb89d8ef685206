"""Gain co-design of the real loop (lmi_ptc.codesign): what it gains over the paper's gains, in
how many certified evaluations, SDPs and seconds.

Rows (each in a fresh process, gain entries bounded by 50):

* the example, ``"max_delta_theta"`` (b free) within 2 minutes, with the real loop's
  constant-theta limit of the co-designed gains (how close the certified box comes to it);
* the example, ``"min_b"`` at its own box and kappa_a = 0.001, within 2 minutes;
* the example, ``"max_delta_theta"`` at b <= 10 (``b_bound``), within 2 minutes;
* a path of 12 and a star of 10 followers (the example's K, G, rho, T; follower 1 pinned),
  ``"max_delta_theta"`` within 2 minutes each;
* a ring of 1000 followers, ``"max_delta_theta"`` within 5 minutes (the search's time limit
  4 minutes, the final certification and the design after it: about 35 s);
* the path and the star, ``"min_b"`` at their box 0.05 (kappa_a = 0.001);
* the example's trade-off front (``lmi_ptc.robust.codesign_front``) at the boxes
  ``FRONT_BOXES``, each design simulated on the paper's manipulators from the paper's initial
  state under the box's adversary (its peak control input); the figure is saved to
  docs/figures/codesign_front_example.png.

Usage: python benchmarks/bench_codesign.py [--resume] [--row-timeout 900]
Prints the table, saves benchmarks/results/codesign.{json,md} and replaces the co-design section
of docs/benchmarks.md. Rows are journaled to benchmarks/results/codesign_rows.jsonl as they
finish; ``--resume`` keeps those.
"""

import argparse
import resource
import time

from _results import (RESULTS, find_row, read_rows, replace_docs_section, run_in_fresh_process,
                      run_meta, save, write_rows)

from lmi_ptc._results import markdown_cell

SECTION = "gain co-design"
SCRIPT = "bench_codesign.py"
JOURNAL = RESULTS / "codesign_rows.jsonl"
#: (network, N, objective, bound on b or None, search time limit in s)
CASES = [("example", 4, "max_delta_theta", None, 110.0),
         ("example", 4, "min_b", None, 110.0),
         ("example", 4, "max_delta_theta", 10.0, 110.0),
         ("path", 12, "max_delta_theta", None, 110.0),
         ("star", 10, "max_delta_theta", None, 110.0),
         ("ring", 1000, "max_delta_theta", None, 240.0),
         ("path", 12, "min_b", None, 110.0),
         ("star", 10, "min_b", None, 110.0)]
#: The example's trade-off front: its boxes and each box's evaluations.
FRONT_BOXES = (0.05, 0.1, 0.2, 0.3, 0.4)
FRONT_EVALUATIONS = 40
FIGURE = RESULTS.parent.parent / "docs" / "figures" / "codesign_front_example.png"


def problem(network, N):
    from lmi_ptc import ConsensusProblem, Network
    from lmi_ptc.examples import paper_problem
    if network == "example":
        return paper_problem()
    return ConsensusProblem(2, getattr(Network, network)(N, pinned=(0,)), [8.0, 9.0], [2.0, 2.0],
                            0.05, [1.8, 0.19], 2.0)


def codesign_row(network, N, objective, b_bound, time_limit):
    from lmi_ptc import codesign
    from lmi_ptc.robust import constant_theta_limit
    pb = problem(network, N)
    r = codesign(pb, objective=objective, time_limit=time_limit, kappa_a=0.001, b_bound=b_bound)
    row = {"start": r.start_value, "value": r.value, "residual": r.residual,
           "K": r.K.ravel().tolist(), "G": r.G.ravel().tolist(),
           "evaluations": r.n_evaluations, "sdps": r.n_sdps, "time_s": r.wall_time,
           "success": r.success, "message": r.message,
           "design_b": None if r.design is None else r.design.b,
           "design_kappa_b": None if r.design is None else r.design.kappa_b,
           "design_certified": None if r.design is None else r.design.certified}
    if objective == "max_delta_theta" and b_bound is None and N <= 12:
        limit = constant_theta_limit(r.codesigned, model="real", profile="uniform")
        row["constant_theta_limit"] = limit.max_delta_theta
    row["peak_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return row


def front_row():
    from lmi_ptc.examples import paper_initial_state
    from lmi_ptc.robust import codesign_front
    from lmi_ptc.simulation import robot_manipulators
    f = codesign_front(problem("example", 4), FRONT_BOXES, kappa_a=0.001,
                       max_evaluations=FRONT_EVALUATIONS, x0=paper_initial_state(),
                       plant=robot_manipulators())
    FIGURE.parent.mkdir(exist_ok=True)
    f.plot().savefig(FIGURE, dpi=110)
    return {"boxes": f.boxes.tolist(), "b": f.b.tolist(), "start_b": f.start_b.tolist(),
            "peak_input": f.peak_input.tolist(), "start_peak_input": f.start_peak_input.tolist(),
            "simulations_ok": f.simulations_ok.tolist(),
            "K": [p.K.ravel().tolist() for p in f.points],
            "G": [p.G.ravel().tolist() for p in f.points],
            "delta_limit": f.delta_limit.value, "sdps": f.n_sdps, "time_s": f.wall_time,
            "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}


def front_table(row):
    if not row or "boxes" not in row:
        return f"(not measured: {row.get('error', 'no row')})"
    lines = ["| box | least b, co-designed | least b, paper's gains | K | G | peak abs(u), "
             "co-designed | peak abs(u), paper's gains | run converged, V decreased |",
             "|---:|---:|---:|---|---|---:|---:|---|"]
    for i, box in enumerate(row["boxes"]):
        lines.append(f"| {box:g} | {row['b'][i]:.4g} | {row['start_b'][i]:.4g} | "
                     f"{_cell(row['K'][i])} | {_cell(row['G'][i])} | "
                     f"{_cell(row['peak_input'][i])} | {_cell(row['start_peak_input'][i])} | "
                     f"{row['simulations_ok'][i]} |")
    lines += ["", f"b -> infinity: certified box {row['delta_limit']:.6g}; {row['sdps']} SDPs, "
              f"{row['time_s']:.0f} s (with the simulations); figure "
              "docs/figures/codesign_front_example.png."]
    return "\n".join(lines)


def _cell(x, spec=".4g"):
    if x is None:
        return "-"
    if isinstance(x, list):
        return "(" + ", ".join(format(v, spec) for v in x) + ")"
    return markdown_cell(format(x, spec) if isinstance(x, (int, float)) and
                         not isinstance(x, bool) else str(x))


COLUMNS = [("network", "network", "s"), ("N", "N", "d"), ("objective", "objective", "s"),
           ("b bound", "b_bound", ".4g"),
           ("paper's gains", "start", ".6g"), ("co-designed", "value", ".6g"),
           ("residual", "residual", ".1e"), ("K", "K", ".4g"), ("G", "G", ".4g"),
           ("constant-theta limit", "constant_theta_limit", ".4g"),
           ("evaluations", "evaluations", "d"), ("SDPs", "sdps", "d"),
           ("time (s)", "time_s", ".1f"),
           ("design b", "design_b", ".4g"), ("design kappa_b", "design_kappa_b", ".4g"),
           ("peak MB", "peak_mb", ".0f"), ("error", "error", "s")]


def table(rows):
    head = "| " + " | ".join(c[0] for c in COLUMNS) + " |"
    rule = "|" + "|".join("---" if c[2] == "s" else "---:" for c in COLUMNS) + "|"
    body = ["| " + " | ".join(_cell(r.get(k), spec if spec != "s" else "") for _, k, spec in
                              COLUMNS) + " |" for r in rows]
    return "\n".join([head, rule, *body])


def targets(rows):
    def row(network, objective):
        return next((r for r in rows if r["network"] == network and r["objective"] == objective
                     and r.get("b_bound") is None), {})
    widest, least, ring = (row("example", "max_delta_theta"), row("example", "min_b"),
                           row("ring", "max_delta_theta"))

    def entries_ok(r):
        return bool(r.get("K")) and all(0 < v <= 50 for v in r["K"] + r["G"])
    lines = ["| target | measured | met |", "|---|---|---|"]
    v, t = widest.get("value", float("nan")), widest.get("time_s", float("nan"))
    lines.append(f"| the example, b free: certified real-loop box above 0.692, entries <= 50, "
                 f"within 2 minutes | {v:.6g} in {t:.1f} s (constant-theta limit "
                 f"{widest.get('constant_theta_limit', float('nan')):.4g}) | "
                 f"{bool(v > 0.692 and t <= 120 and entries_ok(widest))} |")
    v, t = least.get("value", float("nan")), least.get("time_s", float("nan"))
    lines.append(f"| the example, min_b at its own box (kappa_a = 0.001): certified b below 3.63 "
                 f"| {v:.6g} (paper's gains {least.get('start', float('nan')):.6g}) in "
                 f"{t:.1f} s | {bool(v < 3.63 and entries_ok(least))} |")
    t = ring.get("time_s", float("nan"))
    lines.append(f"| a ring of 1000 followers: co-design within 5 minutes | "
                 f"{ring.get('start', float('nan')):.4g} -> {ring.get('value', float('nan')):.4g}"
                 f" in {t:.0f} s | {bool(ring.get('success') and t <= 300)} |")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--row-timeout", type=float, default=900.0)
    parser.add_argument("--resume", action="store_true")
    args = parser.parse_args(argv)
    rows = read_rows(JOURNAL, args.resume)
    for network, N, objective, b_bound, limit in CASES:
        key = {"network": network, "N": N, "objective": objective, "b_bound": b_bound}
        if find_row(rows, key):
            continue
        t0 = time.perf_counter()
        r = dict(key, **run_in_fresh_process(codesign_row, network, N, objective, b_bound, limit,
                                             timeout=args.row_timeout))
        rows.append(r)
        write_rows(JOURNAL, rows)
        print(f"  {key}: {r.get('start')} -> {r.get('value')} in "
              f"{time.perf_counter() - t0:.1f} s {r.get('error', '')}", flush=True)
    key = {"network": "example", "N": 4, "objective": "front"}
    if not find_row(rows, key):
        rows.append(dict(key, **run_in_fresh_process(front_row, timeout=args.row_timeout)))
        write_rows(JOURNAL, rows)
        print(f"  front: {rows[-1].get('b')} {rows[-1].get('error', '')}", flush=True)
    front = next(r for r in rows if r["objective"] == "front")
    meta = run_meta()
    section = "\n".join([
        "## Gain co-design of the real loop", "",
        f"{meta['date']}; {meta['machine']}. `python benchmarks/{SCRIPT}`: `lmi_ptc.codesign` "
        "(docs/conventions.md §10) from the paper's gains K = (8, 9), G = (2, 2), every gain "
        "entry in (0, 50], every evaluation certified for the real loop by the eigenbasis "
        "method. \"paper's gains\" and \"co-designed\" are the certified box (b free) or least "
        "b; the time is the whole call (search, final certification, design).", "",
        "### Targets", "", targets(rows), "", "### Rows", "",
        table([r for r in rows if r["objective"] != "front"]), "",
        "### The example's trade-off front (least b against the box)", "", front_table(front)])
    print(section)
    save("codesign", section, meta, rows)
    replace_docs_section(SECTION, SCRIPT, section)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
