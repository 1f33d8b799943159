"""Difficulty metrics (abm.world.surface_metrics) on hand-made grids with known values, against direct formulas,
and Moran's I of uniform random surfaces against its expectation and variance under randomization
(Cliff & Ord 1981); stored metrics equal those of the regenerated surface."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from abm import api
from abm.world import patterns
from abm.world import surface_metrics as M
from abm.config import ArenaConfig
from abm.world.scenario import run_surface, surface
from conftest import make_cfg


def checker(t: int, cell: int = 1) -> np.ndarray:
    iy, ix = np.indices((t, t))
    return (iy // cell + ix // cell) % 2 == 0


def halves(t: int) -> np.ndarray:
    g = np.zeros((t, t), bool)
    g[:, t // 2:] = True
    return g


def rook_weights(rows: int, cols: int) -> np.ndarray:
    """The N x N binary rook matrix, built pair by pair."""
    n = rows * cols
    w = np.zeros((n, n))
    for r in range(rows):
        for c in range(cols):
            for dr, dc in ((0, 1), (1, 0), (0, -1), (-1, 0)):
                rr, cc = r + dr, c + dc
                if 0 <= rr < rows and 0 <= cc < cols:
                    w[r * cols + c, rr * cols + cc] = 1.0
    return w


def moran_direct(g: np.ndarray) -> float:
    """Moran's I straight from its definition, O(N^2)."""
    x = g.reshape(-1).astype(float)
    z = x - x.mean()
    w = rook_weights(*g.shape)
    return len(x) / w.sum() * float(z @ w @ z) / float(z @ z)


def test_moran_i_equals_the_direct_formula():
    rng = np.random.default_rng(1)
    for shape in ((16, 16), (5, 9), (2, 3), (12, 1)):
        for p in (0.2, 0.5, 0.8):
            g = rng.random(shape) < p
            if g.all() or not g.any():
                continue
            assert M.moran_i(g) == pytest.approx(moran_direct(g), abs=1e-12)


@pytest.mark.parametrize("t", [2, 6, 16])
def test_checkerboard_and_half_planes(t):
    assert M.moran_i(checker(t)) == pytest.approx(-1.0, abs=1e-12)
    assert M.moran_i(checker(t + 1)) == pytest.approx(-1.0, abs=1e-12)  # odd sides too (unequal counts)
    assert M.moran_i(halves(t)) == pytest.approx(1.0 - 1.0 / (t - 1), abs=1e-12)  # ~ +1: 0.933 at t = 16
    assert M.patches(checker(t)) == (t * t, 1.0)
    assert M.patches(halves(t)) == (2, t * t / 2)
    assert M.boundary_share(checker(t)) == 1.0
    assert M.boundary_share(halves(t)) == pytest.approx(t / (2 * t * (t - 1)))


def test_one_colour_surfaces():
    for g in (np.zeros((8, 8), bool), np.ones((8, 8), bool)):
        assert math.isnan(M.moran_i(g))
        assert M.patches(g) == (1, 64.0)
        assert M.boundary_share(g) == 0.0 and M.block_entropy(g) == 0.0


def test_patches_are_four_connected_per_colour():
    diag = np.array([[1, 0], [0, 1]], bool)
    assert M.patches(diag) == (4, 1.0)  # diagonal neighbours are not connected
    ring = np.ones((5, 5), bool)
    ring[1:4, 1:4] = False
    ring[2, 2] = True
    assert M.patches(ring)[0] == 3  # the ring, the black hole, the white centre


def _flood_components(g: np.ndarray) -> int:
    seen = np.zeros_like(g)
    n = 0
    for start in zip(*np.nonzero(~seen)):
        if seen[start]:
            continue
        n += 1
        stack = [start]
        seen[start] = True
        while stack:
            r, c = stack.pop()
            for rr, cc in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
                if 0 <= rr < g.shape[0] and 0 <= cc < g.shape[1] and not seen[rr, cc] and g[rr, cc] == g[r, c]:
                    seen[rr, cc] = True
                    stack.append((rr, cc))
    return n


def test_patches_and_boundaries_match_brute_force_counts():
    rng = np.random.default_rng(2)
    for _ in range(20):
        g = rng.random((9, 7)) < rng.uniform(0.2, 0.8)
        n = _flood_components(g)
        assert M.patches(g) == (n, 63 / n)
        pairs = [(g[r, c], g[r2, c2]) for r in range(9) for c in range(7)
                 for r2, c2 in ((r + 1, c), (r, c + 1)) if r2 < 9 and c2 < 7]
        assert M.boundary_share(g) == pytest.approx(np.mean([a != b for a, b in pairs]))


def _entropy(counts) -> float:
    p = np.asarray(counts, float) / np.sum(counts)
    p = p[p > 0]
    return float(-(p * np.log2(p)).sum())


def test_block_entropy_of_known_grids():
    # 16 x 16 checkerboard: the 225 windows alternate between its two 2 x 2 colourings (113 and 112)
    assert M.block_entropy(checker(16)) == pytest.approx(_entropy([113, 112]), abs=1e-12)
    # half-planes: 7 x 15 all-black, 15 straddling, 7 x 15 all-white windows
    assert M.block_entropy(halves(16)) == pytest.approx(_entropy([105, 15, 105]), abs=1e-12)
    # 2-tile cells: a window sits on one cell, straddles two (either way) or meets four: 2 x 4 colourings
    assert 2.9 < M.block_entropy(checker(16, 2)) <= 3.0
    rng = np.random.default_rng(4)
    for _ in range(10):
        g = rng.random((7, 11)) < rng.uniform(0.1, 0.9)
        windows = Counter(tuple(g[r:r + 2, c:c + 2].reshape(-1)) for r in range(6) for c in range(10))
        assert M.block_entropy(g) == pytest.approx(_entropy(list(windows.values())), abs=1e-12)
    rng = np.random.default_rng(3)
    assert M.block_entropy(rng.random((200, 200)) < 0.5) > 3.99  # near the 4-bit maximum
    assert math.isnan(M.block_entropy(np.ones((1, 5), bool)))


def _randomization_moments(n_white: int, t: int) -> tuple[float, float]:
    """E[I] and Var[I] under randomization (Cliff & Ord 1981, eq. 1.37-1.38) for binary rook weights."""
    n = t * t
    w = rook_weights(t, t)
    s0 = w.sum()
    s1 = 0.5 * ((w + w.T) ** 2).sum()
    s2 = ((w.sum(0) + w.sum(1)) ** 2).sum()
    x = np.zeros(n)
    x[:n_white] = 1.0
    z = x - x.mean()
    b2 = n * (z**4).sum() / (z**2).sum() ** 2
    e = -1.0 / (n - 1)
    e2 = (n * ((n * n - 3 * n + 3) * s1 - n * s2 + 3 * s0**2)
          - b2 * ((n * n - n) * s1 - 2 * n * s2 + 6 * s0**2)) / ((n - 1) * (n - 2) * (n - 3) * s0**2)
    return e, e2 - e * e


def test_moran_i_of_uniform_random_surfaces_has_its_randomization_moments():
    a = ArenaConfig(tiles=16, fill_ratio=0.52)  # exactly 134 white tiles: a random permutation
    values = np.array([M.moran_i(surface(a, s)) for s in range(4000)])
    e, var = _randomization_moments(134, 16)
    assert e == pytest.approx(-1 / 255)
    se = values.std(ddof=1) / math.sqrt(len(values))
    assert abs(values.mean() - e) < 4 * se
    assert abs(values.var(ddof=1) / var - 1.0) < 4 * math.sqrt(2.0 / (len(values) - 1))


def test_metrics_of_a_batch():
    a = ArenaConfig(tiles=8, fill_ratio=0.5)
    white = np.stack([surface(a, s).reshape(-1) for s in range(5)]).astype(np.uint8)
    out = M.batch(white, 8)
    assert set(out) == set(M.METRICS) and all(v.shape == (5,) for v in out.values())
    assert out["n_patches"].dtype == np.int64 and (out["fill_ratio_true"] == 0.5).all()
    for b in range(5):
        one = M.metrics(white[b].reshape(8, 8))
        assert all(out[k][b] == one[k] for k in M.METRICS)


@pytest.mark.parametrize("entry", ["random", "bernoulli", "blocks:2", "stripes:width=3,orientation=horizontal"])
def test_stored_metrics_equal_those_of_the_regenerated_surface(entry):
    cfg = make_cfg(5.0)
    cfg.arena = patterns.apply_label(dataclasses_replace(cfg.arena, tiles=12, fill_ratio=0.45), entry)
    runs = api.run_batch(cfg, [4, 5, 6])["runs"]
    for row in runs.iter_rows(named=True):
        g = run_surface(row)
        assert np.array_equal(g, surface(cfg, row["seed"]))
        m = M.metrics(g)
        assert row["fill_ratio_true"] == m["fill_ratio_true"] and row["n_patches"] == m["n_patches"]
        for k in ("moran_i", "mean_patch_tiles", "boundary_share", "block_entropy"):
            assert row[k] == m[k]
        assert (row["pattern"], row["tiles"]) == (cfg.arena.pattern, 12)
        assert patterns.surface_label(row["pattern"], row["pattern_params"]) == patterns.label(cfg.arena)


def dataclasses_replace(obj, **kw):
    import dataclasses

    return dataclasses.replace(obj, **kw)
