"""The robust LMIs of both error systems, timed: the paper's (33) and the real closed loop,
each with its vertex form and its S-procedure form.

For n = 2 paths and rings of N in {4, 6, 8, 12, 20} followers (the example's K, G, rho, T) and
n = 3 at N = 6: the largest uniform delta_theta certified by the direct robust LMI
(``certified_delta_theta(..., profile="uniform", model=..., method=...)``, bisection included,
design excluded), its wall time, the LMI's size and number of SDPs, and the least b (the GEVP,
``min_b_gevp``) at half the certified box. Each part of a row (the certified box, the GEVP)
runs in a fresh process with its own time limit; the vertex forms are built for at most 12
uncertain followers.

Targets (issue "Certify the loop that actually runs"): the example's real-loop certified max
delta_theta, bisection included, <= 5 s warm; N = 8, n = 2 with the S-procedure <= 60 s.

Usage: python benchmarks/bench_robust.py [--max-n 20] [--row-timeout 300]
Prints a table, saves benchmarks/results/robust.{json,md} and replaces the robust-LMI section
of docs/benchmarks.md.
"""

import argparse
import time

from _results import replace_docs_section, run_in_fresh_process, run_meta, save

from lmi_ptc._results import markdown_cell

SECTION, SCRIPT = "robust LMIs", "bench_robust.py"
NS = (4, 6, 8, 12, 20)
CASES = [(2, graph, N) for graph in ("path", "ring") for N in NS] + [(3, "path", 6), (3, "ring", 6)]
FORMS = [(model, method) for model in ("paper", "real") for method in ("vertices", "s-procedure")]


def problem(n, graph, N):
    from lmi_ptc import ConsensusProblem, Network
    K, G, rho = (([8.0, 9.0], [2.0, 2.0], [1.8, 0.19]) if n == 2 else
                 ([1.0, 6.0, 6.0], [3.0, 3.0, 1.0], [0.5, 0.1, 0.1]))
    return ConsensusProblem(n, getattr(Network, graph)(N, pinned=(0,)), K, G, 0.05, rho, 2.0)


def certified_part(n, graph, N, model, method):
    """The certified uniform box (timed warm: a first call at N = 4 compiles the SDPs)."""
    from lmi_ptc.robust import certified_delta_theta
    certified_delta_theta(problem(n, graph, 4), profile="uniform", model=model, method=method,
                          design=False)
    t0 = time.perf_counter()
    cert = certified_delta_theta(problem(n, graph, N), profile="uniform", model=model,
                                 method=method, design=False)
    return {"certified_max_delta_theta": cert.max_delta_theta, "converged": cert.converged,
            "sdps": len(cert.statuses), "lmi_size": cert.lmi_size, "n_vertices": cert.n_vertices,
            "time_s": time.perf_counter() - t0}


def gevp_part(n, graph, N, model, method, box):
    """The least b (GEVP) at the uniform box ``box``."""
    from lmi_ptc.robust import min_b_gevp
    t0 = time.perf_counter()
    g = min_b_gevp(problem(n, graph, N), delta_theta=box, model=model, method=method,
                   strict=False)
    return {"gevp_box": box, "least_b": g.b, "gevp_certified": g.certified,
            "gevp_s": time.perf_counter() - t0, "gevp_sdps": len(g.log)}


def row(n, graph, N, model, method, timeout):
    """One row: the certified box and the GEVP at half of it, each in a fresh process with its
    own time limit (a GEVP that does not finish keeps the certified box)."""
    key = {"n": n, "graph": graph, "N": N, "model": model, "method": method}
    cert = run_in_fresh_process(certified_part, n, graph, N, model, method, timeout=timeout)
    out = dict(key, **cert)
    if "error" in cert:
        return out
    gevp = run_in_fresh_process(gevp_part, n, graph, N, model, method,
                                0.5 * cert["certified_max_delta_theta"], timeout=timeout)
    if "error" in gevp:
        out.update(error=f"GEVP: {gevp['error']}")
    else:
        out.update(gevp)
    return out


def _fmt(x, spec):
    return "-" if x is None else format(x, spec)


def table(rows):
    lines = ["| n | graph | N | error system | form | certified max dtheta | SDPs | LMI size "
             "| vertices | time (s) | least b at half the box | GEVP (s) | not finished |",
             "|---|---|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        lines.append(
            f"| {r['n']} | {r['graph']} | {r['N']} | {r['model']} | {r['method']} | "
            f"{_fmt(r.get('certified_max_delta_theta'), '.4f')} | {r.get('sdps', '-')} | "
            f"{r.get('lmi_size', '-')} | {r.get('n_vertices', '-')} | "
            f"{_fmt(r.get('time_s'), '.2f')} | {_fmt(r.get('least_b'), '.4g')} | "
            f"{_fmt(r.get('gevp_s'), '.2f')} | {markdown_cell(r.get('error', ''))} |")
    return "\n".join(lines)


def targets(rows):
    def find(**kw):
        return next((r for r in rows if all(r.get(k) == v for k, v in kw.items())), {})
    out = ["| target | measured | met |", "|---|---|---|"]
    r = find(n=2, graph="path", N=4, model="real", method="s-procedure")
    if "time_s" in r:
        out.append(f"| paper example (path of 4), real loop, certified max delta_theta <= 5 s warm "
                   f"| {r['time_s']:.2f} s ({r['certified_max_delta_theta']:.4f}) | "
                   f"{r['time_s'] <= 5} |")
    for graph in ("path", "ring"):
        for model in ("paper", "real"):
            r = find(n=2, graph=graph, N=8, model=model, method="s-procedure")
            if r:
                measured = f"{r['time_s']:.1f} s" if "time_s" in r else r.get("error", "")
                out.append(f"| N = 8 {graph}, n = 2, {model}, S-procedure <= 60 s | {measured} | "
                           f"{'time_s' in r and r['time_s'] <= 60} |")
    return "\n".join(out)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-n", type=int, default=max(NS))
    parser.add_argument("--row-timeout", type=float, default=120.0,
                        help="seconds for each part of a row (certified box, GEVP)")
    args = parser.parse_args(argv)
    rows = []
    for n, graph, N in CASES:
        if N > args.max_n:
            continue
        for model, method in FORMS:
            key = {"n": n, "graph": graph, "N": N, "model": model, "method": method}
            if method == "vertices" and N > 12:
                rows.append(dict(key, error="vertex form not built beyond 12 uncertain followers"))
                continue
            r = row(n, graph, N, model, method, args.row_timeout)
            rows.append(r)
            print(f"  {key}: {r.get('time_s', float('nan')):.3g} s {r.get('error', '')}",
                  flush=True)
    meta = run_meta()
    section = "\n".join([
        "## Robust LMIs of both error systems", "",
        f"{meta['date']}; {meta['machine']}. `python benchmarks/bench_robust.py`: the largest "
        "uniform delta_theta certified by the direct robust LMI (bisection to relative width "
        "1e-4, warm, design excluded) of the paper's error system (33) and of the real closed "
        "loop, each in vertex and S-procedure form, and the least b (GEVP) at half that box. The "
        "real loop's LMIs are 2nN-sized (its eps block depends on theta); (33)'s reduce to the "
        "nN-sized etahat block. Rows that did not finish within the time limit say so.", "",
        "### Targets", "", targets(rows), "", table(rows)])
    print(section)
    save("robust", section, meta, rows)
    replace_docs_section(SECTION, SCRIPT, section)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
