"""Difficulty metrics of a surface (issue 17), in numpy / scipy, one number each per run.

A surface is a bool [rows, cols] grid (True = white). Neighbours are rook (4-) adjacent tiles.

- `fill_ratio_true`: share of white tiles.
- `moran_i`: Moran's I of the tile colours x (0/1) with binary rook weights w_ij (1 for neighbours):
  I = (N / S0) * sum_ij w_ij z_i z_j / sum_i z_i^2, z = x - mean(x), S0 = sum_ij w_ij (every adjacent
  pair counted in both orders). -1 for a 1-tile checkerboard, 1 - 1/(T-1) for two half-planes of a
  T x T grid, -1/(N-1) in expectation for a uniform random pattern of fixed count; NaN for a
  one-colour surface (no variance).
- `n_patches`: connected components of both colours (4-connectivity, `scipy.ndimage.label`).
- `mean_patch_tiles`: N / n_patches.
- `boundary_share`: share of adjacent tile pairs whose colours differ.
- `block_entropy`: Shannon entropy, in bits, of the 2 x 2 windows: the empirical distribution over the
  16 possible colourings of all (rows-1)(cols-1) overlapping 2 x 2 windows, H = -sum p log2 p, in
  [0, 4]: 0 for one colour, 1 for a 1-tile checkerboard, close to 4 for uniform random tiles at f = 0.5.
  Spatial structure (patches, stripes) makes windows repeat and lowers it.
"""

from __future__ import annotations

import math

import numpy as np

METRICS = ("fill_ratio_true", "moran_i", "n_patches", "mean_patch_tiles", "boundary_share", "block_entropy")
_ROOK = np.array([[False, True, False], [True, True, True], [False, True, False]])  # 4-connectivity


def _grid(surface) -> np.ndarray:
    g = np.asarray(surface).astype(bool)
    if g.ndim != 2 or g.size == 0:
        raise ValueError(f"a surface is a non-empty 2-D grid, not shape {g.shape}")
    return g


def n_adjacent_pairs(rows: int, cols: int) -> int:
    """Unordered rook-adjacent pairs of a rows x cols grid."""
    return rows * (cols - 1) + (rows - 1) * cols


def moran_i(surface) -> float:
    g = _grid(surface)
    z = g.astype(float) - g.mean()
    den = float((z * z).sum())
    pairs = n_adjacent_pairs(*g.shape)
    if den == 0.0 or pairs == 0:
        return math.nan
    num = 2.0 * (float((z[:, :-1] * z[:, 1:]).sum()) + float((z[:-1, :] * z[1:, :]).sum()))
    return (g.size / (2.0 * pairs)) * num / den


def patches(surface) -> tuple[int, float]:
    """(n_patches, mean_patch_tiles): 4-connected components of white plus those of black."""
    from scipy import ndimage  # here: scipy.ndimage takes 0.15-0.3 s to import, off every command's start

    g = _grid(surface)
    n = ndimage.label(g, structure=_ROOK)[1] + ndimage.label(~g, structure=_ROOK)[1]
    return int(n), g.size / n


def boundary_share(surface) -> float:
    g = _grid(surface)
    pairs = n_adjacent_pairs(*g.shape)
    if pairs == 0:
        return math.nan
    differ = int((g[:, :-1] != g[:, 1:]).sum()) + int((g[:-1, :] != g[1:, :]).sum())
    return differ / pairs


def block_entropy(surface) -> float:
    g = _grid(surface)
    if g.shape[0] < 2 or g.shape[1] < 2:
        return math.nan
    b = g.astype(np.int64)
    code = 8 * b[:-1, :-1] + 4 * b[:-1, 1:] + 2 * b[1:, :-1] + b[1:, 1:]
    p = np.bincount(code.reshape(-1), minlength=16) / code.size
    p = p[p > 0]
    return float(-(p * np.log2(p)).sum()) + 0.0  # + 0.0: no -0.0


def metrics(surface) -> dict[str, float]:
    """Every metric of METRICS for one surface."""
    g = _grid(surface)
    n, mean = patches(g)
    return {"fill_ratio_true": float(g.mean()), "moran_i": moran_i(g), "n_patches": n, "mean_patch_tiles": mean,
            "boundary_share": boundary_share(g), "block_entropy": block_entropy(g)}


def batch(white: np.ndarray, tiles: int) -> dict[str, np.ndarray]:
    """METRICS of every run of a batch, white [B, tiles^2] row-major -> {metric: [B]}."""
    rows = [metrics(np.asarray(w).reshape(tiles, tiles)) for w in white]
    out = {}
    for k in METRICS:
        dtype = np.int64 if k == "n_patches" else float
        out[k] = np.array([r[k] for r in rows], dtype=dtype).reshape(len(rows))
    return out
