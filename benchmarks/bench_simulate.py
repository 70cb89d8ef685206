"""Speed of lmi_ptc.simulate() against the issue's targets.

Cases (the real closed loop in original coordinates, robot manipulators (model-robot),
the leader at rest at the origin, theta_k = 1 + kappa_k |sin(10 t)|):

* ``paper-practical``  the paper's example, practical protocol (alpha0-t), 0..10 s, target <= 0.5 s;
  also with BDF and Radau for comparison (no target);
* ``paper-theorem3``   Theorem 3, (observer)+(32), to T - 1e-6 T (no target);
* ``paper-theorem2``   Theorem 2, (u_k_1), to T - 1e-6 T (no target);
* ``ring-200``         200 followers on a ring (follower 1 pinned), practical protocol, 0..5 s, target <= 20 s;
* ``ring-1000``        (``--stretch``) 1000 followers, 0..5 s, target <= 60 s.

Only ``simulate`` is timed (it includes the V, dV/dtau post-processing); the design's own time is
reported in a separate column. The ring designs come from ``design_practical`` (SDP synthesis of
(58)); when that synthesis raises ``SolverError`` they fall back to Pc, P0 from the Lyapunov
equations ``c1 He(Pc Ac) = -(2 + mu) I``, ``He(P0 A0) = -(1 + mu) I`` (the "route" column).

Usage::

    python benchmarks/bench_simulate.py              # paper cases and ring-200 (~1-2 min)
    python benchmarks/bench_simulate.py --stretch    # also ring-1000 (its design alone takes minutes)

Prints a Markdown table and saves ``benchmarks/results/simulate.{json,md}``.
"""

import argparse
import multiprocessing as mp
import resource
import statistics
import time
from pathlib import Path

import numpy as np

from lmi_ptc._results import format_table

from _results import run_meta, save

HERE = Path(__file__).resolve().parent
C1, KAPPA_A, T_F, DELTA = 0.9, 0.001, 1.98, 0.02


def _ring_design(N, delta_theta):
    from lmi_ptc import ConsensusProblem, Network, design_practical
    from lmi_ptc.exceptions import SolverError
    from lmi_ptc.examples import PAPER
    from lmi_ptc.synthesis import lyapunov_equation_pair
    from lmi_ptc.tolerances import DEFAULT_MARGIN

    pb = ConsensusProblem(n=2, network=Network.ring(N, pinned=(0,)), K=PAPER["K"], G=PAPER["G"],
                          delta_theta=delta_theta, rho=PAPER["rho"], T=T_F + DELTA)
    t0 = time.perf_counter()
    try:
        d = design_practical(pb, c1=C1, kappa_a=KAPPA_A, t_f=T_F, delta=DELTA, strict=False)
        route = "SDP (58)"
    except SolverError as exc:
        Pc, P0 = lyapunov_equation_pair(pb, (2.0 + DEFAULT_MARGIN) / C1, 1.0 + DEFAULT_MARGIN)
        d = design_practical(pb, c1=C1, kappa_a=KAPPA_A, t_f=T_F, delta=DELTA, Pc=Pc, P0=P0, strict=False)
        route = f"Lyapunov equations (SDP: {type(exc).__name__})"
    return d, time.perf_counter() - t0, route


def _ring_case(N, t_end, seed=0):
    from lmi_ptc.examples import PAPER
    from lmi_ptc.simulation import SinusoidalSensitivity, robot_manipulators

    dth = 0.01
    d, t_design, route = _ring_design(N, dth)
    rng = np.random.default_rng(seed)
    x0 = np.zeros((N + 1, 2))
    x0[1:] = rng.uniform(-4.0, 4.0, size=(N, 2))
    plant = robot_manipulators(**{k: np.resize(np.asarray(PAPER[k], dtype=float), N + 1) for k in "JBhm"})
    theta = SinusoidalSensitivity(np.concatenate([[0.0], rng.uniform(-1.0, 1.0, N) * dth]))
    return d, plant, x0, theta, t_design, route


def _time_run(design, plant, x0, theta, t_end, repeat, **kw):
    from lmi_ptc.simulation import simulate

    times, res = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = simulate(design, plant, x0=x0, theta=theta, t_end=t_end, **kw)
        times.append(time.perf_counter() - t0)
    return res, times


def _row(case, target, design, res, times, t_design, route, note=""):
    m = res.metrics
    return {
        "case": case, "N": design.problem.N, "n": design.problem.n, "protocol": res.protocol,
        "t_end": float(res.info["t_end"]), "t_stop": res.t_stop,
        "stop_reason": res.stop_reason, "time_s": min(times), "time_median_s": statistics.median(times),
        "repeats": len(times), "target_s": target,
        "meets_target": None if target is None else bool(min(times) <= target),
        "method": res.info["method"], "n_steps": res.info.get("n_steps"), "nfev": res.info["nfev"],
        "njev": res.info["njev"], "n_samples": int(res.t.size), "b": design.b,
        "design_s": t_design, "design_route": route, "design_certified": bool(design.certified),
        "tracking_error_initial": m["tracking_error_initial"], "tracking_error_at_tf": m["tracking_error_at_tf"],
        "tracking_error_final": m["tracking_error_final"], "peak_abs_u": m["peak_abs_u"],
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, "note": note,
    }


def _paper_rows(repeat):
    from lmi_ptc import design_output_feedback, design_practical, design_state_feedback
    from lmi_ptc.examples import paper_initial_state, paper_problem
    from lmi_ptc.simulation import paper_sensitivity, robot_manipulators

    pb, x0, plant, theta = paper_problem(), paper_initial_state(), robot_manipulators(), paper_sensitivity()
    rows = []
    t0 = time.perf_counter()
    d4 = design_practical(pb, c1=C1, kappa_a=KAPPA_A, t_f=T_F, delta=DELTA, x0=x0, strict=False)
    t4 = time.perf_counter() - t0
    _time_run(d4, plant, x0, theta, 10.0, 1)  # warm-up (imports, caches)
    for method, target in (("auto", 0.5), ("BDF", None), ("Radau", None)):
        res, times = _time_run(d4, plant, x0, theta, 10.0, repeat, method=method)
        rows.append(_row("paper-practical" + ("" if method == "auto" else f" ({method})"), target, d4, res, times,
                         t4, "SDP (58)", "(Kp) fails for kappa_a = 0.001: not certified"))
    t0 = time.perf_counter()
    d3 = design_output_feedback(pb, c1=C1, kappa_a=KAPPA_A)
    t3 = time.perf_counter() - t0
    res, times = _time_run(d3, plant, x0, theta, 2.0, repeat)
    rows.append(_row("paper-theorem3", None, d3, res, times, t3, "SDP (58)", "stops at T - 1e-6 T"))
    t0 = time.perf_counter()
    d2 = design_state_feedback(pb, kappa_0=1.0)
    t2 = time.perf_counter() - t0
    res, times = _time_run(d2, plant, x0, None, 2.0, repeat)
    rows.append(_row("paper-theorem2", None, d2, res, times, t2, "SDP (17)", "stops at T - 1e-6 T"))
    return rows


def _ring_row(N, t_end, target):
    d, plant, x0, theta, t_design, route = _ring_case(N, t_end)
    res, times = _time_run(d, plant, x0, theta, t_end, 1)
    note = f"b = {d.b:.3g}; not certified ({', '.join(d.failed)})" if not d.certified else f"b = {d.b:.3g}"
    return _row(f"ring-{N}", target, d, res, times, t_design, route, note)


def _in_fresh_process(fn, *args):
    """Run one case in a fresh process, so that its peak memory is its own."""
    import concurrent.futures as cf

    with cf.ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn")) as ex:
        return ex.submit(fn, *args).result()


def _fmt(v):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "NO"
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def markdown(rows, meta):
    cols = [("case", "case"), ("N", "N"), ("protocol", "protocol"), ("t_stop", "t_stop"),
            ("stop_reason", "stop"), ("time_s", "time (s)"), ("target_s", "target (s)"),
            ("meets_target", "meets"), ("method", "integrator"), ("n_steps", "steps"), ("nfev", "f evals"),
            ("n_samples", "samples"), ("design_s", "design (s)"), ("tracking_error_final", "final error"),
            ("peak_abs_u", "peak |u|"), ("peak_rss_mb", "peak MB")]
    out = ["# lmi_ptc.simulation benchmarks", "",
           f"{meta['date']}; {meta['machine']}; Python {meta['python']}, numpy {meta['numpy']}, "
           f"scipy {meta['scipy']}. Times are wall-clock seconds of `simulate` (best of the repeats; the "
           f"design is timed separately). Robot manipulators, leader at rest at the origin, "
           f"theta_k = 1 + kappa_k |sin(10 t)|.", "",
           # Markdown cells escaped: "peak |u|" holds a "|"
           format_table([h for _, h in cols], [[_fmt(r.get(k)) for k, _ in cols] for r in rows],
                        markdown=True)]
    out.append("")
    for r in rows:
        if r.get("note") or "Lyapunov" in r.get("design_route", ""):
            out.append(f"* {r['case']}: design route {r['design_route']}; {r['note']}")
    return "\n".join(out) + "\n"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stretch", action="store_true", help="also 1000 followers (slow design)")
    parser.add_argument("--skip-ring", action="store_true", help="only the paper cases")
    parser.add_argument("--repeat", type=int, default=3, help="repeats of the paper cases (best is reported)")
    args = parser.parse_args(argv)
    rows = _in_fresh_process(_paper_rows, args.repeat)
    if not args.skip_ring:
        rows.append(_in_fresh_process(_ring_row, 200, 5.0, 20.0))
    if args.stretch:
        rows.append(_in_fresh_process(_ring_row, 1000, 5.0, 60.0))
    meta = run_meta()
    text = markdown(rows, meta)
    print(text)
    save("simulate", text, meta, rows)
    missed = [r["case"] for r in rows if r["meets_target"] is False]
    if missed:
        print("targets missed: " + ", ".join(missed))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
