import math

import numpy as np
from numba import njit, prange, uint64
from scipy import stats

from abm.kernels import rng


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


def test_ziggurat_numba_and_python_agree_on_every_path():
    """30,000 draws cover the fast path, the wedges (~1.2 %) and the tail (~0.05 %) in both versions."""
    paths = {"fast": 0, "wedge": 0, "tail": 0}
    for b in range(30_000):
        base = rng.py_mix(2024, b)
        z = rng.py_normal_zig(base)
        assert rng.normal_zig(np.uint64(base)) == z
        u = 2.0 * rng.py_uniform01(base) - 1.0
        i = base & 127
        if abs(u) < rng.ZIG_RATIO[i]:
            paths["fast"] += 1
        else:
            paths["tail" if i == 0 else "wedge"] += 1
    assert paths["wedge"] > 100 and paths["tail"] > 2, paths


def test_ziggurat_tables_match_the_normal_density():
    # every layer i >= 1 has area v = x[i] (f(x[i+1]) - f(x[i])) ... the defining property of the ziggurat
    x, r = rng.ZIG_X, rng.ZIG_R
    f = np.exp(-0.5 * x**2)
    v = x[1:127] * (f[2:128] - f[1:127])
    np.testing.assert_allclose(v, 9.91256303526217e-3, rtol=1e-9)
    # the base strip: rectangle r * f(r) plus the tail, scipy's normal survival function
    tail = stats.norm.sf(r) * math.sqrt(2.0 * math.pi)
    assert abs(r * f[1] + tail - 9.91256303526217e-3) < 1e-9


def test_streams_differ_by_purpose_robot_and_step():
    k = [int(rng.stream_key(np.uint64(5), p, r)) for p in (1, 2, 3) for r in range(4)]
    assert len(set(k)) == len(k)
    z = [rng.py_sensor_normal(k[0], t, 0) for t in range(50)]
    assert len(set(z)) == 50


def test_sensor_noise_is_standard_normal_and_bounded():
    key = int(rng.stream_key(np.uint64(42), rng.PURPOSE_NOISE, 0))
    z = np.array([rng.py_sensor_normal(key, t, j) for t in range(8000) for j in range(5)])
    assert abs(z.mean()) < 0.02
    assert abs(z.std() - 1.0) < 0.02
    assert stats.kstest(z, "norm").pvalue > 1e-3
    # tails: the share beyond 2.5 sigma against scipy's (40,000 draws: expected 497, sd ~22)
    assert abs(np.mean(np.abs(z) > 2.5) - 2 * stats.norm.sf(2.5)) < 5 * math.sqrt(2 * stats.norm.sf(2.5) / z.size)
    # the bound used to skip sensing (the truncation point)
    assert rng.Z_MAX >= math.sqrt(-2 * math.log(2.0**-53))
    assert np.abs(z).max() <= rng.Z_MAX


def test_uniform_ranges():
    assert rng.py_uniform01(0) == 0.0
    assert rng.py_uniform01((1 << 64) - 1) < 1.0
    assert rng.py_uniform01_open0(0) > 0.0
    assert rng.py_uniform01_open0((1 << 64) - 1) == 1.0


# ------------------------------------------------------------------ distribution of the sensor noise
# Issue 15: a tail rejection used to restart the whole ziggurat, so ~7 % of the mass beyond
# |z| = r = 3.44 was missing (|z| in [3.5, 4.5]: -14 sd in 10^8 draws). The test below bins 10^8
# draws of `normal_zig` (the sensor noise) over |z| and compares with the exact normal mass.

N_DRAWS = 100_000_000
_BLOCKS = 64  # fixed work split: the float sums do not depend on the thread count
# edges over |z|: 0.25 wide to 3.25, then finer around and beyond r; the last bin is [6, inf)
EDGES = np.concatenate([np.arange(0.0, 3.25, 0.25), [3.25, rng.ZIG_R, 3.5, 3.75, 4.0, 4.5, 6.0, np.inf]])


@njit(parallel=True, cache=True)
def _abs_normal_counts(key, n, edges):
    """Counts of |normal_zig(mix(key, k))|, k < n, in [edges[b], edges[b+1]), and the sums of z, z^2, z^4."""
    nb = edges.size - 1
    counts = np.zeros((_BLOCKS, nb), np.int64)
    sums = np.zeros((_BLOCKS, 3))
    size = (n + _BLOCKS - 1) // _BLOCKS
    for blk in prange(_BLOCKS):
        s1 = 0.0
        s2 = 0.0
        s4 = 0.0
        for k in range(blk * size, min(n, (blk + 1) * size)):
            z = rng.normal_zig(rng.mix(key, uint64(k)))
            a = abs(z)
            b = int(a * 4.0) if a < 3.25 else np.searchsorted(edges, a, side="right") - 1
            counts[blk, b] += 1
            z2 = z * z
            s1 += z
            s2 += z2
            s4 += z2 * z2
        sums[blk, 0] = s1
        sums[blk, 1] = s2
        sums[blk, 2] = s4
    return counts.sum(axis=0), sums.sum(axis=0)


def _noise_distribution_report(key=uint64(0x15), n=N_DRAWS):
    counts, sums = _abs_normal_counts(uint64(key), n, EDGES)
    p = 2.0 * (stats.norm.sf(EDGES[:-1]) - stats.norm.sf(EDGES[1:]))  # exact mass of each |z| bin
    # chi-square over the bins with [4.5, inf) as one (the mass beyond 6 is 2e-9: 0.2 expected draws)
    obs = np.append(counts[:-2], counts[-2:].sum())
    exp = n * np.append(p[:-2], p[-2:].sum())
    chi2 = float(np.sum((obs - exp) ** 2 / exp))
    df = obs.size - 1
    rep = {"n": n, "chi2": chi2, "df": df, "chi2_p": float(stats.chi2.sf(chi2, df)), "counts": counts,
           "expected": n * p}
    for lo, hi in ((3.5, 4.5), (4.5, 6.0), (rng.ZIG_R, np.inf)):
        sel = (EDGES[:-1] >= lo) & (EDGES[1:] <= hi)
        c, q = counts[sel].sum(), p[sel].sum()
        rep[f"tail[{lo:.4g},{hi:.4g}]"] = (int(c), n * q, (c - n * q) / math.sqrt(n * q * (1 - q)))
    m1, m2, m4 = sums / n
    rep["mean_z"] = m1 * math.sqrt(n)  # standard errors of the normal: 1, sqrt(2), sqrt(24) over sqrt(n)
    rep["var"], rep["var_z"] = m2 - m1 * m1, (m2 - m1 * m1 - 1.0) / math.sqrt(2.0 / n)
    rep["exkurt"] = m4 / (m2 * m2) - 3.0  # mean 0 within 1e-4: raw moments are central ones here
    rep["exkurt_z"] = rep["exkurt"] / math.sqrt(24.0 / n)
    return rep


def test_sensor_noise_distribution_over_1e8_draws():
    """10^8 ziggurat draws binned over |z| in [0, 6] against the exact normal mass: chi-square, the two
    tail bins alone (binomial z), mean, variance, excess kurtosis. On the pre-issue-15 ziggurat (tail
    rejections restarted it) this gave chi2 = 292.4 on 18 df (p = 1.7e-51), [3.5, 4.5]: 42,786 draws
    vs 45,846.3 (z = -14.3), [4.5, 6]: 624 vs 679.3 (z = -2.1), variance z = -3.7, excess kurtosis
    z = -9.7; fixed: chi2 = 11.1 (p = 0.89), z = -0.02 and -0.59, variance z = -0.25, kurtosis z = -0.75."""
    rep = _noise_distribution_report()
    msg = {k: v for k, v in rep.items() if k not in ("counts", "expected")}
    assert rep["chi2_p"] > 1e-6, msg
    for lo, hi in (("3.5", "4.5"), ("4.5", "6")):
        assert abs(rep[f"tail[{lo},{hi}]"][2]) < 5.0, msg
    assert abs(rep["mean_z"]) < 5.0 and abs(rep["var_z"]) < 5.0 and abs(rep["exkurt_z"]) < 5.0, msg
    assert rep["counts"][-1] <= 5, msg  # beyond 6: 0.2 expected


@njit(cache=True)
def _tail_entries(key, n, want, first_rejects):
    """Bases k < n (hashes mix(key, k)) whose first attempt enters the tail; with first_rejects, only
    those whose first tail pair rejects (the draws issue 15 changed)."""
    out = np.zeros(want, np.uint64)
    m = 0
    for k in range(n):
        base = rng.mix(key, uint64(k))
        u = 2.0 * rng.uniform01(base) - 1.0
        if (base & uint64(127)) != 0 or abs(u) < rng.ZIG_RATIO[0]:
            continue
        if first_rejects:
            hb = rng.mix(base, uint64(1))
            x = math.log(rng.uniform01_open0(hb)) / rng.ZIG_R
            y = math.log(rng.uniform01_open0(rng.mix(hb, uint64(1))))
            if -2.0 * y >= x * x:
                continue
        out[m] = base
        m += 1
        if m == want:
            break
    return out[:m]


def test_tail_repeats_its_own_draw_and_agrees_with_python():
    rejected = _tail_entries(uint64(7), 5_000_000, 150, True)
    assert rejected.size == 150
    for base in rejected:
        z = rng.normal_zig(base)
        assert z == rng.py_normal_zig(int(base))
        u = 2.0 * rng.py_uniform01(int(base)) - 1.0
        # the tail's own next pair decides: the sign is the first attempt's, |z| stays beyond r
        assert rng.ZIG_R <= abs(z) <= rng.Z_MAX and (z < 0) == (u < 0)
        assert abs(z) == rng.normal_tail(np.uint64(rng.mix(base, uint64(1))), rng.Z_MAX)


def test_tail_sampler_is_the_truncated_normal_tail():
    """The tail alone against scipy's normal conditioned on |z| >= r, and with a low truncation point
    (the z > zmax rejection), numba against the plain-Python reference."""
    r = rng.ZIG_R
    hashes = [rng.py_mix(15, k) for k in range(20_000)]
    for zmax in (rng.Z_MAX, 3.6):
        z = np.array([rng.normal_tail(np.uint64(h), zmax) for h in hashes])
        assert all(rng.py_normal_tail(h, zmax) == v for h, v in zip(hashes[:3000], z[:3000]))
        assert z.min() >= r and z.max() <= zmax
        mass = stats.norm.sf(r) - stats.norm.sf(zmax)
        assert stats.kstest(z, lambda t: (stats.norm.sf(r) - stats.norm.sf(t)) / mass).pvalue > 1e-3
