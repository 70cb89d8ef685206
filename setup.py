"""The build's one hook: record the git commit the package is built from.

``pip install .`` copies the package out of its checkout, where :func:`lmi_ptc.provenance` can
no longer ask git which commit it is; the commit is therefore written, at build time, into the
built package as ``lmi_ptc/_build_commit.json``, which ``provenance`` reads when the package is
not in a checkout. Everything else about the build is in pyproject.toml.
"""

import json
from pathlib import Path
import re
import subprocess

from setuptools import setup
from setuptools.command.build_py import build_py

SOURCE = Path(__file__).resolve().parent

#: lmi_ptc.tolerances.GIT_TIMEOUT_SECONDS, read from its text (the build cannot import the package:
#: numpy is not in the build's environment).
GIT_TIMEOUT_SECONDS = float(re.search(r"^GIT_TIMEOUT_SECONDS = ([0-9.]+)$",
                                      (SOURCE / "lmi_ptc" / "tolerances.py").read_text(),
                                      re.M).group(1))


def _git(*args):
    """Output of ``git -C <the source folder> args``, or None (no git, not a checkout)."""
    try:
        done = subprocess.run(["git", "-C", str(SOURCE), *args], capture_output=True, text=True,
                              timeout=GIT_TIMEOUT_SECONDS, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


class BuildPyWithCommit(build_py):
    """build_py, then ``_build_commit.json`` beside the built package (not for an editable
    install, which runs from the checkout)."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return
        top = _git("rev-parse", "--show-toplevel")
        commit = _git("rev-parse", "HEAD") if top and Path(top).resolve() == SOURCE else None
        status = _git("status", "--porcelain", "--untracked-files=no") if commit else None
        record = {"git_commit": commit, "git_dirty": None if status is None else bool(status)}
        target = Path(self.build_lib) / "lmi_ptc" / "_build_commit.json"
        target.write_text(json.dumps(record) + "\n")


setup(cmdclass={"build_py": BuildPyWithCommit})
