"""Worked conservatism study: writes docs/conservatism.md and its figures (docs/figures/).

1. The paper example: every sensitivity bound side by side (lmi_ptc.robust.conservatism_table).
2. The paper example over c1 and the synthesis margin: how the design choices move b and the bounds.
3. Growing N (path and ring, follower 1 pinned): how much each bound shrinks (the paper's remark).
4. The empirical limit of the paper example under the adversarial sensitivity, next to the certified values,
   for the pencil design (a certificate of the paper's error system (33)) and for the real-loop design
   (lmi_ptc.design_real_loop, a certificate of the loop that runs).

Every number says which error system it is of: "(33)" (the paper's model) or "real" (the closed loop
that runs, docs/conventions.md §8); the empirical limits always simulate the real loop.

Usage: python benchmarks/study_conservatism.py
"""

from datetime import datetime, timezone
from pathlib import Path
import platform

from lmi_ptc._results import format_table

DOCS = Path(__file__).resolve().parent.parent / "docs"
FIGS = DOCS / "figures"
BOUNDS = ("allowable_frobenius", "allowable_spectral", "allowable_exact", "direct_lmi", "constant_theta_limit")
#: the real loop's certified box and constant-theta limit, beside (33)'s in section 3
REAL_BOUNDS = ("direct_lmi_real", "constant_theta_limit_real")


def _fmt(x):
    return "-" if x is None else (f"{x:.4g}" if isinstance(x, float) else str(x))


def _table(rows, cols):
    # Markdown cells escaped: a quantity such as 1/|Pc Ag| holds a "|"
    return format_table(cols, [[_fmt(r.get(c)) for c in cols] for r in rows], markdown=True)


def main():
    from lmi_ptc.examples import paper_problem
    from lmi_ptc.robust import conservatism_table
    from lmi_ptc.studies import plot_allowable_vs_n, plot_sweep, sweep
    FIGS.mkdir(parents=True, exist_ok=True)
    pb = paper_problem()
    md = [f"# Conservatism of the certificates\n\nProduced by `benchmarks/study_conservatism.py` on "
          f"{datetime.now(timezone.utc).date()} ({platform.machine()}). All bounds are in terms of "
          "max_k delta_theta_k. Each bound names its error system: the paper's (33) (every pencil "
          "bound and the rows marked paper) or the real closed loop (rows and columns marked real, "
          "docs/conventions.md §8); the empirical limits simulate the real loop. A constant-theta "
          "vertex limit shown as 1 means that every vertex stays Hurwitz up to delta_theta = 1 to "
          "the digits shown (at theta_k = 0 a follower reads nothing of its output and stability "
          "is lost).\n"]

    md.append("## 1. The paper example: every bound side by side\n")
    for label, kw in (("uniform profile", {"profile": [1.0, 1.0, 1.0, 1.0]}),
                      ("the example's profile (0.08, 0.09, 0.08, 0.09)", {})):
        rows = conservatism_table(pb, **kw)
        md.append(f"### {label}\n")
        md.append(_table([r.to_dict() for r in rows], ["quantity", "kind", "model", "max_delta_theta",
                                                       "ratio_to_published"]) + "\n")

    md.append("## 2. Design choices on the paper example\n")
    table = sweep(pb, {"c1": [0.5, 0.7, 0.9], "margin": [0.02, 0.05, 0.1, 0.3, 1.0, 3.0]},
                  ("b", "c", "kappa_b") + BOUNDS[:3], executor="serial", progress=False)
    for y in ("b", "allowable_exact"):
        fig = plot_sweep(table, "margin", y, hue="c1", logx=True)
        fig.savefig(FIGS / f"paper_{y}_vs_margin.png", dpi=120)
        md.append(f"![{y} against the margin](figures/paper_{y}_vs_margin.png)\n")
    md.append("The margin mu of (58) trades b against the allowable sensitivity: a small margin leaves "
              "-Q_b1 nearly singular and b large; a large one scales Pc up and shrinks 1/|Pc Ag|.\n")
    md.append(_table(list(table), ["c1", "margin", "b", "c", "allowable_frobenius", "allowable_exact"]) + "\n")

    md.append("## 3. Growing N\n")
    # the vertex LMI has 2^N vertices: N up to 8 keeps the study to minutes
    grid = [{"N": N, "topology": topo} for topo in ("path", "ring") for N in (2, 3, 4, 6, 8)]
    growth = sweep(pb.replace(delta_theta=0.01), grid, BOUNDS + REAL_BOUNDS, executor="serial",
                   progress=False)
    for topo in ("path", "ring"):
        sub = type(growth)(rows=tuple(r for r in growth if r["topology"] == topo), axes=growth.axes,
                           measures=growth.measures)
        fig = plot_allowable_vs_n(sub, bounds=BOUNDS + REAL_BOUNDS)
        fig.axes[0].set_title(f"{topo}, follower 1 pinned")
        fig.savefig(FIGS / f"allowable_vs_N_{topo}.png", dpi=120)
        md.append(f"![bounds against N, {topo}](figures/allowable_vs_N_{topo}.png)\n")
        first, last = sub.rows[0], sub.rows[-1]
        shrink = {b: (first[b] / last[b] if first.get(b) and last.get(b) else None) for b in BOUNDS}
        md.append(f"{topo}: from N = {first['N']} to N = {last['N']} the bounds shrink by factors "
                  + ", ".join(f"{b} {_fmt(v)}" for b, v in shrink.items()) + ".\n")
    md.append("Columns ending in _real are of the real loop; the others of (33).\n")
    md.append(_table(list(growth), ["topology", "N"] + list(BOUNDS + REAL_BOUNDS) + ["error"]) + "\n")

    try:
        from lmi_ptc.studies import empirical_delta_theta_limit
    except ImportError:
        empirical_delta_theta_limit = None
    if empirical_delta_theta_limit is not None:
        from lmi_ptc import design_output_feedback
        md.append("## 4. Empirical limit of the paper example\n")
        d = design_output_feedback(pb, c1=0.9, kappa_a=0.001)
        emp = empirical_delta_theta_limit(d, rtol=0.05)
        from lmi_ptc.robust import certified_delta_theta
        md.append(f"Under the adversarial sensitivity (profile of the example) the closed loop of the "
                  f"certified pencil design (c1 = 0.9, margin 0.1; a certificate of (33)) still converged at "
                  f"max delta_theta = {emp.lower:.4g} and failed at {emp.upper:.4g} ({emp.criterion}). "
                  f"Certified for the same profile: exact-norm pencil bound "
                  f"{d.delta_theta_scale_exact * 0.09:.4g} (33), direct LMI of (33) "
                  f"{certified_delta_theta(pb).max_delta_theta:.4g}, direct LMI of the real loop "
                  f"{certified_delta_theta(pb, model='real', design=False).max_delta_theta:.4g}.\n")
        from lmi_ptc import design_real_loop
        real = design_real_loop(pb, kappa_a=0.001)
        emp_real = empirical_delta_theta_limit(real, rtol=0.05)
        md.append(f"The real-loop design at the example's box (b = {real.b:.4g}, kappa_b = "
                  f"{real.kappa_b:.4g}, certified for max delta_theta = 0.09 of the real loop) under the "
                  f"adversary against its own V: converged at {emp_real.lower:.4g}, failed at "
                  f"{emp_real.upper:.4g}. The certificates are sufficient conditions; an empirical value "
                  "brackets a design's true limit from above (for that design's b: the certified boxes "
                  "above are those of some design, as b grows).\n")
    (DOCS / "conservatism.md").write_text("\n".join(md))
    print(f"wrote {DOCS / 'conservatism.md'}")


if __name__ == "__main__":
    main()
