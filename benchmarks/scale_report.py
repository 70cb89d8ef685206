"""The report of the scale benchmark: Markdown tables of its rows, the issue's targets, the notes.

``bench_scale.py`` calls :func:`report`; the notes (prose with the measured numbers, kept up to
date by hand when the rows are re-measured) live in ``docs/benchmarks_notes.md``.
"""

from pathlib import Path

import numpy as np

from lmi_ptc._results import format_table

from scale_rows import C1, KAPPA_A, SYMBOLIC_PENCILS, default_atol, integrators

NOTES = Path(__file__).resolve().parent.parent / "docs" / "benchmarks_notes.md"


def markdown_table(rows, cols, title):
    # Markdown cells escaped (format_table): a header such as 1/|Pc Ag|_F or an error message
    # holds a "|"
    table = format_table([c for c, _, _ in cols],
                         [[fmt(r.get(k)) if r.get(k) is not None else "-" for _, k, fmt in cols]
                          for r in rows], markdown=True)
    return f"## {title}\n\n{table}\n"


def targets(rows):
    """The issue's targets against the measured rows (missing rows say so)."""
    def find(**kw):
        for r in rows:
            if all(r.get(k) == v for k, v in kw.items()):
                return r
        return {}

    out = ["## Targets", "", "| target | measured | met |", "|---|---|---|"]
    for graph in ("ring", "path"):
        r = find(table="design", N=1000, graph=graph)
        if r and "error" not in r:
            out.append(f"| N = 1000 {graph}: full design <= 30 s and 4 GB | {r['time_s']:.1f} s, "
                       f"{r['peak_mb'] / 1024:.2f} GB | {r['time_s'] <= 30 and r['peak_mb'] <= 4096} |")
        elif r:
            out.append(f"| N = 1000 {graph}: full design <= 30 s and 4 GB | {r['error']} | False |")
    for graph in ("path", "ring"):
        dec, full = find(table="synthesis", N=40, graph=graph, method="decomposed"), \
            find(table="synthesis", N=40, graph=graph, method="full")
        if dec and full and "error" not in dec and "error" not in full:
            sp = full["time_s"] / dec["time_s"]
            rel = abs(full["objective_value"] - dec["objective_value"]) / dec["objective_value"]
            out.append(f"| N = 40 {graph}: decomposed >= 100x faster than the full SDP, equal objective | "
                       f"{sp:.0f}x, objective rel. diff {rel:.1e} | {sp >= 100 and rel <= 1e-6} |")
    for r in rows:
        if r.get("table") == "constants" and r.get("N", 0) >= 100 and "error" not in r:
            out.append(f"| N = {r['N']} {r['graph']}: all constants and certificates of Theorem 3 together within "
                       f"3x of one raw eigh of size nN | "
                       f"{r['ratio']:.1f}x ({r['time_s']:.3f} s vs {r['eigh_floor_s']:.4f} s) | {r['ratio'] <= 3} |")
    for r in rows:
        if r.get("table") == "pencils" and "error" not in r:
            said = "; ".join(f"{p['pencil']} {p['ratio']:.1f}x" + ("" if p["certified"] else " (not certified)")
                             if "ratio" in p else f"{p['pencil']}: refused" for p in r["pencils"])
            met = all(p.get("ratio", np.inf) <= 3 and p["certified"] for p in r["pencils"])
            out.append(f"| N = {r['N']} {r['graph']}: each dense pencil of the design, as full matrices through "
                       f"threshold, certified within 3x of one raw eigh of its size | {said} | {met} |")
    sym = [r for r in rows if r.get("table") == "symbolic" and "error" not in r]
    for r in rows:
        if r.get("table") == "symbolic" and "error" in r:
            out.append(f"| paper example, {r['pencil']}: symbolic det | {r['error']} (toolbox: milliseconds) | "
                       "symbolic did not finish |")
    all_sym = [r for r in rows if r.get("table") == "symbolic"]
    if sym and len(all_sym) == len(SYMBOLIC_PENCILS):
        t_sym = sum(r["symbolic_s"] if "error" not in r else r["time_s"] for r in all_sym)
        t_tool = sum(r["toolbox_s"] for r in sym) * len(all_sym) / len(sym)
        bound = ">= " if len(sym) < len(all_sym) else ""
        out.append(f"| paper example, the {len(all_sym)} pencils together: >= 1000x faster than symbolic det | "
                   f"{bound}{t_sym / t_tool:.0f}x ({bound}{t_sym:.0f} s vs {t_tool * 1e3:.2f} ms; unfinished "
                   f"symbolic pencils counted at their time limit) | {t_sym / t_tool >= 1000} |")
    if sym:
        worst = min(r["speedup"] for r in sym)
        diff = max(r["rel_diff"] for r in sym)
        out.append(f"| paper example, each finished pencil: >= 1000x faster than symbolic det, same values | "
                   f"least speedup {worst:.0f}x, "
                   f"largest rel. diff {diff:.1e} | {worst >= 1000 and diff <= 1e-6} |")
    for graph in ("ring", "path"):
        for integrator in integrators():
            for mode in ("uniform", "rate-scaled"):
                r = find(table="simulation", N=1000, graph=graph, atol_mode=mode, integrator=integrator)
                if r:
                    measured = f"{r['time_s']:.1f} s" + (f" ({r['error']})" if "error" in r else "")
                    label = "LSODA" if integrator == "auto" else integrator
                    out.append(f"| simulation, 1000 followers ({graph}), practical protocol, 0-5 s, {label}, "
                               f"{mode} atol: <= 60 s | {measured} | {'error' not in r and r['time_s'] <= 60} |")
    return "\n".join(out) + "\n"



def report(rows, graphs, ns, meta):
    """The Markdown text of docs/benchmarks.md from the rows."""
    f3 = lambda x: f"{x:.3g}"
    f4 = lambda x: f"{x:.4f}"
    syn = [r for r in rows if r["table"] == "synthesis"]
    by = {(r["N"], r["graph"], r["method"]): r for r in syn}
    syn_rows = []
    for graph in graphs:
        for N in ns:
            dec, full, lyap = (by.get((N, graph, m), {}) for m in ("decomposed", "full", "lyapunov"))
            ok = lambda r: "error" not in r and r
            syn_rows.append({
                "N": N, "graph": graph, "dec_s": dec.get("time_s") if ok(dec) else None,
                "dec_obj": dec.get("objective_value"), "full_s": full.get("time_s") if ok(full) else None,
                "full_obj": full.get("objective_value"),
                "speedup": full["time_s"] / dec["time_s"] if ok(full) and ok(dec) else None,
                "obj_rel_diff": (abs(full["objective_value"] - dec["objective_value"]) / dec["objective_value"]
                                 if ok(full) and ok(dec) else None),
                "lyap_s": lyap.get("time_s") if ok(lyap) else None, "lyap_obj": lyap.get("objective_value"),
                "peak_mb": max([r["peak_mb"] for r in (dec, full, lyap) if ok(r)] or [float("nan")]),
                "error": "; ".join(f"{m}: {r['error']}" for m, r in zip(("decomposed", "full", "lyapunov"),
                                                                      (dec, full, lyap)) if "error" in r) or None})
    md = [f"# lmi_ptc benchmarks\n\n{meta['date']}; {meta['machine']}; Python {meta['python']}, "
          f"numpy {meta['numpy']}. Problems: n = 2, K = [8, 9], G = [2, 2], follower 1 pinned, "
          f"c1 = {C1}, kappa_a = {KAPPA_A}, objective 'allowable' (min ||Pc Ag||_F), margin 0.1. "
          "Times are wall-clock seconds of one warm call (constants, pencils and the eigh floors: the least of "
          "three calls, after an idle pause); peak memory is the max RSS of a fresh process running that row.\n"]
    md.append(markdown_table(syn_rows, [("N", "N", str), ("graph", "graph", str), ("decomposed (s)", "dec_s", f4),
                             ("objective", "dec_obj", f3), ("full SDP (s)", "full_s", f4),
                             ("objective", "full_obj", f3), ("full / decomposed", "speedup", f3),
                             ("objective rel. diff", "obj_rel_diff", f3),
                             ("Lyapunov (s)", "lyap_s", f4), ("objective", "lyap_obj", f3),
                             ("peak MB", "peak_mb", f3), ("not finished", "error", str)],
                  "Synthesis of (58)"))
    md.append(markdown_table([r for r in rows if r["table"] == "constants"],
                  [("N", "N", str), ("graph", "graph", str), ("constants (s)", "time_s", f4),
                   ("raw eigh (s)", "eigh_floor_s", f4), ("ratio", "ratio", f3),
                   ("failed", "failed", lambda x: ", ".join(x) or "-"),
                   ("peak MB", "peak_mb", f3), ("not finished", "error", str)],
                  "Pencil constants and certificates (from a given synthesis) vs one raw eigh of size nN"))
    pencil_rows = [dict(p, N=r["N"], graph=r["graph"]) for r in rows if r["table"] == "pencils" and "error" not in r
                   for p in r["pencils"]] + [r for r in rows if r["table"] == "pencils" and "error" in r]
    md.append(markdown_table(pencil_rows,
                  [("N", "N", str), ("graph", "graph", str), ("pencil", "pencil", str), ("size", "size", str),
                   ("threshold (s)", "time_s", f4), ("raw eigh (s)", "eigh_floor_s", f4), ("ratio", "ratio", f3),
                   ("residual", "residual", f3), ("certified", "certified", str),
                   ("rel. diff to the design", "design_rel_diff", f3), ("not finished", "error", str)],
                  "Each dense pencil of the design, as full matrices, through the public threshold "
                  "(value and certificate) vs one raw eigh of its size"))
    md.append(markdown_table([r for r in rows if r["table"] == "design"],
                  [("N", "N", str), ("graph", "graph", str), ("design (s)", "time_s", f4),
                   ("of which synthesis (s)", "synthesis_s", f4), ("certified", "certified", str),
                   ("failed", "failed", lambda x: ", ".join(x) or "-"),
                   ("max residual of the others", "max_residual", f3),
                   ("1/|Pc Ag|_F", "delta_theta_bound", f3),
                   ("peak MB", "peak_mb", f3), ("not finished", "error", str)],
                  "Whole Theorem 3 design (synthesis, every constant, every certificate)"))
    md.append(markdown_table([r for r in rows if r["table"] == "symbolic"],
                  [("pencil", "pencil", str), ("symbolic value", "symbolic_value", lambda x: f"{x:.10g}"),
                   ("real roots", "n_real_roots", str),
                   ("toolbox value", "toolbox_value", lambda x: f"{x:.10g}"), ("rel. diff", "rel_diff", f3),
                   ("symbolic (s)", "symbolic_s", f4), ("toolbox (s)", "toolbox_s", lambda x: f"{x:.2e}"),
                   ("speedup", "speedup", lambda x: f"{x:.0f}"), ("not finished", "error", str)],
                  "Paper example: symbolic det(Q1 - s Q2) (sympy) vs the toolbox"))
    sims = [r for r in rows if r["table"] == "simulation"]
    if sims:
        md.append(markdown_table(sims, [("N", "N", str), ("graph", "graph", str), ("atol", "atol_mode", str),
                             ("t_end", "t_end", f3),
                             ("time (s)", "time_s", f4), ("b", "b", f3), ("integrator", "method", str),
                             ("f evals", "nfev", str), ("in rhs and Jacobian (s)", "model_s", f3),
                             ("outside them, per f eval (us)", "own_us", lambda x: f"{x:.0f}"),
                             ("peak MB", "peak_mb", f3), ("not finished", "error", str)],
                      f"Simulation, practical protocol (rtol 1e-6; atol {default_atol():g} on every state, or "
                      f"rate-scaled: {default_atol():g} (b/T)^(j-1) on the j-th state of every agent)"))
    acc = [r for r in rows if r["table"] == "accuracy"]
    if acc:
        f2 = lambda x: f"{x:.2e}"
        md.append(markdown_table(acc, [("N", "N", str), ("graph", "graph", str), ("b", "b", f3),
                            ("max abs x_k1", "x1_scale", f2), ("max abs x_k2", "x2_scale", f2),
                            ("uniform: x_k1 error", "uniform_x1_err", f2),
                            ("uniform: x_k2 error", "uniform_x2_err", f2), ("uniform (s)", "uniform_s", f4),
                            ("rate-scaled: x_k1 error", "rate-scaled_x1_err", f2),
                            ("rate-scaled: x_k2 error", "rate-scaled_x2_err", f2),
                            ("rate-scaled (s)", "rate-scaled_s", f4),
                            ("CVODE rate-scaled: x_k1 error", "cvode_x1_err", f2),
                            ("CVODE rate-scaled: x_k2 error", "cvode_x2_err", f2),
                            ("CVODE rate-scaled (s)", "cvode_s", f4), ("not finished", "error", str)],
                      "Simulation accuracy: largest error over samples and followers against a reference run "
                      "(rtol 1e-10, atol 1e-15)"))
    md.insert(1, targets(rows))
    md.append(NOTES.read_text())
    return "\n".join(md)
