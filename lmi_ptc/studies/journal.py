"""The journal of a sweep: every finished row on disk, fsynced, as it finishes.

A journal is a JSON-lines file (strict JSON, :func:`lmi_ptc.to_json`): a header holding the
study's fingerprint (a hash of the base problem, the configurations, the measures and the toolbox
version) and the number of rows, then one line per finished row (``{"index", "row", "lost"}``).
A sweep resumes only a journal of its own fingerprint; a last line cut short by a kill is ignored
and dropped on resume.
"""

from pathlib import Path
import hashlib
import json
import os

from .._provenance import provenance
from .._results import from_plain_json, to_json, to_plain
from ..exceptions import JournalError

__all__ = ["JOURNAL_FORMAT", "fingerprint", "read_journal", "finished_rows", "Journal",
           "open_journal"]


#: Version of the journal format (the header's ``lmi_ptc_sweep_journal`` entry).
JOURNAL_FORMAT = 1


def fingerprint(base_problem, configs, measures):
    from .. import __version__   # rows of another toolbox version are not this study's rows
    study = {"format": JOURNAL_FORMAT, "lmi_ptc": __version__, "problem": to_plain(base_problem),
             "configurations": to_plain(configs), "measures": list(measures)}
    text = json.dumps(study, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def read_journal(path):
    """The contents of a sweep journal (``journal=`` of :func:`sweep`).

    A journal is a JSON-lines file: a header line ``{"lmi_ptc_sweep_journal": 1, "fingerprint":
    ..., "n_rows": ..., "axes": [...], "measures": [...]}``, then one line per finished row,
    ``{"index": i, "row": {...}, "lost": false}``, appended and fsynced as rows finish. A row is
    *lost* when the executor could not run it (its worker died beyond the retry budget); resuming
    reruns lost rows. A later line for an index replaces an earlier one. A last line cut short (the
    writer killed mid-line) is ignored.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    dict
        ``header`` (the header line), ``rows`` (index -> row of every finished row, lost rows
        included), ``lost`` (set of the lost indices) and ``valid_bytes`` (the length of the
        complete lines).

    Raises
    ------
    JournalError
        The file is not a sweep journal, or a line other than the last is not valid.
    """
    data = Path(path).read_bytes()
    lines = data.split(b"\n")
    complete = lines[:-1]  # what follows the last newline is a line cut short, or nothing
    header = _journal_line(complete[0], path, 1) if complete else None
    if not (isinstance(header, dict) and header.get("lmi_ptc_sweep_journal") == JOURNAL_FORMAT
            and isinstance(header.get("fingerprint"), str)
            and isinstance(header.get("n_rows"), int)):
        raise JournalError(f"{path} is not a sweep journal (format {JOURNAL_FORMAT})")
    rows, lost = {}, set()
    for number, line in enumerate(complete[1:], start=2):
        entry = _journal_line(line, path, number)
        index = entry.get("index") if isinstance(entry, dict) else None
        if not isinstance(index, int) or not 0 <= index < header["n_rows"]:
            raise JournalError(f"{path}, line {number}: not a row of this journal")
        rows[index] = entry["row"]
        if entry.get("lost"):
            lost.add(index)
        else:
            lost.discard(index)
    return {"header": header, "rows": rows, "lost": lost,
            "valid_bytes": len(data) - len(lines[-1])}


def _journal_line(line, path, number):
    try:
        return from_plain_json(json.loads(line))
    except ValueError as exc:
        raise JournalError(f"{path}, line {number}: not valid JSON ({exc})") from None


class Journal:
    """Appends finished rows to a journal file, each batch flushed and fsynced."""

    def __init__(self, path, header, keep_bytes=None):
        self.path = path
        if keep_bytes is None:
            self._fh = open(path, "w")
            self._write([header])
        else:
            self._fh = open(path, "r+")
            self._fh.truncate(keep_bytes)  # drop a line cut short before appending
            self._fh.seek(keep_bytes)

    def append(self, items, lost):
        self._write([{"index": i, "row": row, "lost": lost} for i, row in items])

    def _write(self, entries):
        # strict JSON (a non-finite number is null with a reason), read back by read_journal
        self._fh.write("".join(to_json(e, indent=None) + "\n" for e in entries))
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self):
        self._fh.close()


def open_journal(path, resume, fingerprint, keys, measures, n_rows):
    """The journal of a sweep and the rows it already holds (index -> row, lost rows left out)."""
    if path is None:
        if resume:
            raise JournalError("resume=True needs journal=PATH, the journal to resume")
        return None, {}
    path = Path(path)
    header = {"lmi_ptc_sweep_journal": JOURNAL_FORMAT, "fingerprint": fingerprint,
              "n_rows": n_rows, "axes": list(keys), "measures": list(measures),
              "provenance": provenance()}
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        return Journal(path, header), {}
    if not resume:
        raise JournalError(f"journal {path} exists; pass resume=True to finish it, or another "
                           "journal path")
    old = read_journal(path)
    if old["header"].get("fingerprint") != fingerprint:
        raise JournalError(f"journal {path} belongs to another study (fingerprint "
                           f"{str(old['header'].get('fingerprint'))[:12]}, this study "
                           f"{fingerprint[:12]}); use another journal path")
    return Journal(path, header, keep_bytes=old["valid_bytes"]), finished_rows(old)


def finished_rows(held):
    """index -> row of the rows a journal (:func:`read_journal`) holds as done: its lost rows
    are to be rerun."""
    return {i: row for i, row in held["rows"].items() if i not in held["lost"]}
