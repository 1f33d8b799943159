"""The wall scan of a spin (issue 30): `skip._spin_margin_reads` casts each front ray once where the kernels cast
it three times (the margin pass `_front_wall_margin`, kept here as the reference, then `_front_in_band` and
`_triggers` where the margin is negative); on random poses near and far from the walls, with and without noise, it
gives the same margin and the same answer."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from abm.config import RunConfig
from abm.kernels import rng
from abm.kernels.sensing import sensor_ray
from abm.kernels.skip import _front_in_band, _spin_margin_reads, _triggers
from abm.world.scenario import Scenario


@njit(_nrt=False)
def _front_wall_margin(layout, x, y, c, s, size_m, thr_m):
    """Smallest margin, over the four front sensors and the four walls, of (distance from the sensor's
    origin to the wall) - thr_m * (the ray's component towards it): negative iff some front sensor's
    wall distance along its ray is below thr_m (the `_front_in_band` test)."""
    g = math.inf
    for q in range(4):
        ox, oy, ux, uy = sensor_ray(layout, q, x, y, c, s)
        g = min(g, min(min((size_m - ox) - thr_m * ux, ox + thr_m * ux), min((size_m - oy) - thr_m * uy, oy + thr_m * uy)))
    return g


def _old(layout, x, y, c, s, size_m, thr_m, range_mm, noise_mm, key, t, d, band):
    margin = _front_wall_margin(layout, x, y, c, s, size_m, thr_m)
    if margin >= 0.0:
        return margin, False
    need = _front_in_band(layout, x, y, c, s, size_m, thr_m)
    hit = need != 0 and _triggers(layout, need, x, y, c, s, size_m, range_mm, noise_mm, np.uint64(rng.step_key(key, t)), d,
                                       band)
    return margin, bool(hit)


def test_spin_scan_equals_the_three_passes():
    sc = Scenario.from_config(RunConfig())
    layout, size_m, radius_m = sc.layout(), sc.arena.size_m, sc.robot.radius_m
    range_mm = sc.robot.sensor_range_mm
    gen = np.random.default_rng(30)
    seen = {"jump": 0, "in band, no hit": 0, "hit": 0}
    for k in range(20000):
        noise_mm = (0.0, 1.0, 5.0)[k % 3]
        d = float(gen.uniform(10.0, 80.0))
        band = noise_mm * rng.Z_MAX + 1e-6
        thr_m = (d + band + 1e-6) / 1000.0 + 1e-7
        # centres within a few centimetres of a wall or a corner (the scan's whole domain), some anywhere
        x, y = (float(v) for v in gen.uniform(radius_m, size_m - radius_m, 2))
        if k % 4:
            x = radius_m + float(gen.uniform(0.0, 0.05)) if gen.random() < 0.5 else size_m - radius_m - float(gen.uniform(0.0, 0.05))
        if k % 8 == 1:
            y = radius_m + float(gen.uniform(0.0, 0.05))
        th = float(gen.uniform(-math.pi, math.pi))
        c, s = math.cos(th), math.sin(th)
        key, t = np.uint64(gen.integers(0, 2**63)), int(gen.integers(0, 450000))
        args = (layout, x, y, c, s, size_m, thr_m, range_mm, noise_mm, key, t, d, band)
        margin, hit = _spin_margin_reads(*args)
        old_margin, old_hit = _old(*args)
        assert hit == old_hit, (k, args)
        if not hit:
            assert margin == old_margin, (k, margin, old_margin)
        seen["hit" if hit else ("jump" if old_margin >= 0.0 else "in band, no hit")] += 1
    assert min(seen.values()) > 500, seen  # every branch, many times
