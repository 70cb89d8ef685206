"""The journal of a sweep: every finished row on disk, fsynced, as it finishes.

A journal is a JSON-lines file (strict JSON, :func:`lmi_ptc.to_json`): a header holding the
study's fingerprint (a hash of the base problem, the configurations, the measures and the toolbox
version) and the number of rows, then one line per finished row (``{"index", "row", "lost"}``).
A sweep resumes only a journal of its own fingerprint and number of rows, every journaled row's
axis values equal to its configuration's; a last line cut short by a kill is ignored and dropped
on resume. One sweep writes a journal at a time: the writer holds an exclusive lock
(``fcntl.flock``, where the platform has it) from before it reads the journal until it closes
it, and a second writer is refused with a :class:`~lmi_ptc.exceptions.JournalError`; lines are
appended (``O_APPEND``). A row's measure values are taken as journaled: only a recomputation
could check them, and the fingerprint and the axes already tie the row to its configuration.
"""

from pathlib import Path
import hashlib
import json
import os
import stat

try:
    import fcntl
except ImportError:   # pragma: no cover - no advisory locks on this platform
    fcntl = None

from .._provenance import provenance
from .._results import from_plain_json, to_json, to_plain
from ..exceptions import JournalError
from .rows import row_value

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
    _regular_file(path)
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
        index, row, is_lost = _row_entry(_journal_line(line, path, number), header, path, number)
        rows[index] = row
        if is_lost:
            lost.add(index)
        else:
            lost.discard(index)
    return {"header": header, "rows": rows, "lost": lost,
            "valid_bytes": len(data) - len(lines[-1])}


def _regular_file(path):
    """Refuse a journal that is not a regular file: reading a FIFO waits for a writer forever,
    and /dev/zero never ends."""
    path = Path(path)
    if path.exists() and not path.is_file():
        what = ("a folder" if path.is_dir() else "a FIFO" if stat.S_ISFIFO(path.stat().st_mode)
                else "a device or special file")
        raise JournalError(f"journal {path} is {what}, not a regular file; give a file path")


def _journal_line(line, path, number):
    try:
        return from_plain_json(json.loads(line))
    except (ValueError, RecursionError) as exc:   # RecursionError: nested beyond the parser
        what = "nested too deeply" if isinstance(exc, RecursionError) else exc
        raise JournalError(f"{path}, line {number}: not valid JSON ({what})") from None


def _row_entry(entry, header, path, number):
    """``(index, row, lost)`` of a row line, checked: an integer index within the header's
    rows, a row that is a JSON object, ``lost`` a boolean."""
    if not isinstance(entry, dict):
        raise JournalError(f"{path}, line {number}: not a row of this journal (not an object)")
    index, row, is_lost = entry.get("index"), entry.get("row"), entry.get("lost", False)
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < header["n_rows"]:
        raise JournalError(f"{path}, line {number}: not a row of this journal (index {index!r}, "
                           f"{header['n_rows']} rows)")
    if not isinstance(row, dict):
        raise JournalError(f"{path}, line {number}: its \"row\" must be a JSON object; got "
                           f"{type(row).__name__}")
    if not isinstance(is_lost, bool):
        raise JournalError(f"{path}, line {number}: its \"lost\" must be true or false; got "
                           f"{is_lost!r}")
    return index, row, is_lost


def _locked(path, mode):
    """``path`` opened in ``mode`` with an exclusive lock held (JournalError if another writer
    holds it; no lock where the platform has no ``fcntl``)."""
    fh = open(path, mode)
    if fcntl is not None:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            raise JournalError(f"journal {path} is being written by another sweep (it holds the "
                               "journal's lock); wait for it to end, or use another journal "
                               "path") from None
    return fh


class Journal:
    """Appends finished rows to a journal file, each batch flushed and fsynced, holding the
    journal's lock (module docstring) from its opening to :meth:`close`.

    ``Journal.create(path, header)`` writes a new journal (refused if the path exists);
    ``Journal.locked(path)`` takes the lock of an existing one, to read it before
    :meth:`keep` truncates a line cut short and appends."""

    def __init__(self, path, fh):
        self.path, self._fh = path, fh

    @classmethod
    def create(cls, path, header):
        try:
            journal = cls(path, _locked(path, "x"))
        except FileExistsError:
            raise JournalError(f"journal {path} was created by another sweep meanwhile; pass "
                               "resume=True to finish it, or another journal path") from None
        journal._write([header])
        return journal

    @classmethod
    def locked(cls, path):
        return cls(path, _locked(path, "a"))

    def keep(self, valid_bytes):
        """Drop what follows the complete lines (a line cut short) before appending."""
        self._fh.flush()
        os.ftruncate(self._fh.fileno(), valid_bytes)

    def append(self, items, lost):
        self._write([{"index": i, "row": row, "lost": lost} for i, row in items])

    def _write(self, entries):
        # strict JSON (a non-finite number is null with a reason), read back by read_journal
        try:
            self._fh.write("".join(to_json(e, indent=None) + "\n" for e in entries))
            self._fh.flush()
            os.fsync(self._fh.fileno())
        except OSError as exc:   # a full disk: say which file, and that its rows are kept
            raise JournalError(f"could not write the journal {self.path}: "
                               f"{exc.strerror or exc}; the rows it holds are kept: free the "
                               "space and resume (resume=True, or lmi-ptc sweep --resume)"
                               ) from exc

    def close(self):
        self._fh.close()


def open_journal(path, resume, fingerprint, keys, measures, configs):
    """The journal of a sweep over ``configs`` and the rows it already holds (index -> row,
    lost rows left out), the journal locked for this sweep (module docstring)."""
    if path is None:
        if resume:
            raise JournalError("resume=True needs journal=PATH, the journal to resume")
        return None, {}
    path = Path(path)
    _regular_file(path)
    header = {"lmi_ptc_sweep_journal": JOURNAL_FORMAT, "fingerprint": fingerprint,
              "n_rows": len(configs), "axes": list(keys), "measures": list(measures),
              "provenance": provenance()}
    if not path.exists():
        if resume:   # a mistyped path would otherwise start the study afresh, silently
            raise JournalError(f"resume=True, but journal {path} does not exist; check the "
                               "path, or pass resume=False to start the study")
        path.parent.mkdir(parents=True, exist_ok=True)
        return Journal.create(path, header), {}
    if not resume:
        raise JournalError(f"journal {path} exists; pass resume=True to finish it, or another "
                           "journal path")
    journal = Journal.locked(path)
    try:
        old = read_journal(path)
        _check_resumed(path, old, fingerprint, configs)
        journal.keep(old["valid_bytes"])
    except BaseException:
        journal.close()
        raise
    return journal, finished_rows(old)


def _check_resumed(path, old, fingerprint, configs):
    """A journal to resume must be this study's: its fingerprint, its number of rows and, row
    by row, the axis values of the configuration at the row's index."""
    header = old["header"]
    if header.get("fingerprint") != fingerprint:
        raise JournalError(f"journal {path} belongs to another study (fingerprint "
                           f"{str(header.get('fingerprint'))[:12]}, this study "
                           f"{fingerprint[:12]}); use another journal path")
    if header["n_rows"] != len(configs):
        raise JournalError(f"journal {path} says it has {header['n_rows']} rows; this study has "
                           f"{len(configs)}: its header was edited")
    for index, row in old["rows"].items():
        for key, value in configs[index].items():
            if key not in row or row[key] != row_value(key, value):
                raise JournalError(f"journal {path}: row {index} has {key} = "
                                   f"{row.get(key)!r}, but configuration {index} of this study "
                                   f"has {row_value(key, value)!r}; the journal was edited or is "
                                   "not this study's")


def finished_rows(held):
    """index -> row of the rows a journal (:func:`read_journal`) holds as done: its lost rows
    are to be rerun."""
    return {i: row for i, row in held["rows"].items() if i not in held["lost"]}
