"""The controller's decision rules (SPEC 4) and the sensor queries they need, shared by the kernels.

A noisy reading is clip(exact + noise_mm * z, 0, range) with |z| <= Z_MAX (abm.kernels.rng): RW's trigger
(`front_below_d`) draws noise only for a front sensor whose exact reading lies within that band of
d, where the noise can change the answer. CA (`ca_transition`) reads the four front sensors with
their noise, then the others only as far as the first applying rule needs them: sensors 6..9 enter
the rules only as "< d" and are noised only inside the band; sensors 4 and 5 only when s2 >= s3.
(An earlier version that noised all ten readings lazily measured slower than reading them all; the front
four, whose values are compared with each other, stay eager.)

Credibility (`credible_change`): a PULL needs only whether p = I_theta(a, b) exceeds p_c or falls
below 1 - p_c, and only on the side that would change the robot's decision. Beta(a, b) is
sub-Gaussian with variance proxy <= 1/(4 (a + b + 1)) (Marchal & Arbel 2017), so the tail beyond
theta on the far side from the mean mu is <= exp(-2 (a + b) (mu - theta)^2) (we use a + b, a weaker
bound); where that bound settles every side in question, the continued fraction is skipped. Where it does
not (about one PULL in eleven of a canonical run, most of them with a + b in the thousands, where the continued
fraction takes ~500 ns), a Berry-Esseen bracket usually does (`berry_esseen_sides`): for whole a, b >= 1,
I_theta(a, b) = P(S >= a) with S ~ Binomial(a + b - 1, theta), and the normal approximation of that tail is
within 0.4748 rho / (sigma^3 sqrt(n)) of it (Shevtsova 2011, i.i.d. summands); the continued fraction is left
for the brackets that hold p_c or 1 - p_c.

The sensor queries take the other bodies as (xs, ys, n_bodies) and are built with `_nrt=False`
(no reference counting on their arrays: see abm.kernels.stepped).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from abm.kernels import rng
from abm.kernels.betainc import betainc
from abm.kernels.sensing import exact_reading_mm, noisy_reading_mm

STOP, FORWARD, BACKWARD, LEFT, RIGHT = 0, 1, 2, 3, 4
SIDE_NONE, SIDE_BLACK, SIDE_WHITE = -1, 0, 1  # credible: p > p_c (black) / 1 - p > p_c (white)
# the self index of a sensing call where no body is the robot itself; an int64, not the literal -1 (a literal
# argument compiles the callees once more: numba types a call per literal value)
NO_SELF = np.int64(-1)


@njit(cache=True, _nrt=False)
def ca_command(r, d):
    """Collision-avoidance rule of SPEC 4 on readings r[0..9]: the first rule that applies."""
    if (r[0] < d and r[1] < d) or (r[2] < d and r[3] < d):
        return BACKWARD
    if r[6] < d or r[7] < d:
        return LEFT
    if r[8] < d or r[9] < d:
        return RIGHT
    if r[2] < r[3] or r[4] < r[5]:
        return RIGHT
    if r[3] < r[2] or r[5] < r[4]:
        return LEFT
    if r[0] < r[1]:
        return RIGHT
    return LEFT


@njit(cache=True)
def credible_change(a, b, theta, p_c, decision):
    """The side a PULL acts on for a robot whose decision is `decision` (-1 none, 0 black, 1 white):
    SIDE_BLACK or SIDE_WHITE where that side is credible and a change, else SIDE_NONE. Equal to
    `credibility_side` filtered by the change rule of SPEC 4, but only the sides that would be a
    change are tested, so the sub-Gaussian bound settles most cases of a robot that has decided
    (its one question: is the other side credible?) without the continued fraction, and the Berry-Esseen
    bracket most of the rest (`berry_esseen_sides`)."""
    want_black = decision != 0
    want_white = decision != 1
    if a == 0.0 and b == 0.0:
        return SIDE_NONE
    if b == 0.0:
        return SIDE_WHITE if want_white else SIDE_NONE  # p = 0
    if a == 0.0:
        return SIDE_BLACK if want_black else SIDE_NONE  # p = 1
    gap = a / (a + b) - theta
    if gap != 0.0:
        # the tail beyond theta, on the far side from the mean, is at most `bound`
        bound = math.exp(-2.0 * (a + b) * gap * gap)
        near_certain = bound < 0.5 * (1.0 - p_c)  # that tail is below 1 - p_c: the mean's side is credible
        far_impossible = bound < p_c - 1e-9  # that tail cannot exceed p_c: the far side is not credible
        near = SIDE_WHITE if gap > 0.0 else SIDE_BLACK  # the side of the mean
        want_near = want_white if gap > 0.0 else want_black
        want_far = want_black if gap > 0.0 else want_white
        if want_near and near_certain:
            return near
        if (not want_near or near_certain) and (not want_far or far_impossible):
            return SIDE_NONE
    if_black = SIDE_BLACK if want_black else SIDE_NONE  # the answer where p > p_c
    if_white = SIDE_WHITE if want_white else SIDE_NONE  # where not, and 1 - p > p_c
    black, white = berry_esseen_sides(a, b, theta, p_c)
    if black == 1:
        return if_black
    if black == 0:
        if white == 1:
            return if_white
        if white == 0 or if_white == SIDE_NONE:
            return SIDE_NONE
    elif if_black == SIDE_NONE and (white == 0 or if_white == SIDE_NONE):
        return SIDE_NONE  # (p > p_c unknown, but both of its answers are "none")
    return _exact_change(a, b, theta, p_c, if_black, if_white)


BE_CONSTANT = 0.4748  # Berry-Esseen for i.i.d. summands (Shevtsova 2011)
BE_MIN_N = 100.0  # below this the bracket is wider than it is worth (and the continued fraction short)
BE_MARGIN = 1e-8  # beyond the bracket: the float error of erfc here and of `betainc` (1e-10 of scipy's)


@njit(cache=True)
def berry_esseen_sides(a, b, theta, p_c):
    """What a Berry-Esseen bracket of p = I_theta(a, b) says of the two tests of a PULL: (black, white) with
    black = 1 if p > p_c for certain, 0 if p < p_c for certain, -1 if the bracket holds p_c; white the same for
    1 - p > p_c. For whole a, b >= 1 (a + b - 1 >= BE_MIN_N, 0 < theta < 1), I_theta(a, b) = P(S >= a) with
    S ~ Binomial(n = a + b - 1, theta), and |P(S <= a - 1) - Phi(z)| <= C rho / (sigma^3 sqrt(n)) with
    z = (a - 1 - n theta) / (sigma sqrt(n)), sigma^2 = theta (1 - theta), rho = E|X - theta|^3 of one
    Bernoulli(theta) draw; elsewhere (-1, -1)."""
    if not (a >= 1.0 and b >= 1.0 and a == math.floor(a) and b == math.floor(b) and 0.0 < theta < 1.0):
        return -1, -1
    n = a + b - 1.0
    if n < BE_MIN_N:
        return -1, -1
    v = theta * (1.0 - theta)
    z = (a - 1.0 - n * theta) / math.sqrt(n * v)
    q = 0.5 * math.erfc(z / math.sqrt(2.0))  # 1 - Phi(z): the normal approximation of P(S >= a) = p
    err = BE_CONSTANT * (theta * theta + (1.0 - theta) * (1.0 - theta)) / math.sqrt(v) / math.sqrt(n) + BE_MARGIN
    black = 1 if q - err > p_c else (0 if q + err < p_c else -1)
    white = 1 if 1.0 - (q + err) > p_c else (0 if 1.0 - (q - err) < p_c else -1)
    return black, white


@njit(cache=True)
def _exact_change(a, b, theta, p_c, if_black, if_white):
    """The change rule on p from the continued fraction."""
    p = betainc(a, b, theta)
    if p > p_c:
        return if_black
    if 1.0 - p > p_c:
        return if_white
    return SIDE_NONE


@njit(cache=True, _nrt=False)
def front_clear(i, x, y, xs, ys, n_bodies, size_m, clear_m, clear_robot2):
    """True if robot i's centre is farther than clear_m from every wall and its squared distance to
    every other centre exceeds clear_robot2: then no front sensor can read below d."""
    if x < clear_m or y < clear_m or size_m - x < clear_m or size_m - y < clear_m:
        return False
    for j in range(n_bodies):
        if j != i:
            dx = x - xs[j]
            dy = y - ys[j]
            if dx * dx + dy * dy <= clear_robot2:
                return False
    return True


@njit(cache=True, inline="always")
def _reads_below_d(L, k, x, y, c, s, xs, ys, n_bodies, i, size_m, radius_m, range_mm, noise_mm, step_k, d, band):
    """Does sensor k read < d? Its noise is drawn only where it can change the answer (|noise| < band)."""
    e = exact_reading_mm(L, k, x, y, c, s, size_m, xs, ys, n_bodies, i, radius_m, range_mm)
    if e - band >= d:
        return False
    if e + band < d:
        return True
    if noise_mm == 0.0:
        return e < d
    return noisy_reading_mm(e, noise_mm, rng.sensor_normal(step_k, k), range_mm) < d


@njit(cache=True, _nrt=False)
def front_below_d(L, i, x, y, c, s, xs, ys, n_bodies, size_m, radius_m, range_mm, noise_mm, step_k, d, band):
    """RW's trigger: does any of sensors 0..3 read < d? Noise only where it can change the answer."""
    for k in range(4):
        if _reads_below_d(L, k, x, y, c, s, xs, ys, n_bodies, i, size_m, radius_m, range_mm, noise_mm, step_k, d, band):
            return True
    return False


@njit(cache=True, _nrt=False)
def ca_transition(L, i, x, y, c, s, xs, ys, n_bodies, size_m, radius_m, range_mm, noise_mm, step_k, d, readings):
    """CA's step: -1 to go back to RW (all of sensors 0..3 read > d), else the command of `ca_command` on the
    ten noisy readings. Sensors 0..3 are read with their noise (written into readings[0..3]); the others only
    as far as the first rule that applies needs them: sensors 6..9 enter the rules only as "< d" (their
    noise is drawn only where it can change that answer), sensors 4 and 5 only when s2 >= s3. The result
    equals `ca_command` on all ten noisy readings (tests/test_fsm.py)."""
    for k in range(4):
        e = exact_reading_mm(L, k, x, y, c, s, size_m, xs, ys, n_bodies, i, radius_m, range_mm)
        readings[k] = e if noise_mm == 0.0 else noisy_reading_mm(e, noise_mm, rng.sensor_normal(step_k, k), range_mm)
    r0 = readings[0]
    r1 = readings[1]
    r2 = readings[2]
    r3 = readings[3]
    if r0 > d and r1 > d and r2 > d and r3 > d:
        return -1
    if (r0 < d and r1 < d) or (r2 < d and r3 < d):
        return BACKWARD
    band = noise_mm * rng.Z_MAX + 1e-6
    for k in range(6, 8):
        if _reads_below_d(L, k, x, y, c, s, xs, ys, n_bodies, i, size_m, radius_m, range_mm, noise_mm, step_k, d, band):
            return LEFT
    for k in range(8, 10):
        if _reads_below_d(L, k, x, y, c, s, xs, ys, n_bodies, i, size_m, radius_m, range_mm, noise_mm, step_k, d, band):
            return RIGHT
    if r2 < r3:
        return RIGHT
    r4 = exact_reading_mm(L, np.int64(4), x, y, c, s, size_m, xs, ys, n_bodies, i, radius_m, range_mm)
    r5 = exact_reading_mm(L, np.int64(5), x, y, c, s, size_m, xs, ys, n_bodies, i, radius_m, range_mm)
    if noise_mm != 0.0:
        r4 = noisy_reading_mm(r4, noise_mm, rng.sensor_normal(step_k, np.int64(4)), range_mm)
        r5 = noisy_reading_mm(r5, noise_mm, rng.sensor_normal(step_k, np.int64(5)), range_mm)
    if r4 < r5:
        return RIGHT
    if r3 < r2 or r5 < r4:
        return LEFT
    if r0 < r1:
        return RIGHT
    return LEFT
