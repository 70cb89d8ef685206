"""The sensitivity bounds of one problem side by side: the conservatism table.

References
----------
Paper (58), (allowable), (42-2), (49-2), (33); docs/conventions.md §3, §5.2, §7.
"""

from dataclasses import dataclass


from .._progress import reporter
from .._results import Result, format_table, format_value
from .._validation import check_c1, check_problem, optional_time_limit, positive_real
from ..design import design_output_feedback
from ..synthesis import lyapunov_equation_pair
from ..tolerances import CONSTANT_THETA_SAMPLES, DEFAULT_MARGIN, SCALE_RTOL, VERTEX_N_LIMIT
from .common import DEFAULT_KAPPA_A, METHODS, check_method, resolve_profile
from .hurwitz import constant_theta_limit
from .sensitivity import certified_delta_theta

__all__ = ["PUBLISHED_BOUND", "ConservatismRow", "conservatism_table", "format_conservatism"]

#: The paper's published allowable-sensitivity number ``1/|Pc Ag| = 0.1015``
#: (docs/conventions.md §7).
PUBLISHED_BOUND = 0.1015


@dataclass(frozen=True, repr=False)
class ConservatismRow(Result):
    """One sensitivity bound of :func:`conservatism_table`, as ``max_k delta_theta_k``.

    Attributes
    ----------
    quantity : str
    kind : str
        ``"published"``, ``"pencil bound"`` (sufficient, Theorem 3),
        ``"direct LMI"`` (sufficient, docs/conventions.md §5.2) or ``"necessary"`` (the
        constant-theta limit: no method can certify more).
    max_delta_theta : float
    ratio_to_published : float
        ``max_delta_theta / published``.
    reference : str
        Equation labels and sections of docs/conventions.md.
    note : str
    model : str
        The error system the bound is of (``"paper"``: (33); ``"published"`` for the printed
        number).
    """

    quantity: str
    kind: str
    max_delta_theta: float
    ratio_to_published: float
    reference: str
    note: str = ""
    model: str = "paper"

    _repr_fields = ("quantity", "kind", "max_delta_theta", "model")


def _pencil_rows(row, along, c1, kappa_a, margin, time_limit, note):
    """The Frobenius, spectral and exact bounds of the paper's Pc and of the SDP design."""
    dmax = float(along.delta_theta.max())
    Pc_eq, P0_eq = lyapunov_equation_pair(along, 2.0 / c1, 1.0)
    paper = design_output_feedback(along, c1=c1, kappa_a=kappa_a, Pc=Pc_eq, P0=P0_eq, strict=False)
    sdp = design_output_feedback(along, c1=c1, kappa_a=kappa_a, margin=margin,
                                 objective="allowable", strict=False, time_limit=time_limit)
    rows = []
    for label, dsg, src in (("paper Pc", paper, "(58) met with equality (Lyapunov equations)"),
                            ("SDP Pc", sdp, f"(58) with margin {margin:g}, objective 'allowable'")):
        rows += [
            row(f"{label}: Frobenius 1/|Pc Ag|_F", "pencil bound", dsg.delta_theta_bound,
                "(allowable), (42-2), docs/conventions.md §3", src),
            row(f"{label}: spectral 1/||Pc Ag||_2", "pencil bound", dsg.delta_theta_bound_spectral,
                "(49-2), docs/conventions.md §3", src),
            row(f"{label}: exact ||Pc Ag kron(I_dtheta, I_n)||_2 <= 1", "pencil bound",
                dsg.delta_theta_scale_exact * dmax, "(49-2), docs/conventions.md §3",
                f"{src}; along the profile ({note})"),
        ]
    return rows


def _robust_rows(row, problem, d, note, model, methods, kappa_a, rtol, time_limit, report):
    """The direct-LMI rows of one model and its constant-theta limit (a report each)."""
    where = ("(33), docs/conventions.md §5.2" if model == "paper" else
             "the real loop, docs/conventions.md §8")
    what = "(33)" if model == "paper" else "the real loop"
    rows = []
    for method in methods:
        cert = certified_delta_theta(problem, method=method, profile=d, kappa_a=kappa_a, rtol=rtol,
                                     design=False, time_limit=time_limit, model=model)
        scope = (f"the uniform box of the profile's largest entry ({cert.profile_note})"
                 if cert.method == "eigenbasis" else f"along the profile ({note})")
        rows.append(row(f"direct LMI of {what} ({cert.method})", "direct LMI",
                        cert.max_delta_theta, where,
                        f"{scope}; not certified at "
                        f"{cert.max_delta_theta_upper:.6g}; {len(cert.log)} SDPs, "
                        f"{cert.wall_time:.2f} s", model))
        report.step(f"direct LMI of {what} ({cert.method}): {cert.max_delta_theta:.6g}")
    sampled = (d > 0).sum() > VERTEX_N_LIMIT
    ct = constant_theta_limit(problem, profile=d, model=model,
                              n_samples=CONSTANT_THETA_SAMPLES if sampled else None)
    matrix = "Ac + Ag kron(Theta - I, I_n)" if model == "paper" else "M(Theta) of the real loop"
    rows.append(row(f"constant-theta vertex limit of {what}", "necessary", ct.max_delta_theta,
                    where, f"every vertex of {matrix} Hurwitz; along the profile ({note})"
                    + ("" if ct.exhaustive else "; sampled vertices (upper bound)")
                    + ("; capped: Hurwitz up to the end of the range" if ct.capped else ""),
                    model))
    report.step(f"constant-theta limit of {what}: {ct.max_delta_theta:.6g}")
    return rows


def conservatism_table(problem, *, c1=0.9, kappa_a=DEFAULT_KAPPA_A, margin=DEFAULT_MARGIN,
                       profile=None, published=PUBLISHED_BOUND, methods=METHODS,
                       real_methods=("s-procedure", "eigenbasis"), rtol=SCALE_RTOL,
                       time_limit=None,
                       progress=None):
    """The sensitivity bounds of one problem side by side, as ``max_k delta_theta_k``.

    Rows, each with its ratio to the paper's published ``1/|Pc Ag| = 0.1015``:

    1. the published number itself;
    2. Theorem 3 with the paper's Pc (Lyapunov equations, (58) met with
       equality: ``c1 He(Pc Ac) = -2 I``, ``He(P0 A0) = -I``): the paper's
       Frobenius bound ``1/|Pc Ag|`` (allowable), the spectral bound
       ``1/||Pc Ag||_2``, and the exact condition of (49-2)
       ``||Pc Ag kron(I_dtheta, I_n)||_2 <= 1`` along the profile
       (``delta_theta_scale_exact * max(profile)``);
    3. the same three for the SDP-optimized pencil design
       (``objective="allowable"``, strictness margin ``margin``);
    4. the direct robust LMI of (33) for each of ``methods`` (:func:`certified_delta_theta`,
       etahat-block bisection only);
    5. the constant-theta vertex limit of (33) (:func:`constant_theta_limit`), necessary
       (over ``CONSTANT_THETA_SAMPLES`` random vertices plus the two uniform ones
       when more than ``VERTEX_N_LIMIT`` followers are uncertain: then an upper
       bound of it);
    6. and 7. the same two for the real closed loop (``real_methods``; docs/conventions.md
       §8): the certified box of the loop that runs, and its necessary limit.

    ``row.model`` says which error system a row is of: the pencil bounds and rows 4, 5 are of
    the paper's (33), rows 6, 7 of the real loop. An empirical limit (closed-loop simulation)
    is :func:`lmi_ptc.studies.empirical_delta_theta_limit`. The Frobenius and spectral bounds
    hold for any profile with that maximum; the exact, direct-LMI and constant-theta values
    are along ``profile``.

    Parameters
    ----------
    problem : ConsensusProblem
    c1 : float
        In (0, 1), (58).
    kappa_a : float
        > 0; enters the pencil designs only through constants not reported here.
    margin : float
        Strictness margin of the SDP design.
    profile : None, "uniform" or (N,) array_like
        Default ``problem.delta_theta`` (ones when it is all zero).
    published : float
        The reference of the ratios.
    methods : sequence of {"vertices", "s-procedure", "eigenbasis", "auto"}
        The forms of (33)'s direct LMI (default all three; the eigenbasis row is of the uniform
        box of the profile's largest entry, docs/conventions.md §9).
    real_methods : sequence of {"vertices", "s-procedure", "eigenbasis", "auto"}
        The forms of the real loop's (default the S-procedure and the eigenbasis method: its
        2nN vertex LMIs cost Clarabel far more).
    rtol : float
        Relative width of the direct-LMI scale bracket.
    time_limit : float, optional
    progress : None, bool or callable
        Progress of the table (the library never prints): None or False (default) silent;
        True a tqdm bar when tqdm is installed (silent without it); a callable
        ``progress(done, total, message)`` is called after the pencil bounds, after each
        direct LMI and after each constant-theta limit (``total = 3 + len(methods) +
        len(real_methods)``; the message names the row and its value) and once more at the end.

    Returns
    -------
    tuple of ConservatismRow

    References
    ----------
    Paper (58), (allowable), (42-2), (49-2); docs/conventions.md §3 (Theorem 3, allowable
    sensitivity), §5.2, §7.
    """
    check_problem(problem)
    c1 = check_c1(c1)
    kappa_a = positive_real(kappa_a, "kappa_a")
    published = positive_real(published, "published")
    time_limit = optional_time_limit(time_limit)
    for method in tuple(methods) + tuple(real_methods):
        check_method(method)
    d, note = resolve_profile(problem, profile)
    # The bounds are scale-invariant along the profile; a valid delta_theta in its direction.
    along = problem.replace(delta_theta=0.5 * d / d.max())

    def row(quantity, kind, value, reference, text="", model="paper"):
        return ConservatismRow(quantity, kind, float(value), float(value) / published, reference,
                               text, model)

    rows = [row("published 1/|Pc Ag|", "published", published,
                "(allowable), docs/conventions.md §7",
                "the paper's number; docs/conventions.md §7: 1/||Pc Ag||_2 with He(Pc Ac) = -2 I, "
                "which violates (58)", model="published")]
    total = 3 + len(tuple(methods)) + len(tuple(real_methods))
    with reporter(progress, total, "conservatism table") as report:
        rows += _pencil_rows(row, along, c1, kappa_a, margin, time_limit, note)
        report.step("the pencil bounds")
        for model, forms in (("paper", methods), ("real", real_methods)):
            rows += _robust_rows(row, problem, d, note, model, forms, kappa_a, rtol, time_limit,
                                 report)
        report.finish(f"{len(rows)} rows")
    return tuple(rows)


def format_conservatism(rows):
    """A conservatism table as plain text (what the command line and the benchmark print)."""
    return format_table(["quantity", "kind", "model", "max delta_theta", "ratio to published"],
                        [[r.quantity, r.kind, r.model, format_value(r.max_delta_theta),
                          f"{r.ratio_to_published:.3f}"] for r in rows])
