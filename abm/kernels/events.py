"""The asynchronous event kernel: every robot keeps its own clock and runs ahead alone (issue 7).

The time-stepped kernel (abm.kernels.stepped) advances all robots together, one 8 ms step at a time. Here
each robot has a clock (the next step it will execute) and runs as far as it can on its own,
skipping trivial stretches in closed form (`kernel.trivial_steps` logic: pauses, straight drives and
spins that cannot read < d, with in-band noise checked per step on walls only). Robots interact
through three channels, and each is made exact:

- Sensing and contact. A robot executing step t needs the start-of-step pose at t of every robot
  within its reach (front sensors in RW, the full 150 mm range in CA, contact when moving; nothing
  in PAUSE/OBS/SEND/PULL/CHECK). A robot whose clock is past t has that pose in its history ring;
  one at t has it as its current pose (and, if its index is lower, must move first: contact order);
  one behind t may be anywhere within one step length per step of its current pose, and must be
  provably out of reach, or the robot waits.
- Messages (latency L): a PULL at step t waits until every other robot has executed step t - L,
  so every message it may consume has been sent. Sends are kept per step and reach the robots in
  range at send time (their pose histories) once every robot is past that step (abm.kernels.radio); a
  message not yet due at its receiver's clock waits in that robot's ring of pending deliveries.
- Series samples: a robot records its own state as its clock reaches a sample step (its run stops
  there only to record it); covered tiles come from each tile's first observation step, the beliefs
  from `betainc_many` at the end. Recorded readings need everyone's pose: then every robot waits at
  the sample step and the sample is taken when all are there.
- Strategies (abm.strategies.interface): their hooks run at the robot's own steps. A timed strategy's
  events are events of the robot's clock (timer_next bounds every closed-form stretch); a robot's timer
  and its PULL at step t wait until every message deliverable by t has been received. A strategy that
  hears each message gets them at absorption, in (delivery step, sender, sequence) order, once every
  robot's clock has reached their delivery step (so its state is the one of that step).

The scheduler always resumes the robot with the lowest clock (lowest index on ties), which can
always execute its next step, so the run makes progress. Large swarms (dims[D_CELL_MIN] robots on)
keep the clocks in a heap (abm.kernels.schedule) and the current positions in a cell list (abm.kernels.cells): every
clock stays within CELLS_HISTORY steps of the lowest, so the robots that can matter to a robot's run
are those near it, and a step costs the same at any swarm size. Results are bit-identical to the
stepped kernel (tests/test_kernels.py); the time-stepped kernel remains the reference. Message logs
run on `kernel.simulate_run`'s synchronous event mode.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, uint64

from abm.kernels import rng
from abm.kernels.betainc import betainc_many
from abm.kernels.fsm import tile_of
from abm.kernels.controller import BACKWARD, FORWARD, LEFT, NO_SELF, RIGHT, SIDE_NONE, STOP, ca_transition, front_below_d, front_clear
from abm.kernels.stepped import (
    CA,
    CF_ALPHA0,
    CF_BETA0,
    CF_D_MM,
    CF_P_C,
    CF_THETA,
    CI_FEEDBACK,
    CI_H,
    CI_S,
    CI_TAU,
    D_CELL_MIN,
    D_CHANGE_STEP,
    D_CHUNKS,
    D_DEC_CAP,
    D_EACH,
    D_LATENCY,
    D_MSG_CAP,
    D_N,
    D_PAUSE,
    D_READINGS,
    D_RULE_FLOATS,
    D_RULE_INTS,
    D_SERIES_EVERY,
    D_STEPS,
    D_TILES,
    D_TIMED,
    D_TURN_MAX,
    OBS,
    P_COMM_RANGE,
    P_DROP,
    P_DTHETA,
    P_FLIP,
    P_FRONT_OFF,
    P_NOISE_MM,
    P_RADIUS,
    P_RANGE_MM,
    P_SIZE,
    P_STEP,
    P_TILE,
    PAUSE,
    PULL,
    R_CA_LONGEST,
    R_CA_STEPS,
    R_CONSUMED,
    R_FINAL,
    R_FIRST,
    R_FIRST_STEP,
    R_LAST_STEP,
    R_STEPPED,
    RW,
    SEND,
    SPIN_TABLE_STEPS,
    _centre_limit,
    _read,
    check,
    fault_roles,
    front_body_gap_m,
    observe,
    simulate_run,
    spin_cos_sin,
    spin_table,
    walk_redraw,
    wall_trivial_steps,
    whole_steps,
    write_outputs,
)
from abm.kernels import cells as CL
from abm.kernels import schedule as HEAP
from abm.kernels.radio import absorb_sends, absorb_totals, bucket_send, deliveries_from_totals, inbox_at_pull
from abm.kernels.sensing import exact_reading_mm, noisy_reading_mm
from abm.kernels.threads import deal
from abm.strategies.interface import NEVER, NO_MESSAGE

CELLS_HISTORY = 128  # history_length with a cell list
NON_NEGATIVE = 0x7FFFFFFFFFFFFFFF  # an index & this is known non-negative: no wraparound where it indexes


@njit(cache=True)
def history_length(n, cells):
    """Steps of pose history kept per robot (a power of two): how far a robot may run ahead of the slowest.
    With a cell list it also bounds how far a robot strays from the position the cell list knows (one step
    length per step), and so the neighbour search radius: short there."""
    if cells:
        return CELLS_HISTORY
    return 4096 if n <= 64 else 1024


@njit(cache=True, inline="always")
def fill_still(hxf, hyf, i, t, k, hmask, x, y):
    """History of robot i for steps t .. t + k - 1: standing at (x, y). hxf, hyf are the history rings
    flattened (robot i's ring starts at i * (hmask + 1)); two contiguous runs with every value in a local and
    unsigned indices (no negative-index wraparound), so the compiler stores whole vector registers."""
    h_len = hmask + 1
    a = t & hmask
    n1 = min(k, h_len - a)
    o = uint64(i * h_len + a)
    for m in range(n1):
        hxf[o + uint64(m)] = x
        hyf[o + uint64(m)] = y
    o = uint64(i * h_len)
    for m in range(k - n1):
        hxf[o + uint64(m)] = x
        hyf[o + uint64(m)] = y


@njit(cache=True, inline="always")
def fill_line(hxf, hyf, i, t, k, hmask, x0, y0, k0, dx, dy):
    """History of robot i for steps t .. t + k - 1 of a forward segment: x0 + (k0 + m) * dx (the arithmetic
    of the step itself), written as `fill_still` does."""
    h_len = hmask + 1
    a = t & hmask
    n1 = min(k, h_len - a)
    o = uint64(i * h_len + a)
    for m in range(n1):
        hxf[o + uint64(m)] = x0 + (k0 + m) * dx
        hyf[o + uint64(m)] = y0 + (k0 + m) * dy
    o = uint64(i * h_len)
    for m in range(k - n1):
        hxf[o + uint64(m)] = x0 + (k0 + n1 + m) * dx
        hyf[o + uint64(m)] = y0 + (k0 + n1 + m) * dy


@njit(cache=True, inline="always")
def _pose_at(i, t, ct, xs, ys, hx, hy, hmask, step_m):
    """Robot i's position at the start of step t as far as it is known, and how far it may be from it:
    from the history if its clock ct is past t, else its current position, one step length per step of lag."""
    if ct > t:
        return hx[i, t & hmask], hy[i, t & hmask], 0.0
    return xs[i], ys[i], step_m * (t - ct)


@njit(cache=True, _nrt=False)
def _is_member(i, members, m):
    for q in range(m):
        if members[q] == i:
            return True
    return False


@njit(cache=True, inline="always")
def _candidate(cand, q, cells):
    """Candidate q of the running robot: cand[q] with a cell list, else robot q. Masked non-negative (robot
    indices are), which lets the compiler drop the negative-index wraparound where it sees the mask (object
    code of the event kernel: 213 instructions and 154 stack loads fewer, with the two masks below)."""
    i = cand[q] if cells else q
    return i & NON_NEGATIVE


@njit(cache=True, _nrt=False)
def static_cluster_steps(j, t, limit, clock, xs, ys, cos_th, sin_th, fsm, cmd, fwd, phase, pause_ctr, tau,
                         seg_x, seg_y, seg_dx, seg_dy, seg_k, hx, hy, hmask, noise_key, layout, size_m, radius_m,
                         step_m, range_mm, noise_mm, d_mm, band_mm, reach, members, mx, my, cand, cells, m_cand, r_member):
    """Robots pressed against each other stand still: how many steps from t can the cluster around
    robot j (robots within `reach` of a member, all at clock t) skip in closed form?

    Every member must stand still for the whole window: PAUSE with the wheels stopped, or RW driving
    forward into a wall or a member (a move that does not happen, and keeps not happening while
    nobody moves), with no observation tick and its forward count left. Each RW member's front
    readings are then fixed (walls and the other members' bodies) and only its counter-based noise
    changes from step to step. Every other robot must stay out of reach (one step length per step,
    plus how far its clock lags). Only robot j's candidates may matter (cand[:m_cand] with
    a cell list, else all m_cand = n robots), as long
    as every member lies within r_member of robot j: a cluster that reaches further is not skipped.
    Returns (steps, members); members[:m] are written."""
    min_d2 = 4.0 * radius_m * radius_m
    cap = members.shape[0]
    members[0] = j
    m = np.int64(1)  # not Literal[int](1): callees compiled once (numba_cache)
    head = 0
    while head < m:
        a = members[head]
        head += 1
        for c in range(m_cand):
            i = _candidate(cand, c, cells)
            if i == j:
                continue
            if _is_member(i, members, m):
                continue
            ct = clock[i]
            px, py, lag_m = _pose_at(i, t, ct, xs, ys, hx, hy, hmask, step_m)
            dx = px - xs[a]
            dy = py - ys[a]
            if dx * dx + dy * dy < (reach + lag_m) * (reach + lag_m):
                if ct != t or m == cap:
                    return 0, m
                if (xs[i] - xs[j]) * (xs[i] - xs[j]) + (ys[i] - ys[j]) * (ys[i] - ys[j]) > r_member * r_member:
                    return 0, m
                members[m] = i
                m += 1
    for q in range(m):
        mx[q] = xs[members[q]]
        my[q] = ys[members[q]]
    lo = radius_m
    hi = size_m - radius_m
    k = limit - t
    for q in range(m):
        i = members[q]
        if fsm[i] == PAUSE and cmd[i] == STOP:
            k = min(k, pause_ctr[i])
        elif fsm[i] == RW and cmd[i] == FORWARD and fwd[i] > 0 and phase[i] != 0:
            k = min(k, min(tau - phase[i], fwd[i]))
            kk = seg_k[i] + 1
            nx = seg_x[i] + kk * seg_dx[i]
            ny = seg_y[i] + kk * seg_dy[i]
            blocked = not (lo <= nx <= hi and lo <= ny <= hi)
            if not blocked:
                for p in range(m):
                    if p != q and (nx - mx[p]) * (nx - mx[p]) + (ny - my[p]) * (ny - my[p]) < min_d2:
                        blocked = True
                        break
            if not blocked:
                return 0, m
        else:
            return 0, m
        if k <= 0:
            return 0, m
    if m == 1:
        return 0, m  # alone: the single-robot skip covers it
    for q in range(m):
        a = members[q]
        for c in range(m_cand):
            i = _candidate(cand, c, cells)
            if i == j:
                continue
            if _is_member(i, members, m):
                continue
            ct = clock[i]
            px, py, lag_m = _pose_at(i, t, ct, xs, ys, hx, hy, hmask, step_m)
            dx = px - xs[a]
            dy = py - ys[a]
            gap = math.sqrt(dx * dx + dy * dy) - lag_m - reach
            if gap < 0.0:
                return 0, m
            k = min(k, whole_steps(gap / step_m) + 1)
    for q in range(m):
        i = members[q]
        if fsm[i] != RW:
            continue
        for sn in range(4):
            e = exact_reading_mm(layout, sn, xs[i], ys[i], cos_th[i], sin_th[i], size_m, mx, my, m, q,
                                 radius_m, range_mm)
            if e - band_mm >= d_mm:
                continue
            if e + band_mm < d_mm or noise_mm == 0.0:
                if e < d_mm or e + band_mm < d_mm:
                    return 0, m
                continue
            for step in range(k):
                sk = rng.step_key(noise_key[i], t + step)
                if noisy_reading_mm(e, noise_mm, rng.sensor_normal(sk, sn), range_mm) < d_mm:
                    k = step
                    break
            if k <= 0:
                return 0, m
    return k, m


@njit(cache=True, _nrt=False)
def _sample(i, r, xs, ys, ths, fsm, decision, pulled_a, pulled_b, n_pairs, pair_of, pair_a, pair_b, ser_pair,
            ser_pose, ser_state, ser_dec):
    """Series sample r of robot i: its state at the start of the sample step; its belief's posterior is noted
    (see ser_pair). Returns the number of posteriors noted."""
    ser_pose[r, i, 0] = xs[i]
    ser_pose[r, i, 1] = ys[i]
    ser_pose[r, i, 2] = ths[i]
    if pair_of[i] < 0:
        pair_a[n_pairs] = pulled_a[i]
        pair_b[n_pairs] = pulled_b[i]
        pair_of[i] = n_pairs
        n_pairs += 1
    ser_pair[r, i] = pair_of[i]
    ser_state[r, i] = fsm[i]
    ser_dec[r, i] = decision[i]
    return n_pairs


@njit(cache=True, _nrt=False)
def _sample_due(i, every, n_rec, no_sample, nxt_s, xs, ys, ths, fsm, decision, pulled_a, pulled_b, n_pairs, pair_of,
                pair_a, pair_b, ser_pair, ser_pose, ser_state, ser_dec):
    """Robot i's sample at its next sample step nxt_s[i] (where its clock stands), then the step after it
    (no_sample once the series is full). Returns the number of posteriors noted. (A call, as `_sample`: inlined,
    its fifteen array parameters were 30 atomic reference-count operations per sample; `abm.kernels.stepped`.)"""
    r = nxt_s[i] // every
    n_pairs = _sample(i, r, xs, ys, ths, fsm, decision, pulled_a, pulled_b, n_pairs, pair_of, pair_a, pair_b,
                      ser_pair, ser_pose, ser_state, ser_dec)
    nxt_s[i] = nxt_s[i] + every if r + 1 < n_rec else no_sample
    return n_pairs


@njit(cache=True, inline="always")
def _first_obs(first_obs, tile, step):
    if step < first_obs[tile]:
        first_obs[tile] = step


@njit(cache=True)
def covered_series(first_obs, every, no_obs, ser_cov):
    """ser_cov[r]: the tiles first observed before sample step r * every (in any robot's order of execution)."""
    n_rec = ser_cov.shape[0]
    ser_cov[:] = 0
    for tile in range(first_obs.shape[0]):
        r0 = first_obs[tile] // every + 1
        if first_obs[tile] < no_obs and r0 < n_rec:
            ser_cov[r0] += 1
    for r in range(1, n_rec):
        ser_cov[r] += ser_cov[r - 1]


@njit(cache=True, nogil=True)
def simulate_run_async(white, x0, y0, th0, run_key, ci, cf, phys, dims, layout, correct,
                       out_ri, out_rf, dec_step, dec_val, ser_pose, ser_belief, ser_state, ser_dec,
                       ser_cov, ser_read, msg_log, msg_count, hx, hy, b_sender, b_seq, b_val, rule, pi, pf, faults,
                       lie, white_new, correct_new):
    """One run (no message log); same outputs as `kernel.simulate_run` (`rule`, pi, pf: the strategy's hooks and
    packed parameters; faults, lie and a surface change, white_new and correct_new from step dims[D_CHANGE_STEP] on,
    as there). A change needs no event of its own: nothing a robot skips in closed form reads the surface or the
    truth, and each observation and Byzantine broadcast reads them at its own step (docs/change.md).
    hx, hy [n, h_len] and b_sender, b_seq, b_val [h_len, n] (h_len = history_length) are scratch (`workspace`):
    their contents on entry do not matter (nothing is read before this run writes it).

    Map (lines of this file). The loop is written out, not split into a function per phase: the per-step code
    factored into shared inlined helpers measured 10-20 % slower here (abm.kernels.stepped's docstring), and a
    call per phase would pass some forty arrays (reference counts: abm.kernels.stepped).
       395       constants and reaches: sensing skip bounds, r_contact, r_rw, r_ca, r_alone
       443       per-robot state: poses, motion segments, FSM counters, Beta posteriors, decisions, keys
       500       the strategy's state (si, sf), its keys, timer_next / timer_wait, init hook
       520       clocks, pose history rings, per-step send buckets, neighbour buffers
       540       series samples (per robot, or a barrier when readings are recorded)
       555       large swarms: cell list, clock heap, candidate radius; radio rings and running totals
       591       scheduler loop: the robot j with the lowest clock
       602         sends of steps every robot has passed enter the inboxes (or the hearing rule's receive)
       640         how far robot j may run: history, barrier sample, its next sample
       649         the robots that may matter to it (all, or the cell list's)
       655       robot j's run, until it must wait:
       674         its timed event (the strategy's timer; waits for messages where timer_wait says so)
       696         the observation cycle (PAUSE, OBS, SEND) in one go
       730         closed-form walk and pause stretches: the segment, neighbours out of reach, walls
                       (skip.wall_trivial_steps), a step into CA at the end
       854         the stretch applied: history, pose, walk counters, phase, clock
       929         robots pressed together stand still together (static_cluster_steps)
       992         one step taken alone: waits (PULL), the neighbours it senses or touches, alone_until
      1074         its FSM transition (RW, CA, PAUSE, OBS: observe hook, SEND: message hook, PULL: pull hook,
                       CHECK)
      1156         its move, contact against the neighbours' poses
      1192       the end: a hearing rule's last sends, the last samples, covered tiles, beliefs, outputs"""
    n = dims[D_N]
    n_tiles = dims[D_TILES]
    n_steps = dims[D_STEPS]
    turn_max = dims[D_TURN_MAX]
    pause_steps = dims[D_PAUSE]
    every = dims[D_SERIES_EVERY]
    dec_cap = dims[D_DEC_CAP]
    latency = dims[D_LATENCY]
    record_readings = dims[D_READINGS] != 0
    tau = ci[CI_TAU]
    s_max = ci[CI_S]
    h = ci[CI_H]
    feedback = ci[CI_FEEDBACK]
    d_mm = cf[CF_D_MM]
    p_c = cf[CF_P_C]
    theta = cf[CF_THETA]
    size_m = phys[P_SIZE]
    radius_m = phys[P_RADIUS]
    step_m = phys[P_STEP]
    dtheta = phys[P_DTHETA]
    tile_m = phys[P_TILE]
    drop_p = phys[P_DROP]
    comm_range = phys[P_COMM_RANGE]
    flip_p = phys[P_FLIP]
    noise_mm = phys[P_NOISE_MM]
    range_mm = phys[P_RANGE_MM]
    front_off = phys[P_FRONT_OFF]
    lo = radius_m
    hi = size_m - radius_m
    band_mm = noise_mm * rng.Z_MAX + 1e-6
    can_skip = range_mm - band_mm >= d_mm
    clear_m = (d_mm + band_mm) / 1000.0 + front_off + 1e-9
    clear_robot2 = (clear_m + radius_m) * (clear_m + radius_m)
    min_d2 = 4.0 * radius_m * radius_m
    thr_m = (d_mm + band_mm + 1e-6) / 1000.0
    eps = 1e-9
    # reach (centre to centre) beyond which another robot cannot change this robot's step
    off_all = 0.0
    for k in range(layout.shape[0]):
        off_all = max(off_all, math.sqrt(layout[k, 0] * layout[k, 0] + layout[k, 1] * layout[k, 1]))
    r_contact = 2.0 * radius_m + 2.0 * step_m + 1e-6
    r_rw = max(clear_m + radius_m, r_contact) + 1e-6
    r_ca = max(range_mm / 1000.0 + off_all + radius_m, r_contact) + 1e-6
    gap_m = clear_m + radius_m + eps
    # "alone": no other robot within r_alone (+ its lag) of robot j, so no sensing, contact or window check of
    # robot j can involve one: covers every reach above with a margin of a step
    r_alone = max(max(r_ca, r_rw), gap_m + 2.0 * step_m) + 1e-6

    xs = x0.copy()
    ys = y0.copy()
    ths = th0.copy()
    cos_th = np.cos(th0)
    sin_th = np.sin(th0)
    for i in range(n):
        cos_th[i] = math.cos(ths[i])
        sin_th[i] = math.sin(ths[i])
    phase = np.zeros(n, np.int64)
    for i in range(n):
        phase[i] = i % tau
    cmd = np.zeros(n, np.int64)
    seg_x = x0.copy()
    seg_y = y0.copy()
    seg_th = th0.copy()
    seg_c = cos_th.copy()  # direction at the segment start: spin headings rotate it (kernel.spin_cos_sin)
    seg_s = sin_th.copy()
    spin_tab = spin_table(dtheta, SPIN_TABLE_STEPS)
    seg_dx = np.zeros(n)
    seg_dy = np.zeros(n)
    seg_k = np.zeros(n, np.int64)
    fsm = np.zeros(n, np.int64)
    fwd = np.zeros(n, np.int64)
    turn = np.zeros(n, np.int64)
    turn_cmd = np.full(n, LEFT, np.int64)
    pause_ctr = np.zeros(n, np.int64)
    draws = np.zeros(n, np.int64)
    alpha = np.full(n, cf[CF_ALPHA0])
    beta = np.full(n, cf[CF_BETA0])
    obs = np.zeros(n, np.int64)
    obs_start = np.zeros(n, np.int64)
    decision = np.full(n, -1, np.int64)
    last_colour = np.zeros(n, np.int64)
    inbox_white = np.zeros(n, np.int64)
    inbox_n = np.zeros(n, np.int64)
    ca_run = np.zeros(n, np.int64)
    win_fail = np.full(n, -1, np.int64)  # the step at which robot j's walk window last failed on a neighbour
    ri = np.zeros((n, out_ri.shape[1]), np.int64)
    ri[:, R_FINAL] = -1
    ri[:, R_FIRST] = -1
    ri[:, R_FIRST_STEP] = -1
    ri[:, R_LAST_STEP] = -1
    readings = np.zeros(layout.shape[0])
    side = np.full(n, SIDE_NONE, np.int64)
    pulled_a = np.full(n, cf[CF_ALPHA0])
    pulled_b = np.full(n, cf[CF_BETA0])
    sampled = np.zeros(n_tiles * n_tiles, np.bool_)
    covered = 0
    noise_key = np.empty(n, np.uint64)
    walk_key = np.empty(n, np.uint64)
    drop_key = np.empty(n, np.uint64)
    flip_key = np.empty(n, np.uint64)
    for i in range(n):
        noise_key[i] = rng.stream_key(run_key, rng.PURPOSE_NOISE, i)
        walk_key[i] = rng.stream_key(run_key, rng.PURPOSE_WALK, i)
        drop_key[i] = rng.stream_key(run_key, rng.PURPOSE_DROP, i)
        flip_key[i] = rng.stream_key(run_key, rng.PURPOSE_COLOUR, i)
    # the strategy: its state, stream keys and (timed strategies) next timed step per robot
    timed = dims[D_TIMED] != 0
    each = dims[D_EACH] != 0  # each delivered message to its receive hook (else inbox counts)
    strat_key = np.empty(n, np.uint64)
    for i in range(n):
        strat_key[i] = rng.stream_key(run_key, rng.PURPOSE_STRATEGY, i)
    rsi = np.zeros((n, max(1, dims[D_RULE_INTS])), np.int64)  # (its si, sf)
    rsf = np.zeros((n, max(1, dims[D_RULE_FLOATS])))
    strat_next = np.full(n, NEVER, np.int64)
    timer_wait = np.ones(n, np.int64)  # 1: robot i's next timed event waits for the messages due by its step
    rule.init(n, strat_key, rsi, rsf, pi, pf, decision, ri, dec_step, dec_val, strat_next, timer_wait)
    crash_at, stuck, liar = fault_roles(faults, n)  # faults (issue 29), as in the stepped kernel
    wrong = 1 - correct
    change_step = dims[D_CHANGE_STEP]  # a surface change (issue 29): white_new and correct_new from this step on
    wrong_new = 1 - correct_new
    # a hearing strategy's messages are absorbed once every clock is at their delivery step: a_lag steps later
    # than the inboxes' (whose deliveries may wait in `pend`)
    a_lag = latency - 1 if each else 0
    order = np.zeros(b_sender.shape[1], np.int64)  # a step's sends in sender order (radio.absorb_sends)

    # clocks, pose history (start-of-step positions) and per-step send buckets
    use_cells = n >= dims[D_CELL_MIN]
    h_len = history_length(n, use_cells)
    hmask = (h_len - 1) & NON_NEGATIVE  # (non-negative: slots t & hmask index without wraparound)
    hxf = hx.reshape(n * h_len)  # the same memory, flat: the history fills store contiguously
    hyf = hy.reshape(n * h_len)
    uh = uint64(h_len)  # flat index of (robot i, step t): i * h_len + (t & hmask), unsigned (no wraparound test)
    clock = np.zeros(n, np.int64)
    b_cnt = np.zeros(h_len, np.int64)  # (the buckets' entries beyond b_cnt are never read)
    absorbed = np.int64(0)  # sends of steps < absorbed are in the inboxes
    # neighbours of the executing robot: start-of-step poses (sensing) and contact poses
    nbx = np.zeros(n)
    nby = np.zeros(n)
    ncx = np.zeros(n)
    ncy = np.zeros(n)
    members = np.zeros(min(n, 8), np.int64)  # a cluster of robots standing still together
    mx_cl = np.zeros(min(n, 8))
    my_cl = np.zeros(min(n, 8))
    rec = np.int64(0)
    n_rec = ser_pose.shape[0]
    # series samples: each robot records its own state as its clock reaches a sample step (no robot waits for
    # the others), and a tile's first observation step gives the covered counts at the end. Recorded readings
    # need everyone's pose at the sample step: then every robot waits at the sample step instead (barrier)
    per_robot = every > 0 and not record_readings
    barrier = every > 0 and record_readings
    no_sample = n_steps + 1
    nxt_s = np.full(n, 0 if per_robot and n_rec > 0 else no_sample, np.int64)  # robot i's next sample step
    first_obs = np.full(n_tiles * n_tiles if per_robot else 0, no_sample, np.int64)  # a tile's first observation
    # the beliefs of the samples are computed at the end, side by side (betainc_many), once per PULL state:
    # sample (r, i) has the posterior pair_a, pair_b [ser_pair[r, i]]; pair_of[i] is robot i's (-1: a new one)
    ser_pair = np.zeros((n_rec, n), np.int64)
    pair_a = np.zeros(n_rec * n)
    pair_b = np.zeros(n_rec * n)
    pair_of = np.full(n, -1, np.int64)
    n_pairs = np.int64(0)
    # large swarms: a cell list of the current positions and a heap of the clocks. Every clock lies within
    # h_len steps of the lowest, so a robot stands at most h_len step lengths from where it stood at any step
    # its neighbours ask about, and robot j strays at most as far while it runs: the robots further than
    # r_cand from robot j when it resumes cannot matter to any test of its run (each reaches at most
    # 3 h_len step lengths beyond its radius; a cluster of robots standing still together may reach r_member)
    cand = np.zeros(n if use_cells else 0, np.int64)  # robot j's candidates: cand[:m_cand], or all n robots
    r_member = 2.0 * r_rw if use_cells else math.inf
    r_cand = max(max(r_alone, gap_m), max(r_ca, 3.0 * r_rw)) + 5.0 * h_len * step_m + 1e-6
    n_cells = 1
    cell_w = size_m
    if use_cells:
        n_cells, cell_w = CL.grid_shape(size_m, r_cand)
    c_head = np.full(n_cells * n_cells if use_cells else 0, -1, np.int64)
    c_nxt = np.full(n, -1, np.int64)
    c_prv = np.full(n, -1, np.int64)
    c_of = np.zeros(n, np.int64)
    rcv = np.zeros(n if use_cells else 0, np.int64)  # a broadcast's receivers found through the cell list
    if use_cells:
        CL.build(xs, ys, n, cell_w, n_cells, c_head, c_nxt, c_prv, c_of)
    heap = np.zeros(n, np.int64)
    hpos = np.zeros(n, np.int64)
    HEAP.heap_init(n, heap, hpos)
    # a broadcast's receivers: within range + slack_m of the sender by their current positions (each within
    # h_len + 1 step lengths of where it stood at the send), and the running robot's cell is where it
    # resumed (up to h_len step lengths back): the cells searched reach that much further
    slack_m = 2.0 * (h_len + 1) * step_m + 1e-9
    # radio latency > 1: deliveries not yet due at the receiver's clock wait in a ring of delivery steps
    l_ring = 1
    while l_ring < latency:
        l_ring *= 2
    pend = np.full((n if latency > 1 else 0, l_ring, 3), -1, np.int64)
    # the paper's radio: running totals instead of n - 1 inbox updates per message (radio.absorb_sends)
    tot = np.zeros(3, np.int64)
    totals = comm_range == math.inf and drop_p == 0.0 and latency == 1 and not each
    own = np.zeros((n if totals else 0, 5), np.int64)

    while True:
        # -- the robot with the lowest clock (lowest index on ties) can always execute its next step
        if use_cells:
            j = heap[0]
        else:
            j = 0
            for i in range(1, n):
                if clock[i] < clock[j]:
                    j = i
        j &= NON_NEGATIVE  # (non-negative, as _candidate's: no wraparound at robot j's many array accesses)
        c_min = clock[j]
        # sends of steps every robot has passed enter the inboxes
        upto = c_min - a_lag
        if absorbed < upto:
            pending = False  # most steps send nothing: no call (its fourteen array arguments are reference-counted)
            for q in range(absorbed, upto):
                if b_cnt[q & hmask] > 0:
                    pending = True
                    break
            if pending and totals:
                absorbed = absorb_totals(absorbed, upto, n_steps, hmask, b_cnt, b_sender, b_val, tot, own)
            elif pending:
                absorbed = absorb_sends(absorbed, upto, n, n_steps, hmask, b_cnt, b_sender, b_seq, b_val, drop_key,
                                        drop_p, inbox_white, inbox_n, ri, latency, comm_range, clock, xs, ys, hx, hy,
                                        cell_w, n_cells, c_head, c_nxt, slack_m, rcv, pend, tot, own, each, rule.receive,
                                        strat_key, rsi, rsf, pi, pf, order, crash_at)
            else:
                absorbed = upto
        if barrier and rec < n_rec and c_min == rec * every:
            for i in range(n):  # every robot waits at the sample step: all clocks are c_min
                n_pairs = _sample(i, rec, xs, ys, ths, fsm, decision, pulled_a, pulled_b, n_pairs, pair_of,
                                  pair_a, pair_b, ser_pair, ser_pose, ser_state, ser_dec)
                if record_readings:
                    c = cos_th[i]
                    s = sin_th[i]
                    sk = rng.step_key(noise_key[i], c_min)
                    for k in range(layout.shape[0]):
                        ser_read[rec, i, k] = _read(layout, k, i, xs[i], ys[i], c, s, xs, ys, phys, sk)
            ser_cov[rec] = covered
            rec += 1
        if c_min >= n_steps:
            break
        if use_cells:
            others_min = HEAP.second_min(n, n_steps, clock, heap)
        else:
            others_min = n_steps
            for i in range(n):
                if i != j and clock[i] < others_min:
                    others_min = clock[i]
        limit0 = min(n_steps, c_min + h_len - 1 - a_lag)  # history and send buckets stay valid until absorbed
        limit = limit0
        if barrier and rec < n_rec:
            limit = min(limit, rec * every)
        if per_robot:
            if nxt_s[j] < c_min:
                raise RuntimeError("a robot ran past its series sample (scheduler invariant)")
            limit = min(limit, nxt_s[j])  # (robot j records its sample at nxt_s[j] before it goes on)

        # the robots that may matter to robot j while it runs: all others, or those the cell list finds near it
        if use_cells:
            m_cand = CL.query(xs[j], ys[j], r_cand, j, xs, ys, cell_w, n_cells, c_head, c_nxt, cand)
        else:
            m_cand = n  # (robot j itself is skipped)

        # -- run robot j until it must wait for another
        first = True
        # robot j is alone (see r_alone) at every step <= alone_until: the others' clocks and poses stay fixed
        # while j runs, and each gap closes by at most two step lengths per step (j's move and i's)
        alone_until = -1
        while True:
            t = clock[j]
            if t == nxt_s[j]:
                n_pairs = _sample_due(j, every, n_rec, no_sample, nxt_s, xs, ys, ths, fsm, decision, pulled_a,
                                      pulled_b, n_pairs, pair_of, pair_a, pair_b, ser_pair, ser_pose, ser_state,
                                      ser_dec)
                limit = min(limit0, nxt_s[j])
            if t >= limit:
                break
            if t >= crash_at[j]:  # crashed (issue 29): it stands where it stopped, an obstacle, until the limit
                fill_still(hxf, hyf, j, t, limit - t, hmask, xs[j], ys[j])
                clock[j] = limit
                first = False
                continue
            if timed and t >= strat_next[j]:  # robot j's timed event at step t, before its step t (stepped kernel)
                if timer_wait[j] != 0:  # it must see every message deliverable by t (as a PULL, below)
                    if others_min < t - latency + 1 + a_lag:
                        break
                    if not totals and absorbed < min(t, others_min) - a_lag:
                        waiting = False
                        for q in range(absorbed, min(t, others_min) - a_lag):
                            waiting = waiting or b_cnt[q & hmask] > 0
                        if waiting:
                            break  # the next round absorbs them first
                        absorbed = min(t, others_min) - a_lag
                value = rule.timer(j, t, strat_key, rsi, rsf, pi, pf, decision, ri, dec_step, dec_val, strat_next,
                                   timer_wait)
                if strat_next[j] <= t:
                    strat_next[j] = t + 1
                if value != NO_MESSAGE and liar[j]:
                    value = lie(value, wrong if t < change_step else wrong_new)
                if value != NO_MESSAGE:
                    bucket_send(t & hmask, j, value, ri, b_cnt, b_sender, b_seq, b_val)
            # closed-form stretches end before robot j's next timed event and its crash
            lim = min(min(limit, strat_next[j]), crash_at[j])
            st = fsm[j]
            # the observation cycle in one go: the PAUSE steps (wheels stopped), OBS and SEND touch no sensor
            # and no other robot; the PULL after them waits for the others
            if st == PAUSE:
                n_cyc = pause_ctr[j] + 3
                if t + n_cyc <= lim:
                    if cmd[j] != STOP:
                        cmd[j] = STOP
                        seg_x[j] = xs[j]
                        seg_y[j] = ys[j]
                        seg_th[j] = ths[j]
                        seg_c[j] = cos_th[j]
                        seg_s[j] = sin_th[j]
                        seg_dx[j] = step_m * cos_th[j]
                        seg_dy[j] = step_m * sin_th[j]
                        seg_k[j] = 0
                    fill_still(hxf, hyf, j, t, n_cyc, hmask, xs[j], ys[j])
                    pause_ctr[j] = 0
                    covered += observe(j, t + n_cyc - 2, xs[j], ys[j], tile_m, n_tiles, white, white_new, change_step,
                                       flip_p, flip_key, ri, alpha, beta, obs, last_colour, sampled, stuck)
                    if per_robot:  # (the OBS step of the cycle)
                        _first_obs(first_obs, tile_of(xs[j], ys[j], tile_m, n_tiles), t + n_cyc - 2)
                    rule.observe(j, t + n_cyc - 2, last_colour[j], strat_key, rsi, rsf, pi, pf, decision)
                    value = rule.message(j, t + n_cyc - 1, last_colour[j], feedback, strat_key, rsi, rsf, pi, pf,
                                         decision)
                    if value != NO_MESSAGE and liar[j]:
                        value = lie(value, wrong if t + n_cyc - 1 < change_step else wrong_new)
                    if value != NO_MESSAGE:
                        bucket_send((t + n_cyc - 1) & hmask, j, value, ri, b_cnt, b_sender, b_seq, b_val)
                    fsm[j] = PULL
                    ca_run[j] = 0
                    phase[j] = (phase[j] + n_cyc) % tau
                    clock[j] = t + n_cyc
                    first = False
                    continue
            # trivial stretches in closed form
            k = 0
            n_exit = 0
            blocked = False
            trig = False
            if st == PAUSE and cmd[j] == STOP:
                k = pause_ctr[j]
            elif st == RW and win_fail[j] != t:  # (a window that failed on a neighbour is not retried at once)
                # the walk segment that steps t, t + 1, ... continue (or start: a new wheel command takes effect
                # at step t, from the current pose, exactly as the step itself would set it), up to and including
                # the step that redraws the counters (the command is unchanged that step) and the observation tick
                c_seg = cmd[j]
                f_j = fwd[j]
                tr_j = turn[j]
                k_seg = 0
                if f_j > 0:
                    c_seg = FORWARD
                    k_seg = f_j + 1 if tr_j == 0 else f_j
                elif tr_j > 0:
                    c_seg = turn_cmd[j]
                    k_seg = tr_j + 1
                elif c_seg == FORWARD or c_seg == LEFT or c_seg == RIGHT:
                    k_seg = 1
                new_seg = c_seg != cmd[j]
                if new_seg:
                    sx = xs[j]
                    sy = ys[j]
                    sth = ths[j]
                    sc = cos_th[j]
                    ss = sin_th[j]
                    sdx = step_m * cos_th[j]
                    sdy = step_m * sin_th[j]
                    sk = 0
                else:
                    sx = seg_x[j]
                    sy = seg_y[j]
                    sth = seg_th[j]
                    sc = seg_c[j]
                    ss = seg_s[j]
                    sdx = seg_dx[j]
                    sdy = seg_dy[j]
                    sk = seg_k[j]
                to_tick = (tau - phase[j]) % tau  # the observation tick is step t + to_tick
                k = min(k_seg, to_tick + 1)
                moving = c_seg == FORWARD
                if moving:
                    # a forward move that would leave the arena does not happen, now or at any later step of
                    # the segment (the target pose stays the same): the robot stands still
                    kk = sk + 1
                    nx = sx + kk * sdx
                    ny = sy + kk * sdy
                    if not (lo <= nx <= hi and lo <= ny <= hi):
                        blocked = True
                        moving = False
                    else:
                        k = _centre_limit(k, xs[j], ys[j], sdx, sdy, size_m, radius_m, eps)
                k = min(k, lim - t)
                if k > 0:
                    if t + k > alone_until:  # else no robot can come within reach of the window
                        for q in range(m_cand):
                            i = _candidate(cand, q, use_cells)
                            if i == j:
                                continue
                            ct = clock[i]
                            if ct > t:
                                px = hxf[uint64(i) * uh + uint64(t & hmask)]
                                py = hyf[uint64(i) * uh + uint64(t & hmask)]
                                lag_m = 0.0
                            else:
                                px = xs[i]
                                py = ys[i]
                                lag_m = step_m * (t - ct)
                            dx = px - xs[j]
                            dy = py - ys[j]
                            d2 = dx * dx + dy * dy
                            closing = 2.0 * step_m if moving else step_m
                            reach = gap_m + lag_m + closing * k
                            if d2 > reach * reach:
                                continue
                            # where the neighbour is matters: only the four front rays (cut at d + band) can see it
                            dist = math.sqrt(d2)
                            if not moving:  # the robot frame turns: a point at distance dist moves dist * dtheta
                                closing = step_m + (dist + step_m * k) * dtheta
                            lx = dx * cos_th[j] + dy * sin_th[j]
                            ly = dy * cos_th[j] - dx * sin_th[j]
                            gap = front_body_gap_m(lx, ly, layout, thr_m) - radius_m - eps - lag_m
                            if moving:  # and never blocked by it
                                gap = min(gap, dist - 2.0 * radius_m - step_m - eps - lag_m)
                            if gap < 0.0:
                                k = 0
                                win_fail[j] = t
                                break
                            k = min(k, whole_steps(gap / closing) + 1)
                    if k > 0:
                        k_in = k
                        # (in a forward window, a CA step that goes straight back to RW is taken inside it: from
                        # step 1 on if the window starts a new segment, whose command the step before does not have;
                        # computed before the call: a conditional among the arguments defeats numba's pruning of
                        # the reference counts around the call)
                        cont_from = 1 if new_seg else 0
                        # far from every wall (two windows in three): wall_trivial_steps' own first test, here (a call
                        # costs 40 ns: its thirty arguments)
                        far_m = min(min(xs[j], ys[j]), min(size_m - xs[j], size_m - ys[j])) - eps
                        if can_skip and far_m >= clear_m + (step_m * k if moving else 0.0):
                            n_exit = 0
                        else:
                            k, n_exit = wall_trivial_steps(k, moving, blocked, xs[j], ys[j], cos_th[j], sin_th[j], sdx,
                                                           sdy, c_seg, layout, size_m, step_m, thr_m, clear_m, sx, sy, sc,
                                                           ss, sk, dtheta, spin_tab, noise_key[j], t, d_mm, noise_mm,
                                                           band_mm, range_mm, can_skip, cont_from)
                        # step t + k reads < d (walls only: the neighbours are out of reach for all k_in steps), so
                        # it goes to CA with its wheel command unchanged: known here, unless that command is one
                        # the window did not bound (a new segment that never started, other than a stop)
                        trig = 0 <= k < k_in and (k > 0 or not new_seg or cmd[j] == STOP)
                if k > 0 and new_seg:
                    cmd[j] = c_seg
                    seg_x[j] = sx
                    seg_y[j] = sy
                    seg_th[j] = sth
                    seg_c[j] = sc
                    seg_s[j] = ss
                    seg_dx[j] = sdx
                    seg_dy[j] = sdy
                    seg_k[j] = 0
            k = min(k, lim - t)
            if k > 0 or trig:
                if k > 0:
                    if st == RW:
                        if cmd[j] == FORWARD and blocked:
                            fill_still(hxf, hyf, j, t, k, hmask, xs[j], ys[j])
                        elif cmd[j] == FORWARD:
                            fill_line(hxf, hyf, j, t, k, hmask, seg_x[j], seg_y[j], seg_k[j], seg_dx[j], seg_dy[j])
                            seg_k[j] += k
                            xs[j] = seg_x[j] + seg_k[j] * seg_dx[j]
                            ys[j] = seg_y[j] + seg_k[j] * seg_dy[j]
                        else:
                            fill_still(hxf, hyf, j, t, k, hmask, xs[j], ys[j])
                            seg_k[j] += k
                            if cmd[j] == LEFT:
                                ths[j] = seg_th[j] + seg_k[j] * dtheta
                            else:
                                ths[j] = seg_th[j] - seg_k[j] * dtheta
                            c_new, s_new = spin_cos_sin(seg_c[j], seg_s[j], seg_k[j], cmd[j] == LEFT, spin_tab, dtheta)
                            cos_th[j] = c_new
                            sin_th[j] = s_new
                        # the walk counters: the segment's steps, then (if reached) the step that redraws them; each
                        # CA step that went straight back to RW, and the step into it, leave them untouched
                        k_walk = k - 2 * n_exit
                        if n_exit > 0:
                            ri[j, R_STEPPED] += 2 * n_exit
                            ri[j, R_CA_STEPS] += n_exit
                            if ri[j, R_CA_LONGEST] < 1:
                                ri[j, R_CA_LONGEST] = 1
                        if fwd[j] > 0:
                            used = min(k_walk, fwd[j])
                            fwd[j] -= used
                        else:
                            used = min(k_walk, turn[j])
                            turn[j] -= used
                        if k_walk > used:
                            fwd[j], turn[j], turn_cmd[j] = walk_redraw(walk_key[j], draws[j], s_max, turn_max)
                            draws[j] += 1
                        if phase[j] == 0 or k > tau - phase[j]:  # the last step was the observation tick
                            fsm[j] = PAUSE
                            pause_ctr[j] = pause_steps
                    else:
                        fill_still(hxf, hyf, j, t, k, hmask, xs[j], ys[j])
                        pause_ctr[j] -= k
                    ca_run[j] = 0
                    phase[j] = (phase[j] + k) % tau
                    clock[j] = t + k
                if trig:  # the step into CA: no walk logic, no tick; the unchanged command moves the robot
                    t2 = t + k
                    hxf[uint64(j) * uh + uint64(t2 & hmask)] = xs[j]
                    hyf[uint64(j) * uh + uint64(t2 & hmask)] = ys[j]
                    ri[j, R_STEPPED] += 1
                    fsm[j] = CA
                    c = cmd[j]
                    if c == FORWARD and not blocked:
                        seg_k[j] += 1
                        xs[j] = seg_x[j] + seg_k[j] * seg_dx[j]
                        ys[j] = seg_y[j] + seg_k[j] * seg_dy[j]
                    elif c == LEFT or c == RIGHT:
                        seg_k[j] += 1
                        if c == LEFT:
                            ths[j] = seg_th[j] + seg_k[j] * dtheta
                        else:
                            ths[j] = seg_th[j] - seg_k[j] * dtheta
                        c_new, s_new = spin_cos_sin(seg_c[j], seg_s[j], seg_k[j], c == LEFT, spin_tab, dtheta)
                        cos_th[j] = c_new
                        sin_th[j] = s_new
                    ca_run[j] = 0
                    phase[j] += 1
                    if phase[j] == tau:
                        phase[j] = 0
                    clock[j] = t2 + 1
                first = False
                continue

            # robots pressed against each other stand still together
            if st == RW and cmd[j] == FORWARD and fwd[j] > 0 and phase[j] != 0:
                kk = seg_k[j] + 1
                nx = seg_x[j] + kk * seg_dx[j]
                ny = seg_y[j] + kk * seg_dy[j]
                touching = False
                for q in range(m_cand):
                    i = _candidate(cand, q, use_cells)
                    if i == j:
                        continue
                    if clock[i] == t and (nx - xs[i]) * (nx - xs[i]) + (ny - ys[i]) * (ny - ys[i]) < min_d2:
                        touching = True
                        break
                # what `static_cluster_steps` requires of robot j's own neighbours, checked before the call (a
                # call passes some thirty arrays): all at clock t, and each in a pause or a blocked-looking drive
                for q in range(m_cand):
                    if not touching:
                        break
                    i = _candidate(cand, q, use_cells)
                    if i == j:
                        continue
                    ct = clock[i]
                    if ct > t:
                        px = hxf[uint64(i) * uh + uint64(t & hmask)]
                        py = hyf[uint64(i) * uh + uint64(t & hmask)]
                        lag_m = 0.0
                    else:
                        px = xs[i]
                        py = ys[i]
                        lag_m = step_m * (t - ct)
                    dx = px - xs[j]
                    dy = py - ys[j]
                    if dx * dx + dy * dy < (r_rw + lag_m) * (r_rw + lag_m):
                        if ct != t or not ((fsm[i] == PAUSE and cmd[i] == STOP) or (
                                fsm[i] == RW and cmd[i] == FORWARD and fwd[i] > 0 and phase[i] != 0)):
                            touching = False
                if touching:
                    k, m_cl = static_cluster_steps(j, t, lim, clock, xs, ys, cos_th, sin_th, fsm, cmd, fwd, phase,
                                                   pause_ctr, tau, seg_x, seg_y, seg_dx, seg_dy, seg_k, hx, hy, hmask,
                                                   noise_key, layout, size_m, radius_m, step_m, range_mm, noise_mm,
                                                   d_mm, band_mm, r_rw, members, mx_cl, my_cl, cand, use_cells, m_cand, r_member)
                    for q in range(m_cl):  # no member's timed event inside the window either
                        k = min(k, min(strat_next[members[q]], crash_at[members[q]]) - t)
                    if k > 0:
                        for q in range(m_cl):
                            i = members[q]
                            if nxt_s[i] == t:  # (at clock t: then its next sample lies beyond t + k, as robot j's)
                                n_pairs = _sample_due(i, every, n_rec, no_sample, nxt_s, xs, ys, ths, fsm, decision,
                                                      pulled_a, pulled_b, n_pairs, pair_of, pair_a, pair_b, ser_pair,
                                                      ser_pose, ser_state, ser_dec)
                            fill_still(hxf, hyf, i, t, k, hmask, xs[i], ys[i])
                            if fsm[i] == RW:
                                fwd[i] -= k
                            else:
                                pause_ctr[i] -= k
                            ca_run[i] = 0
                            phase[i] = (phase[i] + k) % tau
                            clock[i] = t + k
                            if use_cells and i != j:
                                HEAP.sink(i, n, clock, heap, hpos)
                        first = False
                        continue

            # one step t of robot j: may it go, and which robots can it sense or touch?
            if st == PULL and others_min < t - latency + 1 + a_lag:
                break  # a robot has not sent all it may send before t - latency + 1 (deliverable by t)
            if st == PULL and not totals and absorbed < min(t, others_min) - a_lag:
                waiting = False
                for q in range(absorbed, min(t, others_min) - a_lag):
                    waiting = waiting or b_cnt[q & hmask] > 0
                if waiting:
                    break  # sends deliverable by t to absorb first: the next round starts with them (one call site)
                absorbed = min(t, others_min) - a_lag
            if st == RW:
                reach = r_rw
            elif st == CA:
                reach = r_ca
            else:
                reach = 0.0
            m_nb = np.int64(0)
            blocked = False
            if reach > 0.0 and t > alone_until:
                r2 = reach * reach
                for q in range(m_cand):
                    i = _candidate(cand, q, use_cells)
                    if i == j:
                        continue
                    ct = clock[i]
                    if ct > t:
                        px = hxf[uint64(i) * uh + uint64(t & hmask)]
                        py = hyf[uint64(i) * uh + uint64(t & hmask)]
                    else:
                        px = xs[i]
                        py = ys[i]
                    dx = xs[j] - px
                    dy = ys[j] - py
                    d2 = dx * dx + dy * dy
                    if ct < t:
                        lag_m = step_m * (t - ct)
                        if d2 <= (reach + lag_m) * (reach + lag_m):
                            blocked = True
                            break
                        continue
                    if d2 >= r2:
                        continue
                    if ct == t and i < j and d2 < r_contact * r_contact:
                        blocked = True  # i moves first in step t and could block robot j
                        break
                    nbx[m_nb] = px
                    nby[m_nb] = py
                    if i < j and ct > t:
                        if ct == t + 1:
                            ncx[m_nb] = xs[i]
                            ncy[m_nb] = ys[i]
                        else:
                            ncx[m_nb] = hx[i, (t + 1) & hmask]
                            ncy[m_nb] = hy[i, (t + 1) & hmask]
                    else:
                        ncx[m_nb] = px
                        ncy[m_nb] = py
                    m_nb += 1
                if m_nb == 0 and not blocked:
                    # how long robot j stays alone: gap_i = (distance - lag - r_alone) closes by <= 2 step_m a step
                    q_alone = limit - t
                    for q in range(m_cand):
                        i = _candidate(cand, q, use_cells)
                        if i == j:
                            continue
                        px, py, lag_m = _pose_at(i, t, clock[i], xs, ys, hx, hy, hmask, step_m)
                        dx = xs[j] - px
                        dy = ys[j] - py
                        g = math.sqrt(dx * dx + dy * dy) - lag_m - r_alone - eps
                        if g < 0.0:
                            q_alone = -1
                            break
                        q_alone = min(q_alone, whole_steps(g / (2.0 * step_m)))
                    alone_until = t + q_alone
            if blocked:
                if first:
                    raise RuntimeError("the lowest-clock robot could not step (scheduler invariant)")
                break
            first = False
            hxf[uint64(j) * uh + uint64(t & hmask)] = xs[j]
            hyf[uint64(j) * uh + uint64(t & hmask)] = ys[j]

            ri[j, R_STEPPED] += 1
            if st == CA:
                ca_run[j] += 1
                ri[j, R_CA_STEPS] += 1
                if ca_run[j] > ri[j, R_CA_LONGEST]:
                    ri[j, R_CA_LONGEST] = ca_run[j]
            else:
                ca_run[j] = 0
            new_cmd = cmd[j]
            if st == RW:
                near = False
                if not (can_skip and front_clear(NO_SELF, xs[j], ys[j], nbx, nby, m_nb, size_m, clear_m, clear_robot2)):
                    near = front_below_d(layout, NO_SELF, xs[j], ys[j], cos_th[j], sin_th[j], nbx, nby, m_nb, size_m, radius_m,
                                         range_mm, noise_mm, rng.step_key(noise_key[j], t), d_mm, band_mm)
                if near:
                    fsm[j] = CA
                else:
                    if phase[j] == 0:
                        fsm[j] = PAUSE
                        pause_ctr[j] = pause_steps
                    if fwd[j] > 0:
                        new_cmd = FORWARD
                        fwd[j] -= 1
                    elif turn[j] > 0:
                        new_cmd = turn_cmd[j]
                        turn[j] -= 1
                    else:
                        fwd[j], turn[j], turn_cmd[j] = walk_redraw(walk_key[j], draws[j], s_max, turn_max)
                        draws[j] += 1
            elif st == CA:
                act = ca_transition(layout, NO_SELF, xs[j], ys[j], cos_th[j], sin_th[j], nbx, nby, m_nb, size_m, radius_m,
                                    range_mm, noise_mm, rng.step_key(noise_key[j], t), d_mm, readings)
                if act < 0:
                    fsm[j] = RW
                else:
                    new_cmd = act
            elif st == PAUSE:
                new_cmd = STOP
                if pause_ctr[j] == 0:
                    fsm[j] = OBS
                else:
                    pause_ctr[j] -= 1
            elif st == OBS:
                covered += observe(j, t, xs[j], ys[j], tile_m, n_tiles, white, white_new, change_step, flip_p, flip_key,
                                   ri, alpha, beta, obs, last_colour, sampled, stuck)
                if per_robot:
                    _first_obs(first_obs, tile_of(xs[j], ys[j], tile_m, n_tiles), t)
                rule.observe(j, t, last_colour[j], strat_key, rsi, rsf, pi, pf, decision)
                fsm[j] = SEND
            elif st == SEND:
                value = rule.message(j, t, last_colour[j], feedback, strat_key, rsi, rsf, pi, pf, decision)
                if value != NO_MESSAGE and liar[j]:
                    value = lie(value, wrong if t < change_step else wrong_new)
                if value != NO_MESSAGE:
                    bucket_send(t & hmask, j, value, ri, b_cnt, b_sender, b_seq, b_val)
                fsm[j] = PULL
            elif st == PULL:
                # every other robot has executed step t - latency: all sends deliverable by t are complete (and
                # absorbed, but with the paper radio's totals)
                if totals:
                    absorbed = absorb_totals(absorbed, min(t, others_min), n_steps, hmask, b_cnt, b_sender, b_val, tot,
                                             own)
                inbox_at_pull(j, t, inbox_white, inbox_n, pend, tot, own)
                fsm[j] = rule.pull(j, t, strat_key, rsi, rsf, pi, pf, alpha, beta, inbox_white, inbox_n, ri, pulled_a,
                                   pulled_b, side, decision, obs_start, theta, p_c)
                pair_of[j] = -1
            else:  # CHECK
                check(j, t, h, obs, obs_start, side, decision, ri, dec_step, dec_val, dec_cap)
                fsm[j] = RW
            if new_cmd != cmd[j]:
                cmd[j] = new_cmd
                seg_x[j] = xs[j]
                seg_y[j] = ys[j]
                seg_th[j] = ths[j]
                seg_c[j] = cos_th[j]
                seg_s[j] = sin_th[j]
                seg_dx[j] = step_m * cos_th[j]
                seg_dy[j] = step_m * sin_th[j]
                seg_k[j] = 0
            phase[j] += 1
            if phase[j] == tau:
                phase[j] = 0
            # move (contact against the neighbours' poses at this point of step t)
            c = cmd[j]
            if c == FORWARD or c == BACKWARD:
                kk = seg_k[j] + 1
                if c == FORWARD:
                    nx = seg_x[j] + kk * seg_dx[j]
                    ny = seg_y[j] + kk * seg_dy[j]
                else:
                    nx = seg_x[j] - kk * seg_dx[j]
                    ny = seg_y[j] - kk * seg_dy[j]
                free = lo <= nx <= hi and lo <= ny <= hi
                if free:
                    for q in range(m_nb):
                        dx = nx - ncx[q]
                        dy = ny - ncy[q]
                        if dx * dx + dy * dy < min_d2:
                            free = False
                            break
                if free:
                    seg_k[j] = kk
                    xs[j] = nx
                    ys[j] = ny
            elif c == LEFT or c == RIGHT:
                seg_k[j] += 1
                if c == LEFT:
                    ths[j] = seg_th[j] + seg_k[j] * dtheta
                else:
                    ths[j] = seg_th[j] - seg_k[j] * dtheta
                c_new, s_new = spin_cos_sin(seg_c[j], seg_s[j], seg_k[j], c == LEFT, spin_tab, dtheta)
                cos_th[j] = c_new
                sin_th[j] = s_new
            clock[j] = t + 1
        if use_cells:
            HEAP.sink(j, n, clock, heap, hpos)
            CL.move(j, xs[j], ys[j], cell_w, n_cells, c_head, c_nxt, c_prv, c_of)

    if absorbed < n_steps:  # (a hearing strategy with latency > 1: the last sends, delivered after the end)
        absorbed = absorb_sends(absorbed, n_steps, n, n_steps, hmask, b_cnt, b_sender, b_seq, b_val, drop_key, drop_p,
                                inbox_white, inbox_n, ri, latency, comm_range, clock, xs, ys, hx, hy, cell_w, n_cells,
                                c_head, c_nxt, slack_m, rcv, pend, tot, own, each, rule.receive, strat_key, rsi, rsf, pi,
                                pf, order, crash_at)
    if per_robot:
        for i in range(n):  # the samples at the last step (every clock is n_steps)
            while nxt_s[i] <= clock[i]:
                n_pairs = _sample_due(i, every, n_rec, no_sample, nxt_s, xs, ys, ths, fsm, decision, pulled_a,
                                      pulled_b, n_pairs, pair_of, pair_a, pair_b, ser_pair, ser_pose, ser_state,
                                      ser_dec)
        covered_series(first_obs, every, no_sample, ser_cov)
    if every > 0:
        beliefs = np.empty(n_pairs)
        betainc_many(pair_a[:n_pairs], pair_b[:n_pairs], theta, beliefs)
        for r in range(n_rec):
            for i in range(n):
                ser_belief[r, i] = beliefs[ser_pair[r, i]]
    deliveries_from_totals(n, ri, tot, own)
    write_outputs(ri, decision, xs, ys, ths, pulled_a, pulled_b, alpha, beta, theta, out_ri, out_rf)
    msg_count[0] = 0
    return covered


@njit(cache=True)
def workspace(n_chunks, n, cells, sends_per_step=1):
    """Per-chunk scratch of `simulate_run_async` (pose history rings and send buckets: h_len x n each, 5 KB per
    robot with a cell list), allocated once per batch: allocated per run, their fresh pages cost more than a
    short run of a small swarm (20 robots x 20 s: 34 instead of 11 ns per robot-step, measured)."""
    h_len = history_length(n, cells)
    w = n * sends_per_step  # send-bucket entries per step: a SEND and (timed strategies) a timed broadcast per robot
    return (np.empty((n_chunks, n, h_len)), np.empty((n_chunks, n, h_len)), np.empty((n_chunks, h_len, w), np.int64),
            np.empty((n_chunks, h_len, w), np.int64), np.empty((n_chunks, h_len, w), np.int64))


def runs_here(dims) -> bool:
    """Whether `simulate_batch` runs a batch of these dims: any swarm size, radio range, drops, latency >= 1 and
    every strategy; not message logs, nor a hearing strategy (messages="each") whose radio latency is half the
    pose history or more (its messages are absorbed latency - 1 steps late). engine.simulate sends those to the
    stepped kernel's synchronous event mode (`stepped.simulate_batch` with D_EVENTS), so a default run compiles
    this kernel only."""
    n = int(dims[D_N])
    return int(dims[D_LATENCY]) >= 1 and int(dims[D_MSG_CAP]) == 0 and (
        int(dims[D_EACH]) == 0 or 2 * int(dims[D_LATENCY]) < history_length(n, n >= int(dims[D_CELL_MIN])))


def simulate_batch(white, x0, y0, th0, run_keys, ci, cf, phys, dims, layout, correct,
                   out_ri, out_rf, dec_step, dec_val, ser_pose, ser_belief, ser_state, ser_dec,
                   ser_cov, ser_read, msg_log, msg_count, out_covered, rule, pi, pf, faults, lie, white_new, correct_new):
    """`simulate_run_async` for each run (batches for which `runs_here` holds), dealt to dims[D_CHUNKS] threads
    (each takes the next run not yet taken; abm.kernels.threads), each chunk with its own `workspace`. One strategy (`rule`)
    per batch, its parameters pi[b], pf[b] per run; every run's result depends on its inputs only."""
    n = int(dims[D_N])
    n_runs = white.shape[0]
    n_chunks = max(1, min(int(dims[D_CHUNKS]), n_runs))
    ws_hx, ws_hy, ws_bs, ws_bq, ws_bv = workspace(n_chunks, n, n >= int(dims[D_CELL_MIN]),
                                                  2 if dims[D_TIMED] != 0 else 1)

    def run_chunk(c, runs):
        for b in runs:
            out_covered[b] = simulate_run_async(
                white[b], x0[b], y0[b], th0[b], run_keys[b], ci[b], cf[b], phys, dims, layout, correct[b],
                out_ri[b], out_rf[b], dec_step[b], dec_val[b], ser_pose[b], ser_belief[b], ser_state[b],
                ser_dec[b], ser_cov[b], ser_read[b], msg_log[b], msg_count[b:b + 1],
                ws_hx[c], ws_hy[c], ws_bs[c], ws_bq[c], ws_bv[c], rule, pi[b], pf[b], faults[b], lie,
                white_new[b], correct_new[b],
            )

    deal(n_runs, n_chunks, run_chunk)
