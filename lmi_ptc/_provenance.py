"""What produced a result: the toolbox's version and commit, its dependencies, the machine.

:func:`provenance` is recorded in every result the toolbox saves (the command line's JSON, a
sweep's ``table.json`` and journal header, the benchmark results), so that a saved number can be
traced to the code and the solver that computed it. It imports none of the packages it names
(their versions come from the installed distributions' metadata), so it costs milliseconds.
"""

from datetime import datetime, timezone
from functools import lru_cache
from importlib import metadata
import json
import os
from pathlib import Path
import platform
import subprocess

from .tolerances import GIT_TIMEOUT_SECONDS

__all__ = ["provenance", "DEPENDENCIES"]

#: The distributions whose versions a result records (the core dependencies and the solver).
DEPENDENCIES = ("numpy", "scipy", "cvxpy", "clarabel", "matplotlib")

_PACKAGE = Path(__file__).resolve().parent


def _version(distribution):
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


def _git(*args):
    """Output of ``git -C <the package's folder> args``, or None (no git, not a checkout, a
    failure, a timeout): provenance never fails on account of git."""
    try:
        done = subprocess.run(["git", "-C", str(_PACKAGE), *args], capture_output=True,
                              text=True, timeout=GIT_TIMEOUT_SECONDS, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


#: Written by the build (setup.py) into an installed package: the commit it was built from.
BUILD_COMMIT_FILE = _PACKAGE / "_build_commit.json"


def _build_commit():
    """``(commit, dirty, "build")`` recorded by the build, ``(None, None, None)`` without one."""
    try:
        record = json.loads(BUILD_COMMIT_FILE.read_text())
        return record["git_commit"], record["git_dirty"], "build"
    except (OSError, ValueError, KeyError, TypeError):
        return None, None, None


@lru_cache(maxsize=1)
def _git_state():
    """``(commit, dirty, source)`` of this package: from git when the package runs from its
    checkout (``source = "checkout"``), else as the build recorded it (``"build"``: an install
    by ``pip install .``), else ``(None, None, None)``. A wheel installed inside some other
    repository does not take that repository's commit."""
    top = _git("rev-parse", "--show-toplevel")
    if not top or Path(top).resolve() != _PACKAGE.parent:
        return _build_commit()
    commit = _git("rev-parse", "HEAD")
    status = _git("status", "--porcelain", "--untracked-files=no")
    return commit, (None if status is None else bool(status)), "checkout"


def provenance():
    """What produced a result: versions, commit, machine and date.

    Returns
    -------
    dict
        ``lmi_ptc`` (the toolbox's version), ``git_commit`` and ``git_dirty`` (the commit the
        package runs from and whether tracked files differed from it), ``git_source``
        (``"checkout"``: asked of git, the package running from its checkout; ``"build"``:
        recorded when the package was built by ``pip install .``; None, with the commit, when
        neither is known), ``python``, the version of each
        of :data:`DEPENDENCIES` (None when not installed), ``machine`` (architecture, cores,
        platform) and ``date`` (UTC, ISO 8601).

    Examples
    --------
    >>> from lmi_ptc import provenance
    >>> sorted(provenance())[:3]
    ['clarabel', 'cvxpy', 'date']
    """
    from . import __version__
    commit, dirty, source = _git_state()
    return {"lmi_ptc": __version__, "git_commit": commit, "git_dirty": dirty, "git_source": source,
            "python": platform.python_version(),
            **{name: _version(name) for name in DEPENDENCIES},
            "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.platform()}",
            "date": datetime.now(timezone.utc).isoformat(timespec="seconds")}
