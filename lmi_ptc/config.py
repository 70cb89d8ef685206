"""Configuration files (TOML) for the command line: problems, designs, studies.

A configuration is a TOML table with these sections (every key is checked;
an unknown key or a wrong type is a :class:`~lmi_ptc.exceptions.ConfigError`
naming it)::

    [problem]
    example = "paper"            # start from the paper's example, then override below
    n = 2
    adjacency = [[0, 1], [1, 0]] # with pinning; or lbar = [[...]]
    pinning = [1, 0]
    K = [8, 9]
    G = [2, 2]
    delta_theta = 0.05           # or one value per follower
    rho = [1.8, 0.19]
    T = 2.0

    [design]
    theorem = 3                  # 2, 3 or 4
    model = "paper"              # Theorems 3, 4: "paper" (the pencils, certify (33)) or
                                 # "real" (lmi_ptc.design_real_loop, certifies the loop that runs)
    c1 = 0.9
    kappa_a = 0.001
    kappa_0 = 1.0                # Theorem 2
    t_f = 1.98                   # Theorem 4
    delta = 0.02                 # Theorem 4
    margin = 0.1
    objective = "allowable"
    method = "decomposed"

    [simulation]
    t_end = 4.0
    x0 = [[0, 0], [1, 1], ...]   # leader first; default: the paper's x_k(0) = (k, k)
    sensitivity = "paper"        # paper | constant | random | adversarial
    plant = "robot"              # robot (the paper's manipulators, N = 4, n = 2) | linear

    [grid]                       # studies: axis = [values]
    c1 = [0.5, 0.9]

    [sweep]
    measures = ["c", "b"]        # default: DEFAULT_MEASURES
    executor = "process"         # process | serial
    max_workers = 2              # an integer >= 1 (default: the number of CPUs)

    [plots]
    x = "c1"                     # a [grid] axis, a measure or "time" (default: the first axis)
    y = "b"                      # a measure or "time" (default: one figure per measure)
    hue = ""                     # a [grid] axis, or "" for none
    allowable_vs_n = false       # needs an N axis in [grid]

A file that cannot be read (missing, a folder, not UTF-8, not TOML) and a value outside its
range are refused alike, before any work, by a ConfigError naming the file.
"""

import sys

import numpy as np

from ._validation import positive_int
from .exceptions import ConfigError, ModelError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["load_config", "problem_from_config", "design_from_config", "simulation_from_config",
           "SECTIONS", "DEFAULT_MEASURES"]

#: The measures a study evaluates when its [sweep] section names none.
DEFAULT_MEASURES = ["c", "b", "allowable_frobenius", "allowable_spectral", "allowable_exact"]

_NUM = (int, float)
_LIST = (list,)

#: section -> key -> accepted Python types (after TOML parsing)
SECTIONS = {
    "problem": {"example": (str,), "n": (int,), "adjacency": _LIST, "pinning": _LIST + _NUM,
                "lbar": _LIST, "K": _LIST, "G": _LIST, "delta_theta": _LIST + _NUM,
                "rho": _LIST + _NUM, "T": _NUM},
    "design": {"theorem": (int,), "c1": _NUM, "kappa_a": _NUM, "kappa_0": _NUM, "t_f": _NUM,
               "delta": _NUM, "margin": _NUM, "objective": (str,), "method": (str,),
               "strict": (bool,), "model": (str,)},
    "simulation": {"t_end": _NUM, "x0": _LIST, "xhat0": _LIST, "sensitivity": (str,),
                   "seed": (int,), "amplitudes": _LIST, "plant": (str,)},
    "grid": None,  # checked against lmi_ptc.studies.AXES
    "sweep": {"measures": _LIST, "executor": (str,), "max_workers": (int,)},
    "plots": {"x": (str,), "y": (str,), "hue": (str,), "allowable_vs_n": (bool,)},
}


def _check(data, source):
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: the configuration must be a TOML table")
    for section, body in data.items():
        if section not in SECTIONS:
            raise ConfigError(f"{source}: unknown section or top-level key {section!r}; "
                              f"known sections are {list(SECTIONS)}")
        if not isinstance(body, dict):
            raise ConfigError(f"{source}: [{section}] must be a table")
        spec = SECTIONS[section]
        if spec is None:
            from .studies import AXES
            for key, value in body.items():
                if key not in AXES:
                    raise ConfigError(f"{source}: unknown key {key!r} in [grid]; "
                                      f"known axes are {list(AXES)}")
            continue
        for key, value in body.items():
            if key not in spec:
                raise ConfigError(f"{source}: unknown key {key!r} in [{section}]; "
                                  f"known keys are {sorted(spec)}")
            types = spec[key]
            ok = isinstance(value, types) and not (isinstance(value, bool) and bool not in types)
            if not ok:
                names = "/".join(t.__name__ for t in types)
                raise ConfigError(f"{source}: [{section}] {key} must be of type {names}; "
                                  f"got {type(value).__name__} {value!r}")
    _check_study(data, source)
    return data


def _check_study(data, source):
    """The values of [sweep] and [plots] that the types alone do not settle."""
    sweep_opts, plots = data.get("sweep", {}), data.get("plots", {})
    measures = list(sweep_opts.get("measures", DEFAULT_MEASURES))
    if "measures" in sweep_opts:
        from .studies import MEASURES
        unknown = [m for m in measures if not isinstance(m, str) or m not in MEASURES]
        if unknown:
            raise ConfigError(f"{source}: [sweep] measures {unknown} are not measures; "
                              f"known measures are {list(MEASURES)}")
    if "max_workers" in sweep_opts:
        try:
            positive_int(sweep_opts["max_workers"], "[sweep] max_workers")
        except ModelError as exc:
            raise ConfigError(f"{source}: {exc}") from None
    if not plots or "grid" not in data:
        return
    axes = list(data["grid"])
    allowed = {"x": axes + measures + ["time"], "y": measures + ["time"], "hue": axes + [""]}
    for key, choices in allowed.items():
        if key in plots and plots[key] not in choices:
            raise ConfigError(f"{source}: [plots] {key} = {plots[key]!r} is not a column of this "
                              f"study; choose one of {choices}")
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
    from .model import ConsensusProblem, Network
    p = dict(config.get("problem", {}))
    example = p.pop("example", "paper" if not p else None)
    if example not in (None, "paper"):
        raise ConfigError(f"[problem] example must be 'paper'; got {example!r}")
    base = paper_problem() if example == "paper" else None
    if "lbar" in p and ("adjacency" in p or "pinning" in p):
        raise ConfigError("[problem]: give either lbar or adjacency with pinning, not both")
    if "lbar" in p:
        network = Network.from_lbar(p.pop("lbar"))
    elif "adjacency" in p or "pinning" in p:
        if "adjacency" not in p or "pinning" not in p:
            raise ConfigError("[problem]: adjacency and pinning go together")
        network = Network(p.pop("adjacency"), p.pop("pinning"))
    elif base is not None:
        network = base.network
    else:
        raise ConfigError("[problem]: give the network as lbar, or adjacency with pinning")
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


def design_from_config(config, problem=None):
    """Run the design that a configuration's [design] section asks for."""
    from .design import design_output_feedback, design_practical, design_state_feedback
    from .examples import PAPER
    problem = problem if problem is not None else problem_from_config(config)
    d = dict(config.get("design", {}))
    theorem = d.pop("theorem", 3)
    model = d.pop("model", "paper")
    if model == "real":
        return _real_loop_design(config, problem, d, theorem)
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


def _real_loop_design(config, problem, d, theorem):
    """[design] model = "real": lmi_ptc.design_real_loop (Theorem 3, or 4 with t_f, delta)."""
    from .examples import PAPER
    from .robust import design_real_loop
    strict = d.pop("strict", True)
    method = d.pop("method", "auto")
    if theorem == 3:
        _only(d, {"kappa_a"}, "3 for the real loop")
        return design_real_loop(problem, kappa_a=d.get("kappa_a", PAPER["kappa_a"]),
                                method=method, strict=strict)
    if theorem == 4:
        _only(d, {"kappa_a", "t_f", "delta"}, "4 for the real loop")
        t_f, delta, x0 = _practical_stage(config, problem, d)
        return design_real_loop(problem.replace(T=t_f + delta),
                                kappa_a=d.get("kappa_a", PAPER["kappa_a"]), method=method,
                                t_f=t_f, delta=delta, x0=x0, strict=strict)
    raise ConfigError(f"[design] model = 'real' applies to theorem 3 or 4; got {theorem!r}")


def _only(d, allowed, theorem):
    extra = set(d) - allowed
    if extra:
        raise ConfigError(f"[design] keys {sorted(extra)} do not apply to Theorem {theorem} "
                          f"(it takes {sorted(allowed)})")


def simulation_from_config(config, design):
    """Run the closed-loop simulation that a configuration's [simulation] section asks for."""
    from .examples import PAPER
    from .simulation import (AdversarialSensitivity, ConstantSensitivity, IntegratorChain,
                             PiecewiseConstantSensitivity, SinusoidalSensitivity,
                             robot_manipulators, simulate)
    pb = design.problem
    sim = dict(config.get("simulation", {}))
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
    else:
        raise ConfigError("[simulation] sensitivity must be paper, constant, random or "
                          f"adversarial; got {kind!r}")
    t_end = sim.get("t_end", pb.T if not hasattr(design, "t_f") else 2 * pb.T)
    return simulate(design, plant, x0=x0, xhat0=sim.get("xhat0"), theta=theta, t_end=t_end)
