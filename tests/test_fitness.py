import numpy as np
import pytest

from abm.world.fitness import aggregate, fitness_from_log, penalty_s, robot_fitness

P = 4000.0


def test_penalty_from_robot_count():
    assert penalty_s(None, 3600.0, 100.0, 4) == 4000.0
    assert penalty_s(3600.0, 3600.0, 100.0, 4) == 3600.0


def test_hand_made_histories():
    assert robot_fitness([], [], correct=1, penalty=P) == P  # never decided
    assert robot_fitness([100.0], [0], correct=1, penalty=P) == P  # wrong final
    assert robot_fitness([100.0], [1], correct=1, penalty=P) == 100.0
    assert robot_fitness([10.0, 300.0], [0, 1], correct=1, penalty=P) == (P + 300.0) / 2  # flip to right
    assert robot_fitness([10.0, 300.0], [1, 0], correct=1, penalty=P) == P  # flip to wrong
    assert robot_fitness([10.0, 20.0, 30.0], [1, 0, 1], correct=1, penalty=P) == (10 + P + 30) / 3


def test_vectorised_log_matches_definition():
    gen = np.random.default_rng(0)
    b, n, cap = 30, 4, 6
    n_dec = gen.integers(0, cap + 1, size=(b, n))
    steps = np.sort(gen.integers(1, 450_000, size=(b, n, cap)), axis=-1)
    vals = gen.integers(0, 2, size=(b, n, cap)).astype(np.int8)
    correct = gen.integers(0, 2, size=b)
    final = np.where(n_dec > 0, np.take_along_axis(vals, np.maximum(n_dec - 1, 0)[..., None], -1)[..., 0], -1)
    got = fitness_from_log(steps, vals, n_dec, final, correct, 0.008, P)
    for i in range(b):
        for j in range(n):
            k = n_dec[i, j]
            want = robot_fitness(list(steps[i, j, :k] * 0.008), list(vals[i, j, :k]), int(correct[i]), P)
            assert got[i, j] == pytest.approx(want)


def test_aggregate_mu_plus_gamma_sigma_ddof1():
    f = np.array([[100.0, 200.0, 300.0], [5.0, 5.0, 5.0]])
    np.testing.assert_allclose(aggregate(f, 1.1), [200 + 1.1 * 100.0, 5.0])
