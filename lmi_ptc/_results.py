"""One base for every result object (internal): plain dicts, a short repr, a readable summary.

Every result of the toolbox (syntheses, designs, robust designs, simulations,
tables) is a frozen dataclass deriving from :class:`Result`, declared with
``repr=False`` so that the short repr here is the one used:

* ``to_dict(matrices=True)`` -- every field as plain Python (lists, floats,
  nested dicts), through the one converter :func:`to_plain`. With
  ``matrices=False`` arrays of two or more dimensions are left out (at any
  depth), so that the dict of a large design stays small; a
  :class:`~lmi_ptc.model.ConsensusProblem` is always included in full (it is
  the input that reproduces the result).
* ``repr`` -- the class name and the scalar fields named by ``_repr_fields``
  (a problem as its own short repr), never a matrix.
* ``summary()`` -- a plain-text report (the command line prints exactly this).

Every JSON file or stream the toolbox writes goes through :func:`to_json`: strict JSON
(RFC 8259, no ``NaN`` or ``Infinity``). A non-finite float becomes ``null`` and, when it is the
value of a key ``name`` in an object, a sibling key ``name_reason`` says what it was: ``"inf"``,
``"-inf"`` or ``"nan"`` for a number, or for a list a list of the same nesting with those strings
where the value was not finite and ``null`` elsewhere.
"""

from dataclasses import fields
import json
import math

import numpy as np

__all__ = ["Result", "to_plain", "to_json", "from_json", "from_plain_json", "format_table",
           "format_value", "markdown_cell"]

_DROP = object()   # marker: leave this entry out of the dict


def to_plain(value, matrices=True):
    """``value`` as plain Python: arrays as nested lists, numpy scalars as Python scalars, results
    and problems through their ``to_dict``; with ``matrices=False`` arrays of ndim >= 2 become
    :data:`_DROP` (their keys are left out)."""
    if isinstance(value, np.ndarray):
        if not matrices and value.ndim >= 2:
            return _DROP
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, Result):
        return value.to_dict(matrices=matrices)
    if hasattr(value, "to_dict"):   # ConsensusProblem, Network, SolveInfo: inputs, always in full
        return value.to_dict()
    if isinstance(value, dict):
        out = {k: to_plain(v, matrices) for k, v in value.items()}
        return {k: v for k, v in out.items() if v is not _DROP}
    if isinstance(value, (tuple, list)):
        return [v for v in (to_plain(v, matrices) for v in value) if v is not _DROP]
    return value


def _nonfinite_reason(value):
    """``(value with non-finite floats as None, reason or None)`` of a plain value; the reason
    of a list is a list of the same nesting (None where finite), None when all is finite."""
    if isinstance(value, float) and not math.isfinite(value):
        return None, "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, dict):
        return _null_nonfinite(value), None
    if isinstance(value, list):
        pairs = [_nonfinite_reason(v) for v in value]
        reasons = [r for _, r in pairs]
        return [v for v, _ in pairs], (reasons if any(r is not None for r in reasons) else None)
    return value, None


def _null_nonfinite(obj):
    """A plain dict with every non-finite float as None, and its ``<key>_reason`` sibling."""
    out = {}
    for key, value in obj.items():
        clean, reason = _nonfinite_reason(value)
        out[key] = clean
        if reason is not None:
            out[f"{key}_reason"] = reason
    return out


def to_json(value, *, matrices=True, indent=2):
    """``value`` as strict JSON text: through :func:`to_plain`, every non-finite float as ``null``
    with a ``<key>_reason`` sibling (``"inf"``, ``"-inf"``, ``"nan"``; module docstring).

    Parameters
    ----------
    value : object
        A result, a dict or list of plain values and results.
    matrices : bool
        As for :func:`to_plain` (False leaves out arrays of ndim >= 2).
    indent : int or None

    Returns
    -------
    str
        JSON text that any strict parser accepts (written with ``allow_nan=False``).
    """
    plain, _ = _nonfinite_reason(to_plain(value, matrices))
    return json.dumps(plain, indent=indent, allow_nan=False, default=str)


def _restore_nonfinite(value, reason):
    """Inverse of :func:`_nonfinite_reason`: ``value`` with its reason's floats put back."""
    if isinstance(reason, str) and value is None:
        return float(reason)
    if isinstance(reason, list) and isinstance(value, list) and len(reason) == len(value):
        return [_restore_nonfinite(v, r) for v, r in zip(value, reason)]
    return from_plain_json(value)


def from_plain_json(value):
    """A value parsed from :func:`to_json`'s text with its non-finite floats restored: a
    ``null`` with a ``<key>_reason`` sibling becomes that float again, the sibling dropped."""
    if isinstance(value, list):
        return [from_plain_json(v) for v in value]
    if not isinstance(value, dict):
        return value
    out = {}
    for key, item in value.items():
        if key.endswith("_reason") and key[:-len("_reason")] in value:
            continue
        out[key] = _restore_nonfinite(item, value.get(f"{key}_reason"))
    return out


def from_json(text):
    """The value of :func:`to_json`'s text, its non-finite floats restored (inf, -inf, NaN).

    Examples
    --------
    >>> from lmi_ptc import from_json, to_json
    >>> to_json({"b": float("inf")}, indent=None)
    '{"b": null, "b_reason": "inf"}'
    >>> from_json(to_json({"b": float("inf")}))
    {'b': inf}
    """
    return from_plain_json(json.loads(text))


def format_value(x):
    """A value as a table cell: floats to 6 significant digits, booleans as yes / NO."""
    if x is None:
        return "-"
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "NO"
    if isinstance(x, (float, np.floating)):
        return str(float(x)) if not np.isfinite(x) else f"{x:.6g}"
    return str(x)


def markdown_cell(value):
    """``value`` as the text of a Markdown table cell: ``|`` escaped (``\\|``; a bare one would
    end the cell) and line breaks as spaces (a table row is one line)."""
    text = " ".join(str(value).splitlines())
    return text.replace("|", "\\|")


def format_table(header, rows, *, markdown=False):
    """A table of ``header`` and ``rows`` (cells as given, through ``str``): plain text with
    columns sized to their contents, or with ``markdown=True`` a Markdown (GFM) table whose
    cells are escaped by :func:`markdown_cell`."""
    if markdown:
        def md_line(cells):
            return "| " + " | ".join(markdown_cell(c) for c in cells) + " |"
        return "\n".join([md_line(header), "|" + "---|" * len(header)]
                         + [md_line(r) for r in rows])
    cells = [[str(h) for h in header]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]

    def line(r):
        return "  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip()

    return "\n".join([line(cells[0]), line(["-" * w for w in widths])]
                     + [line(r) for r in cells[1:]])


def _short(value):
    """A scalar field for repr: floats to 6 significant digits, arrays by their shape."""
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.6g}"
    if isinstance(value, np.ndarray):
        return f"<array {'x'.join(map(str, value.shape))}>"
    return repr(value)


class Result:
    """Base of the result dataclasses: :meth:`to_dict`, a short repr, :meth:`summary`."""

    #: Fields shown by repr (the scalar fields when empty).
    _repr_fields = ()

    def to_dict(self, matrices=True):
        """Plain-Python dict of every field (arrays of ndim >= 2 left out unless ``matrices``)."""
        out = {}
        for f in fields(self):
            v = to_plain(getattr(self, f.name), matrices)
            if v is not _DROP:
                out[f.name] = v
        return out

    def __repr__(self):
        names = self._repr_fields or tuple(
            f.name for f in fields(self)
            if isinstance(getattr(self, f.name), (bool, int, float, str, np.floating, np.integer)))
        parts = [f"{name}={_short(getattr(self, name))}" for name in names]
        return f"{type(self).__name__}({', '.join(parts)})"

    def summary_rows(self):
        """(name, value) rows of :meth:`summary` (default: the scalar fields)."""
        return [(f.name, getattr(self, f.name)) for f in fields(self)
                if isinstance(getattr(self, f.name),
                              (bool, int, float, str, np.floating, np.integer))]

    def summary(self):
        """A plain-text report of the result."""
        rows = [[name, format_value(value)] for name, value in self.summary_rows()]
        return f"{type(self).__name__}\n" + format_table(["field", "value"], rows)
