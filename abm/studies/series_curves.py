"""Figure 5's curves from one group's series rows: per time, the mean and sd over runs of the swarm-average
belief and of coverage (tiles_covered / n_tiles).

Input: the rows of one group, as arrays (run: the run's index among the group's runs, t_s, robot, belief,
tiles_covered), in the order the store holds them: each run's rows in one part, in (t_s, robot) order,
the runs in any order, a run written twice after a kill repeated. The swarm average of a sample is taken
in robot order, the statistics over runs in run order (sd with ddof 1, NaN from a single run).

`curves` is a numba pass that counts the rows into run order (stable) and reduces them in place; it
handles the store's usual case, every run with its rows once and in order on the same time grid.
Anything else (a repeated run, runs of different durations) goes to `curves_reference`, the plain numpy
reference (sorts, then segment reductions), which handles every case; tests/test_series_curves.py checks
that the two agree. Paper grid, one group of 100 runs of 3600 s (1.44 M rows): about 5 ms instead of
0.2 s.
"""

from __future__ import annotations

import numpy as np
from numba import njit


def _segments(keys: list[np.ndarray]) -> np.ndarray:
    """Start indices of runs of equal keys in rows already sorted by those keys."""
    n = len(keys[0])
    change = np.zeros(n, bool)
    if n:
        change[0] = True
    for k in keys:
        change[1:] |= k[1:] != k[:-1]
    return np.flatnonzero(change)


def _segment_mean_sd(x: np.ndarray, starts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    counts = np.diff(np.append(starts, len(x)))
    mean = np.add.reduceat(x, starts) / counts
    dev2 = np.add.reduceat((x - np.repeat(mean, counts)) ** 2, starts)
    with np.errstate(invalid="ignore", divide="ignore"):
        sd = np.where(counts > 1, np.sqrt(dev2 / (counts - 1)), np.nan)
    return counts, mean, sd


def curves_reference(run, t_s, robot, belief, tiles, n_tiles: int) -> tuple[np.ndarray, ...]:
    """(t_s, n_runs, belief_mean, belief_sd, coverage_mean, coverage_sd), one entry per time, by sorts
    and segment reductions; rows repeated by a rerun are counted once."""
    run = np.asarray(run, np.int64)
    order = np.lexsort((robot, t_s, run))
    run, t_s, robot = run[order], np.asarray(t_s, float)[order], np.asarray(robot)[order]
    belief, tiles = np.asarray(belief, float)[order], np.asarray(tiles)[order]
    keep = _segments([run, t_s, robot])  # one row per (run, t_s, robot)
    run, t_s, belief, tiles = run[keep], t_s[keep], belief[keep], tiles[keep]
    starts = _segments([run, t_s])  # swarm average per (run, time), in robot order
    _, swarm, _ = _segment_mean_sd(belief, starts)
    covered = np.maximum.reduceat(tiles, starts).astype(float) / n_tiles if len(starts) else np.zeros(0)
    run1, t1 = run[starts], t_s[starts]
    order = np.lexsort((run1, t1))  # by time, then run
    t2 = t1[order]
    starts2 = _segments([t2])
    n, b_mean, b_sd = _segment_mean_sd(swarm[order], starts2)
    _, c_mean, c_sd = _segment_mean_sd(covered[order], starts2)
    return t2[starts2], n, b_mean, b_sd, c_mean, c_sd


@njit(cache=True)
def _mean_sd_over_runs(x, present, m):
    """Per column of x (runs x times): mean and sd (ddof 1) over the present runs, in run order."""
    n_t = x.shape[1]
    mean = np.empty(n_t)
    sd = np.empty(n_t)
    for j in range(n_t):
        s = 0.0
        for r in range(x.shape[0]):
            if present[r]:
                s += x[r, j]
        mean[j] = s / m
        d2 = 0.0
        for r in range(x.shape[0]):
            if present[r]:
                d2 += (x[r, j] - mean[j]) ** 2
        sd[j] = np.sqrt(d2 / (m - 1)) if m > 1 else np.nan
    return mean, sd


@njit(cache=True)
def _curves_in_order(run, t_s, robot, belief, tiles, n_runs, n_tiles):
    """The usual case in one pass over the rows counted into run order. ok is False (and the rest
    empty) unless every run present has its rows in strictly increasing (t_s, robot) order and the
    same times as every other."""
    n = run.shape[0]
    empty = np.zeros(0)
    not_in_order = (False, empty, np.zeros(0, np.int64), empty, empty, empty, empty)
    start = np.zeros(n_runs + 1, np.int64)
    for i in range(n):
        start[run[i] + 1] += 1
    for r in range(n_runs):
        start[r + 1] += start[r]
    order = np.empty(n, np.int64)
    pos = start[:n_runs].copy()
    for i in range(n):
        order[pos[run[i]]] = i
        pos[run[i]] += 1
    # the first run present fixes the time grid
    r0 = 0
    while r0 < n_runs and start[r0 + 1] == start[r0]:
        r0 += 1
    if r0 == n_runs:
        return not_in_order
    times = np.empty(start[r0 + 1] - start[r0])
    n_t = 0
    for q in range(start[r0], start[r0 + 1]):
        i = order[q]
        if n_t == 0 or t_s[i] > times[n_t - 1]:
            times[n_t] = t_s[i]
            n_t += 1
        elif t_s[i] != times[n_t - 1]:  # time going back (a repeated run) or NaN
            return not_in_order
    swarm = np.empty((n_runs, n_t))
    cover = np.empty((n_runs, n_t))
    present = np.zeros(n_runs, np.bool_)
    for r in range(n_runs):
        if start[r + 1] == start[r]:
            continue
        present[r] = True
        j = -1
        acc = 0.0
        cnt = 0
        mx = 0
        for q in range(start[r], start[r + 1]):
            i = order[q]
            if j >= 0 and t_s[i] == times[j]:
                if robot[i] <= robot[order[q - 1]]:
                    return not_in_order
                acc += belief[i]
                cnt += 1
                mx = max(mx, tiles[i])
                continue
            if j >= 0:
                swarm[r, j] = acc / cnt
                cover[r, j] = mx / n_tiles
            j += 1
            if j >= n_t or t_s[i] != times[j]:
                return not_in_order
            acc = belief[i]
            cnt = 1
            mx = tiles[i]
        if j != n_t - 1:
            return not_in_order
        swarm[r, j] = acc / cnt
        cover[r, j] = mx / n_tiles
    m = 0
    for r in range(n_runs):
        m += present[r]
    b_mean, b_sd = _mean_sd_over_runs(swarm, present, m)
    c_mean, c_sd = _mean_sd_over_runs(cover, present, m)
    return True, times[:n_t].copy(), np.full(n_t, m, np.int64), b_mean, b_sd, c_mean, c_sd


def curves(run, t_s, robot, belief, tiles, n_tiles: int) -> tuple[np.ndarray, ...]:
    """`curves_reference`'s result: by the one-pass kernel where the rows allow it, else the reference."""
    run = np.ascontiguousarray(run, np.int64)
    if len(run) == 0:
        return curves_reference(run, t_s, robot, belief, tiles, n_tiles)
    t_s = np.ascontiguousarray(t_s, np.float64)
    robot = np.ascontiguousarray(robot, np.int64)
    belief = np.ascontiguousarray(belief, np.float64)
    tiles = np.ascontiguousarray(tiles, np.int64)
    if run.min() < 0:
        return curves_reference(run, t_s, robot, belief, tiles, n_tiles)
    ok, *rest = _curves_in_order(run, t_s, robot, belief, tiles, int(run.max()) + 1, float(n_tiles))
    return tuple(rest) if ok else curves_reference(run, t_s, robot, belief, tiles, n_tiles)
