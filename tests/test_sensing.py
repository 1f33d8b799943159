import math

import numpy as np
import pytest

from abm.kernels.sensing import SENSOR_TABLE, exact_reading_mm, front_offset_m, ray_distance_m, sensor_layout

L, R, RANGE = 1.0, 0.015, 150.0
FAR = np.array([10.0]), np.array([10.0])  # another robot far outside the arena


def read(k, x, y, th, xs=None, ys=None, self_index=0):
    if xs is None:
        xs, ys = np.array([x]), np.array([y])
    return exact_reading_mm(sensor_layout(), k, x, y, math.cos(th), math.sin(th), L, xs, ys, len(xs), self_index, R, RANGE)


def test_layout_matches_spec_table():
    lay = sensor_layout()
    assert lay.shape == (10, 4)
    assert lay[7, 0] == -0.005 and lay[7, 1] == -0.009
    assert lay[2, 2] == pytest.approx(math.cos(math.radians(30)))
    assert lay[5, 3] == pytest.approx(-math.sin(math.radians(60)))
    assert front_offset_m(lay) == pytest.approx(math.hypot(0.008, 0.009))
    assert [row[0] for row in SENSOR_TABLE] == list(range(10))


def test_wall_straight_ahead():
    # robot at x = 0.9 facing +x: front sensors at x = 0.908 -> wall at 1.0 is 92 mm away
    assert read(0, 0.9, 0.5, 0.0) == pytest.approx(92.0, abs=1e-9)
    assert read(1, 0.9, 0.5, 0.0) == pytest.approx(92.0, abs=1e-9)


def test_wall_at_an_angle():
    # 30-degree sensor from (0.908, 0.509): distance to x = 1 along 30 deg is 0.092 / cos 30
    assert read(2, 0.9, 0.5, 0.0) == pytest.approx(92.0 / math.cos(math.radians(30)), abs=1e-9)
    # robot rotated 45 deg near the corner (0.95, 0.95): front-left sensor hits the nearer wall
    th = math.radians(45)
    ox = 0.95 + 0.008 * math.cos(th) - 0.0075 * math.sin(th)
    oy = 0.95 + 0.008 * math.sin(th) + 0.0075 * math.cos(th)
    expect = min((1 - ox), (1 - oy)) / math.cos(th) * 1000
    assert read(0, 0.95, 0.95, th) == pytest.approx(expect, abs=1e-9)


def test_side_sensors_read_side_walls():
    # facing +y at x = 0.05: side left (+90 deg) looks to -x: origin x = 0.05 - 0.009 = 0.041
    assert read(8, 0.05, 0.5, math.pi / 2) == pytest.approx(41.0, abs=1e-9)
    assert read(6, 0.05, 0.5, math.pi / 2) == pytest.approx(150.0)  # right side: 941 mm, capped


def test_robot_ahead():
    xs, ys = np.array([0.5, 0.58]), np.array([0.5, 0.5])
    # front-left origin (0.508, 0.5075); circle at 0.58 r 0.015: hit at x = 0.58 - sqrt(r^2 - 0.0075^2)
    expect = (0.58 - math.sqrt(R**2 - 0.0075**2) - 0.508) * 1000
    assert read(0, 0.5, 0.5, 0.0, xs, ys) == pytest.approx(expect, abs=1e-9)
    # a robot behind is ignored by the forward rays; own body never seen
    xs2 = np.array([0.5, 0.42])
    assert read(0, 0.5, 0.5, 0.0, xs2, ys) == pytest.approx(150.0)


def test_nothing_in_range_reads_range():
    assert read(0, 0.5, 0.5, 0.0) == 150.0
    assert read(4, 0.5, 0.5, 1.0) == 150.0
    assert ray_distance_m(0.5, 0.5, 1.0, 0.0, L, *FAR, len(FAR[0]), -1, R) == pytest.approx(0.5)
