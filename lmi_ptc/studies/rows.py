"""The rows of a sweep: one configuration's problem (:func:`build_problem`) and its measures
(:func:`run_configuration`).

A configuration is a dict of axes (:data:`AXES`); the base problem with those axes applied is
the configuration's problem, on which each named measure (:data:`lmi_ptc.studies.MEASURES`) is
evaluated. A configuration that fails is a row with an ``error`` entry, never an exception.
"""

import os
import time

import numpy as np

from .._results import to_plain
from .._validation import (dense_memory, follower_indices, nonnegative_real, positive_int,
                           probability)
from ..exceptions import ModelError
from ..model import Network
from .measures import CAPPED, DEFAULT_DESIGN, MEASURES, capped_column
from .networks import network_name, network_of

__all__ = ["AXES", "NETWORK_AXES", "PROBLEM_AXES", "DESIGN_AXES", "MEASURE_AXES", "TOPOLOGIES",
           "build_problem", "run_configuration", "run_row", "row_value", "check_network_axes"]


#: Axes that rebuild the network: ``N`` (followers), ``topology`` (path, ring,
#: star, complete or random), ``seed`` (random graphs), ``pinned`` (follower
#: indices), ``edge_probability`` (random graphs), or ``network``, the user's own graphs
#: (:mod:`lmi_ptc.studies.networks`; alone: with it the others are refused).
NETWORK_AXES = ("N", "topology", "seed", "pinned", "edge_probability", "network")

#: Problem fields: ``K``, ``G``, ``rho``, ``T``, ``delta_theta``, ``delta_theta_scale`` (scales
#: the profile).
PROBLEM_AXES = ("K", "G", "rho", "T", "delta_theta", "delta_theta_scale")

#: Options of the Theorem 3 design (:func:`lmi_ptc.design_output_feedback`).
DESIGN_AXES = ("c1", "kappa_a", "margin", "objective", "method")

#: Options of the measures: ``robust_method``, the form of the direct robust LMI
#: (:data:`~lmi_ptc.studies.measures.ROBUST_METHODS`; default ``"auto"``, the S-procedure).
MEASURE_AXES = ("robust_method",)

#: Every axis of a sweep (the keys of a study's [grid]): network, problem, design, measures.
AXES = NETWORK_AXES + PROBLEM_AXES + DESIGN_AXES + MEASURE_AXES

#: The networks the ``topology`` axis builds.
TOPOLOGIES = ("path", "ring", "star", "complete", "random")


def _random_connected(N, seed, p):
    rng = np.random.default_rng(seed)
    # a random spanning tree keeps it connected; extra edges with probability p
    adj = np.zeros((N, N))
    order = rng.permutation(N)
    for k in range(1, N):
        j = order[rng.integers(0, k)]
        adj[order[k], j] = adj[j, order[k]] = 1.0
    extra = np.triu(rng.random((N, N)) < p, 1)
    adj = np.maximum(adj, extra + extra.T)
    np.fill_diagonal(adj, 0.0)
    return adj


def build_problem(base, config):
    """The ConsensusProblem of one configuration: ``base`` with the config's axes applied.

    A configuration with a network axis rebuilds the network, whose follower k need not be the
    base's follower k (nor exist). Its per-follower fields then come from the base as follows,
    for every N (the base's own N included, so that a curve over N or over topologies has one
    rule, without a kink where N equals the base's): ``delta_theta``, unless the configuration
    gives it, is uniform at the base's largest ``delta_theta_k`` (the box holds every base
    follower's error); ``rho``, unless given, is the elementwise largest growth rate over the base's
    followers (the base's own when they share it). ``delta_theta_scale`` then scales the
    profile.

    Raises
    ------
    ModelError
        An unknown axis or a bad value (named).
    """
    unknown = set(config) - set(AXES)
    if unknown:
        raise ModelError(f"unknown sweep axes {sorted(unknown)}; known axes are {list(AXES)}")
    changes = {}
    if any(k in config for k in NETWORK_AXES):
        changes.update(_rebuilt_network(base, config))
    for key in ("K", "G", "rho", "T", "delta_theta"):
        if key in config:
            changes[key] = config[key]
    if "delta_theta_scale" in config:
        profile = np.asarray(changes.get("delta_theta", base.delta_theta), dtype=float)
        changes["delta_theta"] = profile * nonnegative_real(config["delta_theta_scale"],
                                                            "delta_theta_scale")
    return base.replace(**changes) if changes else base


def _rebuilt_network(base, config):
    """The network of a configuration with a network axis, and the per-follower fields that the
    new followers take from the base (:func:`build_problem`)."""
    if "network" in config:
        check_network_axes(config)
        return _followers_from_base(base, network_of(config["network"]))
    N = positive_int(config.get("N", base.N), "N")
    topology = config.get("topology", "path")
    pinned = follower_indices(config.get("pinned", (0,)), "pinned", N)
    if topology == "random":
        edge_probability = probability(config.get("edge_probability", 0.2), "edge_probability")
        dense_memory(1, N, f"N = {N} followers", "the random graph's adjacency")
        adj = _random_connected(N, positive_int(config.get("seed", 0), "seed", minimum=0),
                                edge_probability)
        p = np.zeros(N)
        p[pinned] = 1.0
        net = Network(adj, p)
    elif topology in TOPOLOGIES:   # "random" is the branch above
        net = getattr(Network, topology)(N, pinned=pinned)
    else:
        raise ModelError("topology must be path, ring, star, complete or random; "
                         f"got {topology!r}")
    return _followers_from_base(base, net)


def check_network_axes(axes):
    """Refuse the ``network`` axis beside an axis that builds a graph (N, topology, ...)."""
    others = [k for k in NETWORK_AXES if k in axes and k != "network"]
    if "network" in axes and others:
        raise ModelError(f"the network axis gives the graphs; it cannot be combined with the "
                         f"axes {others}, which build a graph")


def _followers_from_base(base, net):
    # the followers of a new network are not the base's: per-follower values as build_problem says
    return {"network": net, "delta_theta": float(base.delta_theta.max()),
            "rho": base.rho.max(axis=0)}


def row_value(axis, value):
    """A configuration's value as its row (and the journal's check of a resumed row) hold it: a
    network by its name, every other axis as plain data."""
    return network_name(value) if axis == "network" else to_plain(value)


def run_configuration(base, config, measures):
    """Evaluate ``measures`` on one configuration; never raises for a failing configuration.

    Parameters
    ----------
    base : ConsensusProblem
    config : dict
        Axis -> value (:data:`AXES`); the problem is :func:`build_problem` of it.
    measures : sequence of str
        Names from :data:`lmi_ptc.studies.MEASURES`.

    Returns
    -------
    dict
        The configuration's axes, then one entry per measure, ``failed`` (the Theorem 3
        design's failed certificates joined by ``"; "``: ``""`` when it is certified, None when
        no measure built it), ``delta_theta_used`` (the profile of the row's problem, a list;
        None when the problem could not be built), ``time`` (seconds) and ``error`` (None, or
        ``"ErrorType: message"``).
    """
    row = {k: row_value(k, v) for k, v in config.items()}
    if "network" in config and "N" not in row:   # the user's graph's size, for plots over N
        row["N"] = network_of(config["network"]).N
    t0 = time.perf_counter()
    # No cache to clear: every Clarabel solve starts a new solver (lmi_ptc.solver), so a row
    # does not depend on what ran before it in this process, on any executor.
    ctx = {}
    try:
        ctx["problem"] = build_problem(base, config)
        options = dict(DEFAULT_DESIGN)
        options.update({k: config[k] for k in DESIGN_AXES + MEASURE_AXES if k in config})
        ctx["options"] = options
        for name in measures:
            row[name] = to_plain(MEASURES[name](ctx))
            if name in CAPPED:
                row[capped_column(name)] = CAPPED[name](ctx)
        row["error"] = None
    except Exception as exc:  # a failed configuration is a row, not a crash
        for name in measures:
            row.setdefault(name, None)
            if name in CAPPED:
                row.setdefault(capped_column(name), None)
        row["error"] = f"{type(exc).__name__}: {exc}"
    design = ctx.get("design")
    row["failed"] = None if design is None else "; ".join(design.failed)
    row["delta_theta_used"] = (ctx["problem"].delta_theta.tolist() if "problem" in ctx
                               else None)
    row["time"] = time.perf_counter() - t0
    return row


def run_row(base, config, measures, started=None):
    # One row per task (the local pool and run_on_executor): each row reaches the journal as it
    # finishes, and an interrupt or a dead worker costs the running rows only.
    if started is not None:  # tells the local pool which rows run on which worker if it breaks
        # written whole, then renamed: a worker stopped between the open and the write left an
        # empty marker, read as pid 0, and its row counted a retry it had not caused
        with open(started + ".part", "w") as fh:
            fh.write(str(os.getpid()))
        os.replace(started + ".part", started)
    row = run_configuration(base, config, measures)
    if started is not None:
        # finished: a result lost with a dying worker's pipe reruns without counting a retry
        os.remove(started)
    return row
