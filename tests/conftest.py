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
