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


def test_streams_differ_by_purpose_robot_and_step():
    k = [int(rng.stream_key(np.uint64(5), p, r)) for p in (1, 2, 3) for r in range(4)]
    assert len(set(k)) == len(k)
    z = [rng.py_sensor_normal(k[0], t, 0) for t in range(50)]
    assert len(set(z)) == 50


def test_sensor_noise_is_standard_normal_and_bounded():
    key = int(rng.stream_key(np.uint64(42), rng.PURPOSE_NOISE, 0))
    z = np.array([rng.py_sensor_normal(key, t, j) for t in range(4000) for j in range(5)])
    assert abs(z.mean()) < 0.03
    assert abs(z.std() - 1.0) < 0.03
    assert stats.kstest(z, "norm").pvalue > 1e-3
    # the bound used to skip sensing: Box-Muller on 53-bit uniforms
    assert rng.Z_MAX >= math.sqrt(-2 * math.log(2.0**-53))
    assert np.abs(z).max() <= rng.Z_MAX


def test_uniform_ranges():
    assert rng.py_uniform01(0) == 0.0
    assert rng.py_uniform01((1 << 64) - 1) < 1.0
    assert rng.py_uniform01_open0(0) > 0.0
    assert rng.py_uniform01_open0((1 << 64) - 1) == 1.0
