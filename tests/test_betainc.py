import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.special import betainc as scipy_betainc

from abm.kernels.betainc import betainc


@settings(max_examples=400, deadline=None)
@given(a=st.floats(1e-3, 5e4), b=st.floats(1e-3, 5e4),
       x=st.one_of(st.just(0.0), st.floats(1e-300, 1.0 - 2.0**-52), st.just(1.0)))
def test_matches_scipy(a, b, x):
    # subnormal x excluded: there scipy itself drifts from the analytic leading term x^a / (a B(a, b))
    # (e.g. a = 1/64, b = 2, x = 5e-324: scipy 8.974e-06, leading term 9.017e-06, ours 9.017e-06);
    # so is the largest double below 1 (test_largest_double_below_one)
    assert abs(betainc(a, b, x) - scipy_betainc(a, b, x)) <= 1e-10


@pytest.mark.parametrize("a,b", [(0.5, 0.5), (1.0, 2.0), (3.0, 0.01), (0.001, 0.001)])
def test_largest_double_below_one(a, b):
    # at x = 1 - 2^-53 scipy returns its value at 1 - 2^-52 (a = b = 1/2: scipy 0.9999999905136262, mpmath at
    # 50 digits 0.9999999932921207 = ours); 1 - x is exact there, so the symmetry I_x(a, b) = 1 - I_{1-x}(b, a)
    # gives scipy's accurate value as the reference
    x = 1.0 - 2.0**-53
    assert abs(betainc(a, b, x) - (1.0 - scipy_betainc(b, a, 2.0**-53))) <= 1e-10


@pytest.mark.parametrize("a,b,x", [(0.001, 47245.93456703278, 1.175494351e-38),  # found by hypothesis in CI
                                   (0.0012262372601453192, 43513.491707863184, 1.1595604355328094e-63),
                                   (43513.491707863184, 0.0012262372601453192, 1.0 - 1e-12)])
def test_small_a_large_b_no_lgamma_cancellation(a, b, x):
    # lgamma(a + b) - lgamma(b) for a << b lost ~5e-11 to rounding before the Stirling difference
    assert abs(betainc(a, b, x) - scipy_betainc(a, b, x)) <= 1e-10


@pytest.mark.parametrize("a,b", [(3000, 3100), (20000, 20500), (15000, 14999), (1, 40000), (40000, 1), (0.5, 0.5)])
def test_matches_scipy_at_theta(a, b):
    for x in (0.5, 0.4999, 0.25):
        assert abs(betainc(a, b, x) - scipy_betainc(a, b, x)) <= 1e-10


def test_degenerate_priors():
    # alpha > 0, beta = 0 -> p = 0 ; alpha = 0, beta > 0 -> p = 1 (both as scipy's limits)
    assert betainc(3.0, 0.0, 0.5) == 0.0 == scipy_betainc(3.0, 0.0, 0.5)
    assert betainc(0.0, 2.0, 0.5) == 1.0 == scipy_betainc(0.0, 2.0, 0.5)
    # alpha = beta = 0: undefined in scipy; ours gives 0.5, which passes no threshold p_c > 0.5
    assert np.isnan(scipy_betainc(0.0, 0.0, 0.5))
    p = betainc(0.0, 0.0, 0.5)
    assert not (p > 0.5 or 1 - p > 0.5)


def _bits(v):
    return np.asarray(v, dtype=np.float64).view(np.int64)


@pytest.mark.parametrize("n", [0, 1, 15, 16, 17, 1000])
@pytest.mark.parametrize("x", [0.52, 0.1, 0.9, 0.0, 1.0])
def test_betainc_many_is_betainc_bit_for_bit(n, x):
    """The lanes of `betainc_many` (vectorised, a lane refilled as it converges) give exactly `betainc`'s
    doubles: the series' beliefs are stored and compared bit for bit."""
    from abm.kernels.betainc import betainc_many
    rng = np.random.default_rng(n)
    a = np.concatenate([rng.integers(1, 8000, n).astype(float) + 0.5, rng.uniform(1e-3, 5e4, n)])
    b = np.concatenate([rng.integers(1, 8000, n).astype(float) + 0.5, rng.uniform(1e-3, 5e4, n)])
    a[::7] = 0.0  # the degenerate limits (no continued fraction) interleaved with the rest
    b[::11] = 0.0
    a[::13] = 0.001
    out = np.full(a.shape, np.nan)
    betainc_many(a, b, x, out)
    want = np.array([betainc(p, q, x) for p, q in zip(a, b)])
    np.testing.assert_array_equal(_bits(out), _bits(want))
