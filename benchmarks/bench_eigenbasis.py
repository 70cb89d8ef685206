"""The real loop certified in the Laplacian eigenbasis (method="eigenbasis"), against today's full
S-procedure and at scale.

Parts (``--part``, default all):

* ``agreement``: uniform boxes on paths, rings and stars of N in {4, 6, 8, 10, 12} followers and
  ten random connected graphs of 5 to 10 followers (a study's ``topology = "random"``; n = 2,
  the example's K, G, rho, T): the certified box as b -> infinity and the least b at
  kappa_a = 0.001 and half that box, by the full S-procedure (per-follower multipliers, one LMI
  of size 2nN + N) and by the eigenbasis method; their relative difference (target: at most
  1e-3, the eigenbasis never above the full form's least b by more).
* ``scale``: the certified real-loop box of paths, rings, stars and random geometric graphs of
  100, 1000 and 10^4 followers and of a path of 10^5 (every eigenvalue up to 2000 followers, an
  enclosure of the spectrum beyond), and ``design_real_loop`` (Theorems 3 and 4) for 1000
  followers: time and peak memory, each row in a fresh process.
* ``simulation``: the real-loop design of a ring (its box half the certified one) simulated on
  the linear chains at the box's two uniform corners and at a random corner (1000 followers),
  under the continuous adversary against its own V (100 followers; smoothed by
  ``smoothing=0.1``, within 10 % of the worst case, 1000 followers) and under the sampled one
  (``SampledAdversarialSensitivity``, held over tau steps of 0.01: 100 and 1000 followers):
  consensus before T and ``check_lyapunov_decrease()``.

Usage: python benchmarks/bench_eigenbasis.py [--part agreement|scale|simulation]
[--row-timeout 900]
Prints the tables, saves benchmarks/results/eigenbasis.{json,md} and replaces the eigenbasis
section of docs/benchmarks.md. Rows are journaled to benchmarks/results/eigenbasis_rows.jsonl as
they finish; ``--resume`` keeps those (an interrupted run loses no finished row).
"""

import argparse
import json
import resource
import time

import numpy as np
from _results import (RESULTS, find_row, read_rows, replace_docs_section, run_in_fresh_process,
                      run_meta, save, write_rows)

from lmi_ptc._results import markdown_cell

SECTION = "real loop in the eigenbasis"
SCRIPT = "bench_eigenbasis.py"
JOURNAL = RESULTS / "eigenbasis_rows.jsonl"
AGREEMENT_NS = (4, 6, 8, 10, 12)
SCALE_NS = (100, 1000, 10_000)
KAPPA_A = 0.001


def peak_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def random_geometric(N, seed=0):
    """A random geometric graph in the unit square, radius 1.6 sqrt(log N / N), made connected by
    a path through the points in x order (scipy cKDTree; sparse)."""
    import scipy.sparse as sp
    from scipy.spatial import cKDTree
    pts = np.random.default_rng(seed).random((N, 2))
    pairs = cKDTree(pts).query_pairs(1.6 * np.sqrt(np.log(N) / N), output_type="ndarray")
    order = np.argsort(pts[:, 0])
    chain = np.c_[order[:-1], order[1:]]
    ij = np.vstack([pairs, chain])
    A = sp.coo_matrix((np.ones(len(ij)), (ij[:, 0], ij[:, 1])), shape=(N, N)).tocsr()
    A = ((A + A.T) > 0).astype(float)
    A.setdiag(0.0)
    A.eliminate_zeros()
    return A


def problem(graph, N, seed=0, box=0.05):
    """n = 2, the example's K, G, rho and T, follower 1 pinned; ``"random"`` is a study's random
    connected graph (a spanning tree and each other edge with probability 0.3)."""
    from lmi_ptc import ConsensusProblem, Network
    from lmi_ptc.studies.rows import build_problem
    if graph == "random":
        base = problem("path", 4, box=box)
        return build_problem(base, {"N": N, "topology": "random", "seed": seed,
                                    "edge_probability": 0.3})
    net = (Network(random_geometric(N, seed), np.eye(1, N).ravel()) if graph == "geometric"
           else getattr(Network, graph)(N, pinned=(0,)))
    return ConsensusProblem(2, net, [8.0, 9.0], [2.0, 2.0], box, [1.8, 0.19], 2.0)


def agreement_row(graph, N, seed, method):
    """The certified uniform box (b -> infinity) and the least b at half the eigenbasis box."""
    from lmi_ptc.robust import certified_delta_theta
    pb = problem(graph, N, seed)
    certified_delta_theta(problem("path", 3), profile="uniform", model="real", method=method,
                          design=False)        # compile the SDPs
    t0 = time.perf_counter()
    cert = certified_delta_theta(pb, profile="uniform", model="real", method=method,
                                 design=False)
    t1 = time.perf_counter()
    box = 0.5 * cert.max_delta_theta if method == "eigenbasis" else None
    return {"certified": cert.max_delta_theta, "certified_s": t1 - t0, "sdps": len(cert.statuses),
            "box": box, "peak_mb": peak_mb()}


def least_b_row(graph, N, seed, method, box):
    from lmi_ptc.robust import min_b_gevp
    t0 = time.perf_counter()
    d = min_b_gevp(problem(graph, N, seed), delta_theta=box, kappa_a=KAPPA_A, model="real",
                   method=method, strict=False)
    return {"b": d.b, "b_certified": d.certified, "b_s": time.perf_counter() - t0,
            "peak_mb": peak_mb()}


def scale_row(graph, N, what):
    """The certified box (``what = "certified"``) or a design at half of it (``"theorem3"``,
    ``"theorem4"``), timed from the problem's construction."""
    from lmi_ptc import design_real_loop
    from lmi_ptc.robust import certified_delta_theta
    certified_delta_theta(problem("path", 3), profile="uniform", model="real", design=False)
    t0 = time.perf_counter()
    pb = problem(graph, N)
    t_problem = time.perf_counter() - t0
    cert = certified_delta_theta(pb, profile="uniform", model="real", design=False)
    out = {"problem_s": t_problem, "certified": cert.max_delta_theta,
           "spectrum": cert.spectrum.mode, "lower": cert.spectrum.lower,
           "upper": cert.spectrum.upper, "sdps": len(cert.statuses),
           "certified_s": time.perf_counter() - t0,
           "cert_pieces": None if cert.Pc_stability is None else len(cert.Pc_stability.pieces)}
    if what != "certified":
        box = 0.5 * cert.max_delta_theta
        t1 = time.perf_counter()
        practical = dict(t_f=1.98, delta=0.02, V0=1.0) if what == "theorem4" else {}
        # Theorem 4's (Kp) needs kappa_a > kappa_b T: about 4700 for the ring of 1000, whose
        # least b then exceeds B_MAX (its slow blocks decay at a rate ~ lambda_min); 1950 for the
        # geometric graph
        d = design_real_loop(pb.replace(delta_theta=box), kappa_a=KAPPA_A if what == "theorem3"
                             else 1e4, strict=False, **practical)
        out.update(design_s=time.perf_counter() - t1, b=d.b, kappa_b=d.kappa_b,
                   design_certified=d.certified, pieces=len(d.P.pieces) if d.P is not None
                   else None, failed=list(d.failed))
    out["peak_mb"] = peak_mb()
    return out


def simulation_row(N, which):
    """The ring's real-loop design simulated at a corner of its box or under the adversary."""
    from lmi_ptc import design_real_loop
    from lmi_ptc.robust import certified_delta_theta
    from lmi_ptc.simulation import (AdversarialSensitivity, ConstantSensitivity, IntegratorChain,
                                    SampledAdversarialSensitivity, simulate)
    pb = problem("ring", N)
    box = 0.5 * certified_delta_theta(pb, profile="uniform", model="real",
                                      design=False).max_delta_theta
    t0 = time.perf_counter()
    d = design_real_loop(pb.replace(delta_theta=box), kappa_a=KAPPA_A)
    t1 = time.perf_counter()
    dev = np.concatenate([[0.0], d.delta_theta])
    signs = np.concatenate([[0.0], np.random.default_rng(0).choice([-1.0, 1.0], size=N)])
    theta = {"corner+": ConstantSensitivity(1 + dev), "corner-": ConstantSensitivity(1 - dev),
             "random corner": ConstantSensitivity(1 + signs * dev),
             "adversarial": AdversarialSensitivity(),
             "adversarial, smoothed 0.1": AdversarialSensitivity(smoothing=0.1),
             "sampled adversary": SampledAdversarialSensitivity()}[which]
    x0 = np.vstack([np.zeros((1, 2)), np.c_[np.sin(np.arange(N)), np.cos(np.arange(N))]])
    r = simulate(d, IntegratorChain(2, N), x0=x0, theta=theta, t_end=pb.T, n_points=201)
    check = r.check_lyapunov_decrease()
    return {"box": box, "b": d.b, "design_certified": d.certified, "design_s": t1 - t0,
            "simulation_s": time.perf_counter() - t1, "method": r.info["method"].split(" (")[0],
            "restarts": r.info["n_restarts"], "success": r.success,
            "consensus": r.consensus, "lyapunov_ok": check.ok, "stop": r.stop_reason,
            "error_final": r.metrics.get("tracking_error_final"), "peak_mb": peak_mb()}


def run_simulation(rows, timeout):
    # the continuous adversary of 1000 followers does not finish (it chatters: item 6 of the
    # eigenbasis issue); smoothed (tanh, within 10 % of the worst case) it does, and the
    # sampled one restarts LSODA at each of its 1381 holds
    for N, which in ((1000, "corner+"), (1000, "corner-"), (1000, "random corner"),
                     (100, "adversarial"), (100, "sampled adversary"),
                     (1000, "sampled adversary"), (1000, "adversarial, smoothed 0.1")):
        key = {"part": "simulation", "graph": "ring", "N": N, "what": which}
        if find_row(rows, key):
            continue
        r = dict(key, **run_in_fresh_process(simulation_row, N, which, timeout=timeout))
        rows.append(r)
        write_rows(JOURNAL, rows)
        print(f"  {key}: consensus {r.get('consensus')}, Lyapunov {r.get('lyapunov_ok')}, "
              f"{r.get('simulation_s')} s {r.get('error', '')}", flush=True)


def refresh_eigenbasis_columns(row, timeout):
    """A journaled agreement row with its eigenbasis columns recomputed by today's code (the
    certified box, and the least b at the journaled half box ``eig_box``), the full
    S-procedure's kept: the eigenbasis method changed (affine pieces), the full forms did not."""
    graph, N, seed = row["graph"], row["N"], row["seed"]
    eig = run_in_fresh_process(agreement_row, graph, N, seed, "eigenbasis", timeout=timeout)
    if row.get("eig_box"):
        eig.update(run_in_fresh_process(least_b_row, graph, N, seed, "eigenbasis",
                                        row["eig_box"], timeout=timeout))
    for k in ("certified", "certified_s", "sdps", "b", "b_certified", "b_s", "error"):
        row.pop(f"eig_{k}", None)
        if k in eig:
            row[f"eig_{k}"] = eig[k]
    row["eig_refreshed"] = run_meta()["date"]


def run_agreement(rows, timeout, refresh=False):
    cases = [(g, N, 0) for g in ("path", "ring", "star") for N in AGREEMENT_NS]
    cases += [("random", 5 + s % 6, s) for s in range(10)]
    for graph, N, seed in cases:
        key = {"part": "agreement", "graph": graph, "N": N, "seed": seed}
        old = find_row(rows, key)
        if old and refresh:
            refresh_eigenbasis_columns(old, timeout)
            write_rows(JOURNAL, rows)
            print(f"  {key}: refreshed {old.get('eig_certified')} / "
                  f"{old.get('full_certified')}, b {old.get('eig_b')} / {old.get('full_b')}",
                  flush=True)
        if old:
            continue
        r = dict(key)
        eig = run_in_fresh_process(agreement_row, graph, N, seed, "eigenbasis", timeout=timeout)
        full = run_in_fresh_process(agreement_row, graph, N, seed, "s-procedure",
                                    timeout=timeout)
        r.update({f"eig_{k}": v for k, v in eig.items()})
        r.update({f"full_{k}": v for k, v in full.items()})
        box = eig.get("box")
        if box:
            for method, tag in (("eigenbasis", "eig"), ("s-procedure", "full")):
                res = run_in_fresh_process(least_b_row, graph, N, seed, method, box,
                                           timeout=timeout)
                r.update({f"{tag}_{k}": v for k, v in res.items()})
        rows.append(r)
        write_rows(JOURNAL, rows)
        print(f"  {key}: {r.get('eig_certified')} / {r.get('full_certified')}, b "
              f"{r.get('eig_b')} / {r.get('full_b')}", flush=True)


def run_scale(rows, timeout):
    cases = [(g, N, "certified") for N in SCALE_NS for g in ("path", "ring", "star", "geometric")]
    cases += [("path", 100_000, "certified"), ("ring", 1000, "theorem3"),
              ("ring", 1000, "theorem4"), ("geometric", 1000, "theorem3"),
              ("geometric", 1000, "theorem4"), ("ring", 10_000, "theorem3"),
              ("path", 10_000, "theorem3")]
    for graph, N, what in cases:
        key = {"part": "scale", "graph": graph, "N": N, "what": what}
        if find_row(rows, key):
            continue
        r = dict(key, **run_in_fresh_process(scale_row, graph, N, what, timeout=timeout))
        rows.append(r)
        write_rows(JOURNAL, rows)
        print(f"  {key}: {r.get('certified')} in {r.get('certified_s')} s, "
              f"{r.get('peak_mb')} MB {r.get('error', '')}", flush=True)


def _rel(a, b):
    if a is None or b is None or not (np.isfinite(a) and np.isfinite(b)) or b == 0:
        return float("nan")
    return (a - b) / b


def _cell(x, spec=".4g"):
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "-"
    return markdown_cell(format(x, spec) if isinstance(x, (int, float)) else str(x))


def _table(rows, part, columns):
    """The Markdown table of the rows of ``part``: ``columns`` are ``(title, alignment, cell)``
    with ``cell(row)`` the cell's text."""
    head = "| " + " | ".join(c[0] for c in columns) + " |"
    rule = "|" + "|".join("---:" if c[1] == "r" else "---" for c in columns) + "|"
    body = ["| " + " | ".join(c[2](r) for c in columns) + " |" for r in rows
            if r["part"] == part]
    return "\n".join([head, rule, *body])


def _key(name):
    return lambda r: markdown_cell(str(r.get(name, "")))


def _num(name, spec=".4g"):
    return lambda r: _cell(r.get(name), spec)


def _error(r):
    return markdown_cell(r.get("error", ""))


AGREEMENT_COLUMNS = [
    ("graph", "l", _key("graph")), ("N", "r", _key("N")), ("seed", "r", _key("seed")),
    ("full S-procedure", "r", _num("full_certified")), ("eigenbasis", "r", _num("eig_certified")),
    ("rel. diff", "r", lambda r: _cell(_rel(r.get("eig_certified"), r.get("full_certified")),
                                       ".1e")),
    ("full (s)", "r", _num("full_certified_s", ".2f")),
    ("eigenbasis (s)", "r", _num("eig_certified_s", ".2f")), ("half box", "r", _num("eig_box")),
    ("least b, full", "r", _num("full_b")), ("least b, eigenbasis", "r", _num("eig_b")),
    ("rel. diff", "r", lambda r: _cell(_rel(r.get("eig_b"), r.get("full_b")), ".1e")),
    ("full (s)", "r", _num("full_b_s", ".1f")), ("eigenbasis (s)", "r", _num("eig_b_s", ".2f"))]
SCALE_COLUMNS = [
    ("graph", "l", _key("graph")), ("N", "r", _key("N")), ("what", "l", _key("what")),
    ("spectrum", "l", _num("spectrum")),
    ("[lower, upper]", "l", lambda r: f"[{r['lower']:.3g}, {r['upper']:.3g}]"
     if r.get("lower") is not None else "-"),
    ("certified box", "r", _num("certified")), ("SDPs", "r", _num("sdps")),
    ("its pieces", "r", _num("cert_pieces")),
    ("problem (s)", "r", _num("problem_s", ".2f")),
    ("certified (s)", "r", _num("certified_s", ".2f")),
    ("design (s)", "r", _num("design_s", ".2f")), ("b", "r", _num("b")),
    ("pieces", "r", _num("pieces")), ("peak MB", "r", _num("peak_mb", ".0f")),
    ("error", "l", _error)]
SIMULATION_COLUMNS = [
    ("graph", "l", _key("graph")), ("N", "r", _key("N")), ("theta", "l", _key("what")),
    ("box", "r", _num("box")), ("b", "r", _num("b")), ("design (s)", "r", _num("design_s", ".1f")),
    ("simulation (s)", "r", _num("simulation_s", ".1f")), ("method", "l", _key("method")),
    ("restarts", "r", _key("restarts")), ("consensus", "l", _key("consensus")),
    ("Lyapunov check", "l", _key("lyapunov_ok")),
    ("final error", "r", _num("error_final", ".2e")), ("peak MB", "r", _num("peak_mb", ".0f")),
    ("error", "l", _error)]


def targets(rows):
    agree = [r for r in rows if r["part"] == "agreement"]
    worst = max((abs(_rel(r.get("eig_certified"), r.get("full_certified"))) for r in agree),
                default=float("nan"))
    worst_b = max((_rel(r.get("eig_b"), r.get("full_b")) for r in agree
                   if np.isfinite(_rel(r.get("eig_b"), r.get("full_b")))), default=float("nan"))

    def scale(graph, N, what="certified"):
        return find_row(rows, {"part": "scale", "graph": graph, "N": N, "what": what}) or {}

    def line(text, value, ok):
        return f"| {text} | {value} | {ok} |"

    def certified_in(N, graphs, seconds):
        rows_ = [scale(g, N) for g in graphs]
        t = max(r.get("certified_s", np.inf) for r in rows_)
        ok = t <= seconds and all(r.get("certified", 0) > 0 for r in rows_)
        return ", ".join(f"{g} {r.get('certified_s', float('nan')):.1f} s" for g, r in
                         zip(graphs, rows_)), bool(ok)
    p5 = scale("path", 100_000)
    d3, d4 = scale("ring", 1000, "theorem3"), scale("geometric", 1000, "theorem4")
    lines = ["| target | measured | met |", "|---|---|---|",
             line("uniform boxes, N <= 12: certified box equal to the full S-procedure's "
                  "(rel. 1e-3)", f"worst {worst:.1e}", bool(worst <= 1e-3)),
             line("least b at kappa_a = 0.001 never above the full S-procedure's by more than "
                  "1e-3", f"worst {worst_b:+.1e}", bool(worst_b <= 1e-3)),
             line("certified box (> 0), 1000 followers <= 10 s",
                  *certified_in(1000, ("ring", "path", "geometric"), 10)),
             line("certified box (> 0), 10^4 followers <= 60 s",
                  *certified_in(10_000, ("ring", "path", "geometric", "star"), 60)),
             line("path of 10^5: certified box > 0 within 300 s and 8 GB (far below its lowest "
                  "block's limit: docs/conventions.md §9)",
                  f"{p5.get('certified', float('nan')):.3g} in "
                  f"{p5.get('certified_s', float('nan')):.0f} s, "
                  f"{p5.get('peak_mb', float('nan')):.0f} MB",
                  bool(p5.get("certified", 0) > 0 and p5.get("certified_s", np.inf) <= 300 and
                       p5.get("peak_mb", np.inf) <= 8192)),
             line("design_real_loop, 1000 followers, Theorem 3 (ring) / 4 (geometric) certified "
                  "within 30 s and 2 GB",
                  f"{d3.get('design_s', float('nan')):.1f} s / "
                  f"{d4.get('design_s', float('nan')):.1f} s, "
                  f"{max(d3.get('peak_mb', np.nan), d4.get('peak_mb', np.nan)):.0f} MB",
                  bool(d3.get("design_certified") and d4.get("design_certified") and
                       max(d3.get("design_s", np.inf), d4.get("design_s", np.inf)) <= 30 and
                       max(d3.get("peak_mb", np.inf), d4.get("peak_mb", np.inf)) <= 2048))]
    study = RESULTS / "study.json"   # benchmarks/bench_study.py: its real-loop measures use this
    if study.exists():
        t = json.loads(study.read_text())["rows"][0]["time_s"]
        lines.append(line("the study of 200 configurations with every certified measure "
                          "(bench_study.py) <= 60 s", f"{t:.1f} s", bool(t <= 60)))
    return "\n".join(lines)


def refreshed_note(rows):
    """What ``--refresh-eigenbasis`` recomputed, if it ran."""
    dates = sorted({r["eig_refreshed"][:10] for r in rows if r.get("eig_refreshed")})
    if not dates:
        return ""
    return (f" The agreement rows' eigenbasis columns were recomputed on {', '.join(dates)} "
            "(affine pieces, docs/conventions.md §9), the least b at the half box of the first "
            "run; the full S-procedure's columns are from the first run.")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", choices=("agreement", "scale", "simulation"), default=None)
    parser.add_argument("--row-timeout", type=float, default=900.0)
    parser.add_argument("--resume", action="store_true")
    parser.add_argument("--refresh-eigenbasis", action="store_true",
                        help="with --resume: recompute the eigenbasis columns of the journaled "
                             "rows (the agreement part's certified box and least b; every scale "
                             "and simulation row), keeping the full S-procedure's")
    args = parser.parse_args(argv)
    rows = read_rows(JOURNAL, args.resume)
    if args.refresh_eigenbasis:
        rows[:] = [r for r in rows if r["part"] == "agreement" or
                   (args.part is not None and r["part"] != args.part)]
    if args.part in (None, "agreement"):
        run_agreement(rows, args.row_timeout, args.refresh_eigenbasis)
    if args.part in (None, "scale"):
        run_scale(rows, args.row_timeout)
    if args.part in (None, "simulation"):
        run_simulation(rows, args.row_timeout)
    meta = run_meta()
    section = "\n".join([
        "## The real loop in the Laplacian eigenbasis", "",
        f"{meta['date']}; {meta['machine']}. `python benchmarks/{SCRIPT}`: the eigenbasis method "
        "(docs/conventions.md §9) against the full S-procedure on uniform boxes, and at scale. "
        "Each row runs in a fresh process (its peak memory is its own); times are warm (a first "
        "call on a path of 3 compiles the SDPs)." + refreshed_note(rows), "", "### Targets", "",
        targets(rows), "",
        "### Agreement with the full S-procedure (real loop, uniform box)", "",
        _table(rows, "agreement", AGREEMENT_COLUMNS), "", "### At scale", "",
        _table(rows, "scale", SCALE_COLUMNS), "", "### Simulation of a ring's real-loop design",
        "", _table(rows, "simulation", SIMULATION_COLUMNS)])
    print(section)
    save("eigenbasis", section, meta, rows)
    replace_docs_section(SECTION, SCRIPT, section)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
