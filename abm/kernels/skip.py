"""Skip geometry: how many of a robot's next steps are trivial (cannot read < d, touch anything or
change state), in closed form: wall distances along the front rays are linear in the step count, the
steps a front sensor spends inside the noise band are intervals (abm.kernels.stepped's docstring). Both the
stepped kernel's synchronous event mode and the event kernel use them.
"""

from __future__ import annotations

import math

from numba import njit, uint64

from abm.kernels import rng
from abm.kernels.controller import FORWARD, LEFT, STOP
from abm.kernels.layout import PAUSE, RW
from abm.kernels.motion import _centre_limit, spin_cos_sin, whole_steps
from abm.kernels.sensing import noisy_reading_mm, sensor_ray, wall_distance_m


@njit(cache=True, _nrt=False)
def wall_reading_mm(layout, q, x, y, c, s, size_m, range_mm):
    """Sensor q's noise-free reading counting walls only: the same arithmetic as `exact_reading_mm`
    (equal to it whenever every other body is farther than this reading)."""
    ox, oy, ux, uy = sensor_ray(layout, q, x, y, c, s)
    return min(wall_distance_m(ox, oy, ux, uy, size_m) * 1000.0, range_mm)


@njit(cache=True)
def rw_window(cmd_i, fwd_i, turn_i, turn_cmd_i, phase_i, tau):
    """Steps a robot in RW can drive on in its unchanged forward (fwd_i > 0) or spin segment with no
    observation tick, before sensing is considered; 0 if the next step changes something."""
    if phase_i == 0:
        return 0
    k = tau - phase_i
    if fwd_i > 0:
        return min(k, fwd_i) if cmd_i == FORWARD else 0
    if turn_i > 0:
        return min(k, turn_i) if cmd_i == turn_cmd_i else 0
    return 0


@njit(cache=True, _nrt=False)
def _front_in_band(layout, x, y, c, s, size_m, thr_m):
    """Bit mask of the front sensors whose wall distance along the ray is below thr_m at pose (x, y, c, s)."""
    need = 0
    for q in range(4):
        ox, oy, ux, uy = sensor_ray(layout, q, x, y, c, s)
        if (ux > 0.0 and (size_m - ox) < thr_m * ux) or (ux < 0.0 and ox < -thr_m * ux) or (
                uy > 0.0 and (size_m - oy) < thr_m * uy) or (uy < 0.0 and oy < -thr_m * uy):
            need |= 1 << q
    return need


@njit(cache=True, _nrt=False)
def _spin_margin_reads(layout, x, y, c, s, size_m, thr_m, range_mm, noise_mm, noise_key_i, t, d, band):
    """A spin step at pose (x, y, c, s) in one pass over the front sensors: the smallest margin, over the four front sensors and the four
    walls, of (distance from the sensor's origin to the wall) - thr_m * (the ray's component towards it) (>= 0: no
    sensor in the band), and where it is negative the `_triggers` of the sensors `_front_in_band` selects, in
    their order, each read as soon as its ray is known (the same arithmetic as those three: one ray a sensor
    instead of three). Returns (margin, whether a sensor reads < d at step t)."""
    g = math.inf
    step_k = uint64(0)
    keyed = False
    for q in range(4):
        ox, oy, ux, uy = sensor_ray(layout, q, x, y, c, s)
        g = min(g, min(min((size_m - ox) - thr_m * ux, ox + thr_m * ux), min((size_m - oy) - thr_m * uy, oy + thr_m * uy)))
        if (ux > 0.0 and (size_m - ox) < thr_m * ux) or (ux < 0.0 and ox < -thr_m * ux) or (
                uy > 0.0 and (size_m - oy) < thr_m * uy) or (uy < 0.0 and oy < -thr_m * uy):
            e = min(wall_distance_m(ox, oy, ux, uy, size_m) * 1000.0, range_mm)  # (wall_reading_mm's)
            if e - band >= d:
                continue
            if e + band < d:
                return g, True
            if noise_mm > 0.0:
                if not keyed:
                    step_k = rng.step_key(noise_key_i, t)
                    keyed = True
                if noisy_reading_mm(e, noise_mm, rng.sensor_normal(step_k, q), range_mm) < d:
                    return g, True
            elif e < d:
                return g, True
    return g, False


@njit(cache=True, _nrt=False)
def _triggers(layout, need, x, y, c, s, size_m, range_mm, noise_mm, step_k, d, band):
    """`controller.front_below_d` on walls only, for the sensors in bit mask `need` (the others read
    >= d + band; other robots are out of reach)."""
    for q in range(4):
        if need & (1 << q) == 0:
            continue
        e = wall_reading_mm(layout, q, x, y, c, s, size_m, range_mm)
        if e - band >= d:
            continue
        if e + band < d:
            return True
        if noise_mm > 0.0:
            if noisy_reading_mm(e, noise_mm, rng.sensor_normal(step_k, q), range_mm) < d:
                return True
        elif e < d:
            return True
    return False


@njit(cache=True, _nrt=False)
def front_body_gap_m(lx, ly, layout, thr_m):
    """Distance from a point (robot frame: x forward, y left) to the nearest of the four front sensor
    rays cut at thr_m: a body of radius r centred farther than r + this cannot make a front sensor
    read below thr_m (nor hold its origin). One square root, of the smallest square (sqrt is correctly
    rounded, hence monotone: the same value as the smallest of the four roots)."""
    g2 = math.inf
    for q in range(4):
        wx = lx - layout[q, 0]
        wy = ly - layout[q, 1]
        ux = layout[q, 2]
        uy = layout[q, 3]
        t = min(max(wx * ux + wy * uy, 0.0), thr_m)
        ex = wx - t * ux
        ey = wy - t * uy
        g2 = min(g2, ex * ex + ey * ey)
    return math.sqrt(g2)


@njit(cache=True, inline="always")
def _band_steps(d0, r, thr_f, k):
    """Steps m in [lo, hi) within [0, k) at which a wall distance along a ray, d0 - m * r (m forward steps
    on), may be below thr_f: a superset (one step wider), since these only select what is read."""
    if r > 0.0:
        if d0 < thr_f:
            return 0, k
        return min(whole_steps((d0 - thr_f) / r), k), k
    if r < 0.0:
        if d0 >= thr_f:
            return k, k
        return 0, min(whole_steps((thr_f - d0) / -r) + 2, k)
    if d0 < thr_f:
        return 0, k
    return k, k


@njit(cache=True, inline="always")
def _band_at(m, lo, hi, bit, need, end):
    """Adds `bit` to need if step m lies in [lo, hi); lowers `end` to the next step where that may change."""
    if lo < hi:
        if lo <= m < hi:
            return need | bit, min(end, hi)
        if lo > m:
            return need, min(end, lo)
    return need, end


@njit(cache=True, inline="always")
def _band_reads_below(layout, q, m, da, ra, db, rb, step_k, seg_x_i, seg_y_i, seg_k_i, vx, vy, c, s, size_m, d_mm,
                      noise_mm, range_mm):
    """Forward step m of a walk window: does front sensor q (wall distances along its ray da - m ra, db - m rb)
    read < d? The linear value decides unless the noisy reading lies within 1e-6 mm of d; there the exact
    reading (the stepped kernel's arithmetic, at the pose of step m) does."""
    z = rng.sensor_normal(step_k, q) if noise_mm > 0.0 else 0.0
    r_lin = noisy_reading_mm(min(min(da - m * ra, db - m * rb) * 1000.0, range_mm), noise_mm, z, range_mm)
    if r_lin >= d_mm + 1e-6:
        return False
    if r_lin < d_mm - 1e-6:
        return True
    xm = seg_x_i + (seg_k_i + m) * vx
    ym = seg_y_i + (seg_k_i + m) * vy
    return noisy_reading_mm(wall_reading_mm(layout, q, xm, ym, c, s, size_m, range_mm), noise_mm, z, range_mm) < d_mm


@njit(cache=True, _nrt=False)
def wall_trivial_steps(k, moving, blocked, x, y, c, s, vx, vy, cmd_i, layout, size_m, step_m, thr_m, clear_m,
                       seg_x_i, seg_y_i, seg_c_i, seg_s_i, seg_k_i, dtheta, spin_tab, noise_key_i, t_first, d_mm, noise_mm,
                       band_mm, range_mm, can_skip, cont_from):
    """How many of the next k steps of an RW segment (neighbours already out of reach) read no front
    sensor below d.

    Forward: each front sensor's wall distance along its ray shrinks linearly with the step count, so
    the steps at which a sensor may be inside the noise band (d + bound) form intervals known in closed
    form (`_band_steps`); steps outside every interval are skipped, and a stretch with one sensor in the
    band (most) is read in a tight loop of that sensor alone. At a step inside the band only the sensors
    in it are read, exactly (walls only, the same arithmetic as the stepped kernel) with their
    counter-based noise. A forward segment blocked by a wall stands still: its
    in-band sensors are read at every step. Spins near a wall: each sensor's margin to each wall changes
    by at most (origin offset + thr) * dtheta per step, so steps are jumped while all margins stay
    positive, and only steps whose sensors may be inside the band are read exactly. The linear values
    and margins only select what to read, with a margin far above their rounding error.

    Returns (steps, exits). A forward step that reads < d at m >= cont_from, followed by a CA step (the
    robot moves on: command unchanged) that reads all four front sensors > d, is taken inside the window
    when both lie before its last step: the robot is back in RW at m + 2 with the walk counters
    untouched, and the window goes on; `exits` counts these (each is two steps without walk logic).
    cont_from >= k (the stepped kernel) never does."""
    eps = 1e-9
    if not can_skip:
        # d + noise bound exceeds the range: an empty reading (range + noise) may read < d, so every
        # front sensor is inside the band at every step
        thr_m = math.inf
    wall = min(min(x, y), min(size_m - x, size_m - y)) - eps
    if wall >= clear_m + (step_m * k if moving else 0.0) and can_skip:
        return k, 0  # the centre stays farther than the front sensors' reach from every wall
    thr_f = thr_m + 1e-9
    m = 0
    n_exit = 0  # CA steps that went straight back to RW (forward windows from step cont_from on)
    if blocked:  # standing still against a wall, heading fixed: the same exact readings at every step
        need = _front_in_band(layout, x, y, c, s, size_m, thr_f)
        if need == 0:
            return k, 0
        while m < k:
            if _triggers(layout, need, x, y, c, s, size_m, range_mm, noise_mm,
                         rng.step_key(noise_key_i, t_first + m), d_mm, band_mm):
                return m, 0
            m += 1
        return k, 0
    if moving:
        # per sensor and axis: wall distance along the ray at the first step, and its loss per step
        d00 = d01 = d10 = d11 = d20 = d21 = d30 = d31 = math.inf
        r00 = r01 = r10 = r11 = r20 = r21 = r30 = r31 = 0.0
        for q in range(4):
            ox, oy, ux, uy = sensor_ray(layout, q, x, y, c, s)
            dx_ = math.inf
            rx_ = 0.0
            dy_ = math.inf
            ry_ = 0.0
            if ux != 0.0:
                dx_ = (size_m - ox) / ux if ux > 0.0 else -ox / ux
                rx_ = vx / ux
            if uy != 0.0:
                dy_ = (size_m - oy) / uy if uy > 0.0 else -oy / uy
                ry_ = vy / uy
            if q == 0:
                d00, r00, d01, r01 = dx_, rx_, dy_, ry_
            elif q == 1:
                d10, r10, d11, r11 = dx_, rx_, dy_, ry_
            elif q == 2:
                d20, r20, d21, r21 = dx_, rx_, dy_, ry_
            else:
                d30, r30, d31, r31 = dx_, rx_, dy_, ry_
        la0, ha0 = _band_steps(d00, r00, thr_f, k)
        lb0, hb0 = _band_steps(d01, r01, thr_f, k)
        la1, ha1 = _band_steps(d10, r10, thr_f, k)
        lb1, hb1 = _band_steps(d11, r11, thr_f, k)
        la2, ha2 = _band_steps(d20, r20, thr_f, k)
        lb2, hb2 = _band_steps(d21, r21, thr_f, k)
        la3, ha3 = _band_steps(d30, r30, thr_f, k)
        lb3, hb3 = _band_steps(d31, r31, thr_f, k)
        while m < k:
            # the sensors that may be in the band at step m, and the next step at which that set may change
            need = 0
            end = k
            need, end = _band_at(m, la0, ha0, 1, need, end)
            need, end = _band_at(m, lb0, hb0, 1, need, end)
            need, end = _band_at(m, la1, ha1, 2, need, end)
            need, end = _band_at(m, lb1, hb1, 2, need, end)
            need, end = _band_at(m, la2, ha2, 4, need, end)
            need, end = _band_at(m, lb2, hb2, 4, need, end)
            need, end = _band_at(m, la3, ha3, 8, need, end)
            need, end = _band_at(m, lb3, hb3, 8, need, end)
            if need == 0:  # no sensor in the band: jump to the first step at which one may enter it
                m = end
                continue
            # steps m .. end - 1 inside the band: does an in-band sensor read < d? The linear wall distance
            # decides unless the noisy reading lies within 1e-6 mm of d (its error is below 1e-10 mm); there
            # the exact reading (the stepped kernel's arithmetic) does
            hit = end
            if need & (need - 1) == 0:  # one sensor (most steps): its own tight loop
                q = 0 if need == 1 else (1 if need == 2 else (2 if need == 4 else 3))
                if q == 0:
                    da, ra, db, rb = d00, r00, d01, r01
                elif q == 1:
                    da, ra, db, rb = d10, r10, d11, r11
                elif q == 2:
                    da, ra, db, rb = d20, r20, d21, r21
                else:
                    da, ra, db, rb = d30, r30, d31, r31
                for mm in range(m, end):
                    if _band_reads_below(layout, q, mm, da, ra, db, rb, rng.step_key(noise_key_i, t_first + mm),
                                         seg_x_i, seg_y_i, seg_k_i, vx, vy, c, s, size_m, d_mm, noise_mm, range_mm):
                        hit = mm
                        break
            else:
                for mm in range(m, end):
                    step_k = rng.step_key(noise_key_i, t_first + mm)
                    found = False
                    for q in range(4):
                        if need & (1 << q) == 0:
                            continue
                        if q == 0:
                            da, ra, db, rb = d00, r00, d01, r01
                        elif q == 1:
                            da, ra, db, rb = d10, r10, d11, r11
                        elif q == 2:
                            da, ra, db, rb = d20, r20, d21, r21
                        else:
                            da, ra, db, rb = d30, r30, d31, r31
                        if _band_reads_below(layout, q, mm, da, ra, db, rb, step_k, seg_x_i, seg_y_i, seg_k_i, vx,
                                             vy, c, s, size_m, d_mm, noise_mm, range_mm):
                            found = True
                            break
                    if found:
                        hit = mm
                        break
            if hit == end:
                m = end
                continue
            m = hit
            # step m goes to CA with the command unchanged (the robot moves on). If step m + 1 (CA, moving on
            # too) reads all four front sensors > d, the robot is back in RW at step m + 2 with its walk counters
            # untouched: the window goes on (both steps are inside it: its neighbour and wall bounds hold, and
            # the observation tick, at most at step k - 1, comes later)
            m1 = m + 1
            if m < cont_from or m1 + 1 >= k:
                return m, n_exit
            step_k = rng.step_key(noise_key_i, t_first + m1)
            stays = False
            for q in range(4):
                if q == 0:
                    da, ra, db, rb = d00, r00, d01, r01
                elif q == 1:
                    da, ra, db, rb = d10, r10, d11, r11
                elif q == 2:
                    da, ra, db, rb = d20, r20, d21, r21
                else:
                    da, ra, db, rb = d30, r30, d31, r31
                lin = min(da - m1 * ra, db - m1 * rb)
                if lin >= thr_f:
                    continue  # reads >= d + band: > d whatever the noise
                z = rng.sensor_normal(step_k, q) if noise_mm > 0.0 else 0.0
                r_lin = noisy_reading_mm(min(lin * 1000.0, range_mm), noise_mm, z, range_mm)
                if r_lin > d_mm + 1e-6:
                    continue
                if r_lin < d_mm - 1e-6:
                    stays = True
                    break
                xm = seg_x_i + (seg_k_i + m1) * vx
                ym = seg_y_i + (seg_k_i + m1) * vy
                if not (noisy_reading_mm(wall_reading_mm(layout, q, xm, ym, c, s, size_m, range_mm), noise_mm, z,
                                         range_mm) > d_mm):
                    stays = True
                    break
            if stays:
                return m, n_exit
            n_exit += 1
            m += 2
        return k, n_exit
    # spin: the margin of a sensor to a wall (distance to it minus thr along the ray; < 0 in the band)
    # changes per step by at most (origin offset + thr) * dtheta, so steps are jumped while every margin
    # stays positive; steps that may be in the band are read exactly
    thr_s = thr_m + 1e-7
    off = 0.0
    for q in range(4):
        off = max(off, math.sqrt(layout[q, 0] * layout[q, 0] + layout[q, 1] * layout[q, 1]))
    rate = (off + thr_s) * dtheta * (1.0 + 1e-6) + 1e-12
    ca = c
    sa = s
    while m < k:
        margin, hit = _spin_margin_reads(layout, x, y, ca, sa, size_m, thr_s, range_mm, noise_mm, noise_key_i,
                                         t_first + m, d_mm, band_mm)
        if hit:
            return m, 0
        if margin >= 0.0:
            m += whole_steps(margin / rate) + 1
        else:
            m += 1
        if m < k:  # the heading at step m, exactly as the stepped kernel has it
            ca, sa = spin_cos_sin(seg_c_i, seg_s_i, seg_k_i + m, cmd_i == LEFT, spin_tab, dtheta)
    return k, 0


@njit(cache=True, _nrt=False)
def trivial_steps(i, st, cmd_i, fwd_i, turn_i, turn_cmd_i, pause_i, phase_i, tau, c, s, vx, vy, xs, ys,
                  layout, size_m, radius_m, step_m, thr_m, clear_m, can_skip,
                  seg_x_i, seg_y_i, seg_c_i, seg_s_i, seg_k_i, dtheta, spin_tab, noise_key_i, t_first, d_mm, noise_mm,
                  band_mm, range_mm):
    """How many steps from robot i's current step t_first on are trivial for it, whatever the others do.

    Trivial: PAUSE counting down with the wheels stopped; or RW with no observation tick, driving on
    in an unchanged forward or spin segment, never blocked and not reading < d. Other robots are
    bounded by the centre gap closing at most one step length per step for each robot, so inside the
    window only walls can be read (`wall_trivial_steps`). thr_m = (d + noise bound) in m,
    clear_m = thr_m + front sensor offset. Scalars of robot i are passed by value: array arguments
    cost reference counting on every call."""
    if st == PAUSE:
        return pause_i if cmd_i == STOP else 0
    if st != RW or not can_skip:
        return 0
    k = rw_window(cmd_i, fwd_i, turn_i, turn_cmd_i, phase_i, tau)
    moving = fwd_i > 0
    eps = 1e-9
    x = xs[i]
    y = ys[i]
    if moving:
        k = _centre_limit(k, x, y, vx, vy, size_m, radius_m, eps)
    if k <= 0:
        return 0
    gap_m = clear_m + radius_m + eps
    closing = 2.0 * step_m if moving else step_m
    for j in range(xs.shape[0]):
        if j == i:
            continue
        dx = x - xs[j]
        dy = y - ys[j]
        reach = gap_m + closing * k
        d2 = dx * dx + dy * dy
        if d2 > reach * reach:
            continue  # cannot constrain this window
        gap = math.sqrt(d2) - gap_m
        if gap < 0.0:
            return 0
        k = min(k, whole_steps(gap / closing) + 1)
    return wall_trivial_steps(k, moving, False, x, y, c, s, vx, vy, cmd_i, layout, size_m, step_m, thr_m, clear_m,
                              seg_x_i, seg_y_i, seg_c_i, seg_s_i, seg_k_i, dtheta, spin_tab, noise_key_i, t_first,
                              d_mm, noise_mm, band_mm, range_mm, True, k)[0]
