"""A cell list over the robots' current positions, kept up to date robot by robot (the event kernel's
neighbour search for large swarms; the stepped kernel rebuilds its own each step).

Square cells of width `cell_w` (at least the widest query radius the kernel uses, so most queries look at
the 3 x 3 cells around a point), each a doubly linked list of robots (head, nxt, prv), and the cell of
every robot. A query returns every robot whose current position lies within `radius` of a point (and
possibly a few more, never fewer): the kernel then applies its exact tests to the poses it needs.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def grid_shape(size_m, cell_min_m):
    """(cells per side, cell width): cells at least `cell_min_m` wide tiling the arena."""
    n_cells = max(1, int(size_m / cell_min_m))
    return n_cells, size_m / n_cells


@njit(cache=True, _nrt=False)
def cell_of_point(x, y, cell_w, n_cells):
    cx = min(max(int(x / cell_w), 0), n_cells - 1)
    cy = min(max(int(y / cell_w), 0), n_cells - 1)
    return cy * n_cells + cx


@njit(cache=True, _nrt=False, inline="always")
def _link(i, c, head, nxt, prv, cell_of):
    """Robot i at the head of cell c's list."""
    cell_of[i] = c
    prv[i] = -1
    nxt[i] = head[c]
    if head[c] >= 0:
        prv[head[c]] = i
    head[c] = i


@njit(cache=True, _nrt=False)
def build(xs, ys, n, cell_w, n_cells, head, nxt, prv, cell_of):
    """Every robot into the cell of its current position (head must hold -1 everywhere)."""
    for i in range(n):
        _link(i, cell_of_point(xs[i], ys[i], cell_w, n_cells), head, nxt, prv, cell_of)


@njit(cache=True, _nrt=False)
def move(i, x, y, cell_w, n_cells, head, nxt, prv, cell_of):
    """Robot i is now at (x, y): into that point's cell if it changed (O(1))."""
    c = cell_of_point(x, y, cell_w, n_cells)
    old = cell_of[i]
    if c == old:
        return
    if prv[i] >= 0:
        nxt[prv[i]] = nxt[i]
    else:
        head[old] = nxt[i]
    if nxt[i] >= 0:
        prv[nxt[i]] = prv[i]
    _link(i, c, head, nxt, prv, cell_of)


@njit(cache=True, _nrt=False)
def query(x, y, radius, skip, xs, ys, cell_w, n_cells, head, nxt, out):
    """Robots (other than `skip`) whose current position is within `radius` of (x, y), written into
    out; returns how many. Looks at the cells that the disc of that radius touches."""
    span = int(math.ceil(radius / cell_w))
    cx = min(max(int(x / cell_w), 0), n_cells - 1)
    cy = min(max(int(y / cell_w), 0), n_cells - 1)
    r2 = radius * radius
    m = 0
    for gy in range(max(cy - span, 0), min(cy + span + 1, n_cells)):
        for gx in range(max(cx - span, 0), min(cx + span + 1, n_cells)):
            i = head[gy * n_cells + gx]
            while i >= 0:
                if i != skip:
                    dx = xs[i] - x
                    dy = ys[i] - y
                    if dx * dx + dy * dy <= r2:
                        out[m] = i
                        m += 1
                i = nxt[i]
    return m


def allocate(n: int, size_m: float, cell_min_m: float):
    """(n_cells, cell_w, head, nxt, prv, cell_of) for n robots (plain-Python callers and tests)."""
    n_cells, cell_w = grid_shape(size_m, cell_min_m)
    return (n_cells, cell_w, np.full(n_cells * n_cells, -1, np.int64), np.full(n, -1, np.int64),
            np.full(n, -1, np.int64), np.zeros(n, np.int64))
