"""Conservatism of the sensitivity bounds (docs/conventions.md §5.2) and the S-procedure at N = 20.

Prints, and saves as Markdown and JSON under ``benchmarks/results/``:

1. the conservatism table of the paper's example (:func:`lmi_ptc.robust.conservatism_table`) for a
   uniform delta_theta profile (the direction of the paper's ``max_k delta_theta_k`` bounds) and for
   the example's own profile ``|kappa_k| = (0.08, 0.09, 0.08, 0.09)``, with the full direct designs at
   the certified scale and the least b at the example's own sensitivity (:func:`min_b_gevp`) against
   the pencil b of Theorem 3;
2. the S-procedure on a path of N = 20 followers (n = 2, the example's K, G, rho), timed: the
   certified sensitivity with its design, next to the pencil bounds and a sampled constant-theta
   limit.

Usage::

    python benchmarks/conservatism_table.py [--rtol 1e-4] [--n20-rtol 1e-2,1e-3] [--skip-n20] [--out DIR]
"""

import argparse
import os
import platform
import time


from lmi_ptc import ConsensusProblem, Network, design_output_feedback, to_json
from lmi_ptc.examples import PAPER, paper_problem
from lmi_ptc.robust import (PUBLISHED_BOUND, ConservatismRow, certified_delta_theta, conservatism_table,
                         min_b_gevp)
from lmi_ptc.synthesis import lyapunov_equation_pair

HERE = os.path.dirname(os.path.abspath(__file__))


def _cell(text):
    return str(text).replace("|", "\\|")


def markdown_table(rows):
    lines = ["| quantity | kind | error system | max_k delta_theta_k | / 0.1015 | reference |",
             "|---|---|---|---:|---:|---|"]
    for r in rows:
        lines.append(f"| {_cell(r.quantity)} | {r.kind} | {r.model} | {r.max_delta_theta:.5f} | "
                     f"{r.ratio_to_published:.3f} | {_cell(r.reference)} |")
    return "\n".join(lines)


def design_summary(label, cert):
    d = cert.design
    return {
        "label": label, "model": cert.model, "method": cert.method,
        "certified_max_delta_theta": cert.max_delta_theta,
        "not_certified_at": cert.max_delta_theta_upper, "design_max_delta_theta": cert.design_max_delta_theta,
        "b": cert.b, "kappa_b": cert.kappa_b, "kappa_b_tilde": d.kappa_b_tilde if d else float("nan"),
        "gamma": d.gamma if d else float("nan"), "design_certified": bool(d and d.certified),
        "sdp_solves": len(cert.statuses), "statuses": sorted({s.status for s in cert.statuses}),
        "wall_time_s": cert.wall_time,
    }


def paper_section(rtol):
    problem = paper_problem()
    c1, kappa_a = PAPER["c1"], PAPER["kappa_a"]
    out = {"tables": {}, "designs": [], "b_at_example_sensitivity": {}}
    md = ["## Paper example (N = 4, n = 2)", ""]
    for label, profile in (("uniform profile", "uniform"), ("example profile (0.08, 0.09, 0.08, 0.09)", None)):
        t0 = time.perf_counter()
        rows = conservatism_table(problem, c1=c1, kappa_a=kappa_a, profile=profile, rtol=rtol)
        elapsed = time.perf_counter() - t0
        out["tables"][label] = {"rows": [r.to_dict() for r in rows], "wall_time_s": elapsed}
        md += [f"### {label}", "", markdown_table(rows), "", f"({elapsed:.1f} s)", ""]
        print(f"\n== paper example, {label} ({elapsed:.1f} s)")
        print(markdown_table(rows))
        for model, method in (("paper", "vertices"), ("paper", "s-procedure"),
                              ("real", "s-procedure")):
            cert = certified_delta_theta(problem, method=method, profile=profile, kappa_a=kappa_a,
                                         rtol=rtol, model=model)
            out["designs"].append(design_summary(label, cert))
    md += ["### Full direct designs at the certified scale", "",
           "(33): the Schur construction, P0t = gamma P0; the real loop: its quadratic-stability "
           "certificate P itself.", "",
           "| profile | error system | method | certified | design at | b | kappa_b | SDPs | s |",
           "|---|---|---|---:|---:|---:|---:|---:|---:|"]
    print("\n== full direct designs at the certified scale")
    for s in out["designs"]:
        line = (f"| {s['label']} | {s['model']} | {s['method']} | {s['certified_max_delta_theta']:.5f} | "
                f"{s['design_max_delta_theta']:.5f} | {s['b']:.4g} | {s['kappa_b']:.4g} | {s['sdp_solves']} | "
                f"{s['wall_time_s']:.1f} |")
        md.append(line)
        print(line)
    md.append("")

    # b at the example's own sensitivity: the GEVP against the pencil (b) of Theorem 3
    Pc, P0 = lyapunov_equation_pair(problem, 2.0 / c1, 1.0)
    pencil_eq = design_output_feedback(problem, c1=c1, kappa_a=kappa_a, Pc=Pc, P0=P0, strict=False)
    pencil_sdp = design_output_feedback(problem, c1=c1, kappa_a=kappa_a)
    rows_b = [("pencil (b), (58) with equality", pencil_eq.b_pencil, pencil_eq.certified, pencil_eq.kappa_b, 0.0),
              ("pencil (b), SDP Pc (margin 0.1)", pencil_sdp.b, pencil_sdp.certified, pencil_sdp.kappa_b, 0.0)]
    for model, method in (("paper", "vertices"), ("paper", "s-procedure"), ("real", "s-procedure")):
        t0 = time.perf_counter()
        g = min_b_gevp(problem, method=method, kappa_a=kappa_a, strict=False, model=model)
        rows_b.append((f"direct LMI GEVP of the {model} error system ({method})", g.b, g.certified,
                       g.kappa_b, time.perf_counter() - t0))
    md += ["### b at the example's sensitivity delta_theta = (0.08, 0.09, 0.08, 0.09)", "",
           "| design | b | certified | kappa_b | s |", "|---|---:|---|---:|---:|"]
    print("\n== b at the example's sensitivity")
    for name, b, ok, kb, secs in rows_b:
        line = f"| {name} | {b:.4f} | {ok} | {kb:.4g} | {secs:.1f} |"
        md.append(line)
        print(line)
        out["b_at_example_sensitivity"][name] = {"b": b, "certified": bool(ok), "kappa_b": kb, "wall_time_s": secs}
    md.append("")
    return out, md


def n20_section(rtols):
    N = 20
    problem = ConsensusProblem(n=2, network=Network.path(N), K=PAPER["K"], G=PAPER["G"], delta_theta=0.05,
                               rho=PAPER["rho"], T=PAPER["t_f"] + PAPER["delta"])
    runs, md = [], [f"## S-procedure, path of N = {N} followers, n = 2", ""]
    for rtol in rtols:
        t0 = time.perf_counter()
        cert = certified_delta_theta(problem, method="s-procedure", rtol=rtol)
        elapsed = time.perf_counter() - t0
        clarabel = sum(s.solve_time for s in cert.statuses)
        summary = design_summary("uniform profile", cert)
        summary.update(wall_time_s=elapsed, clarabel_time_s=clarabel, rtol=rtol, lmi_size=cert.lmi_size)
        runs.append({"summary": summary, "log": [s.to_dict() for s in cert.log], "cert": cert})
        text = (f"rtol {rtol:g}: certified max delta_theta {cert.max_delta_theta:.6f} (not certified at "
                f"{cert.max_delta_theta_upper:.6f}) with {len(cert.statuses)} SDPs of size {cert.lmi_size} in "
                f"**{elapsed:.1f} s** (Clarabel's own time {clarabel:.1f} s); design at "
                f"{cert.design_max_delta_theta:.6f}: b = {cert.b:.4g}, kappa_b = {cert.kappa_b:.4g}, "
                f"certified {bool(cert.design and cert.design.certified)}")
        print(f"\n== path of N = {N}, S-procedure: {text}")
        md += [text, "", "| trial scale | certified | status | extended to | Clarabel s |",
               "|---:|---|---|---:|---:|"]
        for s in cert.log:
            md.append(f"| {s.value:.6g} | {s.certified} | {s.status} | {s.extended_to:.6g} | {s.solve_time:.1f} |")
        md.append("")
    finest = min(runs, key=lambda r: r["summary"]["rtol"])["cert"]
    rows = list(conservatism_table(problem, profile="uniform", methods=()))
    at = next(i for i, r in enumerate(rows) if r.quantity == "constant-theta vertex limit of (33)")
    rows.insert(at, ConservatismRow("direct LMI of (33) (s-procedure)", "direct LMI", finest.max_delta_theta,
                                    finest.max_delta_theta / PUBLISHED_BOUND, "(33), docs/conventions.md §5.2",
                                    f"rtol {min(rtols):g}"))
    print(markdown_table(rows))
    md += ["### Bounds for N = 20 (uniform profile)", "", markdown_table(rows), ""]
    for r in runs:
        del r["cert"]
    return {"rows": [r.to_dict() for r in rows], "runs": runs}, md


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rtol", type=float, default=1e-4, help="scale bracket, paper example")
    parser.add_argument("--n20-rtol", default="1e-2,1e-3", help="scale brackets, N = 20 (comma-separated)")
    parser.add_argument("--skip-n20", action="store_true")
    parser.add_argument("--out", default=os.path.join(HERE, "results"))
    args = parser.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    result = {"machine": {"python": platform.python_version(), "platform": platform.platform(),
                          "cpus": os.cpu_count()},
              "published_bound": PUBLISHED_BOUND}
    paper, md = paper_section(args.rtol)
    result["paper"] = paper
    md = ["# Conservatism of the sensitivity bounds (docs/conventions.md §5.2)", "",
          "All bounds as max_k delta_theta_k; ratios to the paper's published 1/|Pc Ag| = 0.1015. "
          "A constant-theta vertex limit shown as 1 means that every vertex stays Hurwitz up to "
          "delta_theta = 1 to the digits shown (at theta_k = 0 a follower reads nothing of its "
          "output and stability is lost).", ""] + md
    if not args.skip_n20:
        n20, md20 = n20_section([float(x) for x in args.n20_rtol.split(",")])
        result["n20"] = n20
        md += md20
    with open(os.path.join(args.out, "conservatism_table.json"), "w") as fh:
        fh.write(to_json(result))
    with open(os.path.join(args.out, "conservatism_table.md"), "w") as fh:
        fh.write("\n".join(md) + "\n")
    print(f"\nsaved {args.out}/conservatism_table.md and .json")


if __name__ == "__main__":
    main()
