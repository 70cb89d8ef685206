"""The certified bisection shared by both robust searches (internal).

Both searches look for the end of an interval of parameters at which an LMI is
certified: the largest delta_theta scale (:func:`lmi_ptc.robust.certified_delta_theta`,
certified below the limit) and the least b (:func:`lmi_ptc.robust.min_b_gevp`,
certified above it). Every solve either certifies a point (its eigenvalue
recheck holds strictly) or does not; a certified point's certificate is then
moved to its own limit, the threshold of a symmetric-definite pencil, and
backed off until it rechecks strictly (:func:`back_off`). :class:`Bracket`
keeps the certified end and the nearest non-certified trial that no extended
certificate has passed (a rechecked certificate outranks a failed solve).
"""

import numpy as np

from ..tolerances import EXTEND_BACKOFFS

__all__ = ["back_off", "Bracket"]


def back_off(limit, start, direction, rechecks, clip=None):
    """Move a certificate from ``start`` to just inside its own ``limit``.

    Tries ``limit * (1 - direction * backoff)`` for each backoff of ``EXTEND_BACKOFFS``
    (``clip`` applied), stopping once a candidate no longer lies beyond ``start`` in
    ``direction`` (+1: larger, -1: smaller); returns the first candidate at which
    ``rechecks(candidate)`` holds, or None.
    """
    for backoff in EXTEND_BACKOFFS:
        candidate = limit * (1.0 - direction * backoff)
        if clip is not None:
            candidate = clip(candidate)
        if (candidate - start) * direction <= 0:
            return None
        if rechecks(candidate):
            return candidate
    return None


class Bracket:
    """The bracket of a certified 1-d search.

    ``direction = +1``: the parameter is certified below its limit (the scale), the certified
    end is the largest certified point and the open end the smallest non-certified trial above
    it (``outer_default`` when there is none). ``direction = -1``: certified above (b), the
    certified end the least certified point and the open end the largest non-certified trial
    below it (NaN when there is none).
    """

    def __init__(self, direction, certified=None, outer_default=float("nan")):
        self.direction = direction
        self.certified = certified
        self.certificate = None
        self.outer_default = outer_default
        self.failed = []

    def certify(self, x, certificate=None):
        """A certified point (and what certifies it): the certified end moves there when it is
        further on; returns whether it moved."""
        if self.certified is None or (x - self.certified) * self.direction > 0:
            self.certified, self.certificate = x, certificate
            return True
        return False

    def fail(self, x):
        self.failed.append(x)

    @property
    def outer(self):
        """The nearest non-certified trial beyond the certified end (refuted ones ignored)."""
        c = self.certified
        beyond = [x for x in self.failed if c is None or (x - c) * self.direction > 0]
        if not beyond:
            return self.outer_default
        return min(beyond) if self.direction > 0 else max(beyond)

    def converged(self, rtol):
        """Both ends known and ``hi - lo <= rtol hi``."""
        if self.certified is None or not np.isfinite(self.outer):
            return False
        lo, hi = sorted((self.certified, self.outer))
        return bool(hi - lo <= rtol * hi)

    def midpoint(self, geometric_ratio):
        """The geometric midpoint while the ends differ by more than ``geometric_ratio``, else
        the arithmetic one."""
        lo, hi = sorted((self.certified, self.outer))
        return float(np.sqrt(lo * hi)) if 0 < lo < hi / geometric_ratio else 0.5 * (lo + hi)
