"""Benchmark suite for scale (issue "Scale to a thousand agents").

Tables over N (n = 2, path and ring graphs, follower 0 pinned):

* synthesis of (58): decomposed vs the full SDP (N <= 40) vs the Lyapunov equations,
  objective values side by side;
* pencil constants (every constant and certificate, Pc and P0 given) against the floor of one raw
  ``scipy.linalg.eigh`` (eigenvalues only) of a symmetric nN x nN matrix;
* the whole design (synthesis, every constant, every certificate);
* the paper's way of computing sigma — symbolic ``solve(det(Q1 - s Q2))`` (sympy) — against the
  toolbox on the paper example;
* simulation time against N (when ``lmi_ptc.simulate`` is available);
* peak memory (max RSS) of each row, each row run in a fresh process.

Usage::

    python benchmarks/bench_scale.py                 # everything, N up to 1000 (several minutes)
    python benchmarks/bench_scale.py --max-n 100     # quicker

Prints Markdown tables and saves ``benchmarks/results/scale.{json,md}`` and ``docs/benchmarks.md``.
"""

import argparse
import concurrent.futures as cf
import json
import multiprocessing as mp
import platform
import resource
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
DOCS = HERE.parent / "docs"
NS = (4, 10, 20, 40, 100, 300, 1000)
FULL_SDP_MAX_N = 40
C1, KAPPA_A = 0.9, 0.001


def _problem(N, graph):
    from lmi_ptc import ConsensusProblem, Network
    net = getattr(Network, graph)(N, pinned=(0,))
    return ConsensusProblem(2, net, [8.0, 9.0], [2.0, 2.0], 1e-3, [1.8, 0.19], 2.0)


def _peak_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _row_synthesis(N, graph, method):
    from lmi_ptc import synthesize_output_feedback
    pb = _problem(N, graph)
    synthesize_output_feedback(_problem(4, graph), c1=C1, method=method)  # compile the block SDPs
    t0 = time.perf_counter()
    r = synthesize_output_feedback(pb, c1=C1, method=method, objective="allowable")
    dt = time.perf_counter() - t0
    return {"table": "synthesis", "N": N, "graph": graph, "method": method, "time_s": dt,
            "objective_value": r.objective_value, "status": r.status, "blocks": len(r.solves),
            "peak_mb": _peak_mb()}


def _row_constants(N, graph):
    import scipy.linalg as sla
    from lmi_ptc import design_output_feedback, synthesize_output_feedback
    pb = _problem(N, graph)
    s = synthesize_output_feedback(pb, c1=C1)
    design_output_feedback(pb, c1=C1, kappa_a=KAPPA_A, synthesis=s, strict=False)  # warm
    t0 = time.perf_counter()
    d = design_output_feedback(pb, c1=C1, kappa_a=KAPPA_A, synthesis=s, strict=False)
    dt = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    X = rng.standard_normal((pb.nN, pb.nN))
    M = X + X.T
    t0 = time.perf_counter()
    sla.eigh(M, eigvals_only=True)
    floor = time.perf_counter() - t0
    return {"table": "constants", "N": N, "graph": graph, "time_s": dt, "eigh_floor_s": floor,
            "ratio": dt / floor, "certified": d.certified, "failed": list(d.failed), "c": d.c, "b": d.b,
            "peak_mb": _peak_mb()}


def _row_design(N, graph):
    from lmi_ptc import design_output_feedback
    pb = _problem(N, graph)
    design_output_feedback(_problem(4, graph), c1=C1, kappa_a=KAPPA_A, strict=False)
    t0 = time.perf_counter()
    d = design_output_feedback(pb, c1=C1, kappa_a=KAPPA_A, strict=False)
    dt = time.perf_counter() - t0
    return {"table": "design", "N": N, "graph": graph, "time_s": dt, "synthesis_s": d.synthesis.wall_time,
            "certified": d.certified, "failed": list(d.failed),
            "max_residual": max(v for v in d.certificates.values() if np.isfinite(v)),
            "delta_theta_bound": d.delta_theta_bound, "peak_mb": _peak_mb()}


def _row_symbolic():
    import sympy as sp
    from lmi_ptc import design_output_feedback
    from lmi_ptc.examples import paper_problem
    from lmi_ptc.model import he
    from lmi_ptc.pencil import sigma_max, sigma_min
    pb = paper_problem()
    d = design_output_feedback(pb, c1=C1, kappa_a=KAPPA_A)
    HcA, H0A = he(d.Pc @ pb.Ac), he(d.P0 @ pb.A0)
    I = np.eye(pb.nN)
    pencils = {
        "delta_Ac (59-A)": (HcA, np.diag(np.diag(HcA)), "min"),
        "delta_A0 (59-A)": (H0A, np.diag(np.diag(H0A)), "min"),
        "b, eps block (b)": (he(d.P0 @ pb.D) + KAPPA_A * d.P0, -C1 * H0A, "max"),
        "b, eta block (b)": (he(d.Pc @ pb.D) + KAPPA_A * d.Pc, -(C1 * HcA + 2 * I), "max"),
    }
    rows = []
    s = sp.symbols("s")
    for name, (Q1, Q2, which) in pencils.items():
        t0 = time.perf_counter()
        poly = sp.Poly((sp.Matrix(Q1) - s * sp.Matrix(Q2)).det(method="berkowitz"), s)
        roots = [complex(r) for r in poly.nroots(n=15, maxsteps=200)]
        # A multiple root (delta_Ac = 1 is 8-fold) comes back from the polynomial as a
        # cluster of complex roots: take real parts, and report the largest imaginary part.
        real = [r.real for r in roots]
        sym_value = max(real) if which == "max" else min(real)
        imag = max(abs(r.imag) for r in roots)
        t_sym = time.perf_counter() - t0
        fn = sigma_max if which == "max" else sigma_min
        fn(Q1, Q2)
        t0 = time.perf_counter()
        reps = 200
        for _ in range(reps):
            value = fn(Q1, Q2)
        t_tool = (time.perf_counter() - t0) / reps
        rows.append({"table": "symbolic", "pencil": name, "symbolic_value": sym_value, "toolbox_value": value,
                     "max_imag_root": imag,
                     "rel_diff": abs(sym_value - value) / abs(value), "symbolic_s": t_sym, "toolbox_s": t_tool,
                     "speedup": t_sym / t_tool, "peak_mb": _peak_mb()})
    return rows


def _row_simulation(N, graph):
    from lmi_ptc import design_practical
    from lmi_ptc.simulate import benchmark_row
    pb = _problem(N, graph)
    d = design_practical(pb, c1=C1, kappa_a=KAPPA_A, t_f=1.98, delta=0.02, strict=False)
    row = benchmark_row(d, t_end=5.0)
    row["graph"] = graph
    return row


def _run(fn, *args):
    """Run one row in a fresh process so that its peak memory is its own."""
    ctx = mp.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=1, mp_context=ctx) as ex:
        return ex.submit(fn, *args).result()


def _md(rows, cols, title):
    out = [f"### {title}", "", "| " + " | ".join(c for c, _, _ in cols) + " |",
           "|" + "---|" * len(cols)]
    for r in rows:
        out.append("| " + " | ".join(fmt(r.get(k)) if r.get(k) is not None else "-" for _, k, fmt in cols) + " |")
    return "\n".join(out) + "\n"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-n", type=int, default=max(NS))
    parser.add_argument("--graphs", default="path,ring")
    args = parser.parse_args(argv)
    ns = [N for N in NS if N <= args.max_n]
    graphs = args.graphs.split(",")
    rows = []
    for graph in graphs:
        for N in ns:
            for method in ("decomposed", "full", "lyapunov"):
                if method == "full" and N > FULL_SDP_MAX_N:
                    continue
                rows.append(_run(_row_synthesis, N, graph, method))
            rows.append(_run(_row_constants, N, graph))
            rows.append(_run(_row_design, N, graph))
            sim = _run(_row_simulation, N, graph)
            if sim is not None:
                rows.append(sim)
    rows.extend(_run(_row_symbolic))
    f3 = lambda x: f"{x:.3g}"
    f4 = lambda x: f"{x:.4f}"
    meta = {"date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "machine": f"{platform.machine()}, {mp.cpu_count()} cores, {platform.platform()}",
            "python": platform.python_version(), "numpy": np.__version__}
    syn = [r for r in rows if r["table"] == "synthesis"]
    by = {(r["N"], r["graph"], r["method"]): r for r in syn}
    syn_rows = []
    for graph in graphs:
        for N in ns:
            dec, full, lyap = (by.get((N, graph, m)) for m in ("decomposed", "full", "lyapunov"))
            syn_rows.append({"N": N, "graph": graph, "dec_s": dec["time_s"], "dec_obj": dec["objective_value"],
                             "full_s": full["time_s"] if full else None,
                             "full_obj": full["objective_value"] if full else None,
                             "speedup": full["time_s"] / dec["time_s"] if full else None,
                             "lyap_s": lyap["time_s"], "lyap_obj": lyap["objective_value"],
                             "peak_mb": max(r["peak_mb"] for r in (dec, full, lyap) if r)})
    md = [f"# lmi_ptc benchmarks\n\n{meta['date']}; {meta['machine']}; Python {meta['python']}, "
          f"numpy {meta['numpy']}. Problems: n = 2, K = [8, 9], G = [2, 2], follower 0 pinned, "
          f"c1 = {C1}, kappa_a = {KAPPA_A}, objective 'allowable' (min ||Pc Ag||_F), margin 0.1. "
          "Times are wall-clock seconds of one warm call; peak memory is the max RSS of a fresh process "
          "running that row.\n"]
    md.append(_md(syn_rows, [("N", "N", str), ("graph", "graph", str), ("decomposed (s)", "dec_s", f4),
                             ("objective", "dec_obj", f3), ("full SDP (s)", "full_s", f4),
                             ("objective", "full_obj", f3), ("full / decomposed", "speedup", f3),
                             ("Lyapunov (s)", "lyap_s", f4), ("objective", "lyap_obj", f3),
                             ("peak MB", "peak_mb", f3)],
                  "Synthesis of (58)"))
    md.append(_md([r for r in rows if r["table"] == "constants"],
                  [("N", "N", str), ("graph", "graph", str), ("constants (s)", "time_s", f4),
                   ("raw eigh (s)", "eigh_floor_s", f4), ("ratio", "ratio", f3), ("certified", "certified", str),
                   ("peak MB", "peak_mb", f3)],
                  "Pencil constants and certificates (from a given synthesis) vs one raw eigh of size nN"))
    md.append(_md([r for r in rows if r["table"] == "design"],
                  [("N", "N", str), ("graph", "graph", str), ("design (s)", "time_s", f4),
                   ("of which synthesis (s)", "synthesis_s", f4), ("certified", "certified", str),
                   ("failed", "failed", lambda x: ", ".join(x) or "-"), ("1/|Pc Ag|_F", "delta_theta_bound", f3),
                   ("peak MB", "peak_mb", f3)],
                  "Whole Theorem 3 design (synthesis, every constant, every certificate)"))
    md.append(_md([r for r in rows if r["table"] == "symbolic"],
                  [("pencil", "pencil", str), ("symbolic value", "symbolic_value", lambda x: f"{x:.10g}"),
                   ("toolbox value", "toolbox_value", lambda x: f"{x:.10g}"), ("rel. diff", "rel_diff", f3),
                   ("symbolic (s)", "symbolic_s", f4), ("toolbox (s)", "toolbox_s", lambda x: f"{x:.2e}"),
                   ("speedup", "speedup", lambda x: f"{x:.0f}")],
                  "Paper example: symbolic det(Q1 - s Q2) (sympy) vs the toolbox"))
    sims = [r for r in rows if r["table"] == "simulation"]
    if sims:
        md.append(_md(sims, [("N", "N", str), ("graph", "graph", str), ("t_end", "t_end", f3),
                             ("time (s)", "time_s", f4), ("peak MB", "peak_mb", f3)],
                      "Simulation, practical protocol"))
    text = "\n".join(md)
    print(text)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "scale.md").write_text(text)
    (RESULTS / "scale.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=2, default=str))
    DOCS.mkdir(exist_ok=True)
    (DOCS / "benchmarks.md").write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
