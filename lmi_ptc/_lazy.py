"""Public names imported on first use (PEP 562), so that importing a package stays cheap
(internal).

A package lists where each public name lives and gets a module ``__getattr__`` and ``__dir__``:
``from lmi_ptc.simulation import SimulationResult`` imports ``simulation.result`` only, and
cvxpy, scipy.stats and matplotlib load when a function that needs them is called.
"""

import importlib
import sys

__all__ = ["lazy_names"]


def lazy_names(package, where, submodules=()):
    """``(__getattr__, __dir__)`` for ``package`` (its ``__name__``).

    Parameters
    ----------
    package : str
    where : dict
        Public name -> the module defining it, relative to ``package`` (``".run"``).
    submodules : iterable of str
        Modules reachable as attributes (``lmi_ptc.robust``), imported on first use.
    """
    submodules = frozenset(submodules)

    def __getattr__(name):
        if name in where:
            value = getattr(importlib.import_module(where[name], package), name)
        elif name in submodules:
            value = importlib.import_module(f".{name}", package)
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        setattr(sys.modules[package], name, value)   # the next look-up is a plain attribute
        return value

    def __dir__():
        module = sys.modules[package]
        return sorted(set(vars(module)) | set(getattr(module, "__all__", ())) | set(where)
                      | submodules)

    return __getattr__, __dir__
