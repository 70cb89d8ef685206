"""Command-line interface: ``lmi-ptc``.

``lmi-ptc paper``
    Prints the reproduction table of the paper's example, then a certified
    Theorem 3 design of the same example with every certificate, then the
    model check (what the paper's error system (33) omits of the real loop and
    what it changes, :func:`lmi_ptc.examples.model_check`), then simulates that
    design on the paper's manipulators (Theorem 3 protocol and the practical
    protocol of Theorem 4) and saves the figure as PNG.
``lmi-ptc design CONFIG.toml``
    The design a configuration file asks for (see :mod:`lmi_ptc.config`).
``lmi-ptc simulate CONFIG.toml``
    The design, then its closed-loop simulation ([simulation]), the Lyapunov
    check and, with ``--figure``, the plot.
``lmi-ptc codesign CONFIG.toml``
    Gain co-design of the real loop ([codesign], :func:`lmi_ptc.codesign`; with ``front``, the
    trade-off front :func:`lmi_ptc.robust.codesign_front`): the summary, or ``--json``; its
    certified evaluations reported on stderr (``--quiet``: not); ``--figure`` saves the plot.
``lmi-ptc sweep STUDY.toml``
    A conservatism study: writes the table (CSV, JSON) and figures into ``--out``. Rows are
    journaled to ``--out``/journal.jsonl as they finish; Ctrl-C stops at once, keeps them and
    names the ``--resume`` command (exit status 130); ``--resume`` computes only the missing
    rows. An ``--out`` holding another study's results (or this study's journal) is refused
    unless ``--resume`` or ``--overwrite`` is given; ``--overwrite`` removes only the journal and
    the files of the folder's ``manifest.json`` (what a sweep wrote), after every other check,
    and a file no sweep wrote is never written over. ``--json`` prints the table (``table.json``)
    on stdout; ``--executor process|serial|dask://HOST:PORT`` (or ``[sweep] executor``) chooses
    where the rows run.
``lmi-ptc --version``
    The toolbox's version. ``lmi-ptc --help`` lists the commands with examples.

``design`` and ``simulate`` take ``--progress`` (off by default): the calls that can take long
(a real-loop design's search on b, the simulation) report on stderr, as a tqdm bar when tqdm is
installed, else as :class:`ProgressLines`; stdout is what it is without it, so ``--json``
output stays parseable. ``sweep`` reports its rows so by default (``--quiet``: not). ``paper`` runs
in seconds (the example is small) and reports nothing.

Every JSON output (``--json``, ``table.json``, the journal's header) carries ``"provenance"``,
:func:`lmi_ptc.provenance`: the toolbox's version and git commit, its dependencies' versions,
the machine and the date. The JSON of ``design --json``, ``codesign --json`` and ``table.json``
is the result as :func:`lmi_ptc.to_json` saves it: :func:`lmi_ptc.load` (or
:func:`lmi_ptc.from_json`) returns the design, the co-design or the sweep table itself. Followers
are numbered 1..N in everything printed, the leader 0.

Bad input (a configuration, an option, an output path that cannot be written) ends with exit
status 2 and a one-line reason on stderr, and output paths are checked before any work starts;
an interrupt (Ctrl-C) ends with status 130 and one line. An unexpected exception is a bug in
lmi_ptc: one line saying so and status 1; with ``--debug`` (or the environment variable
``LMI_PTC_DEBUG=1``) its traceback is shown instead. JSON output (``--json``, a study's
``table.json``) is strict JSON: a non-finite number is ``null`` with a sibling key
``<name>_reason`` saying ``"inf"``, ``"-inf"`` or ``"nan"``.

The streams: a closed standard output is refused before any work (status 2: the results would
be lost); a closed standard error is replaced by ``os.devnull`` (progress and messages are then
lost, the exit status is not). A character a stream cannot encode (an ASCII locale and "§") is
written as a backslash escape. A reader that goes away (``lmi-ptc paper | head -1``) ends the
command silently with status 141 (128 + SIGPIPE, as a shell reports a tool killed by it).

The library never prints; this module does.
"""

import argparse
import json
import os
import shlex
import sys
import time

from . import __version__
from ._outputs import output_file, output_folder
from .exceptions import ConfigError, LmiPtcError

__all__ = ["main", "ProgressLines", "format_table"]  # noqa: F822 (format_table: module __getattr__)

# numpy, scipy, cvxpy and matplotlib are imported by the commands, not here: ``lmi-ptc --help``
# and ``--version`` load argparse and the exceptions only.


def __getattr__(name):
    if name == "format_table":   # re-exported (lmi_ptc._results), imported on first use
        from ._results import format_table
        return format_table
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    # the re-exported name too, so that dir() (and the API reference) lists all of __all__
    return sorted(set(globals()) | {"format_table"})


def _json_text(value, matrices=True):
    """Strict JSON (non-finite numbers as null with a reason: lmi_ptc._results) with the
    provenance of the result (:func:`lmi_ptc.provenance`): a result as :func:`lmi_ptc.to_json`
    saves it (``lmi_ptc.load`` returns it), a dict with ``"provenance"`` added."""
    from ._provenance import provenance
    from ._results import to_json
    if isinstance(value, dict):
        value = {**value, "provenance": provenance()}
    return to_json(value, matrices=matrices)


def _print_json(value, matrices=True):
    """:func:`_json_text` on stdout."""
    print(_json_text(value, matrices))


class ProgressLines:
    """``--progress`` without tqdm: a ``progress(done, total, message)`` callable for the
    library's long calls that writes one short line a step on stderr,
    ``lmi-ptc LABEL: DONE/TOTAL MESSAGE``, at most one every ``interval`` seconds; the first
    report and every report of the end (``done == total``) are always written.

    Parameters
    ----------
    label : str
        What reports (``"design"``, ``"simulation"``).
    interval : float, optional
        Least seconds between two lines (default
        :data:`~lmi_ptc.tolerances.PROGRESS_LINE_SECONDS`).
    clock : callable
        Seconds, for the throttle (tests pass a fake one).
    """

    def __init__(self, label, interval=None, clock=time.monotonic):
        from .tolerances import PROGRESS_LINE_SECONDS
        self.label, self.clock = label, clock
        self.interval = PROGRESS_LINE_SECONDS if interval is None else interval
        self.last = None

    def __call__(self, done, total, message):
        now = self.clock()
        if done < total and self.last is not None and now - self.last < self.interval:
            return
        self.last = now
        print(f"lmi-ptc {self.label}: {done}/{total} {message}".rstrip(), file=sys.stderr,
              flush=True)


def _progress(wanted, label):
    """The library's ``progress`` argument (``wanted``: ``--progress``, or sweep's default
    without ``--quiet``): None when not wanted; True (a tqdm bar on stderr) when tqdm is
    installed, else :class:`ProgressLines` labelled ``label``."""
    if not wanted:
        return None
    from ._progress import tqdm_installed
    return True if tqdm_installed() else ProgressLines(label)


def _cmd_paper(args):
    from .design import design_output_feedback
    from .examples import PAPER, format_reproduction, model_check, paper_problem, reproduce_paper
    figure = None if args.json or args.no_simulate else output_file(args.figure, "--figure",
                                                                      figure=True)
    rows = reproduce_paper()
    problem = paper_problem()
    design = design_output_feedback(problem, c1=PAPER["c1"], kappa_a=PAPER["kappa_a"],
                                    strict=False)
    check = model_check(design)
    if args.json:
        _print_json({"reproduction": [r.to_dict() for r in rows],
                     "design": design.to_dict(matrices=False), "model_check": check.to_dict()})
        return 0
    print("Reproduction of the paper's example (Ye, Wen, Song; Section 'Simulations')")
    print(format_reproduction(rows))
    print()
    print(f"Certified Theorem 3 design of the example (c1 = {PAPER['c1']}, kappa_a = "
          f"{PAPER['kappa_a']}, T = {problem.T:g}, delta_theta = {problem.delta_theta.tolist()})")
    print(design.summary())
    print()
    print(check.summary())
    if not args.no_simulate:
        print()
        _simulate_paper(design, figure)
    return 0


def _lyapunov_cell(check):
    said = "holds" if check.ok else f"FAILS at {check.n_failed} of {check.n_checked} samples"
    return said + ("" if check.design_certified else " (design not certified: no bound claimed)")


def _simulate_paper(design, path):
    from ._results import format_table, format_value
    from .design import design_practical
    from .examples import PAPER, paper_initial_state
    from .simulation import paper_sensitivity, robot_manipulators, simulate
    plant, x0 = robot_manipulators(), paper_initial_state()
    problem = design.problem
    practical = design_practical(problem, c1=PAPER["c1"], kappa_a=PAPER["kappa_a"],
                                 t_f=PAPER["t_f"], delta=PAPER["delta"], x0=x0, strict=False)
    runs = [("Theorem 3 (r = b/(T - t))", design, problem.T),
            ("Theorem 4 (saturated gain)", practical, 4.0)]
    rows, results = [], []
    for name, dsg, t_end in runs:
        r = simulate(dsg, plant, x0=x0, theta=paper_sensitivity(), t_end=t_end)
        m = r.metrics
        results.append(r)
        rows.append([name, f"{r.t[-1]:.6g}", r.stop_reason,
                     format_value(m.get("tracking_error_at_tf")),
                     format_value(m.get("tracking_error_final")), format_value(m.get("peak_abs_u")),
                     _lyapunov_cell(r.check_lyapunov_decrease())])
    print("Closed-loop simulation of the example (paper's manipulators, "
          "theta_k = 1 + kappa_k |sin(10 t)|; observers start at zero)")
    print(format_table(["protocol", "stopped at t", "why", "|e(t_f)|", "|e(end)|", "peak |u|",
                        "dV/dtau bound"], rows))
    if not practical.certified:
        print("Theorem 4 design not certified: " + "; ".join(practical.notes.values()))
    results[1].plot().savefig(path, dpi=110)
    print(f"figure: {path.resolve()}")


def _cmd_design(args):
    from .config import design_from_config, load_config
    from .exceptions import NotCertifiedError
    config = load_config(args.config)
    try:
        design = design_from_config(config, progress=_progress(args.progress, "design"))
    except NotCertifiedError as exc:
        if args.json:
            _print_json({"certified": False, "error": str(exc), "design": exc.design},
                        matrices=False)
        raise
    if args.json:
        _print_json(design, matrices=args.matrices)
        return 0
    pb = design.problem
    print(f"{type(design).__name__} for {pb.N} followers, n = {pb.n}, T = {pb.T:g}")
    print(design.summary())
    return 0


def _cmd_simulate(args):
    from .config import design_from_config, load_config, simulation_from_config
    config = load_config(args.config)
    figure = output_file(args.figure, "--figure", figure=True) if args.figure else None
    cfg_design = dict(config.get("design", {}))
    cfg_design.setdefault("strict", False)  # simulate non-certified designs too, and say so
    design = design_from_config(dict(config, design=cfg_design),
                                progress=_progress(args.progress, "design"))
    result = simulation_from_config(config, design,
                                    progress=_progress(args.progress, "simulation"))
    if figure:
        result.plot().savefig(figure, dpi=110)
    if args.json:
        check = result.check_lyapunov_decrease()
        _print_json({"design_certified": design.certified, "design_failed": list(design.failed),
                     "stop_reason": result.stop_reason, "t_stop": result.t_stop,
                     "consensus": result.consensus, "method": result.info["method"],
                     "sensitivity": result.info["sensitivity"], "metrics": result.metrics,
                     "lyapunov_check": {"ok": check.ok, "n_failed": check.n_failed,
                                        "n_checked": check.n_checked,
                                        "worst_violation": check.worst_violation}})
        return 0
    certified = "yes" if design.certified else "NO: " + ", ".join(design.failed)
    # the summary begins "simulated to t = ... (stop reason)", then the metrics and the check
    print(f"{type(design).__name__} (certified: {certified}); {result.summary()}")
    if args.figure:
        print(f"figure: {args.figure}")
    return 0


def _cmd_codesign(args):
    from .config import codesign_from_config, load_config
    config = load_config(args.config)
    figure = output_file(args.figure, "--figure", figure=True) if args.figure else None
    result = codesign_from_config(config, progress=_progress(not args.quiet, "codesign"))
    if figure:
        result.plot().savefig(figure, dpi=110)
    if args.json:
        _print_json(result, matrices=args.matrices)
        return 0
    print(result.summary())
    if figure:
        print(f"figure: {args.figure}")
    return 0


def _cmd_sweep(args):
    from .config import DEFAULT_MEASURES, load_config, problem_from_config
    from .exceptions import SweepInterrupted
    from .studies import study_fingerprint, sweep
    config = load_config(args.config)
    problem = problem_from_config(config)
    grid = config.get("grid", {})
    if not grid:
        raise ConfigError(f"{args.config}: a study needs a [grid] section with at least one axis")
    if "network" in grid:   # the user's graph files, read relative to the study's file
        from .studies.networks import network_axis
        grid = dict(grid, network=network_axis(grid["network"], os.path.dirname(args.config)))
    opts = config.get("sweep", {})
    where = ("--executor", args.executor) if args.executor else (
        "[sweep] executor", opts.get("executor", "process"))
    kind, address = _parse_executor(*where)
    measures = opts.get("measures", DEFAULT_MEASURES)
    out = output_folder(args.out, "--out")
    journal = out / SWEEP_JOURNAL
    robust_method = opts.get("robust_method")
    kept, stale = _prepare_sweep_out(out, study_fingerprint(problem, grid, measures,
                                                            robust_method=robust_method), args,
                                     [name for name, _, _ in _sweep_outputs(config, grid,
                                                                            measures)])
    executor = _open_executor(kind, address, where[0])
    for path in stale:       # --overwrite: only now that everything has been checked
        path.unlink()
    try:
        table = sweep(problem, grid, measures, executor=executor,
                      progress=_progress(not args.quiet, "sweep"),
                      max_workers=opts.get("max_workers"), journal=journal,
                      resume=journal.exists(), robust_method=robust_method)
        written, table_json = _write_sweep_outputs(table, out, config, grid, measures)
    except KeyboardInterrupt as exc:
        done = (f"{len(exc.table)} of {exc.total} rows" if isinstance(exc, SweepInterrupted)
                else "every row")
        _say(f"interrupted: {done} kept in {journal}; finish with: lmi-ptc sweep "
             f"{shlex.quote(args.config)} --out {shlex.quote(str(out))} --resume")
        return 130
    finally:
        if kind == "dask":
            executor.close()
    if args.json:
        print(table_json)   # the text of table.json
        return 0
    errors = sum(1 for r in table if r["error"])
    resumed = f" ({kept} from the journal)" if kept else ""
    print(f"{len(table)} configurations{resumed}, {errors} with errors; wrote "
          + ", ".join(str(p) for p in written) + "\n" + table.summary())
    return 0


#: The executors of ``lmi-ptc sweep`` (``--executor`` or ``[sweep] executor``).
SWEEP_EXECUTORS = ("process", "serial", "dask://HOST:PORT")


def _parse_executor(source, spec):
    """``(kind, address)`` of an executor named by ``source`` (the option or the TOML key):
    ``"process"`` (local processes), ``"serial"`` or ``"dask://HOST:PORT"`` (a Dask scheduler)."""
    if spec in ("process", "serial"):
        return spec, None
    if isinstance(spec, str) and spec.startswith("dask://"):
        host, _, port = spec[len("dask://"):].rpartition(":")
        if not host or not port.isdigit():
            raise ConfigError(f"{source} {spec!r}: a Dask scheduler is dask://HOST:PORT "
                              "(e.g. dask://127.0.0.1:8786)")
        if "/" in host:   # another scheme inside (dask://tls://...): the command speaks TCP only
            raise ConfigError(f"{source} {spec!r}: HOST is a host name or address, not an "
                              f"address with its own scheme ({host!r}); a scheduler over TLS "
                              "takes a dask.distributed.Client configured for it, passed to "
                              "lmi_ptc.studies.sweep(executor=...)")
        return "dask", f"tcp://{host}:{port}"
    raise ConfigError(f"{source} must be one of {', '.join(SWEEP_EXECUTORS)}; got {spec!r}")


def _open_executor(kind, address, source):
    """What :func:`lmi_ptc.studies.sweep` takes as ``executor`` for a parsed executor: a
    ``dask.distributed.Client`` connected to ``address`` for Dask (the caller closes it)."""
    if kind != "dask":
        return "serial" if kind == "serial" else None
    from .exceptions import ExecutorError
    from .tolerances import DASK_CONNECT_SECONDS
    try:
        from dask.distributed import Client
    except ImportError:
        raise ConfigError(f"{source} {address}: a Dask executor needs dask.distributed, which is "
                          "not installed (pip install 'lmi_ptc[dask]')") from None
    _answers_as_dask(address, source, DASK_CONNECT_SECONDS)
    try:
        client = Client(address, timeout=DASK_CONNECT_SECONDS)
    except (OSError, ValueError, TypeError) as exc:   # tls:// without certificates: ValueError
        raise ExecutorError(f"{source}: cannot connect to the Dask scheduler at {address} "
                            f"within {DASK_CONNECT_SECONDS:g} s ({type(exc).__name__}: {exc})"
                            ) from None
    try:   # a scheduler without workers would hold every row forever, silently
        client.wait_for_workers(1, timeout=DASK_CONNECT_SECONDS)
    except Exception:  # noqa: BLE001 (dask raises TimeoutError or its own)
        client.close()
        raise ExecutorError(f"{source}: the Dask scheduler at {address} has no worker "
                            f"(none joined within {DASK_CONNECT_SECONDS:g} s); start "
                            "dask workers for it") from None
    return client


def _answers_as_dask(address, source, seconds):
    """Refuse an address that accepts TCP but does not answer Dask's handshake within
    ``seconds`` (dask's own connect timeout stops before the handshake, which then waits
    forever: over 100 s measured)."""
    import asyncio
    from distributed.comm import connect
    from .exceptions import ExecutorError

    async def handshake():
        # one second beyond dask's connect timeout: a refused address fails there, first
        comm = await asyncio.wait_for(connect(address, timeout=seconds), seconds + 1.0)
        await comm.close()

    try:
        asyncio.run(handshake())
    except (asyncio.TimeoutError, TimeoutError):
        raise ExecutorError(f"{source}: {address} accepts connections but does not answer as a "
                            f"Dask scheduler within {seconds:g} s") from None
    except (OSError, ValueError, TypeError) as exc:
        raise ExecutorError(f"{source}: cannot connect to the Dask scheduler at {address} "
                            f"within {seconds:g} s ({type(exc).__name__}: {exc})") from None


#: The sweep command's journal in ``--out`` (lmi_ptc.studies.read_journal reads it).
SWEEP_JOURNAL = "journal.jsonl"
#: The list of the files a sweep command wrote into ``--out`` (all that ``--overwrite`` removes,
#: with the journal).
SWEEP_MANIFEST = "manifest.json"


def _sweep_outputs(config, grid, measures):
    """``[(name, y, x)]`` of the files the sweep command writes besides the journal and the
    manifest (y, x of a figure, None for the tables)."""
    plots, axes = config.get("plots", {}), list(grid)
    x = plots.get("x", axes[0])
    out = [("table.csv", None, None), ("table.json", None, None)]
    out += [(f"{y}_vs_{x}.png", y, x) for y in ([plots["y"]] if "y" in plots else list(measures))]
    if plots.get("allowable_vs_n") and "N" in grid:
        out.append(("allowable_vs_N.png", "allowable", "N"))
    return out


def _plot_style(plots):
    """The keywords of plot_sweep / plot_allowable_vs_n from [plots]: ``hue = ""`` is no
    grouping (None), no hue key every other varying axis ("auto")."""
    return dict(hue=plots.get("hue", "auto") or None, aggregate=plots.get("aggregate"),
                spread=plots.get("spread"), over=plots.get("over"))


def _allowable_bounds(plots):
    """``bounds=`` of plot_allowable_vs_n from ``[plots] bounds`` (its default when absent)."""
    return {} if "bounds" not in plots else {"bounds": tuple(plots["bounds"])}


def _manifest_files(out):
    """The names the manifest of ``--out`` lists ([] without one; a manifest that is not one is
    a JournalError, not something to trust with deletions)."""
    from .exceptions import JournalError
    path = out / SWEEP_MANIFEST
    if not path.exists():
        return []
    try:
        files = json.loads(path.read_text()).get("lmi_ptc_sweep_outputs")
    except (ValueError, AttributeError, RecursionError):
        files = None
    if not (isinstance(files, list) and all(isinstance(f, str) and "/" not in f and f not in
                                            ("", ".", "..") for f in files)):
        raise JournalError(f"{path} is not a manifest of lmi-ptc sweep; remove it, or choose "
                           "another --out")
    return files


def _prepare_sweep_out(out, fingerprint, args, planned):
    """Check ``--out`` before any work: refuse one holding another study's results (or this
    study's, unless resuming), or a file this sweep would write over that no sweep of lmi_ptc
    wrote (not in its manifest). Returns ``(rows the journal holds, files to remove)``: with
    ``--overwrite``, the journal and the files of the manifest, removed by the caller only once
    every other check (the executor's) has passed."""
    from .exceptions import JournalError
    from .studies.journal import finished_rows, read_journal
    journal = out / SWEEP_JOURNAL
    ours = set(_manifest_files(out))
    present = sorted(n for n in ours | set(planned) if (out / n).exists())
    strangers = [n for n in present if n not in ours and not journal.exists()]
    if strangers:
        raise JournalError(f"--out {out} holds {', '.join(strangers)}, which no sweep of lmi_ptc "
                           f"wrote there (not in its {SWEEP_MANIFEST}) and this sweep would write "
                           "over; move them, or choose another --out")
    if args.overwrite:
        held = [n for n in sorted(ours) + [SWEEP_MANIFEST] if (out / n).exists()]
        if journal.exists():
            read_journal(journal)      # a file of that name that is not a journal: refused
            held.append(SWEEP_JOURNAL)
        return 0, [out / n for n in held]
    if not journal.exists():
        if present:
            raise JournalError(f"--out {out} holds results of another sweep ({', '.join(present)}"
                               ") and no journal; pass --overwrite to replace them, or another "
                               "--out")
        return 0, []
    held = read_journal(journal)
    if held["header"].get("fingerprint") != fingerprint:
        raise JournalError(f"--out {out} holds another study's results (its journal's "
                           "fingerprint differs); pass --overwrite to replace them, or another "
                           "--out")
    done = len(finished_rows(held))
    if not args.resume:
        raise JournalError(f"--out {out} holds this study's journal ({done} of "
                           f"{held['header']['n_rows']} rows); pass --resume to finish it, or "
                           "--overwrite to start again")
    return done, []


def _write_sweep_outputs(table, out, config, grid, measures):
    """Write table.csv, table.json and the figures, each listed in the manifest before it is
    written (a file cut short by a crash is still ours to overwrite); returns their paths and
    table.json's text (what ``--json`` prints)."""
    from .studies import plot_allowable_vs_n, plot_sweep
    outputs = _sweep_outputs(config, grid, measures)
    names = sorted(set(_manifest_files(out)) | {name for name, _, _ in outputs})
    (out / SWEEP_MANIFEST).write_text(_json_text({"lmi_ptc_sweep_outputs": names}))
    table_json = _json_text(table)   # the table as lmi_ptc.load reads it, and its origin
    style = _plot_style(config.get("plots", {}))
    for name, y, x in outputs:
        path = out / name
        try:
            if name == "table.csv":
                table.to_csv(path)
            elif name == "table.json":
                path.write_text(table_json)
            elif name == "allowable_vs_N.png":
                plot_allowable_vs_n(table, **style, **_allowable_bounds(config.get("plots", {}))
                                    ).savefig(path, dpi=120)
            else:
                plot_sweep(table, x, y, **style).savefig(path, dpi=120)
        except OSError as exc:   # a full disk: name the file; the rows are in the journal
            raise OSError(exc.errno, f"{exc.strerror or exc} while writing {path}; every row is "
                          f"in {out / SWEEP_JOURNAL}: free the space and rerun with --resume to "
                          "write the outputs") from exc
    return [out / name for name, _, _ in outputs], table_json


#: The top-level help's examples (``lmi-ptc --help``).
EXAMPLES = """\
examples:
  lmi-ptc paper                         reproduce the paper's example, certify and simulate it
  lmi-ptc paper --json --no-simulate    the same as strict JSON, without the simulation
  lmi-ptc design examples/paper_design.toml --json
                                        the design a configuration asks for, as JSON
  lmi-ptc simulate examples/paper_simulate.toml --figure run.png
                                        design, simulate, check the Lyapunov bound, plot
  lmi-ptc simulate examples/real_loop.toml --json --progress
                                        the progress of the design and the run on stderr
  lmi-ptc codesign examples/codesign.toml --figure search.png
                                        gains K, G co-designed for the real loop, certified
  lmi-ptc sweep examples/study_paper.toml --out study --executor serial
                                        a conservatism study: table.csv, table.json, figures
  lmi-ptc sweep examples/study_paper.toml --out study --resume
                                        finish an interrupted study (only its missing rows)
  lmi-ptc sweep STUDY.toml --executor dask://127.0.0.1:8786 --json
                                        on a Dask cluster, the table as JSON on stdout

Followers are numbered 1..N in every message and table (the leader is agent 0); the Python API
indexes them from 0 (docs/conventions.md). Bad input ends with status 2 and one line on stderr,
Ctrl-C with status 130; --debug shows the traceback of an unexpected error.
"""


def _add_progress_option(parser, what):
    parser.add_argument("--progress", action="store_true",
                        help=f"report the progress of {what} on stderr: a tqdm bar when tqdm is "
                             "installed, else a short line a step (throttled: "
                             "lmi_ptc.tolerances.PROGRESS_LINE_SECONDS); stdout stays as "
                             "without it")


def build_parser():
    parser = argparse.ArgumentParser(
        prog="lmi-ptc", epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Design, certify and simulate prescribed-time leader-following consensus\n"
                    "(matrix pencils and LMIs), and run conservatism studies.")
    parser.add_argument("--version", action="version", version=f"lmi_ptc {__version__}")
    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of an unexpected error (also LMI_PTC_DEBUG=1)")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("paper", help="reproduce the paper's example and print a certified design")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--no-simulate", action="store_true", help="skip the closed-loop simulation")
    p.add_argument("--figure", default="paper_simulation.png",
                   help="where to save the simulation figure")
    p.set_defaults(func=_cmd_paper)
    p = sub.add_parser("design", help="run the design a configuration file asks for")
    p.add_argument("config", help="TOML configuration (see lmi_ptc.config)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--matrices", action="store_true", help="with --json, include Pc and P0")
    _add_progress_option(p, "the design (a real-loop design's search on b)")
    p.set_defaults(func=_cmd_design)
    p = sub.add_parser("simulate",
                       help="design, then simulate the closed loop, from a configuration file")
    p.add_argument("config", help="TOML configuration (see lmi_ptc.config)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--figure", help="save the plot to this file (png, pdf, svg, ...)")
    _add_progress_option(p, "the design (a real-loop design's search on b) and the simulation")
    p.set_defaults(func=_cmd_simulate)
    p = sub.add_parser("codesign",
                       help="co-design the gains K and G for the real loop from a configuration")
    p.add_argument("config", help="TOML configuration: [problem], [codesign] (see lmi_ptc.config)")
    p.add_argument("--json", action="store_true",
                   help="print the result (with provenance) as strict JSON on stdout")
    p.add_argument("--matrices", action="store_true",
                   help="with --json, include the matrices (certificates' P)")
    p.add_argument("--figure", help="save the search's (or the front's) plot to this file")
    p.add_argument("--quiet", action="store_true",
                   help="no progress (a bar with tqdm, else a line a step on stderr)")
    p.set_defaults(func=_cmd_codesign)
    p = sub.add_parser("sweep", help="run a conservatism study from a TOML file")
    p.add_argument("config", help="TOML study: [problem], [grid], [sweep], [plots]")
    p.add_argument("--out", default="study-out", help="output folder (default: study-out)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress (a bar with tqdm, else a line a second on stderr)")
    p.add_argument("--json", action="store_true",
                   help="print the table (as in table.json) as strict JSON on stdout")
    p.add_argument("--executor", metavar="process|serial|dask://HOST:PORT",
                   help="where the rows run (overrides [sweep] executor; default: process, a "
                        "local process pool)")
    again = p.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true",
                       help="finish the study whose journal is in --out (only its missing rows)")
    again.add_argument("--overwrite", action="store_true",
                       help="discard the results a sweep wrote in --out (its journal and the "
                            "files its manifest.json lists), once every other check has passed")
    p.set_defaults(func=_cmd_sweep)
    return parser


#: Exit status of bad input, of an interrupt (128 + SIGINT) and of a bug in lmi_ptc.
EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_BUG, EXIT_BROKEN_PIPE = 2, 130, 1, 141


def _say(message):
    print("lmi-ptc: " + message.replace("\n", " "), file=sys.stderr)


def _prepare_streams():
    """Whether standard output is open; a closed standard error becomes ``os.devnull``, and both
    write what they cannot encode as backslash escapes (module docstring)."""
    if sys.stderr is None:
        sys.stderr = open(os.devnull, "w")
    for stream in (sys.stdout, sys.stderr):
        if hasattr(stream, "reconfigure"):
            stream.reconfigure(errors="backslashreplace")
    return sys.stdout is not None


def _reader_gone():
    """Standard output's reader went away: what is still buffered goes to ``os.devnull`` (not
    to a second BrokenPipeError at exit)."""
    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):   # no file descriptor (a test's capture)
        pass
    return EXIT_BROKEN_PIPE


def main(argv=None):
    """Run the command line; returns the exit status (module docstring)."""
    if not _prepare_streams():
        _say("error: standard output is closed: the results would be lost; nothing was done")
        return EXIT_BAD_INPUT
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "matrices", False) and not getattr(args, "json", False):
        _say("error: --matrices needs --json: the matrices are written into the JSON output")
        return EXIT_BAD_INPUT
    debug = args.debug or os.environ.get("LMI_PTC_DEBUG", "") not in ("", "0")
    try:
        status = args.func(args)
        sys.stdout.flush()     # a reader gone is found here, not at the interpreter's exit
        return status
    except BrokenPipeError:
        return _reader_gone()
    # OSError: a file the checks could not foresee (a full disk, a removed folder)
    except (LmiPtcError, OSError) as exc:
        _say(f"error: {type(exc).__name__}: {exc}")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        _say("interrupted")
        return EXIT_INTERRUPTED
    except Exception as exc:
        if debug:
            raise
        _say(f"internal error (a bug in lmi_ptc; please report it with the traceback that "
             f"--debug or LMI_PTC_DEBUG=1 shows): {type(exc).__name__}: {exc}")
        return EXIT_BUG


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
