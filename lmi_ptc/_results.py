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

A result saved by :func:`to_json` (or :func:`save`) loads back as itself with :func:`from_json`
(or :func:`load`); :func:`to_json`'s Notes give the keys its loader reads.
"""

from dataclasses import fields
import importlib
import json
import math
import os
from pathlib import Path

import numpy as np

__all__ = ["Result", "to_plain", "to_json", "from_json", "from_plain_json", "save", "load",
           "SAVED_TYPES", "format_table", "format_value", "markdown_cell"]

_DROP = object()   # marker: leave this entry out of the dict

#: What a saved object is, and the metadata its loader reads (module docstring).
TYPE_KEY, ARRAYS_KEY, TUPLES_KEY, DROPPED_KEY = (
    "lmi_ptc_type", "lmi_ptc_arrays", "lmi_ptc_tuples", "lmi_ptc_dropped")

#: Every type :func:`to_json` saves with its name, and the module that defines it: the result
#: types, then the inputs saved inside them (each with a ``from_dict``).
SAVED_TYPES = {
    "SynthesisResult": "lmi_ptc.synthesis",
    "SolveInfo": "lmi_ptc.solver",
    "PencilSpectrum": "lmi_ptc.pencil",
    "PencilThreshold": "lmi_ptc.pencil",
    "EigenvalueEnclosure": "lmi_ptc.spectrum",
    "HurwitzGains": "lmi_ptc.spectrum",
    "StateFeedbackDesign": "lmi_ptc.design.theorem2",
    "OutputFeedbackDesign": "lmi_ptc.design.theorem3",
    "PracticalDesign": "lmi_ptc.design.theorem4",
    "RealLoopCheck": "lmi_ptc.design.real_loop",
    "PencilLmiRow": "lmi_ptc.robust.compare",
    "BisectionStep": "lmi_ptc.robust.forms",
    "ConstantThetaLimit": "lmi_ptc.robust.hurwitz",
    "RobustDesign": "lmi_ptc.robust.gevp",
    "RobustPracticalDesign": "lmi_ptc.robust.real_loop",
    "CertifiedSensitivity": "lmi_ptc.robust.sensitivity",
    "SpectralSet": "lmi_ptc.robust.spectral",
    "DesignChart": "lmi_ptc.robust.chart",
    "CodesignResult": "lmi_ptc.robust.gain_codesign",
    "CodesignFront": "lmi_ptc.robust.gain_codesign",
    "ConservatismRow": "lmi_ptc.robust.table",
    "SimulationResult": "lmi_ptc.simulation.result",
    "LyapunovCheck": "lmi_ptc.simulation.result",
    "EmpiricalLimit": "lmi_ptc.studies.empirical",
    "SweepTable": "lmi_ptc.studies.sweep",
    "ReproductionRow": "lmi_ptc.examples",
    "ModelCheck": "lmi_ptc.examples",
    "ConsensusProblem": "lmi_ptc.model",
    "Network": "lmi_ptc.model",
    "EigenbasisMatrix": "lmi_ptc.eigenbasis",
}


def to_plain(value, matrices=True, typed=False):
    """``value`` as plain Python: arrays as nested lists, numpy scalars as Python scalars, results
    and problems through their ``to_dict``; with ``matrices=False`` arrays of ndim >= 2 become
    :data:`_DROP` (their keys are left out). With ``typed=True`` every result and every object of
    :data:`SAVED_TYPES` carries its type and metadata (module docstring), for :func:`from_json`."""
    if isinstance(value, np.ndarray):
        if not matrices and value.ndim >= 2:
            return _DROP
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, Result):
        return _typed_fields(value, matrices) if typed else value.to_dict(matrices=matrices)
    if hasattr(value, "to_dict"):   # ConsensusProblem, Network, EigenbasisMatrix: always in full
        plain = value.to_dict()
        name = type(value).__name__
        return {TYPE_KEY: name, **plain} if typed and name in SAVED_TYPES else plain
    if isinstance(value, dict):
        out = {k: to_plain(v, matrices, typed) for k, v in value.items()}
        return {k: v for k, v in out.items() if v is not _DROP}
    if isinstance(value, (tuple, list)):
        return [v for v in (to_plain(v, matrices, typed) for v in value) if v is not _DROP]
    return value


def _tuple_depth(value):
    """How many levels of ``value`` are tuples: 1 for a tuple of scalars, 2 for a tuple of
    non-empty tuples, ..."""
    inner = [_tuple_depth(v) for v in value if isinstance(v, tuple)]
    return 1 + (min(inner) if value and len(inner) == len(value) else 0)


def _typed_fields(result, matrices):
    """A result's fields as :func:`to_plain` with ``typed=True``, with its type and the
    metadata that restores its arrays and tuples."""
    out, arrays, tuples, dropped = {TYPE_KEY: type(result).__name__}, {}, {}, []
    for f in fields(result):
        value = getattr(result, f.name)
        plain = to_plain(value, matrices, typed=True)
        if plain is _DROP:
            dropped.append(f.name)
            continue
        out[f.name] = plain
        if isinstance(value, np.ndarray):
            arrays[f.name] = [value.dtype.str, list(value.shape)]
        elif isinstance(value, tuple):
            tuples[f.name] = _tuple_depth(value)
    for key, meta in ((ARRAYS_KEY, arrays), (TUPLES_KEY, tuples), (DROPPED_KEY, dropped)):
        if meta:
            out[key] = meta
    return out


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

    Every result in ``value`` is saved with its type, so that :func:`from_json` returns it as
    itself; a result given as ``value`` also carries ``"provenance"``
    (:func:`lmi_ptc.provenance`).

    Parameters
    ----------
    value : object
        A result, a dict or list of plain values and results.
    matrices : bool
        As for :func:`to_plain` (False leaves out arrays of ndim >= 2; they load as None).
    indent : int or None

    Returns
    -------
    str
        JSON text that any strict parser accepts (written with ``allow_nan=False``).

    Notes
    -----
    A saved result's JSON object is its fields (arrays as nested lists, a non-finite number as
    ``null`` with a ``<key>_reason`` sibling) and the keys its loader reads:

    * ``"lmi_ptc_type"``: the class name, one of :data:`SAVED_TYPES` (on every result, problem,
      network and eigenbasis matrix inside it too);
    * ``"lmi_ptc_arrays"``: ``{field: [dtype, shape]}`` of its array fields, so that an array
      comes back with its dtype and shape (an empty one included);
    * ``"lmi_ptc_tuples"``: ``{field: depth}`` of its tuple fields (2 for a tuple of tuples);
    * ``"lmi_ptc_dropped"``: the matrices left out by ``matrices=False`` (they load as None);

    and, at the top level, ``"provenance"``: :func:`lmi_ptc.provenance` of the process that
    saved it. An eigenbasis matrix is saved without its network, which the result's problem
    holds.
    """
    plain = to_plain(value, matrices, typed=True)
    if isinstance(value, Result):
        from ._provenance import provenance
        plain["provenance"] = provenance()
    plain, _ = _nonfinite_reason(plain)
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


def from_json(text, *, typed=True):
    """The value of :func:`to_json`'s text: every saved result as the object it was saved from,
    its non-finite floats restored (inf, -inf, NaN).

    Parameters
    ----------
    text : str
        JSON text written by :func:`to_json` (or any strict JSON).
    typed : bool
        False returns the plain dicts and lists instead (what the file holds, ``"provenance"``
        included, with the non-finite floats restored).

    Returns
    -------
    object
        A result saved by :func:`to_json` comes back as that result: a design, a robust design,
        a simulation result, a sweep table, ... with its problem, its nested results, its arrays
        (dtype and shape) and its tuples; the arrays are read-only. Matrices left out by
        ``matrices=False`` are None. Anything else comes back as plain Python.

    Raises
    ------
    LoadError
        A saved type that is not one of :data:`SAVED_TYPES`, a field missing or unknown, a saved
        object that does not rebuild (the message names the type and the field).

    Examples
    --------
    >>> from lmi_ptc import from_json, to_json
    >>> to_json({"b": float("inf")}, indent=None)
    '{"b": null, "b_reason": "inf"}'
    >>> from_json(to_json({"b": float("inf")}))
    {'b': inf}
    """
    value = from_plain_json(json.loads(text))
    return _decode(value, None) if typed else value


def save(value, path, *, matrices=True):
    """Write :func:`to_json` of ``value`` to ``path`` (through a temporary file beside it, renamed
    when complete, so that an interrupted save leaves the old file or none); returns the path."""
    path = Path(path)
    text = to_json(value, matrices=matrices)
    partial = path.with_name(f".{path.name}.partial")
    partial.write_text(text)
    os.replace(partial, path)
    return path


def load(path):
    """:func:`from_json` of the file at ``path``: the result saved there by :func:`save` or
    :func:`to_json` (``lmi-ptc ... --json``, a sweep's ``table.json``)."""
    return from_json(Path(path).read_text())


def _saved_type(name):
    from .exceptions import LoadError
    if not isinstance(name, str) or name not in SAVED_TYPES:
        raise LoadError(f"{TYPE_KEY} = {name!r} is not a type lmi_ptc saves; "
                        f"expected one of {sorted(SAVED_TYPES)}")
    return getattr(importlib.import_module(SAVED_TYPES[name]), name)


def _decode(value, network):
    """``value`` with every typed dict rebuilt; ``network`` is the nearest enclosing problem's
    (an eigenbasis matrix is saved without its network)."""
    if isinstance(value, list):
        return [_decode(v, network) for v in value]
    if not isinstance(value, dict):
        return value
    if TYPE_KEY not in value:
        return {k: _decode(v, network) for k, v in value.items()}
    name = value[TYPE_KEY]
    cls = _saved_type(name)
    if isinstance(cls, type) and issubclass(cls, Result):
        return _decode_result(cls, value, network)
    body = {k: v for k, v in value.items() if k != TYPE_KEY}
    try:
        if name == "EigenbasisMatrix":
            return cls.from_dict(body, network)
        return cls.from_dict(body)
    except (TypeError, ValueError, KeyError) as exc:
        from .exceptions import LoadError
        raise LoadError(f"a saved {name} does not rebuild: {exc}") from exc


def _restored(value, kind):
    """A field's plain value back as an array (``kind = [dtype, shape]``) or a tuple of the
    saved depth (``kind`` an int)."""
    if isinstance(kind, int):
        return tuple(_restored(v, kind - 1) if isinstance(v, list) and kind > 1 else v
                     for v in value)
    array = np.array(value, dtype=np.dtype(kind[0])).reshape(kind[1])
    array.setflags(write=False)
    return array


def _decode_result(cls, saved, network):
    """The result ``cls`` of its saved dict: its problem first (whose network the eigenbasis
    matrices inside need), then every field, arrays and tuples restored."""
    from .exceptions import LoadError
    name = saved[TYPE_KEY]
    kinds = {**saved.get(ARRAYS_KEY, {}), **saved.get(TUPLES_KEY, {})}
    dropped = set(saved.get(DROPPED_KEY, ()))
    names = [f.name for f in fields(cls)]
    unknown = set(saved) - set(names) - {TYPE_KEY, ARRAYS_KEY, TUPLES_KEY, DROPPED_KEY,
                                        "provenance"}
    if unknown:
        raise LoadError(f"a saved {name} has fields {sorted(unknown)} that {name} does not have")
    kwargs = {}
    problem = saved.get("problem")
    if isinstance(problem, dict) and problem.get(TYPE_KEY) == "ConsensusProblem":
        kwargs["problem"] = _decode(problem, network)
        network = kwargs["problem"].network
    for field_name in names:
        if field_name in kwargs:
            continue
        if field_name not in saved:
            if field_name not in dropped:
                raise LoadError(f"a saved {name} has no field {field_name!r}")
            kwargs[field_name] = None
            continue
        value = _decode(saved[field_name], network)
        try:
            kwargs[field_name] = (value if field_name not in kinds or value is None
                                  else _restored(value, kinds[field_name]))
        except (TypeError, ValueError) as exc:
            raise LoadError(f"field {field_name!r} of a saved {name} does not match its saved "
                            f"kind {kinds[field_name]!r}: {exc}") from exc
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise LoadError(f"a saved {name} does not rebuild: {exc}") from exc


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
