"""What every benchmark script records about the run, and how it saves a table."""

import json
import multiprocessing as mp
import platform
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import scipy

RESULTS = Path(__file__).resolve().parent / "results"


def run_meta(**extra):
    """Date (UTC), machine, Python, numpy and scipy versions, and any extra fields."""
    return {"date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "machine": f"{platform.machine()}, {mp.cpu_count()} cores, {platform.platform()}",
            "python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__, **extra}


def save(name, text, meta, rows):
    """Write ``results/<name>.md`` (the printed table) and ``results/<name>.json`` (meta and rows)."""
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / f"{name}.md").write_text(text if text.endswith("\n") else text + "\n")
    (RESULTS / f"{name}.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=2, default=str))
