"""The ``network`` axis of a sweep: a study over the user's own graphs.

A value of the axis is a :class:`~lmi_ptc.Network`, a networkx graph, a network dict
(:meth:`~lmi_ptc.Network.to_dict`) or a file; the axis takes a list of them, a ``{name: value}``
dict, or a folder (every network file in it, by name). Each becomes the plain configuration value
``{"name": ..., "network": Network.to_dict()}``: the sweep's fingerprint and journal hold the
graph itself, the table its name (and its number of followers, column ``N``).

Files, by extension:

* ``.json``: a network dict (:meth:`~lmi_ptc.Network.to_dict`: ``adjacency`` and ``pinning``,
  or ``N``, ``edges`` and ``pinning``);
* ``.csv``: the N x N adjacency matrix (comma separated), follower 1 pinned with weight 1;
* ``.edges``: one edge a line, ``i j`` or ``i j weight``, followers numbered from 0 (``#``
  starts a comment), follower 0 pinned with weight 1.

A networkx graph is pinned at the nodes whose attribute ``pinning`` is set (their weights), or
else at its first node with weight 1.
"""

import hashlib
import json
from pathlib import Path

import numpy as np

from ..exceptions import GraphError, ModelError
from ..model import Network

__all__ = ["NETWORK_FILE_SUFFIXES", "network_axis", "network_value", "network_of",
           "network_name"]

#: The file extensions the network axis reads (and a folder's files it takes).
NETWORK_FILE_SUFFIXES = (".json", ".csv", ".edges")


def network_axis(values, base_dir=None):
    """The ``network`` axis's values as plain configuration values, named.

    Parameters
    ----------
    values : Network, networkx graph, dict, str or path, list of them, or {name: value}
        A str or path names a file or a folder (relative to ``base_dir`` when given).
    base_dir : str or path, optional
        The folder relative paths are read from (a configuration file's own).

    Returns
    -------
    list of dict
        ``{"name": str, "network": dict}`` per network, names unique.

    Raises
    ------
    ModelError
        A folder without network files, a file of an unknown kind, names that repeat.
    GraphError
        A file or graph that is not a valid network (named).
    """
    if isinstance(values, dict) and not _is_network_dict(values):
        named = [(str(name), value) for name, value in values.items()]
    else:
        items = values if isinstance(values, (list, tuple)) else [values]
        named = [entry for v in items for entry in _expand(v, base_dir)]
    out = []
    for k, (name, value) in enumerate(named):
        net = _network(value, base_dir)
        out.append({"name": name or f"network {k + 1}", "network": net.to_dict()})
    names = [v["name"] for v in out]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ModelError(f"network axis: the names {twice} repeat; give a {{name: network}} dict")
    if not out:
        raise ModelError("network axis: no network given")
    return out


def network_value(value):
    """One configuration's ``network`` (a list grid's) as a plain value; unnamed, it is named by
    eight hex digits of its graph (``network 1a2b3c4d``)."""
    plain = network_axis([value])
    if len(plain) != 1:
        raise ModelError(f"a configuration's network is one graph; {value!r} holds "
                         f"{len(plain)} (a folder is for the network axis of a grid dict)")
    plain = plain[0]
    if not (isinstance(value, (str, Path)) or isinstance(value, dict) and "name" in value):
        plain["name"] = f"network {short_hash(plain['network'])}"
    return plain


def network_of(value):
    """The :class:`~lmi_ptc.Network` of a configuration value of the axis."""
    return Network.from_dict(value["network"])


def network_name(value):
    """The table's entry for a configuration value of the axis: its name."""
    return value["name"]


def _is_network_dict(value):
    return sorted(value) in (["adjacency", "pinning"], ["N", "edges", "pinning"])


def _expand(value, base_dir):
    """``[(name or None, value)]`` of one list entry: a folder gives its network files."""
    if isinstance(value, (str, Path)):
        path = _path(value, base_dir)
        if path.is_dir():
            files = sorted(p for p in path.iterdir() if p.suffix in NETWORK_FILE_SUFFIXES)
            if not files:
                raise ModelError(f"network axis: folder {path} holds no network file "
                                 f"({', '.join(NETWORK_FILE_SUFFIXES)})")
            return [(p.stem, p) for p in files]
        return [(path.stem, path)]
    if isinstance(value, dict) and "name" in value and "network" in value:   # already plain
        return [(value["name"], value["network"])]
    return [(None, value)]


def _path(value, base_dir):
    path = Path(value).expanduser()
    return path if path.is_absolute() or base_dir is None else Path(base_dir) / path


def _network(value, base_dir):
    if isinstance(value, Network):
        return value
    if isinstance(value, dict):
        return Network.from_dict(value)
    if isinstance(value, (str, Path)):
        return _read_file(_path(value, base_dir))
    if hasattr(value, "nodes") and hasattr(value, "edges"):     # a networkx graph
        return _from_networkx(value)
    raise ModelError(f"network axis: a value must be a Network, a networkx graph, a network "
                     f"dict or a file; got {type(value).__name__}")


def _from_networkx(graph):
    pinned = {node: w for node, w in graph.nodes(data="pinning") if w is not None}
    return Network.from_networkx(graph, pinned or {next(iter(graph.nodes)): 1.0})


def _read_file(path):
    if not path.is_file():
        raise ModelError(f"network axis: {path} is not a file")
    try:
        if path.suffix == ".json":
            return Network.from_dict(json.loads(path.read_text()))
        if path.suffix == ".csv":
            adjacency = np.loadtxt(path, delimiter=",", ndmin=2)
            pinning = np.zeros(adjacency.shape[0])
            pinning[0] = 1.0
            return Network(adjacency, pinning)
        if path.suffix == ".edges":
            return _edge_file(path)
    except (ValueError, OSError) as exc:
        raise GraphError(f"network axis: {path}: {exc}") from None
    raise ModelError(f"network axis: {path} is of no known kind "
                     f"({', '.join(NETWORK_FILE_SUFFIXES)})")


def _edge_file(path):
    edges = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        fields = line.split("#", 1)[0].split()
        if not fields:
            continue
        if len(fields) not in (2, 3):
            raise GraphError(f"network axis: {path}, line {number}: an edge is 'i j' or "
                             f"'i j weight'; got {line.strip()!r}")
        i, j = (int(f) for f in fields[:2])
        edges.append([i, j, float(fields[2]) if len(fields) == 3 else 1.0])
    if not edges:
        raise GraphError(f"network axis: {path} has no edge")
    N = 1 + max(max(e[0], e[1]) for e in edges)
    pinning = [1.0] + [0.0] * (N - 1)
    return Network.from_dict({"N": N, "edges": edges, "pinning": pinning})


def short_hash(value):
    """Eight hex digits of a network dict (a name for an unnamed network in a list grid)."""
    return hashlib.sha256(json.dumps(value, sort_keys=True).encode()).hexdigest()[:8]
