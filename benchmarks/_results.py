"""What every benchmark script records about the run, how it saves a table, and how it runs a
row in a fresh process (shared by the benchmark scripts)."""

import json
import multiprocessing as mp
import re
import time
from pathlib import Path

from lmi_ptc import provenance, to_json

RESULTS = Path(__file__).resolve().parent / "results"
DOCS_BENCHMARKS = Path(__file__).resolve().parent.parent / "docs" / "benchmarks.md"


def section_markers(name, script):
    """The comments around the section ``name`` that ``benchmarks/<script>`` writes into
    docs/benchmarks.md."""
    return f"<!-- {name}: benchmarks/{script} -->", f"<!-- end of {name} -->"


def replace_section(text, name, script, section):
    """``text`` with the section ``name`` replaced by ``section`` (appended when missing)."""
    begin, end = section_markers(name, script)
    block = f"{begin}\n{section}\n{end}"
    if begin in text and end in text:
        return text[:text.index(begin)] + block + text[text.index(end) + len(end):]
    return text.rstrip() + "\n\n" + block + "\n"


def replace_docs_section(name, script, section):
    """Replace the section in docs/benchmarks.md (when that file exists)."""
    if DOCS_BENCHMARKS.exists():
        DOCS_BENCHMARKS.write_text(replace_section(DOCS_BENCHMARKS.read_text(), name, script,
                                                   section))


def marked_sections(text):
    """Every section of ``text`` that a benchmark script wrote between its markers, in order."""
    return [m.group(0) for m in
            re.finditer(r"<!-- ([^:>]+): benchmarks/\S+ -->.*?<!-- end of \1 -->", text, re.S)]


def run_meta(**extra):
    """What produced the results (lmi_ptc.provenance: the toolbox's version and git commit, the
    versions of Python, numpy, scipy, cvxpy, clarabel and matplotlib, the machine, the date in
    UTC), and any extra fields."""
    return {**provenance(), **extra}


def save(name, text, meta, rows):
    """Write ``results/<name>.md`` (the printed table) and ``results/<name>.json`` (meta, rows)."""
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"{name}.md").write_text(text if text.endswith("\n") else text + "\n")
    # strict JSON: a non-finite number is null with a "<name>_reason" sibling (lmi_ptc.to_json)
    (RESULTS / f"{name}.json").write_text(to_json({"meta": meta, "rows": rows}))


def _child(conn, fn, args):
    try:
        conn.send(("ok", fn(*args)))
    except Exception as exc:  # the row records the failure; the suite goes on
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
    conn.close()


def read_rows(journal, resume):
    """The rows journaled in ``journal`` (a JSON-lines file) when ``resume`` and it exists, else
    none: a benchmark run with ``--resume`` keeps the rows an interrupted run finished."""
    return ([json.loads(line) for line in journal.read_text().splitlines()]
            if resume and journal.exists() else [])


def write_rows(journal, rows):
    """Journal every row so far (JSON lines), after each row finishes."""
    journal.parent.mkdir(exist_ok=True)
    with journal.open("w") as fh:
        for r in rows:
            fh.write(json.dumps(r) + "\n")


def find_row(rows, key):
    """The first row whose fields include every item of ``key``, or None."""
    return next((r for r in rows if all(r.get(k) == v for k, v in key.items())), None)


def run_in_fresh_process(fn, *args, timeout=None, key=None):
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
        why = (f"no result within {timeout:g} s" if timeout and elapsed >= timeout
               else "the row's process died")
        return {**(key or {}), "error": why, "time_s": elapsed}
    status, value = result
    if status == "error":
        return {**(key or {}), "error": value, "time_s": elapsed}
    return value
