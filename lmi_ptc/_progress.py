"""Progress reports of long calls (internal): a ``progress`` argument becomes a reporter.

``progress`` is None or False (silent, the default: the library never prints), True (a tqdm
bar when tqdm is installed, else silent: tqdm is an optional extra, ``lmi_ptc[progress]``) or a
callable ``progress(done, total, message)``, called after each step with the steps done so far
(``done <= total``, never decreasing), the call's step budget and what the step found, and
once more with ``done == total`` when the call finishes (a search may stop before its budget:
the last message then begins "after k of at most total steps").
"""

from ._validation import progress_option

__all__ = ["Reporter", "reporter", "tqdm_bar", "tqdm_installed"]


def tqdm_bar(total, desc, leave=True):
    """A tqdm bar of ``total`` steps, or None when tqdm is not installed."""
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm(total=total, desc=desc, leave=leave)


def tqdm_installed():
    """Whether ``progress=True`` draws a bar (tqdm can be imported)."""
    try:
        import tqdm.auto  # noqa: F401
    except ImportError:
        return False
    return True


class Reporter:
    """Reports the steps of one call to a callback and/or a bar; use it as a context manager
    (the bar is closed however the call ends)."""

    def __init__(self, total, callback=None, bar=None):
        self.total, self.done = int(total), 0
        self.callback, self.bar = callback, bar

    def step(self, message=""):
        """One step done (the count stops at ``total``: budgets of searches are estimates)."""
        self._move(min(self.done + 1, self.total), message)

    def advance(self, done, message=""):
        """Steps done up to ``done`` (capped at ``total``; a count below the current one reports
        nothing): one report however many steps it covers."""
        done = min(int(done), self.total)
        if done > self.done:
            self._move(done, message)

    def _move(self, done, message):
        if self.bar is not None:
            self.bar.set_postfix_str(message, refresh=False)
            # tqdm redraws at most every mininterval (a forced refresh a step floods a log)
            self.bar.update(done - self.done)
        self.done = done
        if self.callback is not None:
            self.callback(done, self.total, message)

    @property
    def silent(self):
        """Nobody listens (no callback, no bar): a caller may skip building messages."""
        return self.callback is None and self.bar is None

    def note(self, message):
        """A report without a step (e.g. the phase after a search)."""
        self._report(self.done, message)

    def finish(self, message=""):
        """The call's work is done: the last report, with ``done == total``. A search that stops
        before its budget says so (``"after 10 of at most 60 steps: ..."``): its bar, complete
        at the steps taken, went from 10/60 to 10/10 without a word."""
        if self.done < self.total:
            message = f"after {self.done} of at most {self.total} steps" + (
                f": {message}" if message else "")
            if self.bar is not None:   # the bar shows the steps taken, as complete
                self.bar.total = self.bar.n = self.done
        self.done = self.total
        self._report(self.total, message)

    def _report(self, done, message):
        if self.bar is not None:
            self.bar.set_postfix_str(message, refresh=False)
            self.bar.refresh()
        if self.callback is not None:
            self.callback(done, self.total, message)

    def close(self):
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def reporter(progress, total, desc, name="progress"):
    """The :class:`Reporter` of a ``progress`` argument (checked; ``name`` for the error) for a
    call of ``total`` steps; ``desc`` labels the bar."""
    progress = progress_option(progress, name)
    if progress is True:
        return Reporter(total, bar=tqdm_bar(total, desc))
    # not ``progress or None``: a callable object may be falsy (an empty list subclass)
    return Reporter(total, callback=None if progress is False else progress)
