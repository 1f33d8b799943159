"""The ask/tell PSO core (abm.pso.core): convergence on noisy test functions, clip and clamp, a
hand-worked chiu2023 iteration, the noise-resistant bookkeeping, and bad parameters."""

from __future__ import annotations

import math
import statistics

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from abm.config import T_A_STEPS, T_S_STEPS
from abm.errors import ConfigError
from abm.pso import core
from abm.pso.config import PSOConfig, named_bounds, params_from_config
from abm.pso.objectives import NoisyFunction, hashed_normal

PAPER_LB = (T_S_STEPS / 5, T_S_STEPS / 5, 5.0, 0.0)
PAPER_UB = (5 * T_S_STEPS, 5 * T_A_STEPS, 145.0, 128.0)
P_EMP = (282.0, 564.0, 50.0, 0.0)


# --- convergence ------------------------------------------------------------------------------

@pytest.mark.parametrize("preset", ["noise_resistant", "chiu2023"])
def test_noisy_sphere_converges_to_its_optimum(preset):
    # sd 0.01 noise per evaluation; the optimum (1.5, -2) is found to within 0.1 in every seed
    optimum = np.array([1.5, -2.0])
    f = NoisyFunction("sphere", tuple(optimum), noise_sd=0.01)
    params = core.preset(preset, [-5, -5], [5, 5], n_particles=15, n_evals=5, n_iterations=50)
    for seed in range(4):
        state = core.run(params, f, seed)
        assert np.linalg.norm(state.gbest_position - optimum) < 0.1, (preset, seed, state.gbest_position)
        assert state.gbest_fitness < 0.05
        assert state.iteration == 50


def test_noisy_rastrigin_reaches_the_global_basin():
    # 2-D Rastrigin has local minima ~1 apart; with noise sd 0.1 the noise-resistant preset
    # (20 particles, 80 iterations) lands within 0.1 of the global optimum 0 in >= 8 of 10 seeds
    f = NoisyFunction("rastrigin", (0.0, 0.0), noise_sd=0.1)
    params = core.preset("noise_resistant", [-5.12, -5.12], [5.12, 5.12], n_particles=20, n_evals=5, n_iterations=80)
    hits = [np.linalg.norm(core.run(params, f, seed).gbest_position) < 0.1 for seed in range(10)]
    assert sum(hits) >= 8, hits


def test_a_flat_objective_is_not_optimised():
    # control: with pure noise there is no optimum to find, so the sphere test above is not vacuous
    f = NoisyFunction("sphere", (0.0, 0.0), scale=0.0, noise_sd=1.0)
    params = core.preset("noise_resistant", [-5, -5], [5, 5], n_particles=15, n_evals=5, n_iterations=30)
    dists = [np.linalg.norm(core.run(params, f, s).gbest_position) for s in range(4)]
    assert max(dists) > 0.5


# --- clip and clamp ---------------------------------------------------------------------------

@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(1, 6), dim=st.integers(1, 4), iters=st.integers(2, 6), seed=st.integers(0, 2**32 - 1),
    w=st.floats(-2, 2), w_p=st.floats(0, 5), w_n=st.floats(0, 5), clamp=st.floats(0.01, 1.0),
    preset=st.sampled_from(["chiu2023", "noise_resistant"]),
    lo=st.floats(-1e4, 1e4), width=st.floats(1e-3, 1e4),
)
def test_positions_stay_in_bounds_and_velocities_clamped(n, dim, iters, seed, w, w_p, w_n, clamp, preset, lo, width):
    lb = lo + np.arange(dim)
    ub = lb + width * (1 + np.arange(dim))
    params = core.preset(preset, lb, ub, n_particles=n, n_evals=2, n_iterations=iters, w=w, w_p=w_p, w_n=w_n, v_clamp=clamp)
    rng = np.random.default_rng(seed)
    state = core.init(params, seed)
    assert np.all((state.positions >= lb) & (state.positions <= ub))
    vmax = clamp * (ub - lb)
    while not core.done(params, state):
        pos, seeds, _ = core.ask(params, state)
        state = core.tell(params, state, rng.normal(size=seeds.shape) * 10)
        assert np.all((state.positions >= lb) & (state.positions <= ub))
        assert np.all((state.pbest_positions >= lb) & (state.pbest_positions <= ub))
        if state.iteration < iters:  # a move happened (none after the last iteration)
            assert np.all(np.abs(state.velocities) <= vmax)


def test_velocity_clamp_binds_and_position_clips_at_the_bound():
    # a huge attraction: the unclamped move overshoots, so both limits are active
    params = core.PSOParams(lower=(0.0,), upper=(1.0,), n_particles=2, n_evals=2, n_iterations=3, w=0.0,
                            w_p=0.0, w_n=100.0, topology="global", reevaluate_pbest=False, seeds="common")
    state = core.init(params, 1)
    state = state.replace(positions=np.array([[0.0], [1.0]]))
    state = core.tell(params, state, np.array([[5.0, 5.0], [0.0, 0.0]]))  # particle 1 (x=1) is best
    assert state.velocities[0, 0] == pytest.approx(0.15)  # clamped to 0.15 * (1 - 0)
    assert 0.0 < state.positions[0, 0] <= 1.0
    assert state.positions[1, 0] == 1.0  # at the best already: w=0 and zero attraction


# --- chiu2023 by hand -------------------------------------------------------------------------

def _agg(values, gamma=1.1):
    return statistics.fmean(values) + gamma * statistics.stdev(values)


def test_chiu2023_first_iterations_by_hand():
    n, dim, k, seed = 3, 4, 10, 7
    params = core.preset("chiu2023", PAPER_LB, PAPER_UB, n_particles=n, n_iterations=3, init_particle=P_EMP)
    lb, ub = list(PAPER_LB), list(PAPER_UB)
    w, w_p, w_n = -0.1832, 0.5287, 3.1913

    # documented draws: positions of particles 1..n-1 (row major), then velocities U(-ub, ub)
    rng = np.random.default_rng(seed)
    x = [list(P_EMP)] + [[lb[j] + (ub[j] - lb[j]) * rng.random() for j in range(dim)] for _ in range(n - 1)]
    v = [[-ub[j] + (ub[j] + ub[j]) * rng.random() for j in range(dim)] for _ in range(n)]
    state = core.init(params, seed)
    np.testing.assert_array_equal(state.positions, x)
    np.testing.assert_array_equal(state.velocities, v)

    # iteration 0: every particle on seeds 0..9; the best of them becomes the global best
    pos, seeds, tags = core.ask(params, state)
    np.testing.assert_array_equal(seeds, np.tile(np.arange(10), (n, 1)))
    np.testing.assert_array_equal(tags.kind, [core.PARTICLE] * n)
    fit0 = [[1000.0 + 100 * i + (j * 37 % 11) * (3 - i) for j in range(k)] for i in range(n)]
    agg0 = [_agg(r) for r in fit0]
    g = min(range(n), key=lambda i: agg0[i])
    state = core.tell(params, state, np.array(fit0))
    np.testing.assert_allclose(state.fitness, agg0, rtol=1e-14)
    np.testing.assert_array_equal(state.pbest_positions, x)
    assert state.gbest_particle == g and state.gbest_position.tolist() == x[g]
    gbest, gbest_fit = list(x[g]), agg0[g]

    def move(x, v, pbest, gbest):
        r1 = [[rng.random() for _ in range(dim)] for _ in range(n)]
        r2 = [[rng.random() for _ in range(dim)] for _ in range(n)]
        nx, nv = [], []
        for i in range(n):
            xi, vi = [], []
            for j in range(dim):
                vij = w * v[i][j] + w_p * r1[i][j] * (pbest[i][j] - x[i][j]) + w_n * r2[i][j] * (gbest[j] - x[i][j])
                xi.append(min(max(x[i][j] + vij, lb[j]), ub[j]))
                vmax = 0.15 * (ub[j] - lb[j])
                vi.append(min(max(vij, -vmax), vmax))
            nx.append(xi)
            nv.append(vi)
        return nx, nv

    pbest = [list(r) for r in x]
    x, v = move(x, v, pbest, gbest)
    np.testing.assert_array_equal(state.positions, x)
    np.testing.assert_array_equal(state.velocities, v)

    # iteration 1: particle 0 is 0.5 % better than the global best (inside the 1 % margin: no
    # global change, but a better personal best), particle 2 is 5 % better (new global best),
    # particle 1 is worse than its personal best (kept, a copy of its old position)
    fit1 = [[gbest_fit * 0.995] * k, [agg0[1] + 50.0] * k, [gbest_fit * 0.95] * k]
    fit1[0][0] -= 1e-9  # not constant (sd > 0) but as good as stated to 1e-9
    fit1[0][1] += 1e-9
    agg1 = [_agg(r) for r in fit1]
    assert agg1[0] > 0.99 * gbest_fit and agg1[0] < agg0[0]
    state = core.tell(params, state, np.array(fit1))
    pbest = [list(x[0]), pbest[1], list(x[2])]
    gbest = list(x[2])
    np.testing.assert_array_equal(state.pbest_positions, pbest)
    np.testing.assert_allclose(state.pbest_fitness, [agg1[0], agg0[1], agg1[2]], rtol=1e-14)
    assert state.gbest_particle == 2 and state.gbest_position.tolist() == gbest
    assert state.gbest_fitness == pytest.approx(agg1[2], rel=1e-14)
    x, v = move(x, v, pbest, gbest)
    np.testing.assert_array_equal(state.positions, x)
    np.testing.assert_array_equal(state.velocities, v)

    # the last iteration moves nothing and draws nothing
    before = state.rng_state
    state = core.tell(params, state, np.array(fit1))
    assert core.done(params, state) and state.rng_state == before
    np.testing.assert_array_equal(state.positions, x)


def test_chiu2023_margin_is_sequential_in_particle_order():
    params = core.PSOParams(lower=(0.0,), upper=(1.0,), n_particles=3, n_evals=2, n_iterations=3,
                            topology="global", gbest_margin=0.01, reevaluate_pbest=False, seeds="common")
    state = core.tell(params, core.init(params, 0), np.array([[100.0, 100.0], [200.0, 200.0], [300.0, 300.0]]))
    assert state.gbest_fitness == 100.0 and state.gbest_particle == 0
    # particle 1 at 98 replaces (98 < 99); particle 2 at 97.5 does not beat 0.99 * 98 = 97.02
    state = core.tell(params, state, np.array([[150.0, 150.0], [98.0, 98.0], [97.5, 97.5]]))
    assert state.gbest_particle == 1 and state.gbest_fitness == 98.0


def test_personal_best_is_a_copy_not_an_alias():
    params = core.preset("chiu2023", [0, 0], [10, 10], n_particles=4, n_evals=2, n_iterations=5)
    state = core.tell(params, core.init(params, 3), np.ones((4, 2)) * [[1.0, 2.0]])
    first = state.pbest_positions.copy()
    state = core.tell(params, state, np.full((4, 2), 99.0) + [[0.0, 1.0]])  # all worse
    np.testing.assert_array_equal(state.pbest_positions, first)
    assert not np.array_equal(state.positions, first)  # the particles moved, their bests did not


# --- noise_resistant bookkeeping --------------------------------------------------------------

def test_noise_resistant_reevaluates_personal_bests_on_fresh_seeds():
    n, k = 4, 3
    params = core.preset("noise_resistant", [-1, -1], [1, 1], n_particles=n, n_evals=k, n_iterations=4, seed_start=5)
    state = core.init(params, 0)
    rng = np.random.default_rng(0)
    all_seeds, hist = [], {i: [] for i in range(n)}
    for it in range(4):
        pos, seeds, tags = core.ask(params, state)
        assert seeds.shape == ((n if it == 0 else 2 * n), k)
        np.testing.assert_array_equal(core.ask(params, state)[1], seeds)  # ask is pure
        if it > 0:
            np.testing.assert_array_equal(tags.kind, [core.PARTICLE] * n + [core.PBEST] * n)
            np.testing.assert_array_equal(pos[n:], state.pbest_positions)
        all_seeds.append(seeds.ravel())
        fit = rng.normal(size=seeds.shape)
        old_pbest = state.pbest_positions.copy()
        new = core.tell(params, state, fit)
        for i in range(n):
            if it > 0:
                hist[i] = hist[i] + list(fit[n + i])  # the re-evaluation joins the history
            cur = _agg(list(fit[i]))
            if it == 0 or cur < _agg(hist[i]):
                hist[i] = list(fit[i])
                np.testing.assert_array_equal(new.pbest_positions[i], state.positions[i])
            else:
                np.testing.assert_array_equal(new.pbest_positions[i], old_pbest[i])
            assert new.pbest_n_evals[i] == len(hist[i])
            np.testing.assert_allclose(new.pbest_evals[i, :len(hist[i])], hist[i])
            assert np.all(np.isnan(new.pbest_evals[i, len(hist[i]):]))
            assert new.pbest_fitness[i] == pytest.approx(_agg(hist[i]), rel=1e-12)
        g = int(np.argmin(new.pbest_fitness))
        assert new.gbest_particle == g and new.gbest_fitness == new.pbest_fitness[g]
        state = new
    seeds = np.concatenate(all_seeds)
    assert seeds[0] == 5 and len(set(seeds.tolist())) == len(seeds)  # fresh, never reused
    np.testing.assert_array_equal(seeds, np.arange(5, 5 + len(seeds)))
    assert state.seed_counter == 5 + len(seeds)
    assert params.max_seed() == seeds[-1]


def test_ring_neighbourhood():
    f = np.array([5.0, 1.0, 3.0, 3.0, 0.5, 9.0])
    np.testing.assert_array_equal(core.ring_best(f), [1, 1, 1, 4, 4, 4])
    np.testing.assert_array_equal(core.ring_best(np.array([2.0, 2.0])), [0, 0])  # ties: lowest index
    np.testing.assert_array_equal(core.ring_best(np.array([7.0])), [0])


def test_ring_topology_uses_the_neighbourhood_best_not_the_global_one():
    # w = w_p = 0, w_n > 0: every particle moves toward its ring neighbourhood's best only
    params = core.PSOParams(lower=(-10.0,), upper=(10.0,), n_particles=6, n_evals=2, n_iterations=2, w=0.0,
                            w_p=0.0, w_n=1.0, v_clamp=1.0, topology="ring", reevaluate_pbest=True)
    state = core.init(params, 0).replace(positions=np.arange(6, dtype=float)[:, None])
    fit = np.repeat(np.array([5.0, 1.0, 3.0, 3.0, 0.5, 9.0])[:, None], 2, axis=1) + [0.0, 1e-6]
    new = core.tell(params, state, fit)
    target = np.array([1, 1, 1, 4, 4, 4], dtype=float)
    moved = new.positions[:, 0] - state.positions[:, 0]
    assert np.all(np.sign(moved) == np.sign(target - state.positions[:, 0]))
    assert np.all(np.abs(moved) <= np.abs(target - state.positions[:, 0]) + 1e-12)  # r2 in [0, 1)


def test_aggregate_is_mean_plus_gamma_sample_sd():
    x = np.array([[1.0, 2.0, 4.0, 8.0], [3.0, 3.0, 3.0, 3.0]])
    np.testing.assert_allclose(core.aggregate(x, 1.1), x.mean(1) + 1.1 * x.std(1, ddof=1))
    padded = np.array([[1.0, 2.0, 4.0, np.nan, np.nan]])
    assert core.aggregate(padded, 1.1)[0] == pytest.approx(_agg([1.0, 2.0, 4.0]))


def test_tell_rejects_bad_fitness_and_leaves_state_alone():
    params = core.preset("noise_resistant", [0, 0], [1, 1], n_particles=3, n_evals=2, n_iterations=2)
    state = core.init(params, 0)
    x0 = state.positions.copy()
    with pytest.raises(ValueError):
        core.tell(params, state, np.ones((3, 3)))
    with pytest.raises(ValueError):
        core.tell(params, state, np.array([[1.0, np.nan]] * 3))
    new = core.tell(params, state, np.ones((3, 2)) + [[0, 1]])
    np.testing.assert_array_equal(state.positions, x0)  # the old state is untouched
    assert state.iteration == 0 and new.iteration == 1
    core.tell(params, new, np.ones((6, 2)) + [[0, 1]])
    with pytest.raises(ValueError, match="finished"):
        core.ask(params, core.tell(params, new, np.ones((6, 2)) + [[0, 1]]))


def test_candidates_are_distinct_and_best_first():
    params = core.preset("noise_resistant", [0, 0], [1, 1], n_particles=4, n_evals=2, n_iterations=1)
    state = core.tell(params, core.init(params, 0), np.array([[4.0, 4.1], [1.0, 1.1], [3.0, 3.1], [2.0, 2.1]]))
    names = [c[0] for c in core.candidates(params, state, 3)]
    assert names == ["gbest", "pbest-3", "pbest-2"]


def test_hashed_noise_is_deterministic_and_standard_normal():
    rng = np.random.default_rng(0)
    pos = rng.uniform(size=(2000, 3))
    seeds = np.tile(np.arange(4, dtype=np.int64), (2000, 1))
    z = hashed_normal(pos, seeds)
    np.testing.assert_array_equal(z, hashed_normal(pos.copy(), seeds.copy()))
    np.testing.assert_array_equal(z[:7], hashed_normal(pos[:7], seeds[:7]))  # no batch dependence
    assert abs(z.mean()) < 0.05 and abs(z.std() - 1) < 0.05
    assert not np.array_equal(z[:, 0], z[:, 1])


# --- presets and bad input --------------------------------------------------------------------

def test_config_presets_match_the_core_presets():
    lb, ub = named_bounds("paper")
    assert lb == pytest.approx((56.446, 56.446, 5, 0), abs=1e-3)
    assert ub == pytest.approx((1411.14, 22578.17, 145, 128), abs=0.01)
    assert named_bounds("code")[1] == pytest.approx((1411.14, 4515.63, 145, 7972), abs=0.01)
    nr = params_from_config(PSOConfig(), gamma=1.1)
    assert nr == core.preset("noise_resistant", lb, ub, init_particle=P_EMP, seed_limit=1_000_000)


@pytest.mark.parametrize("kwargs, key", [
    (dict(lower=(1.0, 0.0), upper=(0.0, 1.0)), "pso.bounds[0]"),
    (dict(lower=(0.0, 1.0), upper=(1.0, 1.0)), "pso.bounds[1]"),
    (dict(lower=(), upper=()), "pso.lower/upper"),
    (dict(lower=(0.0,), upper=(1.0, 2.0)), "pso.lower/upper"),
    (dict(lower=(0.0, math.inf), upper=(1.0, 2.0)), "pso.lower"),
    (dict(n_particles=0), "pso.n_particles"),
    (dict(n_iterations=0), "pso.n_iterations"),
    (dict(n_evals=0), "pso.n_evals"),
    (dict(n_evals=1), "pso.n_evals"),
    (dict(topology="star"), "pso.topology"),
    (dict(seeds="random"), "pso.seeds"),
    (dict(v_clamp=0.0), "pso.v_clamp"),
    (dict(init_particle=(5.0, 0.5)), "pso.init_particle"),
    (dict(seed_limit=100), "pso.seed_start"),  # 75 iterations of fresh seeds would reach the held-out ones
])
def test_bad_parameters_are_one_line_config_errors(kwargs, key):
    base = dict(lower=(0.0, 0.0), upper=(1.0, 1.0))
    with pytest.raises(ConfigError) as exc:
        core.PSOParams(**{**base, **kwargs})
    assert exc.value.key == key
    assert "\n" not in str(exc.value)


def test_params_round_trip_through_a_dict():
    p = core.preset("chiu2023", PAPER_LB, PAPER_UB, init_particle=P_EMP)
    assert core.PSOParams.from_dict(p.to_dict()) == p
