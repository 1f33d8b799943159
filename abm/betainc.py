"""Regularized incomplete beta I_x(a, b) for the Bayesian belief p = P(f < theta) (SPEC 4).

Continued fraction (modified Lentz) evaluated on the side where it converges fast, with the
improper-prior limits of SPEC 4: a > 0, b = 0 -> 0; a = 0, b > 0 -> 1; a = b = 0 -> 0.5, a value
that never passes a credibility threshold p_c > 0.5 ("no credible change"). Agrees with
`scipy.special.betainc` to 1e-10 wherever both are defined (tests/test_betainc.py).
"""

from __future__ import annotations

import math

from numba import njit

_MAX_ITER = 100_000
_EPS = 1e-16
_TINY = 1e-300


@njit(cache=True)
def _betacf(a, b, x):
    qab = a + b
    qap = a + 1.0
    qam = a - 1.0
    c = 1.0
    d = 1.0 - qab * x / qap
    if abs(d) < _TINY:
        d = _TINY
    d = 1.0 / d
    h = d
    for m in range(1, _MAX_ITER + 1):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        if abs(d) < _TINY:
            d = _TINY
        c = 1.0 + aa / c
        if abs(c) < _TINY:
            c = _TINY
        d = 1.0 / d
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        if abs(d) < _TINY:
            d = _TINY
        c = 1.0 + aa / c
        if abs(c) < _TINY:
            c = _TINY
        d = 1.0 / d
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < _EPS:
            break
    return h


_STIRLING_MIN = 20.0  # from here the Stirling series below is exact to ~1e-15 (next term 1 / (1188 z^9))


@njit(cache=True)
def _stirling_corr(z):
    """lgamma(z) - ((z - 1/2) log z - z + log(2 pi) / 2), for z >= _STIRLING_MIN."""
    z2 = 1.0 / (z * z)
    return (1.0 / 12.0 - z2 * (1.0 / 360.0 - z2 * (1.0 / 1260.0 - z2 / 1680.0))) / z


@njit(cache=True)
def _lgamma_shift(z, s):
    """lgamma(z + s) - lgamma(z) for z >= _STIRLING_MIN, s >= 0, without the cancellation of the two
    lgammas when s << z (a = 0.001, b = 47246: lgamma's 5e-11 rounding made I_x off by 1.1e-10)."""
    return (z - 0.5) * math.log1p(s / z) + s * math.log(z + s) - s + _stirling_corr(z + s) - _stirling_corr(z)


@njit(cache=True)
def _log_inv_beta(a, b):
    """-log B(a, b) = lgamma(a + b) - lgamma(a) - lgamma(b)."""
    if b >= _STIRLING_MIN and b >= a:
        return _lgamma_shift(b, a) - math.lgamma(a)
    if a >= _STIRLING_MIN:
        return _lgamma_shift(a, b) - math.lgamma(b)
    return math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b)


@njit(cache=True)
def betainc(a, b, x):
    """I_x(a, b) for a, b >= 0 and 0 <= x <= 1, with the degenerate limits described above."""
    if a == 0.0 and b == 0.0:
        return 0.5
    if b == 0.0:
        return 0.0 if x < 1.0 else 1.0
    if a == 0.0:
        return 1.0 if x > 0.0 else 0.0
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    log_bt = _log_inv_beta(a, b) + a * math.log(x) + b * math.log1p(-x)
    bt = math.exp(log_bt)
    if x < (a + 1.0) / (a + b + 2.0):
        return bt * _betacf(a, b, x) / a
    return 1.0 - bt * _betacf(b, a, 1.0 - x) / b
