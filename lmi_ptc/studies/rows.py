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
                           real_number)
from ..exceptions import ModelError
from ..model import Network
from .measures import DEFAULT_DESIGN, MEASURES

__all__ = ["AXES", "NETWORK_AXES", "PROBLEM_AXES", "DESIGN_AXES", "build_problem",
           "run_configuration", "run_row"]


#: Axes that rebuild the network: ``N`` (followers), ``topology`` (path, ring,
#: star, complete or random), ``seed`` (random graphs), ``pinned`` (follower
#: indices). Problem fields: ``K``, ``G``, ``rho``, ``T``, ``delta_theta``,
#: ``delta_theta_scale`` (scales the base profile). Design options: ``c1``,
#: ``kappa_a``, ``margin``, ``objective``, ``method``.
NETWORK_AXES = ("N", "topology", "seed", "pinned", "edge_probability")


PROBLEM_AXES = ("K", "G", "rho", "T", "delta_theta", "delta_theta_scale")


DESIGN_AXES = ("c1", "kappa_a", "margin", "objective", "method")


AXES = NETWORK_AXES + PROBLEM_AXES + DESIGN_AXES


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
    """The ConsensusProblem of one configuration: ``base`` with the config's axes applied."""
    unknown = set(config) - set(AXES)
    if unknown:
        raise ModelError(f"unknown sweep axes {sorted(unknown)}; known axes are {list(AXES)}")
    changes = {}
    if any(k in config for k in NETWORK_AXES):
        N = positive_int(config.get("N", base.N), "N")
        topology = config.get("topology", "path")
        pinned = follower_indices(config.get("pinned", (0,)), "pinned", N)
        if topology == "random":
            probability = real_number(config.get("edge_probability", 0.2), "edge_probability")
            if not 0 <= probability <= 1:
                raise ModelError(f"edge_probability must lie in [0, 1]; got {probability!r}")
            dense_memory(1, N, f"N = {N} followers", "the random graph's adjacency")
            adj = _random_connected(N, positive_int(config.get("seed", 0), "seed", minimum=0),
                                    probability)
            p = np.zeros(N)
            p[pinned] = 1.0
            net = Network(adj, p)
        elif topology in ("path", "ring", "star", "complete"):
            net = getattr(Network, topology)(N, pinned=pinned)
        else:
            raise ModelError("topology must be path, ring, star, complete or random; "
                             f"got {topology!r}")
        changes["network"] = net
        if base.delta_theta.size != N and "delta_theta" not in config:
            changes["delta_theta"] = float(base.delta_theta.max())
        if base.rho.shape[0] != N and "rho" not in config:
            changes["rho"] = base.rho[0]
    for key in ("K", "G", "rho", "T", "delta_theta"):
        if key in config:
            changes[key] = config[key]
    if "delta_theta_scale" in config:
        profile = np.asarray(changes.get("delta_theta", base.delta_theta), dtype=float)
        changes["delta_theta"] = profile * nonnegative_real(config["delta_theta_scale"],
                                                            "delta_theta_scale")
    return base.replace(**changes) if changes else base


def run_configuration(base, config, measures):
    """Evaluate ``measures`` on one configuration; never raises for a failing configuration.

    Returns
    -------
    dict
        The configuration's axes, then one entry per measure, ``time`` (seconds)
        and ``error`` (None, or ``"ErrorType: message"``).
    """
    row = {k: to_plain(v) for k, v in config.items()}
    t0 = time.perf_counter()
    # No cache to clear: every Clarabel solve starts a new solver (lmi_ptc.solver), so a row
    # does not depend on what ran before it in this process, on any executor.
    try:
        problem = build_problem(base, config)
        options = dict(DEFAULT_DESIGN)
        options.update({k: config[k] for k in DESIGN_AXES if k in config})
        ctx = {"problem": problem, "options": options}
        for name in measures:
            row[name] = to_plain(MEASURES[name](ctx))
        row["error"] = None
    except Exception as exc:  # a failed configuration is a row, not a crash
        for name in measures:
            row.setdefault(name, None)
        row["error"] = f"{type(exc).__name__}: {exc}"
    row["time"] = time.perf_counter() - t0
    return row


def run_row(base, config, measures, started=None):
    # One row per task (the local pool and run_on_executor): each row reaches the journal as it
    # finishes, and an interrupt or a dead worker costs the running rows only.
    if started is not None:  # tells the local pool which rows ran on which worker if it breaks
        with open(started, "w") as fh:
            fh.write(str(os.getpid()))
    return run_configuration(base, config, measures)
