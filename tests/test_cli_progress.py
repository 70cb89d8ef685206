"""``--progress`` of ``lmi-ptc design`` and ``simulate`` (#18): progress on stderr only (a tqdm
bar, or throttled lines without tqdm), stdout as without it; nothing on stderr without it."""

import builtins

import pytest

from lmi_ptc import ModelError
from lmi_ptc.config import design_from_config, load_config, simulation_from_config
from lmi_ptc.tolerances import SIMULATION_PROGRESS_STEPS

#: A real-loop design (a search on b of a dozen small SDPs) of two followers: a second or so.
SMALL_REAL_LOOP = """\
[problem]
n = 2
adjacency = [[0, 1], [1, 0]]
pinning = [1, 0]
K = [8, 9]
G = [2, 2]
delta_theta = 0.05
T = 1.0

[design]
theorem = 3
model = "real"

[simulation]
t_end = 1.0
"""


@pytest.fixture
def small_real_loop(tmp_path):
    path = tmp_path / "small_real_loop.toml"
    path.write_text(SMALL_REAL_LOOP)
    return str(path)


@pytest.fixture
def no_tqdm(monkeypatch):
    real_import = builtins.__import__

    def refuse_tqdm(name, *args, **kwargs):
        if name.split(".")[0] == "tqdm":
            raise ImportError("no tqdm here")
        return real_import(name, *args, **kwargs)
    monkeypatch.setattr(builtins, "__import__", refuse_tqdm)


class Calls(list):
    def __call__(self, done, total, message):
        self.append((done, total, message))


def test_config_functions_pass_progress_on(small_real_loop):
    config = load_config(small_real_loop)
    design_calls, run_calls = Calls(), Calls()
    design = design_from_config(config, progress=design_calls)
    assert design.certified and design_calls[-1][2] == f"least b {design.b:.6g}"
    assert len(design_calls) == len(design.solves) + 1
    run = simulation_from_config(config, design, progress=run_calls)
    assert run_calls[-1] == (SIMULATION_PROGRESS_STEPS, SIMULATION_PROGRESS_STEPS,
                             f"integrated to t = {run.t_stop:.6g} (prescribed_time)")
    # the paper's designs (one SDP) take the option and report nothing
    paper_calls = Calls()
    assert design_from_config({"design": {"theorem": 3}}, progress=paper_calls).certified
    assert paper_calls == []
    with pytest.raises(ModelError, match="progress must be True, False, None or a callable"):
        design_from_config(config, progress="yes")
