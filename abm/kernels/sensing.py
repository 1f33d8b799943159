"""Distance sensors (SPEC 3): the ten time-of-flight sensors and analytic ray casts.

A ray from a sensor origin hits the first of: the four inner wall faces x=0, x=L, y=0, y=L, or the
body circle of another robot. The reading is that distance in mm, capped at the sensor range.
`ray_distance_m` is numba-compiled; `.py_func` is its plain-Python reference.
The compiled helpers take the other bodies as (xs, ys, n_bodies) and are built with `_nrt=False`
(no reference counting on their arrays: see abm.kernels.stepped).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# idx, name, position in the robot frame (m; x forward, y left), heading (deg, counter-clockwise)
SENSOR_TABLE = (
    (0, "front left", 0.008, +0.0075, 0.0),
    (1, "front right", 0.008, -0.0075, 0.0),
    (2, "angle left", 0.008, +0.009, +30.0),
    (3, "angle right", 0.008, -0.009, -30.0),
    (4, "angle left two", 0.008, +0.009, +60.0),
    (5, "angle right two", 0.008, -0.0075, -60.0),
    (6, "side right", 0.008, -0.009, -90.0),
    (7, "side right two", -0.005, -0.009, -90.0),
    (8, "side left", 0.008, +0.009, +90.0),
    (9, "side left two", -0.005, +0.009, +90.0),
)
N_SENSORS = len(SENSOR_TABLE)
FRONT_SENSORS = 4  # sensors 0..3 trigger collision avoidance
SENSOR_NAMES = tuple(row[1] for row in SENSOR_TABLE)


def sensor_layout() -> np.ndarray:
    """[10, 4] array: x_m, y_m, cos(heading), sin(heading) in the robot frame."""
    out = np.empty((N_SENSORS, 4))
    for i, (_, _, px, py, deg) in enumerate(SENSOR_TABLE):
        rad = math.radians(deg)
        out[i] = (px, py, math.cos(rad), math.sin(rad))
    return out


def front_offset_m(layout: np.ndarray) -> float:
    """Largest distance from the robot centre to a front sensor's origin (bounds every front reading)."""
    return float(np.max(np.hypot(layout[:FRONT_SENSORS, 0], layout[:FRONT_SENSORS, 1])))


@njit(cache=True)
def wall_distance_m(ox, oy, ux, uy, size_m):
    """Distance along unit ray (ux, uy) from (ox, oy) inside the arena to the first wall."""
    t = math.inf
    if ux > 0.0:
        t = min(t, (size_m - ox) / ux)
    elif ux < 0.0:
        t = min(t, -ox / ux)
    if uy > 0.0:
        t = min(t, (size_m - oy) / uy)
    elif uy < 0.0:
        t = min(t, -oy / uy)
    return t


@njit(cache=True, _nrt=False)
def ray_distance_m(ox, oy, ux, uy, size_m, xs, ys, n_bodies, self_index, radius_m):
    """Distance along unit ray (ux, uy) from (ox, oy) to the first wall or other body (inf if none); the
    bodies are xs[:n_bodies], ys[:n_bodies] (a count, not a slice: a slice costs reference counting)."""
    t = wall_distance_m(ox, oy, ux, uy, size_m)
    r2 = radius_m * radius_m
    for j in range(n_bodies):
        if j == self_index:
            continue
        dx = ox - xs[j]
        dy = oy - ys[j]
        b = ux * dx + uy * dy
        c = dx * dx + dy * dy - r2
        if c <= 0.0:
            return 0.0  # origin inside another body (cannot happen without overlap)
        if b >= 0.0:
            continue  # circle behind or beside the origin, ray moving away
        disc = b * b - c
        if disc < 0.0:
            continue
        tj = -b - math.sqrt(disc)
        if tj < t:
            t = tj
    return t


@njit(cache=True, inline="always")
def sensor_ray(layout, k, x, y, c, s):
    """Sensor k's ray in the arena of a robot at (x, y) heading (c, s) = (cos, sin): its origin (ox, oy) and unit
    direction (ux, uy). The one place this arithmetic is written: every reading and every closed-form bound on one
    uses these same values."""
    px = layout[k, 0]
    py = layout[k, 1]
    ox = x + px * c - py * s
    oy = y + px * s + py * c
    ux = c * layout[k, 2] - s * layout[k, 3]
    uy = s * layout[k, 2] + c * layout[k, 3]
    return ox, oy, ux, uy


@njit(cache=True, _nrt=False)
def exact_reading_mm(layout, k, x, y, cos_th, sin_th, size_m, xs, ys, n_bodies, self_index, radius_m, range_mm):
    """Noise-free reading of sensor k of a robot at (x, y) with heading (cos_th, sin_th)."""
    ox, oy, ux, uy = sensor_ray(layout, k, x, y, cos_th, sin_th)
    t = ray_distance_m(ox, oy, ux, uy, size_m, xs, ys, n_bodies, self_index, radius_m)
    return min(t * 1000.0, range_mm)


@njit(cache=True)
def noisy_reading_mm(exact_mm, noise_mm, z, range_mm):
    """Reading = exact + noise_mm * z, clipped to [0, range] (SPEC 3)."""
    r = exact_mm + noise_mm * z
    if r < 0.0:
        return 0.0
    if r > range_mm:
        return range_mm
    return r
