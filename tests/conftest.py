import builtins
import os

import matplotlib
import pytest

matplotlib.use("Agg")
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def paper():
    from lmi_ptc.examples import paper_problem
    return paper_problem()


@pytest.fixture(scope="session")
def paper_design(paper):
    from lmi_ptc import design_output_feedback
    return design_output_feedback(paper, c1=0.9, kappa_a=0.001)


@pytest.fixture
def strict_json():
    """``json.loads`` that refuses ``NaN`` and ``Infinity``: strict JSON (RFC 8259)."""
    import json

    def refuse(constant):
        raise ValueError(f"not strict JSON: {constant}")

    return lambda text: json.loads(text, parse_constant=refuse)


@pytest.fixture(scope="session")
def public_modules():
    """The public modules of lmi_ptc, each with a page in the API reference (docs/api/): not the
    underscore modules, nor ``lmi_ptc.lmi`` (the deprecated former name of ``lmi_ptc.robust``)."""
    import pkgutil

    import lmi_ptc
    deprecated = {"lmi"}
    return sorted(m.name for m in pkgutil.iter_modules(lmi_ptc.__path__)
                  if not m.name.startswith("_") and m.name not in deprecated)


@pytest.fixture
def no_tqdm(monkeypatch):
    """tqdm cannot be imported (the optional extra is absent)."""
    real_import = builtins.__import__

    def refuse_tqdm(name, *args, **kwargs):
        if name.split(".")[0] == "tqdm":
            raise ImportError("no tqdm here")
        return real_import(name, *args, **kwargs)
    monkeypatch.setattr(builtins, "__import__", refuse_tqdm)
