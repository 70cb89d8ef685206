"""Command-line interface: ``lmi-ptc``.

``lmi-ptc paper``
    Prints the reproduction table of the paper's example, then a certified
    Theorem 3 design of the same example with every certificate.

The library never prints; this module does.
"""

import argparse
import json
import sys

import numpy as np

from .exceptions import LmiPtcError

__all__ = ["main", "format_table"]


def format_table(header, rows):
    """Plain-text table with columns sized to their contents."""
    cells = [[str(h) for h in header]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    line = lambda r: "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip()
    out = [line(cells[0]), line(["-" * w for w in widths])]
    out += [line(r) for r in cells[1:]]
    return "\n".join(out)


def _fmt(x):
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "NO"
    if isinstance(x, (float, np.floating)):
        if not np.isfinite(x):
            return str(x)
        return f"{x:.6g}"
    return str(x)


def _design_report(design):
    from .design import CERTIFICATES
    rows = []
    for name in ("lyapunov_Pc", "lyapunov_P0", "delta_Ac", "delta_A0", "c", "b",
                 "kappa_b_tilde", "kappa_b"):
        value = "" if name.startswith("lyapunov") else _fmt(getattr(design, name))
        rows.append([name, value, CERTIFICATES[name][0], f"{design.certificates[name]:.2e}",
                     "holds" if name not in design.failed else "FAILS"])
    lines = [format_table(["constant", "value", "equation", "residual", "certificate"], rows)]
    if design.b_pencil != design.b:
        lines.append(f"b = max(b_pencil, T) with b_pencil = {_fmt(design.b_pencil)}")
    dmax = float(design.problem.delta_theta.max())
    bound_rows = [
        ["1/|Pc Ag|_F (paper, Frobenius)", _fmt(design.delta_theta_bound), _fmt(dmax <= design.delta_theta_bound)],
        ["1/||Pc Ag||_2 (spectral)", _fmt(design.delta_theta_bound_spectral),
         _fmt(dmax <= design.delta_theta_bound_spectral)],
        ["exact: ||Pc Ag kron(I_dtheta, I_n)||_2 <= 1", f"profile x {_fmt(design.delta_theta_scale_exact)}",
         _fmt(design.allowable)],
    ]
    lines.append(f"allowable sensitivity, max delta_theta = {dmax:g} (allowable):")
    lines.append(format_table(["bound", "value", "met"], bound_rows))
    if design.synthesis is not None:
        s = design.synthesis
        lines.append(f"synthesis: {s.inequality} by {s.method!r}, objective {s.objective!r}, margin mu = {s.margin:g}; "
                     f"Clarabel status {s.status} over {len(s.solves)} solve(s), "
                     f"{s.solve_time * 1e3:.1f} ms solver time, {s.wall_time * 1e3:.1f} ms wall; "
                     f"rechecked margins " + ", ".join(f"{k} {v:.6g}" for k, v in s.margins.items()))
    lines.append("certified: " + ("yes" if design.certified else "NO — " + "; ".join(design.notes.values())))
    return "\n".join(lines)


def _cmd_paper(args):
    from .design import design_output_feedback
    from .examples import PAPER, paper_problem, reproduce_paper
    rows = reproduce_paper()
    problem = paper_problem()
    design = design_output_feedback(problem, c1=PAPER["c1"], kappa_a=PAPER["kappa_a"], strict=False)
    if args.json:
        json.dump({"reproduction": [r.to_dict() for r in rows],
                   "design": design.to_dict(matrices=False)}, sys.stdout, indent=2, default=str)
        print()
        return 0
    print("Reproduction of the paper's example (Ye, Wen, Song; Section 'Simulations')")
    print(format_table(["quantity", "published", "recomputed", "reproduced"],
                       [[r.quantity, _fmt(r.published), _fmt(r.recomputed), _fmt(r.reproduced)] for r in rows]))
    print()
    for r in rows:
        print(f"* {r.quantity}: {r.note}")
    print()
    print(f"Certified Theorem 3 design of the example (c1 = {PAPER['c1']}, kappa_a = {PAPER['kappa_a']}, "
          f"T = {problem.T:g}, delta_theta = {problem.delta_theta.tolist()})")
    print(_design_report(design))
    return 0


def build_parser():
    parser = argparse.ArgumentParser(prog="lmi-ptc", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("paper", help="reproduce the paper's example and print a certified design")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=_cmd_paper)
    return parser


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except LmiPtcError as exc:
        print(f"lmi-ptc: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
