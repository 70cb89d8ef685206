"""Property-based tests on random connected graphs, gains and Lyapunov matrices."""

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402

from lmi_ptc import ConsensusProblem, Network, design_output_feedback  # noqa: E402
from lmi_ptc.design import CERTIFICATES  # noqa: E402
from lmi_ptc.tolerances import CERTIFICATE_RTOL  # noqa: E402

SETTINGS = settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def problems(draw):
    N = draw(st.integers(1, 5))
    n = draw(st.integers(1, 2))
    seed = draw(st.integers(0, 10_000))
    rng = np.random.default_rng(seed)
    adj = np.zeros((N, N))
    for k in range(1, N):  # random spanning tree: connected
        j = rng.integers(0, k)
        adj[k, j] = adj[j, k] = rng.uniform(0.5, 2.0)
    extra = np.triu(rng.random((N, N)) < 0.3, 1) * rng.uniform(0.5, 2.0, (N, N))
    adj = np.maximum(adj, extra + extra.T)
    np.fill_diagonal(adj, 0)
    pinning = np.zeros(N)
    pinning[rng.choice(N, size=draw(st.integers(1, N)), replace=False)] = rng.uniform(0.5, 2.0)
    # positive gains make A - lambda B K and A - G'C Hurwitz for n <= 2
    K = rng.uniform(1.0, 5.0, n)
    G = rng.uniform(1.0, 5.0, n)
    rho = rng.uniform(0.0, 1.0, n)
    return ConsensusProblem(n, Network(adj, pinning), K, G, 1e-4, rho, float(rng.uniform(0.5, 3.0)))


@SETTINGS
@given(problems(), st.sampled_from([0.5, 0.9]))
def test_every_certificate_holds(problem, c1):
    d = design_output_feedback(problem, c1=c1, kappa_a=0.01, strict=False)
    for name, residual in d.certificates.items():
        strict = CERTIFICATES[name][2]
        if name == "allowable":
            assert d.allowable == (residual <= CERTIFICATE_RTOL)
            continue
        assert (residual < -CERTIFICATE_RTOL) if strict else (residual <= CERTIFICATE_RTOL), name
    assert d.b >= problem.T and d.c > 0 and 0 < d.delta_Ac <= 1 + 1e-9


@SETTINGS
@given(problems(), st.randoms(use_true_random=False))
def test_invariant_under_relabelling(problem, rnd):
    order = list(range(problem.N))
    rnd.shuffle(order)
    permuted = problem.replace(network=problem.network.permuted(order),
                               rho=problem.rho[order], delta_theta=problem.delta_theta[order])
    d1 = design_output_feedback(problem, c1=0.8, kappa_a=0.01, method="lyapunov", strict=False)
    d2 = design_output_feedback(permuted, c1=0.8, kappa_a=0.01, method="lyapunov", strict=False)
    for name in ("delta_Ac", "delta_A0", "c", "b", "kappa_b_tilde", "kappa_b", "delta_theta_bound",
                 "delta_theta_bound_spectral", "delta_theta_scale_exact"):
        assert getattr(d2, name) == pytest.approx(getattr(d1, name), rel=1e-7), name
    n = problem.n
    perm = np.concatenate([np.arange(k * n, (k + 1) * n) for k in order])
    np.testing.assert_allclose(d2.Pc, d1.Pc[np.ix_(perm, perm)], rtol=1e-7, atol=1e-9 * np.abs(d1.Pc).max())


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems())
def test_pencil_values_equal_lmi_values(problem):
    from lmi_ptc.robust import compare_pencil_lmi
    from lmi_ptc.tolerances import LMI_AGREEMENT_RTOL
    d = design_output_feedback(problem, c1=0.8, kappa_a=0.01, strict=False)
    rows = compare_pencil_lmi(d)
    assert {r.constant for r in rows} >= {"c", "b", "kappa_b"}
    for r in rows:
        if r.pencil_certified:
            assert r.certified and r.relative_difference <= LMI_AGREEMENT_RTOL, r.constant
