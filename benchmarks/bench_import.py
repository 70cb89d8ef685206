"""Start-up cost: ``import lmi_ptc``, ``lmi-ptc --help`` and the first imports that need the
numerical packages, each in a fresh interpreter (wall time, best of the repeats).

Targets (issue "Studies a researcher can run, read and cite"): ``import lmi_ptc`` <= 0.6 s and
``lmi-ptc --help`` <= 0.5 s. ``--tree PATH`` measures another checkout (e.g. an older commit
unpacked with ``git archive``) for a before/after comparison.

Usage: python benchmarks/bench_import.py [--repeat 5] [--tree PATH] [--no-save]
Saves benchmarks/results/import.{json,md}.
"""

import argparse
import os
from pathlib import Path
import subprocess
import sys
import time

from _results import run_meta, save

ROOT = Path(__file__).resolve().parent.parent

#: (case, Python code, target in seconds or None): each runs in a fresh interpreter.
CASES = [
    ("python itself (baseline)", "pass", None),
    ("import lmi_ptc", "import lmi_ptc", 0.6),
    ("lmi-ptc --help", "import sys; sys.argv = ['lmi-ptc', '--help']\n"
                       "from lmi_ptc.cli import main\ntry:\n    main()\nexcept SystemExit:\n"
                       "    pass", 0.5),
    ("lmi-ptc --version", "import sys; sys.argv = ['lmi-ptc', '--version']\n"
                          "from lmi_ptc.cli import main\ntry:\n    main()\nexcept SystemExit:\n"
                          "    pass", None),
    ("from lmi_ptc import Network", "from lmi_ptc import Network", None),
    ("from lmi_ptc import SimulationResult", "from lmi_ptc import SimulationResult", None),
    ("import cvxpy (what a solve needs)", "import cvxpy", None),
    ("from lmi_ptc import design_output_feedback, then cvxpy",
     "from lmi_ptc import design_output_feedback\nimport lmi_ptc.solver, cvxpy", None),
]


def _time(code, tree, repeat):
    """Best and median wall time of ``python -c code`` with ``tree`` first on the path."""
    env = {**os.environ, "PYTHONPATH": str(tree), "MPLBACKEND": "Agg"}
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], env=env, check=True,
                       stdout=subprocess.DEVNULL)
        times.append(time.perf_counter() - t0)
    times.sort()
    return times[0], times[len(times) // 2]


def _loaded(tree):
    """Which numerical packages ``import lmi_ptc`` loads."""
    code = ("import lmi_ptc, sys; print(','.join(m for m in ('numpy', 'scipy', 'cvxpy', "
            "'matplotlib') if m in sys.modules) or 'none')")
    env = {**os.environ, "PYTHONPATH": str(tree)}
    return subprocess.run([sys.executable, "-c", code], env=env, check=True, text=True,
                          capture_output=True).stdout.strip()


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--tree", type=Path, default=ROOT, help="the checkout to measure")
    parser.add_argument("--no-save", action="store_true", help="print only")
    args = parser.parse_args(argv)
    rows = []
    for case, code, target in CASES:
        best, median = _time(code, args.tree, args.repeat)
        rows.append({"case": case, "best_s": best, "median_s": median, "target_s": target,
                     "meets": None if target is None else best <= target})
    meta = run_meta(repeat=args.repeat, tree=str(args.tree.resolve()),
                    import_lmi_ptc_loads=_loaded(args.tree))
    lines = [f"# Start-up times ({meta['date']}, {meta['machine']}, Python {meta['python']})", "",
             f"Wall time of a fresh `python -c ...`, best and median of {args.repeat}; "
             f"`import lmi_ptc` loads: {meta['import_lmi_ptc_loads']}.", "",
             "| case | best (s) | median (s) | target (s) | meets |", "|---|---|---|---|---|"]
    for r in rows:
        target = "-" if r["target_s"] is None else f"{r['target_s']:g}"
        meets = "-" if r["meets"] is None else ("yes" if r["meets"] else "NO")
        lines.append(f"| {r['case']} | {r['best_s']:.3f} | {r['median_s']:.3f} | {target} | "
                     f"{meets} |")
    text = "\n".join(lines)
    print(text)
    if not args.no_save:
        save("import", text, meta, rows)


if __name__ == "__main__":
    main()
