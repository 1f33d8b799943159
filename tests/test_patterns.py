"""Tile patterns (abm.world.patterns): the default `random` surface is bit-identical to the code before patterns existed."""

from __future__ import annotations

import hashlib

import pytest

from abm.world.scenario import Scenario, tile_pattern
from conftest import make_cfg

# sha256 over the white arrays (uint8, row-major) of seeds 0..19, computed by the code of commit 4276672
# (before patterns existed): `random` must keep drawing the same tiles from the same stream.
RANDOM_PINS = {
    (0.52, 16): "9dc85cc1cbf834bea85a37340fee2c87edaaefa63632bba30208ba65d0b63fa9",
    (0.40, 16): "5216c00f6b246aae0f2b7b783306b5a5f8f757a0292a0543ce26b4f72a16b7e0",
    (0.48, 16): "4003c350433b3bb54d533aec24cffb57ee08f8d9e3b0a6b31b0fe05ed2df1a8a",
    (0.60, 16): "c5ca04b997820d5ddc3d7726e729b382300f969a35c4a1254230cd122dbc9371",
    (0.5, 7): "f4deab0968435512441d5b8a3aa9e6402038e9a88e2e0219d0d8ca2d31f34164",
    (0.52, 80): "317740a331014f6610e210157fe28257c9ea0d48a63d816c6964efc8eac98ba6",
}


@pytest.mark.parametrize("fill, tiles", sorted(RANDOM_PINS))
def test_random_is_bit_identical_to_before(fill, tiles):
    sc = Scenario.from_config(make_cfg(arena={"fill_ratio": fill, "tiles": tiles}))
    h = hashlib.sha256()
    for seed in range(20):
        white = tile_pattern(sc, seed)
        assert white.dtype.name == "uint8" and white.shape == (tiles * tiles,)
        h.update(white.tobytes())
    assert h.hexdigest() == RANDOM_PINS[(fill, tiles)]


# ------------------------------------------------------------------------------------------------ every pattern

import math  # noqa: E402

import numpy as np  # noqa: E402
from scipy import ndimage, stats  # noqa: E402

from abm import api, cli  # noqa: E402
from abm.world import patterns
from abm.config import ArenaConfig  # noqa: E402
from abm.errors import ConfigError  # noqa: E402
from abm.world.scenario import correct_decisions, surface  # noqa: E402

EXACT = ["random", "blocks:1", "blocks:3", "blocks:8", "stripes:1", "stripes:4",
         "stripes:width=3,orientation=horizontal"]


def _arena(entry: str, fill: float = 0.52, tiles: int = 16, **kw) -> ArenaConfig:
    return patterns.apply_label(ArenaConfig(fill_ratio=fill, tiles=tiles, **kw), entry)


@pytest.mark.parametrize("entry", EXACT)
@pytest.mark.parametrize("tiles", [1, 5, 16])
def test_exact_patterns_hit_the_white_count_at_every_fill(entry, tiles):
    for fill in (0.0, 0.04, 0.40, 0.52, 0.97, 1.0):
        a = _arena(entry, fill, tiles)
        if patterns.PATTERNS[a.pattern].short and getattr(a, next(iter(patterns.PATTERNS[a.pattern].short.values()))) > tiles:
            continue  # a side or width wider than the grid is rejected by validation
        patterns.check(a)
        for seed in range(4):
            g = surface(a, seed)
            assert g.dtype == bool and g.shape == (tiles, tiles)
            assert int(g.sum()) == math.ceil(fill * tiles * tiles - 1e-9), (entry, tiles, fill, seed)


@pytest.mark.parametrize("entry", ["random", "bernoulli", "blocks:4", "stripes:2"])
def test_a_surface_is_a_function_of_its_seed(entry):
    a = _arena(entry)
    assert np.array_equal(surface(a, 11), surface(a, 11))
    assert len({surface(a, s).tobytes() for s in range(8)}) > 1


def test_bernoulli_tiles_are_independent_with_probability_f():
    a = _arena("bernoulli", 0.3, 8)
    grids = np.stack([surface(a, s) for s in range(2000)]).reshape(2000, 64)
    counts = grids.sum(1)
    # the count is Binomial(64, 0.3): chi-square of its distribution over seeds
    k = np.arange(65)
    expected = stats.binom.pmf(k, 64, 0.3) * 2000
    lo, hi = 12, 26  # pool the tails below 12 and above 26 (expected counts < 5 each)
    obs = np.concatenate([[np.sum(counts < lo)], np.bincount(counts, minlength=65)[lo:hi + 1], [np.sum(counts > hi)]])
    exp = np.concatenate([[expected[:lo].sum()], expected[lo:hi + 1], [expected[hi + 1:].sum()]])
    assert stats.chisquare(obs, exp).pvalue > 1e-3
    # every tile white with probability 0.3, neighbours uncorrelated
    assert np.all(np.abs(grids.mean(0) - 0.3) < 4 * math.sqrt(0.3 * 0.7 / 2000))
    r = np.corrcoef(grids[:, 0], grids[:, 1])[0, 1]
    assert abs(r) < 4 / math.sqrt(2000)


def test_blocks_cluster_more_as_their_side_grows():
    from abm.world import surface_metrics as M

    def mean_patch(entry):
        return np.mean([M.patches(surface(_arena(entry), s))[1] for s in range(30)])

    def moran(entry):
        return np.mean([M.moran_i(surface(_arena(entry), s)) for s in range(30)])

    assert moran("random") < 0.05 < moran("blocks:2") < moran("blocks:4") < moran("blocks:8")
    assert mean_patch("random") < mean_patch("blocks:2") < mean_patch("blocks:4") < mean_patch("blocks:8")


def test_the_blocks_remainder_grows_next_to_existing_white():
    # every rectangle (sides 8..16, at least 64 tiles) overshoots 26 tiles: all of them are grown one by
    # one from a single tile, each next to the white so far, so they form one 4-connected patch
    a = _arena("blocks:16", 0.1)
    for seed in range(10):
        g = surface(a, seed)
        assert g.sum() == 26 and ndimage.label(g)[1] == 1


def test_stripes_are_full_lines_of_the_given_width_with_equal_gaps():
    a = _arena("stripes:4", 0.5)  # 128 = 8 full columns: two stripes of 4
    for seed in range(6):
        g = surface(a, seed)
        cols = g.all(axis=0)
        assert np.array_equal(cols, g.any(axis=0))  # each column all white or all black
        runs, _ = ndimage.label(cols)
        widths = np.bincount(runs)[1:]
        assert list(widths) == [4, 4]
        first = [np.flatnonzero(runs == i)[0] for i in (1, 2)]
        assert first[1] - first[0] == 4 + 4  # gap of 8 // 2 = 4 black columns between them
    h = surface(_arena("stripes:width=4,orientation=horizontal", 0.5), 0)
    assert np.array_equal(h.all(axis=1), h.any(axis=1))  # rows now


def test_the_stripes_partial_line_is_one_run_next_to_the_last_stripe():
    g = surface(_arena("stripes:4", 0.52), 3)  # 134 = 8 full columns + 6 tiles
    full = np.flatnonzero(g.all(axis=0))
    partial = np.flatnonzero(g.any(axis=0) & ~g.all(axis=0))
    assert len(full) == 8 and len(partial) == 1 and partial[0] == full[-1] + 1
    col = g[:, partial[0]]
    assert col.sum() == 6 and ndimage.label(col)[1] == 1


def test_checkerboard_cells_and_its_fixed_fill():
    g = surface(_arena("checkerboard:1", 0.5), 0)
    iy, ix = np.indices(g.shape)
    assert np.array_equal(g, (ix + iy) % 2 == 0)
    g2 = surface(_arena("checkerboard:2", 0.5), 5)
    assert np.array_equal(g2, (ix // 2 + iy // 2) % 2 == 0)
    assert patterns.check(_arena("checkerboard:1", 0.52, tiles=5)) is None  # 13 of 25 white: ceil(0.52 * 25)
    with pytest.raises(ConfigError) as err:
        patterns.check(_arena("checkerboard:1", 0.40))
    msg = str(err.value)
    assert msg.startswith("arena.fill_ratio=0.4 is invalid") and "set arena.fill_ratio=0.5" in msg and "\n" not in msg


# ------------------------------------------------------------------------------------------------ image masks

def _png(path, array_0_1):
    from PIL import Image

    Image.fromarray(np.round(np.asarray(array_0_1) * 255).astype(np.uint8), mode="L").save(path)
    return str(path)


def test_image_masks_png_and_npy_threshold_and_rank(tmp_path):
    rng = np.random.default_rng(0)
    mask = rng.random((16, 16)) < 0.45
    png = _png(tmp_path / "m.png", mask)
    npy = tmp_path / "m.npy"
    np.save(npy, mask)
    for path in (png, str(npy)):
        a = _arena("image", mask.sum() / 256, image_path=path, image_threshold=0.5)
        patterns.check(a)
        # image row 0 is the top of the arena (iy = 15)
        assert np.array_equal(surface(a, 0), mask[::-1])
    # threshold null: the n_white brightest tiles, for any fill
    grey = np.linspace(0, 1, 256).reshape(16, 16)
    a = _arena("image", 0.25, image_path=_png(tmp_path / "g.png", grey))
    g = surface(a, 0)
    assert g.sum() == 64 and np.array_equal(g, (grey >= grey.reshape(-1)[-64])[::-1])


def test_image_masks_are_resampled_to_the_tile_grid(tmp_path):
    fine = np.zeros((64, 48))
    fine[:, :24] = 1.0  # left half white, at 4 x 3 pixels per tile
    a = _arena("image", 0.5, image_path=_png(tmp_path / "f.png", fine), image_threshold=0.5)
    g = surface(a, 0)
    assert g[:, :8].all() and not g[:, 8:].any()
    coarse = np.array([[1, 0], [0, 0]], float)  # top-left quarter white, upsampled
    a = _arena("image", 0.25, image_path=_png(tmp_path / "c.png", coarse), image_threshold=0.5)
    g = surface(a, 0)
    assert g[8:, :8].all() and g.sum() == 64
    # the box mean of a pixel pattern that does not divide evenly
    vals = patterns.resample(np.arange(9, dtype=float).reshape(3, 3), 2)
    np.testing.assert_allclose(vals, [[np.mean([3, 4, 6, 7]), np.mean([4, 5, 7, 8])],
                                      [np.mean([0, 1, 3, 4]), np.mean([1, 2, 4, 5])]])


@pytest.mark.parametrize("make, why", [
    (lambda d: str(d / "missing.png"), "must be an existing file"),
    (lambda d: (d / "bad.png").write_bytes(b"not a png") and str(d / "bad.png"), "must be a readable PNG"),
    (lambda d: (d / "bad.npy").write_bytes(b"\x93NUMPY garbage") and str(d / "bad.npy"), "must be a readable .npy"),
    (lambda d: np.save(d / "v.npy", np.full((4, 4), 2.0)) or str(d / "v.npy"), "values in [0, 1]"),
    (lambda d: np.save(d / "s.npy", np.zeros(4)) or str(d / "s.npy"), "2-D array"),
    (lambda d: (d / "m.txt").write_text("1") and str(d / "m.txt"), "ending in one of ['.png', '.npy']"),
    (lambda d: None, "must name a .png or .npy mask file"),
])
def test_bad_mask_files_are_one_line_errors(tmp_path, make, why):
    path = make(tmp_path)
    with pytest.raises(ConfigError) as err:
        patterns.check(_arena("image", 0.5, image_path=path))
    msg = str(err.value)
    assert msg.startswith(f"arena.image_path={path!r} is invalid") and why in msg and "\n" not in msg


def test_a_thresholded_mask_fixes_the_fill(tmp_path):
    path = _png(tmp_path / "q.png", np.eye(16))
    with pytest.raises(ConfigError, match=r"must give the 16 white tiles of 256 .* \(set arena.fill_ratio=0.0625\)"):
        patterns.check(_arena("image", 0.52, image_path=path, image_threshold=0.5))
    with pytest.raises(ConfigError, match="arena.image_threshold=2"):
        patterns.check(_arena("image", 0.52, image_path=path, image_threshold=2))


# ------------------------------------------------------------------------------------------------ labels

def test_labels_parse_and_print():
    assert patterns.parse_label("blocks:4") == ("blocks", {"block_side_tiles": 4})
    assert patterns.parse_label("stripes:width=2,orientation=horizontal") == (
        "stripes", {"stripe_width_tiles": 2, "stripe_orientation": "horizontal"})
    assert patterns.parse_label("image:path=a/b.png,threshold=0.5") == (
        "image", {"image_path": "a/b.png", "image_threshold": 0.5})
    assert patterns.label(_arena("random")) == "random" and patterns.label(_arena("bernoulli")) == "bernoulli"
    assert patterns.label(_arena("blocks")) == "blocks:side=4"
    assert patterns.label(_arena("stripes:2")) == "stripes:width=2,orientation=vertical"
    assert patterns.label(_arena("image:x.png")) == "image:path=x.png,threshold=rank"
    for entry in ("blocks:side=8", "stripes:width=3,orientation=horizontal", "checkerboard:cell=2"):
        assert patterns.label(_arena(entry)) == entry


@pytest.mark.parametrize("entry, why", [
    ("hexagons", "must be '<pattern>"), ("", "must be '<pattern>"), ("random:3", "only the first parameter"),
    ("blocks:size=3", "pattern blocks takes ['side']"), ("blocks:x", "must be an integer"),
    ("stripes:2,2", "only the first parameter"), ("blocks:side=2,side=3", "given twice"),
])
def test_bad_labels_are_one_line_errors(entry, why):
    with pytest.raises(ConfigError) as err:
        patterns.parse_label(entry)
    assert str(err.value).startswith(f"grid.patterns={entry!r} is invalid") and why in str(err.value)


# ------------------------------------------------------------------------------------------------ validation, CLI

@pytest.mark.parametrize("change, key", [
    ({"pattern": "hexagons"}, "arena.pattern"),
    ({"pattern": "blocks", "block_side_tiles": 0}, "arena.block_side_tiles"),
    ({"pattern": "blocks", "block_side_tiles": 17}, "arena.block_side_tiles"),
    ({"pattern": "stripes", "stripe_width_tiles": 2.5}, "arena.stripe_width_tiles"),
    ({"pattern": "stripes", "stripe_orientation": "diagonal"}, "arena.stripe_orientation"),
    ({"pattern": "checkerboard", "fill_ratio": 0.6}, "arena.fill_ratio"),
    ({"pattern": "image"}, "arena.image_path"),
])
def test_bad_pattern_config_fails_before_running(change, key):
    cfg = make_cfg(arena=change)
    with pytest.raises(ConfigError) as err:
        api.simulate_config(cfg, [0])
    assert str(err.value).startswith(f"{key}=") and "\n" not in str(err.value)


@pytest.mark.parametrize("args, key", [
    (["arena.pattern=hexagons"], "arena.pattern='hexagons'"),
    (["arena.pattern=checkerboard", "arena.fill_ratio=0.4"], "arena.fill_ratio=0.4"),
    (["arena.pattern=image", "arena.image_path=/no/such/mask.png"], "arena.image_path='/no/such/mask.png'"),
])
def test_cli_pattern_errors_are_one_line_exit_2_nothing_written(tmp_path, capsys, args, key):
    store = tmp_path / "store"
    with pytest.raises(SystemExit) as exc:
        cli.main(["abm", "run", f"store.root={store}", "n_seeds=1", "sim.duration_s=5", "progress=false", *args])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert exc.value.code == 2 and len(lines) == 1 and lines[0].startswith("abm run: error: ") and key in lines[0]
    assert not store.exists()


# ------------------------------------------------------------------------------------------------ run ids

def test_run_ids_hash_only_the_parameters_the_pattern_reads(tmp_path):
    base = make_cfg()
    ids = lambda **arena: api.run_id(make_cfg(arena=arena), None, 3)  # noqa: E731
    assert ids() == api.run_id(base, None, 3)
    assert ids(block_side_tiles=8, stripe_width_tiles=1, checker_cell_tiles=2) == ids()  # random ignores them
    assert ids(pattern="blocks") != ids()
    assert ids(pattern="blocks", block_side_tiles=8) != ids(pattern="blocks")
    assert ids(pattern="blocks", stripe_width_tiles=1) == ids(pattern="blocks")
    # a mask file is hashed by its content, not its path
    mask = np.eye(16, dtype=bool)
    np.save(tmp_path / "a.npy", mask)
    np.save(tmp_path / "b.npy", mask)
    np.save(tmp_path / "c.npy", ~mask)
    img = lambda name: ids(pattern="image", image_path=str(tmp_path / name))  # noqa: E731
    assert img("a.npy") == img("b.npy") != img("c.npy")


# ------------------------------------------------------------------------------------------------ ground truth

def test_bernoulli_runs_are_judged_by_their_own_surface():
    from abm.kernels import stepped as K
    from abm.world.fitness import robot_fitness

    cfg = make_cfg(30.0, arena={"pattern": "bernoulli", "fill_ratio": 0.52})
    seeds = list(range(12))
    res = api.simulate_config(cfg, seeds)
    truth = np.array([int(surface(cfg, s).sum() > 128) for s in seeds])
    assert set(truth) == {0, 1}  # some surfaces of f = 0.52 have a black majority
    np.testing.assert_array_equal(correct_decisions(res.scenario, res.white), truth)
    for b in range(len(seeds)):
        for i in range(cfg.robot.n):
            n = int(res.robot_int[b, i, K.R_N_DEC])
            times = (res.dec_step[b, i, :n] * cfg.sim.dt_s).tolist()
            want = robot_fitness(times, res.dec_val[b, i, :n].tolist(), int(truth[b]), res.scenario.penalty_s)
            assert res.robot_fitness[b, i] == pytest.approx(want, rel=1e-12)
    tables = api.run_batch(cfg, seeds)
    runs = tables["runs"]
    final = res.robot_int[..., K.R_FINAL]
    assert runs["robots_correct"].to_list() == (final == truth[:, None]).sum(1).tolist()
    assert runs["fill_ratio_true"].to_list() == [surface(cfg, s).mean() for s in seeds]
    assert runs["fitness"].to_list() == res.fitness.tolist()
    dec = tables["decisions"].join(runs.select("run_id", "seed"), on="run_id")
    assert dec["correct"].to_list() == [int(v) == truth[s] for v, s in zip(dec["decision"], dec["seed"])]


def test_exact_patterns_keep_the_nominal_truth_of_spec_1():
    from abm.world.scenario import Scenario, tile_pattern

    # 5 x 5 tiles at f = 0.5: ceil(12.5) = 13 white tiles, yet SPEC 1's truth (white iff f > 0.5) is black
    sc = Scenario.from_config(make_cfg(arena={"tiles": 5, "fill_ratio": 0.5}))
    white = np.stack([tile_pattern(sc, s) for s in range(3)])
    assert (white.sum(1) == 13).all() and correct_decisions(sc, white).tolist() == [0, 0, 0]
    sc = Scenario.from_config(make_cfg(arena={"pattern": "stripes", "fill_ratio": 0.52}))
    assert correct_decisions(sc, np.stack([tile_pattern(sc, s) for s in range(3)])).tolist() == [1, 1, 1]
