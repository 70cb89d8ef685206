"""Write docs/api.md, the API reference, from the docstrings of every module's ``__all__``.

Usage: python docs/make_api.py
"""

import importlib
import inspect
from pathlib import Path

MODULES = ["model", "synthesis", "eigen", "pencil", "eigenbasis", "inequalities", "error_systems",
           "lyapunov",
           "design", "robust", "simulation", "studies", "examples", "paper", "config", "solver",
           "tolerances", "exceptions", "cli"]
OUT = Path(__file__).resolve().parent / "api.md"


def _signature(obj):
    try:
        return str(inspect.signature(obj))
    except (TypeError, ValueError):
        return ""


def render():
    lines = ["# API reference", "", "Generated from the docstrings by `docs/make_api.py`.", ""]
    for name in MODULES:
        try:
            mod = importlib.import_module(f"lmi_ptc.{name}")
        except ImportError:
            continue
        lines += [f"## `lmi_ptc.{name}`", "", inspect.cleandoc(mod.__doc__ or ""), ""]
        for public in getattr(mod, "__all__", []):
            obj = getattr(mod, public)
            if inspect.isclass(obj) or inspect.isfunction(obj):
                kind = "class" if inspect.isclass(obj) else "function"
                lines += [f"### `{public}{_signature(obj)}` ({kind})", "", "```text",
                          inspect.cleandoc(obj.__doc__ or "(no docstring)"), "```", ""]
            elif isinstance(obj, dict) and any(callable(v) for v in obj.values()):
                # the functions' reprs carry memory addresses: name the keys, so the file is reproducible
                lines += [f"### `{public}`: dict of functions, keys `{tuple(obj)}`"[:300], ""]
            else:
                lines += [f"### `{public}` = `{obj!r}`"[:300], ""]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    OUT.write_text(render())
    print(f"wrote {OUT}")
