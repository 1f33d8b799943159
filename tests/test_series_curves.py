"""Figure 5's curves (abm.studies.series_curves): the one-pass kernel, the numpy reference and plain Python agree."""

from __future__ import annotations

import math

import numpy as np
import pytest

from abm.studies import series_curves as SC

N_TILES = 100


def rows(n_runs=5, n_t=7, n_robots=4, seed=0, shuffle_runs=True):
    """A group's series as the store holds it: each run's rows in (t, robot) order, runs in any order."""
    rng = np.random.default_rng(seed)
    order = rng.permutation(n_runs) if shuffle_runs else np.arange(n_runs)
    out = {k: [] for k in ("run", "t_s", "robot", "belief", "tiles")}
    for r in order:
        tiles = np.maximum.accumulate(rng.integers(0, N_TILES, n_t))
        for j in range(n_t):
            for k in range(n_robots):
                out["run"].append(r)
                out["t_s"].append(float(j))
                out["robot"].append(k)
                out["belief"].append(rng.random())
                out["tiles"].append(tiles[j] + (k * 7) % 3)  # swarm-level in the store; varied to test the max
    return {k: np.array(v) for k, v in out.items()}


def by_hand(d):
    """Plain Python: one row per (run, t, robot), swarm mean per (run, t), then mean / sd over runs per t."""
    seen = {}
    for r, t, k, b, c in zip(d["run"], d["t_s"], d["robot"], d["belief"], d["tiles"]):
        seen.setdefault((int(r), float(t), int(k)), (float(b), int(c)))
    per_sample = {}
    for (r, t, k), (b, c) in sorted(seen.items()):
        per_sample.setdefault((r, t), []).append((b, c))
    per_t = {}
    for (r, t), vals in sorted(per_sample.items()):
        per_t.setdefault(t, []).append((sum(b for b, _ in vals) / len(vals), max(c for _, c in vals) / N_TILES))
    out = []
    for t in sorted(per_t):
        b = np.array([v[0] for v in per_t[t]])
        c = np.array([v[1] for v in per_t[t]])
        sd = (lambda x: float(np.std(x, ddof=1)) if len(x) > 1 else math.nan)
        out.append((t, len(b), b.mean(), sd(b), c.mean(), sd(c)))
    return [np.array(col) for col in zip(*out)] if out else [np.zeros(0)] * 6


def fast_path_taken(d):
    return bool(SC._curves_in_order(d["run"].astype(np.int64), d["t_s"].astype(float), d["robot"].astype(np.int64),
                                    d["belief"].astype(float), d["tiles"].astype(np.int64),
                                    int(d["run"].max()) + 1, float(N_TILES))[0])


def assert_curves(got, want):
    assert len(got) == 6
    np.testing.assert_array_equal(got[0], want[0])  # times
    np.testing.assert_array_equal(got[1], want[1])  # runs per time
    for g, w in zip(got[2:], want[2:]):
        np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-15, equal_nan=True)


def drop(d, mask):
    return {k: v[~mask] for k, v in d.items()}


def cases():
    regular = rows()
    yield "regular", regular, True
    yield "one run", rows(n_runs=1), True
    yield "one robot", rows(n_robots=1, seed=3), True
    d = rows(n_runs=4, seed=1)
    yield "a run index unused", {**d, "run": np.where(d["run"] >= 2, d["run"] + 1, d["run"])}, True
    d = rows(seed=2)
    first = d["run"] == d["run"][0]
    yield "a run written twice", {k: np.concatenate([v, v[first]]) for k, v in d.items()}, False
    d = rows(seed=4)
    yield "a run shorter", drop(d, (d["run"] == 2) & (d["t_s"] >= 5)), False
    d = rows(seed=5)
    yield "a robot's sample missing", drop(d, (d["run"] == 1) & (d["t_s"] == 3.0) & (d["robot"] == 2)), True
    d = rows(seed=6)
    yield "robots out of order", {**d, "robot": np.where(d["run"] == 0, 3 - d["robot"], d["robot"])}, False
    d = rows(seed=7)
    yield "a run's times on another grid", {**d, "t_s": np.where(d["run"] == 3, d["t_s"] + 0.5, d["t_s"])}, False


@pytest.mark.parametrize("name,d,fast", list(cases()), ids=[c[0] for c in cases()])
def test_curves_equal_reference_and_by_hand(name, d, fast):
    want = by_hand(d)
    assert fast_path_taken(d) == fast
    assert_curves(SC.curves_reference(d["run"], d["t_s"], d["robot"], d["belief"], d["tiles"], N_TILES), want)
    assert_curves(SC.curves(d["run"], d["t_s"], d["robot"], d["belief"], d["tiles"], N_TILES), want)


def test_curves_do_not_depend_on_the_order_of_runs():
    a = rows(seed=8, shuffle_runs=False)
    b = {k: np.concatenate([v[a["run"] == r] for r in (3, 0, 4, 1, 2)]) for k, v in a.items()}
    assert not np.array_equal(a["run"], b["run"])
    ca = SC.curves(a["run"], a["t_s"], a["robot"], a["belief"], a["tiles"], N_TILES)
    cb = SC.curves(b["run"], b["t_s"], b["robot"], b["belief"], b["tiles"], N_TILES)
    for x, y in zip(ca, cb):
        np.testing.assert_array_equal(x, y)


def test_no_rows():
    e = np.zeros(0)
    got = SC.curves(e.astype(np.int64), e, e.astype(np.int64), e, e.astype(np.int64), N_TILES)
    assert all(len(x) == 0 for x in got)
