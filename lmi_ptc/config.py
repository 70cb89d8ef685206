"""Configuration files (TOML) for the command line: problems, designs, studies.

A configuration is a TOML table of the sections of :data:`SCHEMA`, which holds every key: its
accepted types, allowed values or range, default and a one-line description (docs/config.md is
generated from it by docs/make_config.py). Every key is checked before any work: an unknown
section or key, a wrong type, a name that is not one of the allowed ones or a number out of its
range is a :class:`~lmi_ptc.exceptions.ConfigError` naming the file, the section and the key.
For example::

    [problem]
    example = "paper"            # start from the paper's example, then override below
    delta_theta = 0.05           # or one value per follower

    [design]
    theorem = 3
    c1 = 0.9

    [grid]                       # studies: axis = [values]
    c1 = [0.5, 0.9]

    [sweep]
    measures = ["c", "b"]

    [plots]
    x = "c1"
    y = "b"

A file that cannot be read (missing, a folder, not UTF-8, not TOML) is refused alike, by a
ConfigError naming the file.
"""

from dataclasses import dataclass
import sys

import numpy as np

from ._validation import (check_c1, nonnegative_real, positive_int, positive_real, probability,
                          progress_option)
from .error_systems import MODELS as _MODELS
from .exceptions import ConfigError, ModelError
# the names the library accepts, so that a file and the library accept the same ones
from .studies import MEASURES
from .studies.measures import ROBUST_METHODS as _ROBUST_METHODS  # the real loop's too
from .studies.rows import TOPOLOGIES as _TOPOLOGIES
from .robust.common import SPECTRUM_MODES as _SPECTRUM_MODES
# the co-design's own checks, so that a file and the library accept the same values
from .robust.gain_codesign import (OBJECTIVES as _CODESIGN_OBJECTIVES,
                                   check_boxes as _check_boxes,
                                   gain_bound_values as _gain_bound_values)
from .synthesis import METHODS as _SYNTHESIS_METHODS, OBJECTIVES as _OBJECTIVES

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["load_config", "problem_from_config", "design_from_config", "simulation_from_config",
           "codesign_from_config", "Key", "SCHEMA", "SECTIONS", "DEFAULT_MEASURES"]

#: The measures a study evaluates when its [sweep] section names none.
DEFAULT_MEASURES = ["c", "b", "allowable_frobenius", "allowable_spectral", "allowable_exact"]


@dataclass(frozen=True)
class Key:
    """One key of a configuration section.

    Attributes
    ----------
    types : tuple of type
        The accepted Python types after TOML parsing (a bool is never a number). In [grid], the
        types of one value of the axis (the key takes one value or a list of them).
    default : str
        The default, as TOML text or in words ("required", "the paper's").
    description : str
        One line.
    choices : tuple, optional
        The allowed values.
    check : callable, optional
        ``check(value, name)`` raising ModelError for a value out of range (the library's own
        argument check, so the file and the library accept the same values).
    """

    types: tuple
    default: str
    description: str
    choices: tuple = None
    check: object = None


_NUM = (int, float)
_LIST = (list,)
_STR = (str,)

_THEOREMS = (2, 3, 4)


def _c1(value, name):
    return check_c1(value)   # its message names c1 and says why (0, 1)


def _nonnegative_int(value, name):
    return positive_int(value, name, minimum=0)


def _executor(value, name):
    if value in ("process", "serial") or (isinstance(value, str) and value.startswith("dask://")):
        return value
    raise ModelError(f'{name} must be "process", "serial" or "dask://HOST:PORT"; got {value!r}')


def _margin(value, name):
    # > 0 for the decomposed and full syntheses; the Lyapunov construction also takes 0
    return nonnegative_real(value, name)


_PROBLEM = {
    "example": Key(_STR, '"paper" when no other key', "start from the paper's example, then "
                   "override the keys given", choices=("paper",)),
    "n": Key((int,), "the paper's 2; required without example", "order of each agent (a chain "
             "of n integrators)", check=positive_int),
    "adjacency": Key(_LIST, "the paper's path", "N x N adjacency of the followers (with "
                     "pinning)"),
    "pinning": Key(_LIST + _NUM, "the paper's", "leader-to-follower weights, one per follower "
                   "(with adjacency or edges)"),
    "lbar": Key(_LIST, "the paper's", "the matrix Lbar = L + diag(pinning), instead of "
                "adjacency and pinning"),
    "N": Key((int,), "none", "number of followers (with edges and pinning)", check=positive_int),
    "edges": Key(_LIST, "none", "the followers' edges [i, j, weight], indices from 0, each once "
                 "(with N and pinning), instead of adjacency: Network.to_dict's sparse form"),
    "K": Key(_LIST, "the paper's [8, 9]; required without example", "feedback gain, n values"),
    "G": Key(_LIST, "the paper's [2, 2]; required without example", "observer gain, n values"),
    "delta_theta": Key(_LIST + _NUM, "the paper's [0.08, 0.09, 0.08, 0.09]; 0 without example",
                       "sensitivity error bound in [0, 1), one value or one per follower"),
    "rho": Key(_LIST + _NUM, "the paper's [1.8, 0.19]; 0 without example",
               "growth rates of Assumption 1: a value, n values or N x n"),
    "T": Key(_NUM, "the paper's 2.0; 1.0 without example", "prescribed settling time, > 0",
             check=positive_real),
}

_DESIGN = {
    "theorem": Key((int,), "3", "the paper's theorem: 2 (state feedback), 3 (output feedback) "
                   "or 4 (practical, finite horizon)", choices=_THEOREMS),
    "model": Key(_STR, '"paper"', 'Theorems 3, 4: "paper" (certify (33)) or "real" '
                 "(lmi_ptc.design_real_loop, the loop that runs)", choices=_MODELS),
    "c1": Key(_NUM, "0.9", "Theorems 3, 4: the split of He(Pc Ac), in (0, 1)", check=_c1),
    "kappa_a": Key(_NUM, "0.001", "Theorems 3, 4: decay rate, > 0", check=positive_real),
    "kappa_0": Key(_NUM, "1.0", "Theorem 2: decay rate, > 0", check=positive_real),
    "t_f": Key(_NUM, "1.98", "Theorem 4: the settling time, > 0", check=positive_real),
    "delta": Key(_NUM, "0.02", "Theorem 4: the switching window, > 0", check=positive_real),
    "margin": Key(_NUM, "0.1", "strictness mu of the LMIs, >= 0 (> 0 unless method = "
                  '"lyapunov")', check=_margin),
    "objective": Key(_STR, '"allowable"', "what the synthesis optimizes",
                     choices=_OBJECTIVES),
    "method": Key(_STR, '"decomposed" (model "paper"), "auto" (model "real")',
                  'the synthesis: decomposed, full or lyapunov (model "paper"); the robust '
                  'LMI: auto, vertices, s-procedure or eigenbasis (model "real"; auto: the '
                  'eigenbasis for a uniform delta_theta, docs/conventions.md §9)',
                  choices=_SYNTHESIS_METHODS + _ROBUST_METHODS),
    "spectrum": Key(_STR, '"auto"', 'model "real", method eigenbasis: cover every eigenvalue '
                    'of Lbar ("eigenvalues", exact) or an enclosure of its spectrum ("interval", '
                    'for very large networks); auto: the eigenvalues up to 2000 followers',
                    choices=_SPECTRUM_MODES),
    "strict": Key((bool,), "true", "refuse a design whose certificate fails (false: report it)"),
}

#: ``lmi_ptc.simulation.integrators.METHODS``, written out so that reading a configuration does
#: not import the integrators (tests/test_config_cli.py checks that the two agree).
SIMULATION_METHODS = ("auto", "Radau", "BDF", "LSODA", "CVODE", "dopri", "expm")

#: ``lmi_ptc.studies.plots.AGGREGATES`` and ``SPREADS``, written out so that reading a
#: configuration does not import matplotlib (tests/test_config_cli.py checks that they agree).
PLOT_AGGREGATES = ("mean", "median")
PLOT_SPREADS = ("std", "minmax", "ci95")

_SIMULATION = {
    "t_end": Key(_NUM, "T (2 T for Theorem 4)", "end of the simulation, > 0",
                 check=positive_real),
    "x0": Key(_LIST, "the paper's x_k(0) = (k, k)", "initial states, leader first: (N + 1) "
              "rows of n"),
    "xhat0": Key(_LIST, "zero", "initial observer states, leader first: (N + 1) rows of n"),
    "sensitivity": Key(_STR, '"paper"', "the sensor sensitivity theta(t)",
                       choices=("paper", "constant", "random", "adversarial",
                                "sampled_adversarial")),
    "seed": Key((int,), "0", 'seed of sensitivity = "random", >= 0', check=_nonnegative_int),
    "hold": Key(_NUM, "0.01", 'sensitivity = "sampled_adversarial": the hold in tau, > 0 '
                "(lmi_ptc.simulation.SampledAdversarialSensitivity)", check=positive_real),
    "amplitudes": Key(_LIST, "the paper's", 'sensitivity = "paper": amplitudes, leader first'),
    "plant": Key(_STR, '"robot" for the paper size (N = 4, n = 2), "linear" otherwise',
                 "the agents: the paper's manipulators or the integrator chains",
                 choices=("robot", "linear")),
    "method": Key(_STR, '"auto"', 'lmi_ptc.simulate\'s integrator; "expm": the linear plant '
                  'under sensitivity = "constant", "random" or "sampled_adversarial", '
                  'propagated exactly; "dopri": the linear plant, the step loop compiled by '
                  'numba (the extra lmi_ptc[fast])',
                  choices=SIMULATION_METHODS),
}

#: [grid]: the sweep axes (lmi_ptc.studies.AXES); each takes one value or a list of them.
_GRID = {
    "N": Key((int,), "the base's", "number of followers (rebuilds the network)",
             check=positive_int),
    "topology": Key(_STR, '"path"', "the network (rebuilds it)", choices=_TOPOLOGIES),
    "seed": Key((int,), "0", "seed of topology = \"random\"", check=_nonnegative_int),
    "pinned": Key((int, list), "[0]", "the pinned follower(s), indices from 0"),
    "edge_probability": Key(_NUM, "0.2", 'extra-edge probability of topology = "random"',
                            check=probability),
    "network": Key(_STR, "none", "the user's graphs: files (.json, .csv, .edges) or a folder of "
                   "them, relative to this file (lmi_ptc.studies.networks); not with N, "
                   "topology, seed, pinned or edge_probability"),
    "K": Key(_LIST, "the base's", "feedback gain"),
    "G": Key(_LIST, "the base's", "observer gain"),
    "rho": Key(_LIST + _NUM, "the base's", "growth rates"),
    "T": Key(_NUM, "the base's", "prescribed settling time", check=positive_real),
    "delta_theta": Key(_LIST + _NUM, "the base's (uniform at its largest when the network is "
                       "rebuilt)", "the sensitivity error profile"),
    "delta_theta_scale": Key(_NUM, "1", "scales the profile, >= 0", check=nonnegative_real),
    "c1": Key(_NUM, "0.9", "Theorem 3's c1, in (0, 1)", check=_c1),
    "kappa_a": Key(_NUM, "0.001", "Theorem 3's decay rate", check=positive_real),
    "margin": Key(_NUM, "0.1", "strictness mu of the LMIs", check=_margin),
    "objective": Key(_STR, '"allowable"', "what the synthesis optimizes", choices=_OBJECTIVES),
    "method": Key(_STR, '"decomposed"', "the synthesis", choices=_SYNTHESIS_METHODS),
    "robust_method": Key(_STR, '"auto" (the eigenbasis for a uniform box, else the S-procedure '
                         'while small)', "the form of the direct robust LMI "
                         "(measures direct_lmi, direct_lmi_real)", choices=_ROBUST_METHODS),
}

_SWEEP = {
    "measures": Key(_LIST, "c, b, allowable_frobenius, allowable_spectral, allowable_exact",
                    "the measures of the study (lmi_ptc.studies.MEASURES)"),
    "executor": Key(_STR, '"process"', 'a local process pool ("process"), this process '
                    '("serial") or a Dask scheduler ("dask://HOST:PORT"); --executor overrides it',
                    check=_executor),
    "robust_method": Key(_STR, '"auto" (the eigenbasis for a uniform box, else the S-procedure '
                         'while small)', "the form of the direct robust LMI "
                         "for configurations whose [grid] does not set it",
                         choices=_ROBUST_METHODS),
    "max_workers": Key((int,), "the number of CPUs", "workers of the process pool, >= 1",
                       check=positive_int),
}

_PLOTS = {
    "x": Key(_STR, "the first [grid] axis", 'a [grid] axis, a measure or "time"'),
    "y": Key(_STR, "one figure per measure", 'a measure of the study or "time"'),
    "hue": Key(_STR, "every other [grid] axis that varies",
               'a [grid] axis, or "" for none (one line per measure over all the rows)'),
    "aggregate": Key(_STR, "none", "each line's rows at one x as one point, their mean or median "
                     "(over the seeds of random graphs by default)", choices=PLOT_AGGREGATES),
    "spread": Key(_STR, "none", "error bars of the aggregated points: standard deviation, range "
                  "or 95 % confidence interval of the mean", choices=PLOT_SPREADS),
    "over": Key(_STR, '"seed" when it is an axis', "the [grid] axis aggregated over"),
    "allowable_vs_n": Key((bool,), "false", "the allowable-delta_theta-versus-N figure (needs "
                          "an N axis in [grid])"),
    "bounds": Key(_LIST, "the allowable bounds among the measures, the real loop's included",
                  "the measures the allowable-versus-N figure draws"),
}

_CODESIGN = {
    "objective": Key(_STR, '"max_delta_theta"', "the largest certified real-loop box with b "
                     'free, or "min_b", the least certified b at the problem\'s box',
                     choices=_CODESIGN_OBJECTIVES),
    "gain_bound": Key(_LIST + _NUM, "50", "the largest magnitude of each entry of K and G: one "
                      "number, or 2n (K's entries, then G's)", check=_gain_bound_values),
    "kappa_a": Key(_NUM, "0.001", "the decay rate of min_b and of the design, > 0",
                   check=positive_real),
    "b_max": Key(_NUM, "1e8", "the largest b the least-b searches try, > 0",
                 check=positive_real),
    "b_bound": Key(_NUM, "none (b free)", 'objective "max_delta_theta": the widest certified '
                   "box at b <= b_bound, >= T", check=positive_real),
    "max_evaluations": Key((int,), "300", "certified evaluations the search may spend, >= 1",
                           check=positive_int),
    "n_samples": Key((int,), "16", "points of the global start besides the problem's gains, "
                     ">= 0", check=_nonnegative_int),
    "seed": Key((int,), "0", "seed of the global start, >= 0", check=_nonnegative_int),
    "time_limit": Key(_NUM, "none", "seconds the search may take (of each box's, with front)",
                      check=positive_real),
    "spectrum": Key(_STR, '"auto"', "how the eigenbasis method covers the spectrum of Lbar",
                    choices=_SPECTRUM_MODES),
    "front": Key(_LIST, "none", "boxes of a trade-off front (lmi_ptc.robust.codesign_front): "
                 "the least b co-designed at each, each in (0, 1)", check=_check_boxes),
}

#: section -> key -> :class:`Key`: every key of a configuration file.
SCHEMA = {"problem": _PROBLEM, "design": _DESIGN, "simulation": _SIMULATION, "grid": _GRID,
          "sweep": _SWEEP, "plots": _PLOTS, "codesign": _CODESIGN}

#: section -> key -> accepted Python types (derived from :data:`SCHEMA`).
SECTIONS = {section: {key: spec.types for key, spec in keys.items()}
            for section, keys in SCHEMA.items()}


def _choices_text(choices):
    items = [repr(c) for c in choices]
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " or " + items[-1]


def _check_value(value, spec, name, source):
    """One value against its key: type, allowed values, range."""
    ok = isinstance(value, spec.types) and not (isinstance(value, bool)
                                                and bool not in spec.types)
    if not ok:
        names = "/".join(t.__name__ for t in spec.types)
        raise ConfigError(f"{source}: {name} must be of type {names}; "
                          f"got {type(value).__name__} {value!r}")
    if spec.choices is not None and value not in spec.choices:
        raise ConfigError(f"{source}: {name} must be {_choices_text(spec.choices)}; "
                          f"got {value!r}")
    if spec.check is not None:
        try:
            spec.check(value, name)
        except ModelError as exc:
            raise ConfigError(f"{source}: {exc}") from None


def _check(data, source):
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: the configuration must be a TOML table")
    for section, body in data.items():
        if section not in SCHEMA:
            raise ConfigError(f"{source}: unknown section or top-level key {section!r}; "
                              f"known sections are {list(SCHEMA)}")
        if not isinstance(body, dict):
            raise ConfigError(f"{source}: [{section}] must be a table")
        spec = SCHEMA[section]
        for key, value in body.items():
            if key not in spec:
                what = "axes" if section == "grid" else "keys"
                raise ConfigError(f"{source}: unknown key {key!r} in [{section}]; "
                                  f"known {what} are {list(spec)}")
            values = value if section == "grid" and isinstance(value, list) else [value]
            if section == "grid" and not values:
                raise ConfigError(f"{source}: [grid] {key} has no values")
            if section == "grid" and spec[key].types == _LIST and not all(
                    isinstance(v, list) for v in values):
                # a list-valued axis: [8, 9] is two values 8 and 9, not one gain row
                raise ConfigError(f"{source}: [grid] {key} takes a list of its values, each a "
                                  f"list: {key} = [{value!r}] for the one value {value!r}, "
                                  f"{key} = [[8, 9], [10, 11]] for two; got {value!r}")
            for item in values:
                _check_value(item, spec[key], f"[{section}] {key}", source)
    _check_design(data.get("design", {}), source)
    _check_study(data, source)
    return data


def _check_design(design, source):
    """[design] method: the synthesis's for the paper's model, the robust LMI's for the real;
    spectrum: the real loop's only."""
    model = design.get("model", "paper")
    if "spectrum" in design and model != "real":
        raise ConfigError(f'{source}: [design] spectrum applies to model = "real" (the '
                          f"eigenbasis method); got model = {model!r}")
    if "method" not in design:
        return
    allowed = _SYNTHESIS_METHODS if model == "paper" else _ROBUST_METHODS
    if design["method"] not in allowed:
        raise ConfigError(f"{source}: [design] method must be {_choices_text(allowed)} with "
                          f"model = {model!r}; got {design['method']!r}")


def _check_study(data, source):
    """The values of [sweep] and [plots] that depend on other keys: measures, columns."""
    sweep_opts, plots = data.get("sweep", {}), data.get("plots", {})
    measures = list(sweep_opts.get("measures", DEFAULT_MEASURES))
    if "measures" in sweep_opts:
        unknown = [m for m in measures if not isinstance(m, str) or m not in MEASURES]
        if unknown:
            raise ConfigError(f"{source}: [sweep] measures {unknown} are not measures; "
                              f"known measures are {list(MEASURES)}")
        if not measures:
            raise ConfigError(f"{source}: [sweep] measures is empty; name at least one of "
                              f"{list(MEASURES)}")
        twice = sorted({m for m in measures if measures.count(m) > 1})
        if twice:
            raise ConfigError(f"{source}: [sweep] measures lists {twice} more than once")
    if not plots:
        return
    axes = list(data.get("grid", {}))
    allowed = {"x": axes + measures + ["time"], "y": measures + ["time"], "hue": axes + [""],
               "over": axes}
    for key, choices in allowed.items():
        if key in plots and plots[key] not in choices:
            raise ConfigError(f"{source}: [plots] {key} = {plots[key]!r} is not a column of this "
                              f"study; choose one of {choices}")
    unknown = [b for b in plots.get("bounds", []) if b not in measures]
    if unknown:
        raise ConfigError(f"{source}: [plots] bounds {unknown} are not measures of this study; "
                          f"choose among {measures}")
    if "spread" in plots and "aggregate" not in plots:
        raise ConfigError(f"{source}: [plots] spread = {plots['spread']!r} needs aggregate "
                          f"(one of {list(PLOT_AGGREGATES)})")
    if plots.get("allowable_vs_n") and "N" not in axes:
        raise ConfigError(f"{source}: [plots] allowable_vs_n = true needs an N axis in [grid]; "
                          f"the axes are {axes}")


def load_config(path):
    """Read and check a TOML configuration file.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    dict

    Raises
    ------
    ConfigError
        The file is missing, a folder, unreadable, not UTF-8 or not TOML, or a section, key,
        type or value is not one this module accepts; the message names the file.
    """
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError as exc:
        raise ConfigError(f"configuration file {str(path)!r} not found") from exc
    except IsADirectoryError as exc:
        raise ConfigError(f"configuration file {str(path)!r} is a folder, not a file") from exc
    except OSError as exc:
        raise ConfigError(f"configuration file {str(path)!r} cannot be read: "
                          f"{exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not a text file in UTF-8 (byte {exc.start}: "
                          f"{exc.reason}); a configuration is TOML text") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from exc
    return _check(data, str(path))


def problem_from_config(config):
    """The ConsensusProblem of a configuration's [problem] section (default: the paper example)."""
    from .examples import paper_problem
    from .model import ConsensusProblem
    p = dict(config.get("problem", {}))
    example = p.pop("example", "paper" if not p else None)
    if example not in (None, "paper"):
        raise ConfigError(f"[problem] example must be 'paper'; got {example!r}")
    base = paper_problem() if example == "paper" else None
    network = _config_network(p)
    if network is None and base is None:
        raise ConfigError("[problem]: give the network as lbar, or adjacency with pinning")
    network = network if network is not None else base.network
    if base is None:
        missing = [k for k in ("n", "K", "G") if k not in p]
        if missing:
            raise ConfigError(f"[problem]: missing keys {missing} (or set example = 'paper')")
        return ConsensusProblem(n=p["n"], network=network, K=p["K"], G=p["G"],
                                delta_theta=p.get("delta_theta", 0.0), rho=p.get("rho", 0.0),
                                T=p.get("T", 1.0))
    fields = {"network": network}
    if network.N != base.N and "delta_theta" not in p:
        fields["delta_theta"] = float(np.max(base.delta_theta))
    if network.N != base.N and "rho" not in p:
        fields["rho"] = base.rho[0]
    fields.update(p)
    return base.replace(**fields)


def _config_network(p):
    """The network of a [problem] section (its keys taken out of ``p``), or None if it names
    none: lbar, adjacency with pinning, or edges with N and pinning (Network.to_dict's forms)."""
    from .model import Network
    if "lbar" in p and ("adjacency" in p or "pinning" in p):
        raise ConfigError("[problem]: give either lbar or adjacency with pinning, not both")
    if "edges" in p and ("adjacency" in p or "lbar" in p):
        raise ConfigError("[problem]: give either edges (with N and pinning) or "
                          f"{'adjacency' if 'adjacency' in p else 'lbar'}, not both")
    if "lbar" in p:
        return Network.from_lbar(p.pop("lbar"))
    if "edges" in p or "N" in p:
        if not all(k in p for k in ("edges", "N", "pinning")):
            raise ConfigError("[problem]: edges, N and pinning go together")
        return Network.from_dict({k: p.pop(k) for k in ("N", "edges", "pinning")})
    if "adjacency" in p or "pinning" in p:
        if "adjacency" not in p or "pinning" not in p:
            raise ConfigError("[problem]: adjacency and pinning go together")
        return Network(p.pop("adjacency"), p.pop("pinning"))
    return None


def design_from_config(config, problem=None, *, progress=None):
    """Run the design that a configuration's [design] section asks for.

    Parameters
    ----------
    config : dict
        A checked configuration (:func:`load_config`).
    problem : ConsensusProblem, optional
        The problem to design for (default: :func:`problem_from_config`).
    progress : None, bool or callable
        Progress of a long design (the library never prints), as for
        :func:`lmi_ptc.design_real_loop`: model = "real" reports its bisection on b; the
        paper's designs (one SDP each) report nothing.

    Returns
    -------
    StateFeedbackDesign, OutputFeedbackDesign, PracticalDesign or RobustDesign

    Raises
    ------
    ConfigError
        A [design] key that does not apply to the theorem or model, or a [problem] that does
        not define a problem.
    ModelError
        A ``progress`` that is not None, a bool or a callable.
    NotCertifiedError
        With ``strict = true`` (the default), a design whose certificate fails.
    """
    from .design import design_output_feedback, design_practical, design_state_feedback
    from .examples import PAPER
    progress = progress_option(progress)
    problem = problem if problem is not None else problem_from_config(config)
    d = dict(config.get("design", {}))
    theorem = d.pop("theorem", 3)
    model = d.pop("model", "paper")
    if model == "real":
        return _real_loop_design(config, problem, d, theorem, progress)
    if model != "paper":
        raise ConfigError(f"[design] model must be 'paper' or 'real'; got {model!r}")
    common = {k: d.pop(k) for k in ("margin", "objective", "method", "strict") if k in d}
    if theorem == 2:
        allowed = {"kappa_0"}
        _only(d, allowed, 2)
        return design_state_feedback(problem, kappa_0=d.get("kappa_0", 1.0), **common)
    if theorem == 3:
        _only(d, {"c1", "kappa_a"}, 3)
        return design_output_feedback(problem, c1=d.get("c1", PAPER["c1"]),
                                      kappa_a=d.get("kappa_a", PAPER["kappa_a"]), **common)
    if theorem == 4:
        _only(d, {"c1", "kappa_a", "t_f", "delta"}, 4)
        t_f, delta, x0 = _practical_stage(config, problem, d)
        return design_practical(problem.replace(T=t_f + delta), c1=d.get("c1", PAPER["c1"]),
                                kappa_a=d.get("kappa_a", PAPER["kappa_a"]), t_f=t_f, delta=delta,
                                x0=x0, **common)
    raise ConfigError(f"[design] theorem must be 2, 3 or 4; got {theorem!r}")


def _practical_stage(config, problem, d):
    """t_f, delta (the paper's by default) and x0 of a Theorem 4 design."""
    from .examples import PAPER, paper_initial_state
    t_f, delta = d.get("t_f", PAPER["t_f"]), d.get("delta", PAPER["delta"])
    x0 = config.get("simulation", {}).get("x0")
    if x0 is None and problem.N == 4 and problem.n == 2:
        x0 = paper_initial_state()
    return t_f, delta, x0


def _real_loop_design(config, problem, d, theorem, progress):
    """[design] model = "real": lmi_ptc.design_real_loop (Theorem 3, or 4 with t_f, delta)."""
    from .examples import PAPER
    from .robust import design_real_loop
    common = dict(method=d.pop("method", "auto"), spectrum=d.pop("spectrum", "auto"),
                  strict=d.pop("strict", True), progress=progress)
    if theorem == 3:
        _only(d, {"kappa_a"}, "3 for the real loop")
        return design_real_loop(problem, kappa_a=d.get("kappa_a", PAPER["kappa_a"]), **common)
    if theorem == 4:
        _only(d, {"kappa_a", "t_f", "delta"}, "4 for the real loop")
        t_f, delta, x0 = _practical_stage(config, problem, d)
        return design_real_loop(problem.replace(T=t_f + delta),
                                kappa_a=d.get("kappa_a", PAPER["kappa_a"]), t_f=t_f,
                                delta=delta, x0=x0, **common)
    raise ConfigError(f"[design] model = 'real' applies to theorem 3 or 4; got {theorem!r}")


def _only(d, allowed, theorem):
    extra = set(d) - allowed
    if extra:
        raise ConfigError(f"[design] keys {sorted(extra)} do not apply to Theorem {theorem} "
                          f"(it takes {sorted(allowed)})")


def simulation_from_config(config, design, *, progress=None):
    """Run the closed-loop simulation that a configuration's [simulation] section asks for.

    Parameters
    ----------
    config : dict
        A checked configuration (:func:`load_config`).
    design : StateFeedbackDesign, OutputFeedbackDesign, PracticalDesign or RobustDesign
        The design to simulate (e.g. :func:`design_from_config`).
    progress : None, bool or callable
        Progress of the integration (the library never prints), as for
        :func:`lmi_ptc.simulation.simulate`.

    Returns
    -------
    SimulationResult

    Raises
    ------
    ConfigError
        A [simulation] plant that does not fit the design's problem.
    ModelError, SensitivityError
        As for :func:`lmi_ptc.simulation.simulate` (x0 of the wrong shape, a theta outside
        its bound, a bad ``progress``).
    """
    from .examples import PAPER
    from .simulation import (AdversarialSensitivity, ConstantSensitivity,
                             PiecewiseConstantSensitivity, SampledAdversarialSensitivity,
                             SinusoidalSensitivity, simulate)
    from .simulation.sensitivity import ADVERSARY_HOLD
    pb = design.problem
    sim = dict(config.get("simulation", {}))
    is_paper_size = pb.N == 4 and pb.n == 2
    plant, x0 = _plant_and_x0(sim, pb)
    kind = sim.get("sensitivity", "paper")
    if kind == "paper":
        alternating = pb.delta_theta * np.where(np.arange(pb.N) % 2 == 0, 1, -1)
        amplitudes = sim.get("amplitudes", PAPER["sensitivity_amplitudes"] if is_paper_size else
                             [0.0] + list(alternating))
        theta = SinusoidalSensitivity(amplitudes)
    elif kind == "constant":
        theta = ConstantSensitivity(1.0)
    elif kind == "random":
        theta = PiecewiseConstantSensitivity(pb.delta_theta, seed=sim.get("seed", 0))
    elif kind == "adversarial":
        theta = AdversarialSensitivity()
    elif kind == "sampled_adversarial":
        theta = SampledAdversarialSensitivity(hold=sim.get("hold", ADVERSARY_HOLD))
    else:
        raise ConfigError("[simulation] sensitivity must be paper, constant, random, "
                          f"adversarial or sampled_adversarial; got {kind!r}")
    t_end = sim.get("t_end", pb.T if not hasattr(design, "t_f") else 2 * pb.T)
    return simulate(design, plant, x0=x0, xhat0=sim.get("xhat0"), theta=theta, t_end=t_end,
                    method=sim.get("method", "auto"), progress=progress)


def _plant_and_x0(sim, pb):
    """The plant and the initial state of a [simulation] section for the problem ``pb``."""
    from .simulation import IntegratorChain, robot_manipulators
    is_paper_size = pb.N == 4 and pb.n == 2
    plant_name = sim.get("plant", "robot" if is_paper_size else "linear")
    if plant_name == "robot":
        if not is_paper_size:
            raise ConfigError("[simulation] plant = 'robot' is the paper's 4 followers with "
                              "n = 2; use 'linear'")
        plant = robot_manipulators()
    elif plant_name == "linear":
        plant = IntegratorChain(pb.n, pb.N)
    else:
        raise ConfigError(f"[simulation] plant must be 'robot' or 'linear'; got {plant_name!r}")
    x0 = sim.get("x0")
    if x0 is None:
        x0 = np.repeat(np.arange(pb.N + 1, dtype=float)[:, None], pb.n, axis=1)
    return plant, x0


def codesign_from_config(config, problem=None, *, progress=None):
    """Run the gain co-design that a configuration's [codesign] section asks for.

    Parameters
    ----------
    config : dict
        A checked configuration (:func:`load_config`).
    problem : ConsensusProblem, optional
        The problem whose gains to co-design (default: :func:`problem_from_config`).
    progress : None, bool or callable
        A report per certified evaluation (per box with ``front``).

    With ``front`` and a [simulation] section, each box's designs are simulated under the
    adversary on its plant from its x0 (for their peak control input).

    Returns
    -------
    CodesignResult or CodesignFront
        :func:`lmi_ptc.codesign`, or :func:`lmi_ptc.robust.codesign_front` when [codesign]
        has ``front``.
    """
    from .robust import codesign, codesign_front
    progress = progress_option(progress)
    problem = problem if problem is not None else problem_from_config(config)
    options = dict(config.get("codesign", {}))
    boxes = options.pop("front", None)
    if boxes is None:
        return codesign(problem, progress=progress, **options)
    objective = options.pop("objective", "min_b")
    if objective != "min_b" or "b_bound" in options:
        raise ConfigError(f"[codesign] front co-designs the least b at each box; objective "
                          f"must be 'min_b' and b_bound is not taken with it (got objective "
                          f"{objective!r}, b_bound {options.get('b_bound')!r})")
    plant, x0 = (_plant_and_x0(config["simulation"], problem) if "simulation" in config
                 else (None, None))
    return codesign_front(problem, boxes, plant=plant, x0=x0, progress=progress, **options)
