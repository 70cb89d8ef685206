"""The paper's example: published values compared to what the code computes."""

import numpy as np
import pytest

from lmi_ptc.examples import PAPER, paper_initial_state, paper_problem, reproduce_paper


@pytest.fixture(scope="module")
def rows():
    return {r.quantity: r for r in reproduce_paper()}


def test_paper_problem_data():
    pb = paper_problem()
    np.testing.assert_array_equal(pb.network.lbar, PAPER["lbar"])
    assert pb.T == pytest.approx(2.0)
    np.testing.assert_allclose(pb.delta_theta, [0.08, 0.09, 0.08, 0.09])
    assert paper_initial_state()[3].tolist() == [3.0, 3.0]


@pytest.mark.parametrize("quantity,published", [("delta_Ac", 1.0), ("delta_A0", 1.0), ("b", 4.45),
                                                ("1/|Pc Ag|", 0.1015)])
def test_published_values_reproduced(rows, quantity, published):
    row = rows[quantity]
    assert row.published == published
    assert row.reproduced
    assert abs(row.recomputed - published) <= 0.5 * 10 ** -len(str(published).split(".")[1])


def test_allowable_claim_checked(rows):
    row = rows["allowable max delta_theta"]
    assert row.published == 0.1 and row.reproduced and row.recomputed >= 0.1
    assert "0.0914" in row.note  # a Pc meeting (58) does not allow 0.1 uniformly


def test_c_not_reproduced_and_explained(rows):
    row = rows["c"]
    assert row.published == 565.79
    assert not row.reproduced
    assert abs(row.recomputed - 565.79) > 100
    assert "not reproduced" in row.note


def test_b_note_says_not_a_certificate(rows):
    assert "not a certificate" in rows["b"].note


def test_no_recomputed_value_is_a_certificate_as_the_paper_computes_it(rows):
    """The paper's Pc meets (58) with equality (c1 He(Pc Ac) = -2 I, checked here by
    eigenvalues), so no value recomputed from it is a certificate, reproduced or not; the
    table prints both columns."""
    from lmi_ptc.examples import format_reproduction
    from lmi_ptc.model import he
    from lmi_ptc.synthesis import lyapunov_equation_pair
    pb = paper_problem()
    Pc, _ = lyapunov_equation_pair(pb, 2.0 / PAPER["c1"], 1.0)
    top = np.linalg.eigvalsh(PAPER["c1"] * he(Pc @ pb.Ac) + 2.0 * np.eye(pb.nN))[-1]
    assert abs(top) < 1e-9                                 # equality: (58) is not strict
    assert rows["b"].reproduced and not rows["b"].certified
    assert not any(r.certified for r in rows.values())
    table = format_reproduction(list(rows.values()))
    assert "certificate" in table.splitlines()[0]


def test_a_design_summary_names_the_model_its_certificate_is_of():
    from lmi_ptc import design_output_feedback
    text = design_output_feedback(paper_problem(), c1=0.9, kappa_a=0.001).summary()
    assert "certified: yes (for the paper's error system (33), not the real loop)" in text
    assert "allowable by the exact condition" in text
