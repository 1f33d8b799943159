"""Counter-based random numbers (SPEC 7): every draw is a pure function of (run key, purpose, robot, counter).

splitmix64 finaliser chained over the counter words. Nothing is sequential across runs, robots
or sensors, so batch size, batch position, thread count and skipped reads never shift a stream.
Each function is numba-compiled; `.py_func` is the plain-Python reference (same arithmetic on
masked Python ints).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, uint64

# Purposes: one stream family per kind of draw.
PURPOSE_NOISE = 1  # distance-sensor noise: (robot, step, sensor)
PURPOSE_WALK = 2  # random-walk redraws: (robot, draw index)
PURPOSE_DROP = 3  # radio drops: (sender, sequence, receiver)
PURPOSE_COLOUR = 4  # colour-sensor flips: (robot, observation index)

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_ONE = np.uint64(1)
TWO_M53 = 2.0**-53
# Box-Muller on 53-bit uniforms: u1 >= 2^-53 bounds |z| <= sqrt(-2 ln 2^-53).
Z_MAX = math.sqrt(-2.0 * math.log(TWO_M53)) + 1e-9
_TWO_PI = 2.0 * math.pi


@njit(uint64(uint64), cache=True)
def splitmix64(z):
    z = z + _GOLDEN
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit(uint64(uint64, uint64), cache=True)
def mix(h, v):
    return splitmix64(h ^ splitmix64(v))


@njit(cache=True)
def stream_key(run_key, purpose, robot):
    return mix(mix(uint64(run_key), uint64(purpose)), uint64(robot))


@njit(cache=True)
def uniform01(h):
    """[0, 1) with 53 bits."""
    return float(uint64(h) >> _S11) * TWO_M53


@njit(cache=True)
def uniform01_open0(h):
    """(0, 1] with 53 bits (safe for log)."""
    return float((uint64(h) >> _S11) + _ONE) * TWO_M53


@njit(cache=True)
def normal_from(h1, h2):
    """Standard normal from two hashes (Box-Muller, cosine branch); |z| <= Z_MAX."""
    return math.sqrt(-2.0 * math.log(uniform01_open0(h1))) * math.cos(_TWO_PI * uniform01(h2))


@njit(cache=True)
def step_key(noise_key, step):
    """Per (robot, step) key of the sensor-noise stream; one per robot-step, shared by its sensors."""
    return mix(uint64(noise_key), uint64(step))


@njit(cache=True)
def sensor_normal(step_k, sensor):
    k = uint64(step_k)
    j = uint64(sensor)
    return normal_from(mix(k, j + j), mix(k, j + j + _ONE))


# ---------------------------------------------------------------- plain-Python reference
_MASK = (1 << 64) - 1


def py_splitmix64(z: int) -> int:
    z = (z + 0x9E3779B97F4A7C15) & _MASK
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
    return z ^ (z >> 31)


def py_mix(h: int, v: int) -> int:
    return py_splitmix64((h ^ py_splitmix64(v & _MASK)) & _MASK)


def py_stream_key(run_key: int, purpose: int, robot: int) -> int:
    return py_mix(py_mix(int(run_key), purpose), robot)


def py_uniform01(h: int) -> float:
    return float(h >> 11) * TWO_M53


def py_uniform01_open0(h: int) -> float:
    return float((h >> 11) + 1) * TWO_M53


def py_normal_from(h1: int, h2: int) -> float:
    return math.sqrt(-2.0 * math.log(py_uniform01_open0(h1))) * math.cos(_TWO_PI * py_uniform01(h2))


def py_sensor_normal(noise_key: int, step: int, sensor: int) -> float:
    k = py_mix(noise_key, step)
    return py_normal_from(py_mix(k, 2 * sensor), py_mix(k, 2 * sensor + 1))
