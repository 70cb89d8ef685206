"""Benchmark suite for scale (issue "Scale to a thousand agents").

Tables over N (n = 2, path and ring graphs, follower 0 pinned):

* synthesis of (58): decomposed vs the full SDP (N <= 40) vs the Lyapunov equations,
  objective values side by side;
* pencil constants (every constant and certificate, Pc and P0 given) against the floor of one raw
  ``scipy.linalg.eigh`` (eigenvalues only) of a symmetric nN x nN matrix;
* each dense pencil of the design, as full matrices through the public ``threshold`` (value and
  certificate), against one raw eigh of its own size (N >= 100);
* the whole design (synthesis, every constant, every certificate);
* the paper's way of computing sigma — symbolic ``solve(det(Q1 - s Q2))`` (sympy) — against the
  toolbox on the paper example;
* simulation time against N, with the default integrator (ODEPACK's LSODA) and, when the optional
  scikit-sundae is installed (``bench`` extra), SUNDIALS CVODE, and their accuracy against a
  tight reference run;
* peak memory (max RSS) of each row, each row run in a fresh process.

Usage::

    python benchmarks/bench_scale.py                 # everything, N up to 1000 (several minutes)
    python benchmarks/bench_scale.py --max-n 100     # quicker

Prints Markdown tables and saves ``benchmarks/results/scale.{json,md}`` and ``docs/benchmarks.md``.
"""

import argparse
import json
import multiprocessing as mp
import resource
import time
from pathlib import Path

import numpy as np

from _results import RESULTS, run_meta, save

HERE = Path(__file__).resolve().parent
DOCS = HERE.parent / "docs"
NS = (4, 10, 20, 40, 100, 300, 1000)
FULL_SDP_MAX_N = 40
PENCILS_MIN_N = 100       # the target "pencil constants within 3x of one raw eigh at N >= 100"
ACCURACY_NS = (10, 100)   # simulation accuracy against a tight reference run (seconds at N = 100)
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


#: Timed sections (constants, pencils, the eigh floor) begin after this idle pause: numpy's and
#: scipy's OpenBLAS pools each keep spinning for a while after a call and slow the other's next
#: calls (see the notes); without it a floor measured right after numpy work came out 13x too slow.
_IDLE_S = 0.5


def _best_of(fn, repeats=3):
    """(least wall time over ``repeats`` calls, last result): timeit's rule, robust to BLAS
    thread wake-ups on a shared machine."""
    best, out = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def _eigh_floor(m):
    """The floor: least wall time of one raw ``scipy.linalg.eigh`` (eigenvalues only) of a seeded
    random symmetric m x m matrix (the caller pauses first, see _IDLE_S)."""
    import scipy.linalg as sla
    X = np.random.default_rng(0).standard_normal((m, m))
    M = X + X.T
    return _best_of(lambda: sla.eigh(M, eigvals_only=True))[0]


def _row_constants(N, graph):
    from lmi_ptc import design_output_feedback, synthesize_output_feedback
    pb = _problem(N, graph)
    s = synthesize_output_feedback(pb, c1=C1)
    design_output_feedback(pb, c1=C1, kappa_a=KAPPA_A, synthesis=s, strict=False)  # warm
    time.sleep(_IDLE_S)
    dt, d = _best_of(lambda: design_output_feedback(pb, c1=C1, kappa_a=KAPPA_A, synthesis=s, strict=False))
    time.sleep(_IDLE_S)
    floor = _eigh_floor(pb.nN)
    return {"table": "constants", "N": N, "graph": graph, "time_s": dt, "eigh_floor_s": floor,
            "ratio": dt / floor, "certified": d.certified, "failed": list(d.failed), "c": d.c, "b": d.b,
            "peak_mb": _peak_mb()}


PENCILS = ("(59-A) delta_Ac", "(Matrix-C) c", "(Matrix-b) eta block", "(Matrix-K) eta block")


def _design_pencils(pb, d):
    """The dense pencils of a Theorem 3 design as full matrices, (name, Q1, Q2, q2_scale, the
    design's value of that constant or None): what a user would hand to ``threshold``. (Matrix-C)
    and (Matrix-b) come from the design module's own constructions of them."""
    from lmi_ptc.design import _MatrixB, _matrix_c_parts, _matrix_c_pencil
    from lmi_ptc.model import he
    HcA, H0A = he(pb.times_Ac(d.Pc)), he(d.P0 @ pb.A0)
    parts = _matrix_c_parts(pb, pb.times_Ag_columns(d.Pc), np.diagonal(H0A), np.diagonal(HcA), d.delta_A0,
                            d.delta_Ac, C1)
    mb = _MatrixB(pb, d.Pc, d.P0, C1, KAPPA_A, None, HcA, H0A)
    return [(PENCILS[0], HcA, np.diag(np.diagonal(HcA)), None, d.delta_Ac),
            (PENCILS[1], *_matrix_c_pencil(pb.n, *parts), None, d.c),
            (PENCILS[2], *mb.pencil(1, mb.Qb2), None),
            (PENCILS[3], d.kappa_b_tilde * np.diag(np.diagonal(d.Pc)), d.Pc, None, None)]


def _row_pencils(N, graph):
    """Each dense pencil of the design, as full matrices, through the public ``threshold`` (value
    and certificate) against one raw eigh of the pencil's own size."""
    from lmi_ptc import design_output_feedback, synthesize_output_feedback
    from lmi_ptc.exceptions import PencilError
    from lmi_ptc.pencil import threshold
    pb = _problem(N, graph)
    d = design_output_feedback(pb, c1=C1, kappa_a=KAPPA_A, synthesis=synthesize_output_feedback(pb, c1=C1),
                               strict=False)
    pencils = _design_pencils(pb, d)
    time.sleep(_IDLE_S)
    out = []
    for name, Q1, Q2, q2_scale, design_value in pencils:
        fn = lambda: threshold(Q1, Q2, q2_scale=q2_scale)
        row = {"pencil": name, "size": Q1.shape[0]}
        try:
            fn()
        except PencilError as exc:   # recorded, not hidden: the public routine refused this pencil
            out.append(dict(row, error=f"PencilError: {exc}"))
            continue
        dt, t = _best_of(fn)
        out.append(dict(row, time_s=dt, value=t.value, residual=t.residual, certified=t.certified,
                        design_rel_diff=(abs(t.value - design_value) / abs(design_value)
                                         if design_value else None)))
    time.sleep(_IDLE_S)
    floors = {m: _eigh_floor(m) for m in sorted({r["size"] for r in out})}
    for r in out:
        r["eigh_floor_s"] = floors[r["size"]]
        if "time_s" in r:
            r["ratio"] = r["time_s"] / floors[r["size"]]
    return {"table": "pencils", "N": N, "graph": graph, "pencils": out,
            "time_s": sum(r.get("time_s", 0.0) for r in out), "peak_mb": _peak_mb()}


def _row_design(N, graph):
    from lmi_ptc import design_output_feedback
    pb = _problem(N, graph)
    design_output_feedback(_problem(4, graph), c1=C1, kappa_a=KAPPA_A, strict=False)
    t0 = time.perf_counter()
    d = design_output_feedback(pb, c1=C1, kappa_a=KAPPA_A, strict=False)
    dt = time.perf_counter() - t0
    return {"table": "design", "N": N, "graph": graph, "time_s": dt, "synthesis_s": d.synthesis.wall_time,
            "certified": d.certified, "failed": list(d.failed),
            "max_residual": max(v for k, v in d.certificates.items() if k not in d.failed),
            "delta_theta_bound": d.delta_theta_bound, "peak_mb": _peak_mb()}


SYMBOLIC_PENCILS = ("delta_Ac (59-A)", "delta_A0 (59-A)", "b, eps block (b)", "b, eta block (b)")


def _row_symbolic(name):
    """One pencil of the paper example the paper's way: ``det(Q1 - s Q2)`` symbolically (sympy,
    exact rationals: the binary values of the floats) and its real roots (``real_roots``, exact
    isolation, so the 8-fold root delta = 1 of a Lyapunov design stays real), against the toolbox."""
    import sympy as sp
    from lmi_ptc import design_output_feedback
    from lmi_ptc.examples import paper_problem
    from lmi_ptc.model import he
    from lmi_ptc.pencil import sigma_max, sigma_min
    pb = paper_problem()
    d = design_output_feedback(pb, c1=C1, kappa_a=KAPPA_A)
    HcA, H0A = he(d.Pc @ pb.Ac), he(d.P0 @ pb.A0)
    I = np.eye(pb.nN)
    Q1, Q2, which = {
        "delta_Ac (59-A)": (HcA, np.diag(np.diag(HcA)), "min"),
        "delta_A0 (59-A)": (H0A, np.diag(np.diag(H0A)), "min"),
        "b, eps block (b)": (he(d.P0 @ pb.D) + KAPPA_A * d.P0, -C1 * H0A, "max"),
        "b, eta block (b)": (he(d.Pc @ pb.D) + KAPPA_A * d.Pc, -(C1 * HcA + 2 * I), "max"),
    }[name]
    s = sp.symbols("s")
    m = Q1.shape[0]
    t0 = time.perf_counter()
    M = sp.Matrix(m, m, lambda i, j: sp.Rational(Q1[i, j]) - s * sp.Rational(Q2[i, j]))
    roots = [float(r.evalf(20)) for r in sp.real_roots(sp.Poly(M.det(method="berkowitz"), s))]
    sym_value = max(roots) if which == "max" else min(roots)
    t_sym = time.perf_counter() - t0
    fn = sigma_max if which == "max" else sigma_min
    fn(Q1, Q2)
    reps = 200
    t0 = time.perf_counter()
    for _ in range(reps):
        value = fn(Q1, Q2)
    t_tool = (time.perf_counter() - t0) / reps
    return {"table": "symbolic", "pencil": name, "symbolic_value": sym_value, "toolbox_value": value,
            "n_real_roots": len(roots), "rel_diff": abs(sym_value - value) / abs(value), "symbolic_s": t_sym,
            "toolbox_s": t_tool, "speedup": t_sym / t_tool, "peak_mb": _peak_mb()}


def _default_atol():
    """simulate's default absolute tolerance (read from its signature, not copied)."""
    import inspect
    from lmi_ptc.simulation import simulate
    return inspect.signature(simulate).parameters["atol"].default


def _atol(mode, d):
    """simulate's atol keyword for a tolerance mode: "uniform", its default on every state;
    "rate-scaled", the default times (b / T)^(j - 1) on the j-th state of every agent, the same
    positional accuracy for every state (x_{k,j+1} ~ r x_{k,j} in the transient)."""
    if mode == "uniform":
        return {}
    return {"atol": _default_atol() * (d.b / d.problem.T) ** np.arange(d.problem.n)}


def _practical(N, graph):
    from lmi_ptc import design_practical
    return design_practical(_problem(N, graph), c1=C1, kappa_a=KAPPA_A, t_f=1.98, delta=0.02, strict=False)


def _integrators():
    """simulate's default method, and CVODE where its optional package is installed."""
    import importlib.util
    return ("auto",) + (("CVODE",) if importlib.util.find_spec("sksundae") else ())


def _row_simulation(N, graph, atol_mode="uniform", integrator="auto"):
    from lmi_ptc.simulation import benchmark_row
    d = _practical(N, graph)
    row = benchmark_row(d, t_end=5.0, method=integrator, **_atol(atol_mode, d))
    row.update(graph=graph, b=d.b, atol_mode=atol_mode, integrator=integrator)
    return row


def _row_accuracy(N, graph):
    """Both tolerances (and CVODE with the rate-scaled one, when installed) against a reference run
    (LSODA, rtol 1e-10, atol 1e-15) of the same problem: the largest error over the samples and
    followers, positions and velocities."""
    from lmi_ptc.simulation import benchmark_inputs, simulate
    d = _practical(N, graph)
    plant, x0, theta = benchmark_inputs(d)   # those of the simulation rows
    t_eval = np.concatenate([np.geomspace(1e-6, 0.05, 60), np.linspace(0.1, 5.0, 20)])
    run = lambda **tolerances: simulate(d, plant, x0=x0, theta=theta, t_end=5.0, t_eval=t_eval, lyapunov=False,
                                        **tolerances)
    ref = run(rtol=1e-10, atol=1e-15)
    row = {"table": "accuracy", "N": N, "graph": graph, "b": d.b,
           "x1_scale": float(np.abs(ref.x[:, 1:, 0]).max()), "x2_scale": float(np.abs(ref.x[:, 1:, 1]).max())}
    runs = [("uniform", "uniform", "auto"), ("rate-scaled", "rate-scaled", "auto")]
    if "CVODE" in _integrators():
        runs.append(("cvode", "rate-scaled", "CVODE"))
    for name, mode, integrator in runs:
        t0 = time.perf_counter()
        r = run(method=integrator, **_atol(mode, d))   # simulate's default rtol (1e-6)
        row[f"{name}_s"] = time.perf_counter() - t0
        row[f"{name}_x1_err"] = float(np.abs(r.x[:, 1:, 0] - ref.x[:, 1:, 0]).max())
        row[f"{name}_x2_err"] = float(np.abs(r.x[:, 1:, 1] - ref.x[:, 1:, 1]).max())
    row["peak_mb"] = _peak_mb()
    return row


def _child(conn, fn, args):
    try:
        conn.send(("ok", fn(*args)))
    except Exception as exc:  # the row records the failure; the suite goes on
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
    conn.close()


def _run(fn, *args, timeout=None, key=None):
    """Run one row in a fresh process, so that its peak memory is its own; a row that fails or
    exceeds ``timeout`` seconds comes back as ``{"error": ...}`` with its key fields."""
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(child, fn, args))
    t0 = time.perf_counter()
    proc.start()
    child.close()
    result = None
    if parent.poll(timeout):
        try:
            result = parent.recv()
        except EOFError:
            result = None
    proc.join(5)
    if proc.is_alive():
        proc.terminate()
        proc.join()
    elapsed = time.perf_counter() - t0
    if result is None:
        why = f"no result within {timeout:g} s" if timeout and elapsed >= timeout else "the row's process died"
        return {**(key or {}), "error": why, "time_s": elapsed}
    status, value = result
    if status == "error":
        return {**(key or {}), "error": value, "time_s": elapsed}
    return value


def _key(row):
    # "method" names the synthesis method; a simulation row's "method" is its integrator, not a key
    method = row.get("method") if row.get("table") == "synthesis" else None
    if row.get("table") == "simulation":
        method = (row.get("atol_mode") or "uniform", row.get("integrator") or "auto")
    return (row.get("table"), row.get("N"), row.get("graph"), method, row.get("pencil"))


def _md(rows, cols, title):
    out = [f"### {title}", "", "| " + " | ".join(c for c, _, _ in cols) + " |",
           "|" + "---|" * len(cols)]
    for r in rows:
        out.append("| " + " | ".join(fmt(r.get(k)) if r.get(k) is not None else "-" for _, k, fmt in cols) + " |")
    return "\n".join(out) + "\n"


NOTES = """### Reading the tables

* **What the constants cost.** Each constant that involves ``diag{}`` or ``|.|_e`` needs its own
  extreme eigenvalue of an nN-sized matrix, and each certificate an independent recheck of its
  inequality. Everything block diagonal in the Laplacian eigenbasis (SPEC §6) costs O(N n^3). Above
  nN = 600, (59-A) for Pc (value and residual) goes by Lanczos, kappa_b's value by Lanczos on
  (S Pc S)^-1 applied through the eigenbasis blocks (two products with U per step), and the
  residuals that Lanczos cannot give cheaply (the eta block of (Matrix-K), every dense threshold
  from nN = 65 to 600) by a rigorous upper bound from one Cholesky factorization
  (``pencil.threshold_residual``; about 4 nN u, 1e-13 to 1e-12 here, against 1e-9 to certify).
  At N = 1000 that is about two eigh floors. At N = 100 and 300 the LAPACK calls alone take three:
  delta_Ac (59-A) and the eta block of (Matrix-K) (kappa_b_tilde / lambda_min(S Pc S)) are not
  block diagonal in any known basis, so each needs a dense nN-sized eigenvalue and a Cholesky
  recheck, and c and the allowable error three N-sized eigenvalues; those seven calls, timed alone
  on random matrices of the same sizes, take 3.0 floors at N = 100 and 3.1 at N = 300, before the
  other certified constants (block by block, about fifteen in all) and the Python around them. So
  with these routes the aggregate target cannot be met below N ~ 1000 without dropping a
  certificate; Lanczos instead of the dense eigenvalues from nN = 150 on was no way out (0.15 s
  instead of 0.17 at N = 300, 39 ms instead of 23 at N = 100: the wanted ends are clustered).
* **Each pencil on its own.** The pencils table hands the design's four dense pencils, assembled as
  full matrices, to the public ``threshold`` (value and certificate): what a user holding these
  matrices would get. (59-A) (a diagonal side: one scaled eigenvalue problem, Lanczos above
  nN = 600) and (Matrix-C) (size 2nN, its singular side deflated exactly through the Schur
  complement of the eta block) take 0.4 to 1.5 floors of their size. The eta blocks of (Matrix-b)
  and (Matrix-K) have a definite, non-diagonal side, whose one extreme eigenvalue comes through its
  Cholesky factor when the side is clearly definite (lambda_min above 1.2 RANK_RTOL ||Q2||_F, shown
  by a second, shifted Cholesky factorization where the free trace bound is too weak): 2.2 to 2.9
  floors up to N = 300, 2.2 to 2.7 at N = 1000 (where a residual's Lanczos gets about a Cholesky
  factorization's worth of products before that factorization's bound takes over).
  (Matrix-K)'s side is Pc, whose eigenvalues span 8e6 (N = 100), 7e8 (N = 300) and 8e10 (N = 1000,
  path): on the 1000-path its smallest eigenvalues are below ``RANK_RTOL`` times its largest, so
  the exact path counts them as a null space on which Q1 is not negative definite: not certified,
  6.7 floors. The (Matrix-C) pencil of the 1000-path is refused as singular: the diagonal of its eta
  block (0.23) is below ``RANK_RTOL ||Q1||_F`` (0.76, from the |Peps|_e block).
  ``threshold(..., equilibrate=True)`` (null spaces judged after the diagonal congruence) changes
  neither: S Pc S spans 1.6e11 there. The design solves neither pencil this way: kappa_b's eta block
  is kappa_b_tilde / lambda_min(S Pc S) and c the largest eigenvalue of an N x N Gram matrix
  (SPEC §3), both certified in the constants table.
* **Two OpenBLAS thread pools.** numpy's and scipy's wheels each bundle an OpenBLAS, and each keeps
  its idle worker threads spinning for a while after every call; on 2 cores the two pools preempt
  each other: a 200 x 200 Frobenius norm right after a scipy eigh took 2.3 ms instead of 10 us.
  The dense eigenvalues and Cholesky factorizations of the certificates, and the pencils' own
  reductions, therefore go through numpy: the N = 100 constants take 23 ms instead of 48 ms, the
  N = 300 ones 0.17 s instead of 0.28 s (taking the one-eigenvalue driver and Cholesky from scipy
  instead, faster on their own, made them 52 ms and 0.29 s). ``OPENBLAS_THREAD_TIMEOUT=4`` (short spin,
  set before Python starts) removes the rest of the contention. The tables use the default
  environment, and the constants, the pencils and the eigh floors are each timed after a 0.5 s idle
  pause (a floor timed right after the constants came out at 36 ms instead of 2.8 ms at N = 100).
* **Why the 1000-follower simulations are slow.** With K = [8, 9] the consensus mode of an
  eigenvalue lambda_i of Lbar has damping ratio 1.59 sqrt(lambda_i); the pinned ring and path of 1000
  have lambda_min(Lbar) = 9.8e-6 and 2.5e-6, so their slowest modes ring for about
  2 / sqrt(lambda_min) = 640 and 1270 cycles before they decay to atol, and every cycle must be
  resolved (the fast observer and consensus modes, at rates up to 35 b / delta, make the loop stiff).
  Nearly all of it happens in the first 1e-4 s, where the rates are ~ b/T (a run of the path to
  t = 1e-4 costs as much as one to 5 s). The count follows lambda_min, not b. The last two columns
  of the simulation table split each run: the seconds spent in the closed loop's right-hand side
  and Jacobian (``SimulationResult.info["model_time"]``; 79 to 102 us per call at N = 1000) and,
  per right-hand-side call, the integrator's own time around them. LSODA's own is 345 to 440 us at
  N = 1000: ODEPACK's banded LU and solves of 4004 states go through per-column BLAS calls
  (LAPACK's dgbtrs makes a dswap and a dger call for every column).
* **CVODE.** ``simulate(method="CVODE")`` (SUNDIALS, the optional package scikit-sundae; ``bench``
  and ``sundials`` extras) runs the same banded systems with SUNDIALS' own band solver in C: 1.2 to
  1.9 times as fast as LSODA at N = 1000 (the ring with the rate-scaled atol in 40 s instead of
  49 s, the path in 94 s instead of 149 s), with position errors of the same size (accuracy table:
  3.1e-7 to 1.0e-6 against the reference run; LSODA's rate-scaled runs 1.5e-7 to 1.5e-6). It needs
  as many right-hand-side calls (3.3e5 on the path) but its own work is 195 to 212 us per call
  instead of LSODA's 345 to 440. On the 1000-path with the rate-scaled atol, 27.8 s of the 92.8 s
  of integration are the right-hand side and Jacobian, and 65 s (195 us x 3.3e5 calls) are CVODE's
  own: its band solves (a quarter of the samples of a profile), vector operations and the Python
  callback. A right-hand side that cost nothing would leave those 65 s: no right-hand side,
  compiled or not, brings the path under 60 s with this integrator. Fewer
  steps do not come cheaply either: on the 300-path, CVODE's 4.6e4 calls fall only to 3.3e4 and
  3.1e4 at rtol 1e-5 and 1e-4; capping its BDF order at 4 saves 8 % on the 1000-path (at 2 and 3
  the 300-path takes 2 and 16 times the calls); scipy's Radau (A-stable, order 5) makes 7.0e4 calls
  and takes 3.7 times CVODE's time at N = 300. Also tried:
  CVODE's LAPACK band and its sparse (SuperLU_MT) solvers (1.5 times slower on the path's first
  1e-5 s); a floor on CVODE's step (min_step, to catch stalls) made it take 1.6 times the steps;
  VODE (BDF, banded, reuses its Jacobian) 105 s (ring) and 338 s (path) with the uniform atol;
  LSODA with the BDF order capped at 2 or 3 and scipy's Radau and BDF were slower.
* **Rate-scaled atol.** The states of a chain have different units: in the transient
  x_{k,2} ~ r x_{k,1}, so one atol on every state keeps the integrator resolving the velocities of
  modes whose positions are already far below atol. atol = 1e-9 (b/T)^(j-1) on the j-th state asks
  for the same positional accuracy of every state; the accuracy table compares both tolerances with
  a reference run: the rate-scaled runs' position errors are 1.1 to 2 times the uniform ones, at
  roughly half the steps (the 1000-ring in 49 s instead of 138 s with LSODA). It is an option of
  ``simulate(atol=...)``, not its default; the targets table lists both.
* **"allowable" fails from N ~ 20 on.** These problems keep delta_theta = 1e-3 while the paper's
  bound 1/|Pc Ag| shrinks with lambda_min(Lbar) (column 1/|Pc Ag|_F): the design reports the
  violation, as it should; every other certificate holds (largest residual in the column before).
* **Symbolic determinants.** The P0 pencils of the example are kron(I_4, p0)-structured, so their
  8x8 determinant has many exact zeros and sympy finishes in about 0.15 s; the Pc pencils are dense
  and the eta block of (b) does not finish within the time limit.
"""


def _targets(rows):
    """The issue's targets against the measured rows (missing rows say so)."""
    def find(**kw):
        for r in rows:
            if all(r.get(k) == v for k, v in kw.items()):
                return r
        return {}

    out = ["### Targets", "", "| target | measured | met |", "|---|---|---|"]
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
        for integrator in _integrators():
            for mode in ("uniform", "rate-scaled"):
                r = find(table="simulation", N=1000, graph=graph, atol_mode=mode, integrator=integrator)
                if r:
                    measured = f"{r['time_s']:.1f} s" + (f" ({r['error']})" if "error" in r else "")
                    label = "LSODA" if integrator == "auto" else integrator
                    out.append(f"| simulation, 1000 followers ({graph}), practical protocol, 0-5 s, {label}, "
                               f"{mode} atol: <= 60 s | {measured} | {'error' not in r and r['time_s'] <= 60} |")
    return "\n".join(out) + "\n"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-n", type=int, default=max(NS))
    parser.add_argument("--graphs", default="path,ring")
    parser.add_argument("--row-timeout", type=float, default=900.0,
                        help="seconds after which a row is recorded as not finished")
    parser.add_argument("--sim-timeout", type=float, default=300.0, help="the same for simulation rows")
    parser.add_argument("--symbolic-timeout", type=float, default=120.0, help="the same for each symbolic pencil")
    parser.add_argument("--resume", action="store_true",
                        help="keep the rows already in benchmarks/results/scale_rows.jsonl")
    args = parser.parse_args(argv)
    ns = [N for N in NS if N <= args.max_n]
    graphs = args.graphs.split(",")
    RESULTS.mkdir(exist_ok=True)
    journal = RESULTS / "scale_rows.jsonl"
    done = {}
    if args.resume and journal.exists():
        for line in journal.read_text().splitlines():
            row = json.loads(line)
            done[_key(row)] = row
    elif journal.exists():
        journal.unlink()
    rows = []

    def run(fn, *fargs, key, timeout):
        k = _key(key)
        if k in done:
            rows.append(done[k])
            return
        row = _run(fn, *fargs, timeout=timeout, key=key)
        rows.append(row)
        with journal.open("a") as fh:
            fh.write(json.dumps(row, default=str) + "\n")
        print(f"  {k}: {row.get('time_s', float('nan')):.3g} s" + (f" -- {row['error']}" if "error" in row else ""),
              flush=True)

    for graph in graphs:
        for N in ns:
            for method in ("decomposed", "full", "lyapunov"):
                if method == "full" and N > FULL_SDP_MAX_N:
                    continue
                run(_row_synthesis, N, graph, method, timeout=args.row_timeout,
                    key={"table": "synthesis", "N": N, "graph": graph, "method": method})
            run(_row_constants, N, graph, timeout=args.row_timeout,
                key={"table": "constants", "N": N, "graph": graph})
            run(_row_design, N, graph, timeout=args.row_timeout, key={"table": "design", "N": N, "graph": graph})
            if N >= PENCILS_MIN_N:
                run(_row_pencils, N, graph, timeout=args.row_timeout, key={"table": "pencils", "N": N, "graph": graph})
            for integrator in _integrators():
                for mode in ("uniform", "rate-scaled"):
                    run(_row_simulation, N, graph, mode, integrator, timeout=args.sim_timeout,
                        key={"table": "simulation", "N": N, "graph": graph, "atol_mode": mode,
                             "integrator": integrator})
            if N in ACCURACY_NS:
                run(_row_accuracy, N, graph, timeout=args.sim_timeout,
                    key={"table": "accuracy", "N": N, "graph": graph})
    for name in SYMBOLIC_PENCILS:
        run(_row_symbolic, name, timeout=args.symbolic_timeout, key={"table": "symbolic", "pencil": name})
    for r in rows:
        if r["table"] == "simulation":
            r.setdefault("atol_mode", "uniform")   # rows journaled before the rate-scaled ones
            r.setdefault("integrator", "auto")     # ... and before CVODE
            if "model_s" in r:
                r["own_us"] = 1e6 * (r["integration_s"] - r["model_s"]) / max(r["nfev"], 1)
    f3 = lambda x: f"{x:.3g}"
    f4 = lambda x: f"{x:.4f}"
    meta = run_meta()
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
          f"numpy {meta['numpy']}. Problems: n = 2, K = [8, 9], G = [2, 2], follower 0 pinned, "
          f"c1 = {C1}, kappa_a = {KAPPA_A}, objective 'allowable' (min ||Pc Ag||_F), margin 0.1. "
          "Times are wall-clock seconds of one warm call (constants, pencils and the eigh floors: the least of "
          "three calls, after an idle pause); peak memory is the max RSS of a fresh process running that row.\n"]
    md.append(_md(syn_rows, [("N", "N", str), ("graph", "graph", str), ("decomposed (s)", "dec_s", f4),
                             ("objective", "dec_obj", f3), ("full SDP (s)", "full_s", f4),
                             ("objective", "full_obj", f3), ("full / decomposed", "speedup", f3),
                             ("objective rel. diff", "obj_rel_diff", f3),
                             ("Lyapunov (s)", "lyap_s", f4), ("objective", "lyap_obj", f3),
                             ("peak MB", "peak_mb", f3), ("not finished", "error", str)],
                  "Synthesis of (58)"))
    md.append(_md([r for r in rows if r["table"] == "constants"],
                  [("N", "N", str), ("graph", "graph", str), ("constants (s)", "time_s", f4),
                   ("raw eigh (s)", "eigh_floor_s", f4), ("ratio", "ratio", f3),
                   ("failed", "failed", lambda x: ", ".join(x) or "-"),
                   ("peak MB", "peak_mb", f3), ("not finished", "error", str)],
                  "Pencil constants and certificates (from a given synthesis) vs one raw eigh of size nN"))
    pencil_rows = [dict(p, N=r["N"], graph=r["graph"]) for r in rows if r["table"] == "pencils" and "error" not in r
                   for p in r["pencils"]] + [r for r in rows if r["table"] == "pencils" and "error" in r]
    md.append(_md(pencil_rows,
                  [("N", "N", str), ("graph", "graph", str), ("pencil", "pencil", str), ("size", "size", str),
                   ("threshold (s)", "time_s", f4), ("raw eigh (s)", "eigh_floor_s", f4), ("ratio", "ratio", f3),
                   ("residual", "residual", f3), ("certified", "certified", str),
                   ("rel. diff to the design", "design_rel_diff", f3), ("not finished", "error", str)],
                  "Each dense pencil of the design, as full matrices, through the public threshold "
                  "(value and certificate) vs one raw eigh of its size"))
    md.append(_md([r for r in rows if r["table"] == "design"],
                  [("N", "N", str), ("graph", "graph", str), ("design (s)", "time_s", f4),
                   ("of which synthesis (s)", "synthesis_s", f4), ("certified", "certified", str),
                   ("failed", "failed", lambda x: ", ".join(x) or "-"),
                   ("max residual of the others", "max_residual", f3),
                   ("1/|Pc Ag|_F", "delta_theta_bound", f3),
                   ("peak MB", "peak_mb", f3), ("not finished", "error", str)],
                  "Whole Theorem 3 design (synthesis, every constant, every certificate)"))
    md.append(_md([r for r in rows if r["table"] == "symbolic"],
                  [("pencil", "pencil", str), ("symbolic value", "symbolic_value", lambda x: f"{x:.10g}"),
                   ("real roots", "n_real_roots", str),
                   ("toolbox value", "toolbox_value", lambda x: f"{x:.10g}"), ("rel. diff", "rel_diff", f3),
                   ("symbolic (s)", "symbolic_s", f4), ("toolbox (s)", "toolbox_s", lambda x: f"{x:.2e}"),
                   ("speedup", "speedup", lambda x: f"{x:.0f}"), ("not finished", "error", str)],
                  "Paper example: symbolic det(Q1 - s Q2) (sympy) vs the toolbox"))
    sims = [r for r in rows if r["table"] == "simulation"]
    if sims:
        md.append(_md(sims, [("N", "N", str), ("graph", "graph", str), ("atol", "atol_mode", str),
                             ("t_end", "t_end", f3),
                             ("time (s)", "time_s", f4), ("b", "b", f3), ("integrator", "method", str),
                             ("f evals", "nfev", str), ("in rhs and Jacobian (s)", "model_s", f3),
                             ("outside them, per f eval (us)", "own_us", lambda x: f"{x:.0f}"),
                             ("peak MB", "peak_mb", f3), ("not finished", "error", str)],
                      f"Simulation, practical protocol (rtol 1e-6; atol {_default_atol():g} on every state, or "
                      f"rate-scaled: {_default_atol():g} (b/T)^(j-1) on the j-th state of every agent)"))
    acc = [r for r in rows if r["table"] == "accuracy"]
    if acc:
        f2 = lambda x: f"{x:.2e}"
        md.append(_md(acc, [("N", "N", str), ("graph", "graph", str), ("b", "b", f3),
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
    md.insert(1, _targets(rows))
    md.append(NOTES)
    text = "\n".join(md)
    print(text)
    save("scale", text, meta, rows)
    DOCS.mkdir(exist_ok=True)
    (DOCS / "benchmarks.md").write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
