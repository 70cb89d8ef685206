"""Write docs/config.md, every key of a configuration file, from lmi_ptc.config.SCHEMA (and the
sweep measures from lmi_ptc.studies.MEASURE_INFO).

Usage: python docs/make_config.py
"""

from pathlib import Path

OUT = Path(__file__).resolve().parent / "config.md"

INTRO = """\
# Configuration files

Generated from `lmi_ptc.config.SCHEMA` by `docs/make_config.py` (a test checks that this file is
current). The command line (`lmi-ptc design | simulate | codesign | sweep FILE.toml`) reads a TOML file of
these sections. Every key is checked before any work: an unknown section or key, a wrong type, a
value that is not one of the allowed ones or a number out of its range is refused with a one-line
ConfigError naming the file, the section and the key (exit status 2). Lists and matrices
(`K`, `adjacency`, ...) are checked when the problem is built, before any design.

Types: `int`, `float` (an integer is accepted as a float), `str`, `bool`, `list` (a TOML array;
a matrix is an array of rows). In `[grid]` every axis takes one value or a list of values (the
types below are those of one value); a study evaluates every combination.
"""

SECTION_NOTES = {
    "problem": "The consensus problem. Without any key: the paper's example.",
    "design": "The design the `design` and `simulate` commands run.",
    "simulation": "The closed-loop run of the `simulate` command.",
    "grid": ("The axes of a study (`lmi_ptc.studies.AXES`). A configuration that rebuilds the "
             "network (`N`, `topology`, `seed`, `pinned`, `edge_probability`) and gives no "
             "`delta_theta` takes a uniform profile at the base's largest `delta_theta_k`, at "
             "every N (column `delta_theta_used` of the table)."),
    "sweep": "How a study runs.",
    "plots": "The figures a study writes to `--out`.",
    "codesign": ("The gain co-design of the `codesign` command (`lmi_ptc.codesign`, "
                 "docs/conventions.md §10); with `front`, the trade-off front "
                 "(`lmi_ptc.robust.codesign_front`), whose designs are simulated under the "
                 "adversary when the file has a `[simulation]` section."),
}


def _types(types):
    return " or ".join(t.__name__ for t in types)


def _allowed(key):
    if key.choices is not None:
        return ", ".join(f"`{c!r}`".replace("'", '"') for c in key.choices)
    return ""


def _cell(text):
    return str(text).replace("|", "\\|")


def render():
    from lmi_ptc.config import SCHEMA
    from lmi_ptc.studies import MEASURE_INFO
    lines = [INTRO]
    for section, keys in SCHEMA.items():
        lines += [f"## `[{section}]`", "", SECTION_NOTES[section], "",
                  "| key | type | allowed | default | description |", "|---|---|---|---|---|"]
        lines += [f"| `{name}` | {_types(key.types)} | {_cell(_allowed(key))} | "
                  f"{_cell(key.default)} | {_cell(key.description)} |"
                  for name, key in keys.items()]
        lines.append("")
    lines += ["## Measures (`[sweep] measures`, `[plots] x`, `y`)", "",
              "From `lmi_ptc.studies.MEASURE_INFO`; `time` (seconds per row) is a column too.",
              "", "| measure | label | unit | description |", "|---|---|---|---|"]
    lines += [f"| `{name}` | {_cell(label)} | {unit or '-'} | {_cell(description)} |"
              for name, (label, unit, description) in MEASURE_INFO.items()]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    OUT.write_text(render())
    print(f"wrote {OUT}")
