import math

import numpy as np
from scipy import stats

from abm import rng


def test_numba_and_python_streams_agree():
    for key in (0, 1, 2**63 + 12345, 987654321):
        for purpose in (rng.PURPOSE_NOISE, rng.PURPOSE_WALK):
            for robot in range(3):
                k = rng.stream_key(np.uint64(key), purpose, robot)
                assert int(k) == rng.py_stream_key(key, purpose, robot)
                for step in (0, 7, 449_999):
                    sk = rng.step_key(np.uint64(k), step)
                    for sensor in range(10):
                        assert rng.sensor_normal(np.uint64(sk), sensor) == rng.py_sensor_normal(int(k), step, sensor)


def test_ziggurat_numba_and_python_agree_on_every_path():
    """30,000 draws cover the fast path, the wedges (~1.2 %) and the tail (~0.05 %) in both versions."""
    paths = {"fast": 0, "wedge": 0, "tail": 0}
    for b in range(30_000):
        base = rng.py_mix(2024, b)
        z = rng.py_normal_zig(base)
        assert rng.normal_zig(np.uint64(base)) == z
        u = 2.0 * rng.py_uniform01(base) - 1.0
        i = base & 127
        if abs(u) < rng.ZIG_RATIO[i]:
            paths["fast"] += 1
        else:
            paths["tail" if i == 0 else "wedge"] += 1
    assert paths["wedge"] > 100 and paths["tail"] > 2, paths


def test_ziggurat_tables_match_the_normal_density():
    # every layer i >= 1 has area v = x[i] (f(x[i+1]) - f(x[i])) ... the defining property of the ziggurat
    x, r = rng.ZIG_X, rng.ZIG_R
    f = np.exp(-0.5 * x**2)
    v = x[1:127] * (f[2:128] - f[1:127])
    np.testing.assert_allclose(v, 9.91256303526217e-3, rtol=1e-9)
    # the base strip: rectangle r * f(r) plus the tail, scipy's normal survival function
    tail = stats.norm.sf(r) * math.sqrt(2.0 * math.pi)
    assert abs(r * f[1] + tail - 9.91256303526217e-3) < 1e-9


def test_streams_differ_by_purpose_robot_and_step():
    k = [int(rng.stream_key(np.uint64(5), p, r)) for p in (1, 2, 3) for r in range(4)]
    assert len(set(k)) == len(k)
    z = [rng.py_sensor_normal(k[0], t, 0) for t in range(50)]
    assert len(set(z)) == 50


def test_sensor_noise_is_standard_normal_and_bounded():
    key = int(rng.stream_key(np.uint64(42), rng.PURPOSE_NOISE, 0))
    z = np.array([rng.py_sensor_normal(key, t, j) for t in range(8000) for j in range(5)])
    assert abs(z.mean()) < 0.02
    assert abs(z.std() - 1.0) < 0.02
    assert stats.kstest(z, "norm").pvalue > 1e-3
    # tails: the share beyond 2.5 sigma against scipy's (40,000 draws: expected 497, sd ~22)
    assert abs(np.mean(np.abs(z) > 2.5) - 2 * stats.norm.sf(2.5)) < 5 * math.sqrt(2 * stats.norm.sf(2.5) / z.size)
    # the bound used to skip sensing (the truncation point)
    assert rng.Z_MAX >= math.sqrt(-2 * math.log(2.0**-53))
    assert np.abs(z).max() <= rng.Z_MAX


def test_uniform_ranges():
    assert rng.py_uniform01(0) == 0.0
    assert rng.py_uniform01((1 << 64) - 1) < 1.0
    assert rng.py_uniform01_open0(0) > 0.0
    assert rng.py_uniform01_open0((1 << 64) - 1) == 1.0
