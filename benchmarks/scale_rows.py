"""The measurements of the scale benchmark (``bench_scale.py``): one function per table row.

Each ``row_*`` function builds its problem, times what its table measures and returns a plain
dict; ``bench_scale.py`` runs each in a fresh process (so that its peak memory is its own) and
``scale_report.py`` turns the rows into tables.
"""

import resource
import time

import numpy as np

C1, KAPPA_A = 0.9, 0.001


def problem(N, graph):
    from lmi_ptc import ConsensusProblem, Network
    net = getattr(Network, graph)(N, pinned=(0,))
    return ConsensusProblem(2, net, [8.0, 9.0], [2.0, 2.0], 1e-3, [1.8, 0.19], 2.0)


def peak_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def row_synthesis(N, graph, method):
    from lmi_ptc import synthesize_output_feedback
    pb = problem(N, graph)
    synthesize_output_feedback(problem(4, graph), c1=C1, method=method)  # compile the block SDPs
    t0 = time.perf_counter()
    r = synthesize_output_feedback(pb, c1=C1, method=method, objective="allowable")
    dt = time.perf_counter() - t0
    return {"table": "synthesis", "N": N, "graph": graph, "method": method, "time_s": dt,
            "objective_value": r.objective_value, "status": r.status, "blocks": len(r.solves),
            "peak_mb": peak_mb()}


#: Timed sections (constants, pencils, the eigh floor) begin after this idle pause: numpy's and
#: scipy's OpenBLAS pools each keep spinning for a while after a call and slow the other's next
#: calls (see the notes); without it a floor measured right after numpy work came out 13x too slow.
IDLE_S = 0.5


def best_of(fn, repeats=3):
    """(least wall time over ``repeats`` calls, last result): timeit's rule, robust to BLAS
    thread wake-ups on a shared machine."""
    best, out = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def eigh_floor(m):
    """The floor: least wall time of one raw ``scipy.linalg.eigh`` (eigenvalues only) of a seeded
    random symmetric m x m matrix (the caller pauses first, see IDLE_S)."""
    import scipy.linalg as sla
    X = np.random.default_rng(0).standard_normal((m, m))
    M = X + X.T
    return best_of(lambda: sla.eigh(M, eigvals_only=True))[0]


def row_constants(N, graph):
    from lmi_ptc import design_output_feedback, synthesize_output_feedback
    pb = problem(N, graph)
    s = synthesize_output_feedback(pb, c1=C1)
    design_output_feedback(pb, c1=C1, kappa_a=KAPPA_A, synthesis=s, strict=False)  # warm
    time.sleep(IDLE_S)
    dt, d = best_of(lambda: design_output_feedback(pb, c1=C1, kappa_a=KAPPA_A, synthesis=s, strict=False))
    time.sleep(IDLE_S)
    floor = eigh_floor(pb.nN)
    return {"table": "constants", "N": N, "graph": graph, "time_s": dt, "eigh_floor_s": floor,
            "ratio": dt / floor, "certified": d.certified, "failed": list(d.failed), "c": d.c, "b": d.b,
            "peak_mb": peak_mb()}


PENCILS = ("(59-A) delta_Ac", "(Matrix-C) c", "(Matrix-b) eta block", "(Matrix-K) eta block")


def design_pencils(pb, d):
    """The dense pencils of a Theorem 3 design as full matrices, (name, Q1, Q2, q2_scale, the
    design's value of that constant or None): what a user would hand to ``threshold``. Each comes
    from its builder in ``lmi_ptc.inequalities``, the one the design uses."""
    from lmi_ptc import inequalities as ineq
    from lmi_ptc.model import he
    HcA, H0A = he(pb.times_Ac(d.Pc)), he(d.P0 @ pb.A0)
    parts = ineq.matrix_c_parts(pb, pb.times_Ag_columns(d.Pc), np.diagonal(H0A), np.diagonal(HcA),
                                d.delta_A0, d.delta_Ac, C1)
    b_eta = ineq.matrix_b(pb, C1, KAPPA_A, Pc=d.Pc, P0=d.P0, HcA=HcA, H0A=H0A).blocks[1]
    k_eta = ineq.matrix_k(d.Pc, d.P0, d.c, d.kappa_b_tilde).blocks[1]
    return [(PENCILS[0], *ineq.delta_59A(HcA, "delta_Ac").blocks[0].pencil(), d.delta_Ac),
            (PENCILS[1], *ineq.matrix_c(parts).blocks[0].pencil(), d.c),
            (PENCILS[2], *b_eta.pencil(), None),
            (PENCILS[3], *k_eta.pencil(), None)]


def row_pencils(N, graph):
    """Each dense pencil of the design, as full matrices, through the public ``threshold`` (value
    and certificate) against one raw eigh of the pencil's own size."""
    from lmi_ptc import design_output_feedback, synthesize_output_feedback
    from lmi_ptc.exceptions import PencilError
    from lmi_ptc.pencil import threshold
    pb = problem(N, graph)
    d = design_output_feedback(pb, c1=C1, kappa_a=KAPPA_A, synthesis=synthesize_output_feedback(pb, c1=C1),
                               strict=False)
    pencils = design_pencils(pb, d)
    time.sleep(IDLE_S)
    out = []
    for name, Q1, Q2, q2_scale, design_value in pencils:
        fn = lambda: threshold(Q1, Q2, q2_scale=q2_scale)
        row = {"pencil": name, "size": Q1.shape[0]}
        try:
            fn()
        except PencilError as exc:   # recorded, not hidden: the public routine refused this pencil
            out.append(dict(row, error=f"PencilError: {exc}"))
            continue
        dt, t = best_of(fn)
        out.append(dict(row, time_s=dt, value=t.value, residual=t.residual, certified=t.certified,
                        design_rel_diff=(abs(t.value - design_value) / abs(design_value)
                                         if design_value else None)))
    time.sleep(IDLE_S)
    floors = {m: eigh_floor(m) for m in sorted({r["size"] for r in out})}
    for r in out:
        r["eigh_floor_s"] = floors[r["size"]]
        if "time_s" in r:
            r["ratio"] = r["time_s"] / floors[r["size"]]
    return {"table": "pencils", "N": N, "graph": graph, "pencils": out,
            "time_s": sum(r.get("time_s", 0.0) for r in out), "peak_mb": peak_mb()}


def row_design(N, graph):
    from lmi_ptc import design_output_feedback
    pb = problem(N, graph)
    design_output_feedback(problem(4, graph), c1=C1, kappa_a=KAPPA_A, strict=False)
    t0 = time.perf_counter()
    d = design_output_feedback(pb, c1=C1, kappa_a=KAPPA_A, strict=False)
    dt = time.perf_counter() - t0
    return {"table": "design", "N": N, "graph": graph, "time_s": dt, "synthesis_s": d.synthesis.wall_time,
            "certified": d.certified, "failed": list(d.failed),
            "max_residual": max(v for k, v in d.certificates.items() if k not in d.failed),
            "delta_theta_bound": d.delta_theta_bound, "peak_mb": peak_mb()}


SYMBOLIC_PENCILS = ("delta_Ac (59-A)", "delta_A0 (59-A)", "b, eps block (b)", "b, eta block (b)")


def row_symbolic(name):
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
            "toolbox_s": t_tool, "speedup": t_sym / t_tool, "peak_mb": peak_mb()}


def default_atol():
    """simulate's default absolute tolerance (read from its signature, not copied)."""
    import inspect
    from lmi_ptc.simulation import simulate
    return inspect.signature(simulate).parameters["atol"].default


def atol(mode, d):
    """simulate's atol keyword for a tolerance mode: "uniform", its default on every state;
    "rate-scaled", the default times (b / T)^(j - 1) on the j-th state of every agent, the same
    positional accuracy for every state (x_{k,j+1} ~ r x_{k,j} in the transient)."""
    if mode == "uniform":
        return {}
    return {"atol": default_atol() * (d.b / d.problem.T) ** np.arange(d.problem.n)}


def practical(N, graph):
    from lmi_ptc import design_practical
    return design_practical(problem(N, graph), c1=C1, kappa_a=KAPPA_A, t_f=1.98, delta=0.02, strict=False)


def integrators():
    """simulate's default method, and CVODE where its optional package is installed."""
    import importlib.util
    return ("auto",) + (("CVODE",) if importlib.util.find_spec("sksundae") else ())


def row_simulation(N, graph, atol_mode="uniform", integrator="auto"):
    from lmi_ptc.simulation import benchmark_row
    d = practical(N, graph)
    row = benchmark_row(d, t_end=5.0, method=integrator, **atol(atol_mode, d))
    row.update(graph=graph, b=d.b, atol_mode=atol_mode, integrator=integrator)
    return row


def row_accuracy(N, graph):
    """Both tolerances (and CVODE with the rate-scaled one, when installed) against a reference run
    (LSODA, rtol 1e-10, atol 1e-15) of the same problem: the largest error over the samples and
    followers, positions and velocities."""
    from lmi_ptc.simulation import benchmark_inputs, simulate
    d = practical(N, graph)
    plant, x0, theta = benchmark_inputs(d)   # those of the simulation rows
    t_eval = np.concatenate([np.geomspace(1e-6, 0.05, 60), np.linspace(0.1, 5.0, 20)])
    run = lambda **tolerances: simulate(d, plant, x0=x0, theta=theta, t_end=5.0, t_eval=t_eval, lyapunov=False,
                                        **tolerances)
    ref = run(rtol=1e-10, atol=1e-15)
    row = {"table": "accuracy", "N": N, "graph": graph, "b": d.b,
           "x1_scale": float(np.abs(ref.x[:, 1:, 0]).max()), "x2_scale": float(np.abs(ref.x[:, 1:, 1]).max())}
    runs = [("uniform", "uniform", "auto"), ("rate-scaled", "rate-scaled", "auto")]
    if "CVODE" in integrators():
        runs.append(("cvode", "rate-scaled", "CVODE"))
    for name, mode, integrator in runs:
        t0 = time.perf_counter()
        r = run(method=integrator, **atol(mode, d))   # simulate's default rtol (1e-6)
        row[f"{name}_s"] = time.perf_counter() - t0
        row[f"{name}_x1_err"] = float(np.abs(r.x[:, 1:, 0] - ref.x[:, 1:, 0]).max())
        row[f"{name}_x2_err"] = float(np.abs(r.x[:, 1:, 1] - ref.x[:, 1:, 1]).max())
    row["peak_mb"] = peak_mb()
    return row


