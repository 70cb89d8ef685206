"""The command line's output paths, checked before any work (internal).

A command that writes files checks where it will write them before it starts
computing, so that a bad ``--out`` or ``--figure`` costs nothing and no finished
work is thrown away by a late failure: a folder is created (with its parents)
and a file's folder likewise, and each is probed for writing; a figure's file
name must end in a format matplotlib writes. Every refusal is a
:class:`~lmi_ptc.exceptions.ConfigError` naming the option and the path.
"""

import os
from pathlib import Path
import tempfile

from .exceptions import ConfigError

__all__ = ["output_folder", "output_file", "figure_formats"]


def figure_formats():
    """The formats matplotlib saves a figure to: ``{extension: description}``."""
    from matplotlib.figure import Figure
    return Figure().canvas.get_supported_filetypes()


def _refuse(option, path, why):
    raise ConfigError(f"{option} {str(path)!r}: {why}")


def _nearest_existing(path):
    """The path itself or its nearest existing ancestor."""
    for candidate in (path, *path.parents):
        if os.path.lexists(candidate):
            return candidate
    return Path(".")


def _check_named(path, option):
    """An empty name is refused: ``Path("")`` is the current folder, which nobody meant."""
    if str(path) == "":
        _refuse(option, path, "is empty; name a file or folder")


def output_folder(path, option="--out"):
    """Create the folder ``path`` (and its parents) and check that files can be written in it.

    Parameters
    ----------
    path : str or path-like
    option : str
        The command-line option that named it, for the message.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    ConfigError
        ``path`` is a file, lies under a file, cannot be created, or is not writable.
    """
    _check_named(path, option)
    folder = Path(path)
    existing = _nearest_existing(folder)
    if not existing.is_dir():
        what = (f"a symbolic link to {os.readlink(existing)!r}, which does not exist"
                if existing.is_symlink() else "a file")
        _refuse(option, path, f"is {what}, not a folder" if existing == folder else
                f"lies under {str(existing)!r}, which is {what}, not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        _refuse(option, path, f"cannot write there: {exc.strerror or exc}")
    return folder


def output_file(path, option, *, figure=False):
    """Check that ``path`` can be written (its folder created if missing) before the work.

    Parameters
    ----------
    path : str or path-like
    option : str
        The command-line option that named it, for the message.
    figure : bool
        The file is a matplotlib figure: its extension must be a format of
        :func:`figure_formats` (without one matplotlib would add ``.png`` to the name).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    ConfigError
        An unknown figure format, ``path`` a folder, or a file that cannot be written there.
    """
    _check_named(path, option)
    target = Path(path)
    if figure:
        formats = figure_formats()
        ext = target.suffix[1:].lower()
        if ext not in formats:
            _refuse(option, path, (f"unknown figure format {ext!r}" if ext else "no extension")
                    + f"; the file name must end in one of {', '.join(sorted(formats))}")
    if target.is_dir():
        _refuse(option, path, "is a folder; give a file name")
    output_folder(target.parent, f"{option} folder")
    if target.exists() and not os.access(target, os.W_OK):
        _refuse(option, path, "exists and is not writable")
    return target
