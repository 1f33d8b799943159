"""Decision rules shared by the kernels: the credibility screen and the numba cache guard."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.special import betainc

from abm.kernels import controller as C
from abm.kernels import numba_cache


def literal_change(a, b, theta, p_c, decision):
    """SPEC 4's rule as written: p from scipy, the credible side, then whether it is a change."""
    if a == 0 and b == 0:
        return C.SIDE_NONE
    p = 0.0 if b == 0 else 1.0 if a == 0 else betainc(a, b, theta)
    side = C.SIDE_BLACK if p > p_c else C.SIDE_WHITE if 1 - p > p_c else C.SIDE_NONE
    if (decision == -1 and side != C.SIDE_NONE) or (decision == 1 and side == C.SIDE_BLACK) or (
            decision == 0 and side == C.SIDE_WHITE):
        return side
    return C.SIDE_NONE


@settings(max_examples=3000, deadline=None)
@given(a=st.integers(0, 40000), b=st.integers(0, 40000), p_c=st.sampled_from([0.9, 0.95, 0.99, 0.6]),
       theta=st.sampled_from([0.5, 0.3, 0.7]), decision=st.sampled_from([-1, 0, 1]))
def test_credibility_screen_equals_literal_rule(a, b, p_c, theta, decision):
    assert C.credible_change(float(a), float(b), theta, p_c, decision) == literal_change(a, b, theta, p_c, decision)


def test_credibility_screen_near_the_threshold():
    # dense sweep across both credible edges, where the screen must hand over to the continued fraction
    hits = set()
    for n in (20, 200, 2000, 20000):
        for a in range(int(n * 0.4), int(n * 0.6) + 1, max(1, n // 400)):
            for prior in (0.0, 0.5):
                for decision in (-1, 0, 1):
                    want = literal_change(a + prior, n - a + prior, 0.5, 0.95, decision)
                    assert C.credible_change(a + prior, n - a + prior, 0.5, 0.95, decision) == want
                    hits.add((decision, want))
    assert len(hits) == 7  # every decision meets "no change" and each change it can make


def test_sub_gaussian_bound_holds():
    gen = np.random.default_rng(1)
    a = np.exp(gen.uniform(-2, 10, 5000))
    b = np.exp(gen.uniform(-2, 10, 5000))
    mu = a / (a + b)
    bound = np.exp(-2 * (a + b) * (mu - 0.5) ** 2)
    exact = np.where(mu > 0.5, betainc(a, b, 0.5), 1 - betainc(a, b, 0.5))
    assert (exact <= bound + 1e-15).all()


def test_cache_dir_changes_with_kernel_sources(tmp_path):
    for name in numba_cache.KERNEL_MODULES[:3]:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("x = 1\n")
    h1 = numba_cache.source_hash(tmp_path)
    (tmp_path / "kernels" / "rng.py").write_text("x = 2\n")
    assert numba_cache.source_hash(tmp_path) != h1
    assert math.isfinite(len(h1)) and len(h1) == 16


def test_every_compiled_module_keys_the_cache():
    """A module with numba functions left out of KERNEL_MODULES could run stale inside a cached kernel."""
    from pathlib import Path

    pkg = Path(numba_cache.__file__).parent.parent  # the abm package
    compiled = {str(p.relative_to(pkg)) for p in pkg.rglob("*.py") if "@njit" in p.read_text()}
    assert compiled <= set(numba_cache.KERNEL_MODULES)


def test_berry_esseen_bracket_agrees_with_scipy_and_decides_near_the_threshold():
    # the bracket's verdicts against scipy's p on posteriors whose mean lies near theta (where the sub-Gaussian
    # screen hands over): never wrong, and it settles most of them (what keeps the continued fraction rare)
    gen = np.random.default_rng(7)
    settled = asked = 0
    for theta in (0.5, 0.3, 0.7):
        for p_c in (0.95, 0.9, 0.99):
            n = np.exp(gen.uniform(np.log(120), np.log(60000), 700)).astype(np.int64)
            z = gen.uniform(-3.5, 3.5, n.size)
            a = np.clip(np.round(n * theta + z * np.sqrt(n * theta * (1 - theta))), 1, n - 1)
            for ai, bi in zip(a.astype(float), (n - a).astype(float)):
                p = betainc(ai, bi, theta)
                black, white = C.berry_esseen_sides(ai, bi, theta, p_c)
                assert black == -1 or (black == 1) == (p > p_c)
                assert white == -1 or (white == 1) == (1 - p > p_c)
                asked += 1
                settled += black != -1 and white != -1
    assert settled > 0.8 * asked
    # outside its domain it says nothing: a fractional posterior, a short one, theta at an end
    for args in ((120.5, 200.0, 0.5), (40.0, 50.0, 0.5), (300.0, 300.0, 1.0), (0.0, 500.0, 0.5)):
        assert C.berry_esseen_sides(*args, 0.95) == (-1, -1)
