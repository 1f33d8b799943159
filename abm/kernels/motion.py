"""Motion inside a segment (SPEC 2): spin headings by angle addition from a per-run table, the random
walk's counter redraws, and the closed-form limits of a straight drive at the walls.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, uint64

from abm.kernels import rng
from abm.kernels.controller import LEFT, RIGHT

SPIN_TABLE_STEPS = 256  # spin steps whose rotation is tabulated per run (longer spins call libm)


@njit(cache=True)
def spin_table(dtheta, n):
    """cos and sin of m * dtheta for m < n: the rotation after m steps of a spin segment."""
    tab = np.empty((n, 2))
    for m in range(n):
        tab[m, 0] = math.cos(m * dtheta)
        tab[m, 1] = math.sin(m * dtheta)
    return tab


@njit(cache=True, _nrt=False)
def spin_cos_sin(c0, s0, m, left, tab, dtheta):
    """(cos, sin) of the heading m steps into a spin segment that started with direction (c0, s0), turning
    left (counter-clockwise) or right: (c0, s0) rotated by m * dtheta by angle addition, a pure function of the
    segment start and m (SPEC 2), with no libm call per step."""
    if m < tab.shape[0]:
        cm = tab[m, 0]
        sm = tab[m, 1]
    else:
        cm = math.cos(m * dtheta)
        sm = math.sin(m * dtheta)
    if left:
        return c0 * cm - s0 * sm, s0 * cm + c0 * sm
    return c0 * cm + s0 * sm, s0 * cm - c0 * sm


@njit(cache=True, inline="always")
def walk_redraw(walk_key_i, draw, s_max, turn_max):
    """RW's redraw number `draw` of a robot (SPEC 4): forward count ~ U{0..s-1}, turn count ~ U{0..turn_max-1}
    and the turn direction, from its walk stream (hashes 3 draw, 3 draw + 1, 3 draw + 2)."""
    c3 = uint64(3 * draw)
    fwd = int(rng.uniform01(rng.mix(walk_key_i, c3)) * s_max)
    turn = int(rng.uniform01(rng.mix(walk_key_i, c3 + uint64(1))) * turn_max)
    cmd = LEFT if rng.uniform01(rng.mix(walk_key_i, c3 + uint64(2))) < 0.5 else RIGHT
    return fwd, turn, cmd


@njit(cache=True)
def whole_steps(x):
    """int(x) for a step count x >= 0 that may be huge (a distance over a rate near 0, e.g. a heading of
    exactly 90 degrees leaves cos = 6e-17): capped at 2^40, far beyond any run, so int() cannot
    overflow into a negative count; NaN gives 0."""
    if x != x:
        return 0
    return int(min(x, 1099511627776.0))


@njit(cache=True, inline="always")
def _centre_limit(k, x, y, vx, vy, size_m, radius_m, eps):
    """Cap k so that k forward moves of (vx, vy) keep the centre inside [r, L - r]^2 (none is blocked)."""
    if vx < 0.0:
        k = min(k, whole_steps((x - radius_m - eps) / -vx))
    elif vx > 0.0:
        k = min(k, whole_steps((size_m - radius_m - x - eps) / vx))
    if vy < 0.0:
        k = min(k, whole_steps((y - radius_m - eps) / -vy))
    elif vy > 0.0:
        k = min(k, whole_steps((size_m - radius_m - y - eps) / vy))
    return max(k, 0)
