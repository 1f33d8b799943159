"""The time-stepped simulation kernel: a batch of runs, each stepped 8 ms at a time (SPEC 2-7).

`simulate_batch` deals the runs to threads (abm.kernels.threads); every run owns its parameters, seed key and state.
Inside step t (SPEC 4): (1) radio events due at t enter inboxes; (2) each robot, in index order,
senses on the start-of-step poses and makes one FSM transition; (3) robots move in index order
with contact blocking. Poses inside a motion segment are computed from the segment start and the
number of executed moves, never accumulated: x0 + m * (dx, dy) driving, and spinning the heading
th0 +- m * dtheta with its direction (cos, sin) the start direction rotated by m * dtheta
(`spin_cos_sin`: angle addition with a per-run table of cos, sin of m * dtheta; no libm call per
spin step, which was ~7-9 % of the event kernel's time). The direction a segment starts with is
the previous segment's last, so the sensed direction and cos/sin of the recorded heading agree to
rounding (1e-13 after ~10^5 segments), not bit for bit.

Sensing is skipped where its outcome is already fixed: in RW a robot whose nearest obstacle is
farther than d plus the largest possible noise cannot read < d on a front sensor, a front reading
whose exact value is farther than that noise bound from d needs no noise draw, and no state other
than RW and CA reads sensors at all. Noise is counter-based (abm.kernels.rng), so skipping shifts
no stream. The plain-Python reference in tests/reference.py steps every sensor every RW/CA step;
the two must agree exactly.

Arrays, not config objects, cross this boundary; abm.kernels.layout names their columns.

Where each idea lives: abm.kernels.layout (constants and array layouts), abm.kernels.motion (segments, spins, walk
redraws), abm.kernels.skip (how many next steps are trivial, in closed form), abm.kernels.sensing and abm.kernels.controller
(ray casts, the RW trigger and CA rules), abm.kernels.fsm (the rare FSM transitions), abm.kernels.radio (broadcasts
and the event kernel's send buckets), abm.strategies.interface (the decision rules' hooks, called as first-class functions), this module (the
stepped loop, its synchronous event mode and the cell list) and abm.kernels.events (the event loop).
The per-step RW, CA and move code stays written out in both loops: factored into shared inlined
helpers it measured 40 % slower (stepped) and 10-20 % slower (event kernel's pose lookups).

Reference counting: numba increments and decrements (atomically) the reference count of every array
a compiled function receives and of every slice or alias it makes. In the per-step paths that was
26 % of the event kernel's time (perf), so helpers that only read or write existing arrays are
compiled with `_nrt=False` (numba's flag for code without its runtime: no counting; they allocate
nothing), and bodies are passed as (xs, ys, count), never as slices. Inlining such a helper with numba's
inline="always" brings the counting back: each array parameter is a new binding, counted up and down, and in
the event kernel (1,124 basic blocks after optimisation; numba's pruning of these counts searches at most 1,000)
the counts stay. So its helpers that run per PULL, per absorbed send step or per series sample are calls, not inlined
(callgrind, canonical run with the 1-s series: 0.8 M atomic count operations per run from the event loop
before, 8 k after).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from abm.kernels import rng
from abm.kernels.betainc import betainc
from abm.kernels.controller import (BACKWARD, FORWARD, LEFT, RIGHT, SIDE_BLACK, SIDE_NONE, SIDE_WHITE, STOP,  # noqa: F401
                            ca_command, ca_transition, credible_change, front_below_d, front_clear)
from abm.kernels.sensing import exact_reading_mm, noisy_reading_mm
from abm.kernels.threads import deal
from abm.strategies.interface import NEVER, NO_MESSAGE
from abm.kernels.fsm import check, fault_roles, observe, write_outputs  # noqa: F401
from abm.kernels.motion import (SPIN_TABLE_STEPS, _centre_limit, spin_cos_sin, spin_table, walk_redraw,  # noqa: F401
                        whole_steps)
from abm.kernels.radio import broadcast, enqueue_broadcast, grown_queue  # noqa: F401
from abm.kernels.skip import (_band_at, _band_reads_below, _band_steps, _front_in_band,  # noqa: F401
                      _triggers, front_body_gap_m, rw_window, trivial_steps, wall_reading_mm, wall_trivial_steps)

from abm.kernels.layout import *  # noqa: E402,F401,F403 - the layout constants, re-exported as kernel.<NAME>
from abm.kernels.layout import (CA, CF_ALPHA0, CF_BETA0, CF_D_MM, CF_P_C, CF_THETA, CI_FEEDBACK, CI_H, CI_S,  # noqa: E402
                        CI_TAU, D_CELL_MIN, D_CHANGE_STEP, D_DEC_CAP, D_EACH, D_EVENTS, D_LATENCY, D_MSG_CAP, D_N,
                        D_RULE_FLOATS,
                        D_RULE_INTS, D_TIMED,
                        D_PAUSE, D_QUEUE_START, D_READINGS, D_SERIES_EVERY, D_STEPS, D_TILES, D_TURN_MAX, M_DELIVER_STEP,
                        M_RECEIVER, M_SEND_STEP, M_SENDER, M_VALUE, OBS, P_COMM_RANGE, P_DROP, P_DTHETA, P_FLIP,
                        P_FRONT_OFF, P_NOISE_MM, P_RADIUS, P_RANGE_MM, P_SIZE, P_STEP, P_TILE, PAUSE, PULL,
                        R_CA_LONGEST, R_CA_STEPS, R_CONSUMED, R_DELIVERED, R_FINAL, R_FIRST,
                        R_FIRST_STEP, R_LAST_STEP, R_STEPPED, RW, SEND)


@njit(cache=True)
def _read(layout, k, i, x, y, c, s, xs, ys, phys, step_k):
    e = exact_reading_mm(layout, k, x, y, c, s, phys[P_SIZE], xs, ys, xs.shape[0], i, phys[P_RADIUS], phys[P_RANGE_MM])
    if phys[P_NOISE_MM] == 0.0:
        return e
    return noisy_reading_mm(e, phys[P_NOISE_MM], rng.sensor_normal(step_k, k), phys[P_RANGE_MM])


@njit(cache=True, _nrt=False)
def _cell_neighbours(i, cell, n_cells, head, nxt, xs, ys, nbx, nby):
    """Current positions of the robots (other than i) in the 3 x 3 cells around `cell`, written into
    nbx, nby; returns how many."""
    m = 0
    cx = cell % n_cells
    cy = cell // n_cells
    for gy in range(max(cy - 1, 0), min(cy + 2, n_cells)):
        for gx in range(max(cx - 1, 0), min(cx + 2, n_cells)):
            j = head[gy * n_cells + gx]
            while j >= 0:
                if j != i:
                    nbx[m] = xs[j]
                    nby[m] = ys[j]
                    m += 1
                j = nxt[j]
    return m


@njit(cache=True, nogil=True)
def simulate_run(white, x0, y0, th0, run_key, ci, cf, phys, dims, layout, correct,
                 out_ri, out_rf, dec_step, dec_val, ser_pose, ser_belief, ser_state, ser_dec,
                 ser_cov, ser_read, msg_log, msg_count, rule, pi, pf, faults, lie, white_new, correct_new):
    """One run from its initial poses to the end; writes into the given output slices. `rule`: the strategy's
    hooks (abm.strategies.interface.Hooks), pi and pf its packed parameters; faults [n, N_FT] the robots' faults
    (issue 29: fsm.fault_roles) and `lie` the rule's liar message (abm.strategies.interface.LIE_SIG). A surface
    change (issue 29, docs/change.md): from step dims[D_CHANGE_STEP] on the surface is white_new and the truth
    correct_new (what an observation reads and a Byzantine robot lies about at its own step; NEVER: no change).

    Map (lines of this file; written out, see the module docstring):
       133       constants: sensing skip bounds, contact distance, radio range
       174       the cell list (large swarms)
       188       poses and motion segments
       210       FSM counters, Beta posteriors, decisions, records
       236       the strategy's state (si, sf), keys, timer_next, init hook
       254       per-robot stream keys
       264       the radio's event queue (FIFO ring)
       276       the synchronous event mode's clocks (sim.kernel=events with message logs)
       284       the step loop:
       285         event mode: the next step anyone must take; every robot brought to its start
       315         (1) deliveries due at t (inbox counts, or the hearing rule's receive)
       335         the series sample at the start of step t
       361         the start-of-step positions each robot senses (all, or the cell list)
       375         (2) one FSM transition per robot in index order:
       388           its timed event, then RW, CA, PAUSE, OBS (observe hook), SEND (message hook),
                         PULL (pull hook), CHECK
       477         (3) moves in index order, contact blocking
       520         event mode: each active robot's next event (skip.trivial_steps, its timer)
       539       outputs"""
    n = dims[D_N]
    n_tiles = dims[D_TILES]
    n_steps = dims[D_STEPS]
    turn_max = dims[D_TURN_MAX]
    pause_steps = dims[D_PAUSE]
    latency = dims[D_LATENCY]
    every = dims[D_SERIES_EVERY]
    dec_cap = dims[D_DEC_CAP]
    msg_cap = dims[D_MSG_CAP]
    record_readings = dims[D_READINGS] != 0
    events = dims[D_EVENTS] != 0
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
    comm_range = phys[P_COMM_RANGE]
    drop_p = phys[P_DROP]
    flip_p = phys[P_FLIP]
    noise_mm = phys[P_NOISE_MM]
    range_mm = phys[P_RANGE_MM]
    front_off = phys[P_FRONT_OFF]
    lo = radius_m
    hi = size_m - radius_m
    # Sensing skip (SPEC 7): a front reading is min(ray, range) + noise, |noise| <= band; the ray is at
    # least the centre's clearance minus the sensor offset. If range - band >= d and the clearance
    # exceeds d + band + offset, no front sensor can read < d and none is computed.
    band_mm = noise_mm * rng.Z_MAX + 1e-6
    can_skip = range_mm - band_mm >= d_mm
    clear_m = (d_mm + band_mm) / 1000.0 + front_off + 1e-9
    clear_robot2 = (clear_m + radius_m) * (clear_m + radius_m)
    min_d2 = 4.0 * radius_m * radius_m
    comm_r2 = comm_range * comm_range

    # cell list (large swarms): linked lists of robots per square cell at least one sensing reach wide,
    # rebuilt from the start-of-step poses; sensing and contact look at the 3 x 3 cells around a robot
    use_cells = n >= dims[D_CELL_MIN]
    off_all = 0.0
    for k in range(layout.shape[0]):
        off_all = max(off_all, math.sqrt(layout[k, 0] * layout[k, 0] + layout[k, 1] * layout[k, 1]))
    cell_reach = max(range_mm / 1000.0 + off_all + radius_m, clear_m + radius_m, 2.0 * radius_m + 2.0 * step_m) + 1e-6
    n_cells = max(1, int(size_m / cell_reach)) if use_cells else 1
    cell_w = size_m / n_cells
    cell_head = np.full(n_cells * n_cells, -1, np.int64)
    cell_next = np.full(n, -1, np.int64)
    cell_of = np.zeros(n, np.int64)
    nbx = np.zeros(n)
    nby = np.zeros(n)
    # pose and motion segments
    xs = x0.copy()
    ys = y0.copy()
    ths = th0.copy()
    cos_th = np.cos(th0)
    sin_th = np.sin(th0)
    for i in range(n):
        cos_th[i] = math.cos(ths[i])
        sin_th[i] = math.sin(ths[i])
    phase = np.zeros(n, np.int64)  # (t + i) % tau, kept incrementally
    for i in range(n):
        phase[i] = i % tau
    cmd = np.zeros(n, np.int64)
    seg_x = x0.copy()
    seg_y = y0.copy()
    seg_th = th0.copy()
    seg_c = cos_th.copy()  # direction at the segment start: spin headings rotate it (spin_cos_sin)
    seg_s = sin_th.copy()
    spin_tab = spin_table(dtheta, SPIN_TABLE_STEPS)
    seg_dx = np.zeros(n)
    seg_dy = np.zeros(n)
    seg_k = np.zeros(n, np.int64)
    # controller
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
    ri = np.zeros((n, out_ri.shape[1]), np.int64)
    ri[:, R_FINAL] = -1
    ri[:, R_FIRST] = -1
    ri[:, R_FIRST_STEP] = -1
    ri[:, R_LAST_STEP] = -1
    readings = np.zeros(layout.shape[0])
    side = np.full(n, SIDE_NONE, np.int64)
    # belief p is needed only for records: keep the (alpha, beta) of the last PULL, evaluate lazily
    pulled_a = np.full(n, cf[CF_ALPHA0])
    pulled_b = np.full(n, cf[CF_BETA0])
    # the strategy: its state, stream keys and (timed strategies) next timed step per robot
    timed = dims[D_TIMED] != 0
    each = dims[D_EACH] != 0  # each delivered message to its receive hook (else inbox counts)
    strat_key = np.empty(n, np.uint64)
    for i in range(n):
        strat_key[i] = rng.stream_key(run_key, rng.PURPOSE_STRATEGY, i)
    ss = np.zeros((n, max(1, dims[D_RULE_INTS])), np.int64)
    sf = np.zeros((n, max(1, dims[D_RULE_FLOATS])))
    strat_next = np.full(n, NEVER, np.int64)
    timer_wait = np.ones(n, np.int64)  # (read by the event kernel only: here every event is in step order)
    rule.init(n, strat_key, ss, sf, pi, pf, decision, ri, dec_step, dec_val, strat_next, timer_wait)
    # faults (issue 29): robot i is frozen from step crash_at[i] on, its sensor reads stuck[i] (>= 0), it lies (liar[i])
    crash_at, stuck, liar = fault_roles(faults, n)
    wrong = 1 - correct  # the colour opposite to the truth: what a Byzantine robot claims
    change_step = dims[D_CHANGE_STEP]  # a surface change: white_new and correct_new from this step on
    wrong_new = 1 - correct_new
    sampled = np.zeros(n_tiles * n_tiles, np.bool_)
    covered = 0
    # per-robot stream keys
    noise_key = np.empty(n, np.uint64)
    walk_key = np.empty(n, np.uint64)
    drop_key = np.empty(n, np.uint64)
    flip_key = np.empty(n, np.uint64)
    for i in range(n):
        noise_key[i] = rng.stream_key(run_key, rng.PURPOSE_NOISE, i)
        walk_key[i] = rng.stream_key(run_key, rng.PURPOSE_WALK, i)
        drop_key[i] = rng.stream_key(run_key, rng.PURPOSE_DROP, i)
        flip_key[i] = rng.stream_key(run_key, rng.PURPOSE_COLOUR, i)
    # radio event queue: FIFO ring; constant latency keeps it ordered by (delivery step, sender, seq)
    q_cap = max(1, min(n * max(n - 1, 1) * latency + 1, dims[D_QUEUE_START]))  # grows when a broadcast would not fit
    q_step = np.zeros(q_cap, np.int64)
    q_send = np.zeros(q_cap, np.int64)
    q_sender = np.zeros(q_cap, np.int64)
    q_recv = np.zeros(q_cap, np.int64)
    q_val = np.zeros(q_cap, np.int64)
    q_head = 0
    q_len = 0
    n_logged = 0
    rec = np.int64(0)
    n_rec = ser_pose.shape[0]
    # event mode: robot i's state is materialized at the start of step synced[i]; its steps
    # synced[i] .. next_event[i] - 1 are trivial and applied in closed form only when needed
    thr_m = (d_mm + band_mm + 1e-6) / 1000.0
    synced = np.zeros(n, np.int64)
    next_event = np.zeros(n, np.int64)
    active = np.ones(n, np.bool_)

    t = 0
    while True:
        if events:
            t = n_steps
            for i in range(n):
                t = min(t, next_event[i])
            if every > 0:
                t = min(t, rec * every)
            for i in range(n):  # materialize every robot at the start of step t
                lag = t - synced[i]
                if lag > 0:
                    if fsm[i] == RW:
                        seg_k[i] += lag
                        if cmd[i] == FORWARD:
                            fwd[i] -= lag
                            xs[i] = seg_x[i] + seg_k[i] * seg_dx[i]
                            ys[i] = seg_y[i] + seg_k[i] * seg_dy[i]
                        else:
                            turn[i] -= lag
                            if cmd[i] == LEFT:
                                ths[i] = seg_th[i] + seg_k[i] * dtheta
                            else:
                                ths[i] = seg_th[i] - seg_k[i] * dtheta
                            c_new, s_new = spin_cos_sin(seg_c[i], seg_s[i], seg_k[i], cmd[i] == LEFT, spin_tab, dtheta)
                            cos_th[i] = c_new
                            sin_th[i] = s_new
                    else:
                        pause_ctr[i] -= lag
                    phase[i] = (phase[i] + lag) % tau
                    ca_run[i] = 0
                    synced[i] = t
                active[i] = next_event[i] == t
        # -- (1) radio events due at t enter the inboxes (at the run's end: those due before it)
        while q_len > 0 and q_step[q_head] <= min(t, n_steps - 1):
            j = q_recv[q_head]
            if each and q_step[q_head] < crash_at[j]:  # (a crashed robot's rule hears nothing more)
                rule.receive(j, q_step[q_head], q_sender[q_head], q_send[q_head], q_val[q_head], strat_key, ss, sf, pi,
                             pf, ri)
            elif not each:
                inbox_white[j] += q_val[q_head]
                inbox_n[j] += 1
            ri[j, R_DELIVERED] += 1
            if n_logged < msg_cap:
                msg_log[n_logged, M_SEND_STEP] = q_send[q_head]
                msg_log[n_logged, M_DELIVER_STEP] = q_step[q_head]
                msg_log[n_logged, M_SENDER] = q_sender[q_head]
                msg_log[n_logged, M_RECEIVER] = j
                msg_log[n_logged, M_VALUE] = q_val[q_head]
            n_logged += 1
            q_head = (q_head + 1) % q_cap
            q_len -= 1

        # -- series sample: the state at the start of step t (t == n_steps: the end of the run)
        if every > 0 and t == rec * every and rec < n_rec:
            for i in range(n):
                ser_pose[rec, i, 0] = xs[i]
                ser_pose[rec, i, 1] = ys[i]
                ser_pose[rec, i, 2] = ths[i]
                ser_belief[rec, i] = betainc(pulled_a[i], pulled_b[i], theta)
                ser_state[rec, i] = fsm[i]
                ser_dec[rec, i] = decision[i]
                if record_readings:
                    c = cos_th[i]
                    s = sin_th[i]
                    sk = rng.step_key(noise_key[i], t)
                    for k in range(layout.shape[0]):
                        ser_read[rec, i, k] = _read(layout, k, i, xs[i], ys[i], c, s, xs, ys, phys, sk)
            ser_cov[rec] = covered
            rec += 1
        if t == n_steps:
            break
        if events:
            any_active = False
            for i in range(n):
                any_active = any_active or active[i]
            if not any_active:
                continue  # a sample-only stop

        if not use_cells:  # every robot senses every other: the start-of-step positions, self index i
            for i in range(n):
                nbx[i] = xs[i]
                nby[i] = ys[i]
        if use_cells:
            for i in range(n):
                cell_head[cell_of[i]] = -1
            for i in range(n):
                cx = min(max(int(xs[i] / cell_w), 0), n_cells - 1)
                cy = min(max(int(ys[i] / cell_w), 0), n_cells - 1)
                cell_of[i] = cy * n_cells + cx
                cell_next[i] = cell_head[cell_of[i]]
                cell_head[cell_of[i]] = i

        # -- (2) one FSM transition per robot, on start-of-step poses
        for i in range(n):
            if not active[i] or t >= crash_at[i]:
                continue  # (a crashed robot does nothing: no timer, sensing, FSM, send or move)
            ri[i, R_STEPPED] += 1
            # the robots robot i may sense: all, or those of the 3 x 3 cells around it (self index -1)
            m_nb = np.int64(0)
            self_i = i
            if use_cells and (fsm[i] == RW or fsm[i] == CA):
                m_nb = _cell_neighbours(i, cell_of[i], n_cells, cell_head, cell_next, xs, ys, nbx, nby)
                self_i = -1
            else:
                m_nb = n  # nbx, nby hold every start-of-step position
            if timed and t >= strat_next[i]:
                value = rule.timer(i, t, strat_key, ss, sf, pi, pf, decision, ri, dec_step, dec_val, strat_next,
                                   timer_wait)
                if strat_next[i] <= t:  # (a timer's next step is later: at the earliest the next one)
                    strat_next[i] = t + 1
                if value != NO_MESSAGE and liar[i]:
                    value = lie(value, wrong if t < change_step else wrong_new)
                if value != NO_MESSAGE:
                    q_step, q_send, q_sender, q_recv, q_val, q_head, q_len = enqueue_broadcast(
                        i, t, value, n, xs, ys, comm_range, comm_r2, drop_p, drop_key, latency, ri, q_step, q_send,
                        q_sender, q_recv, q_val, q_head, q_len)
                    q_cap = q_step.shape[0]
            st = fsm[i]
            if st == CA:
                ca_run[i] += 1
                ri[i, R_CA_STEPS] += 1
                if ca_run[i] > ri[i, R_CA_LONGEST]:
                    ri[i, R_CA_LONGEST] = ca_run[i]
            else:
                ca_run[i] = 0
            new_cmd = cmd[i]
            if st == RW:
                near = False
                if not (can_skip and front_clear(self_i, xs[i], ys[i], nbx, nby, m_nb, size_m, clear_m, clear_robot2)):
                    near = front_below_d(layout, self_i, xs[i], ys[i], cos_th[i], sin_th[i], nbx, nby, m_nb, size_m,
                                         radius_m, range_mm, noise_mm, rng.step_key(noise_key[i], t), d_mm, band_mm)
                if near:
                    fsm[i] = CA
                else:
                    if phase[i] == 0:
                        fsm[i] = PAUSE
                        pause_ctr[i] = pause_steps
                    if fwd[i] > 0:
                        new_cmd = FORWARD
                        fwd[i] -= 1
                    elif turn[i] > 0:
                        new_cmd = turn_cmd[i]
                        turn[i] -= 1
                    else:
                        fwd[i], turn[i], turn_cmd[i] = walk_redraw(walk_key[i], draws[i], s_max, turn_max)
                        draws[i] += 1
            elif st == CA:
                act = ca_transition(layout, self_i, xs[i], ys[i], cos_th[i], sin_th[i], nbx, nby, m_nb, size_m, radius_m,
                                    range_mm, noise_mm, rng.step_key(noise_key[i], t), d_mm, readings)
                if act < 0:
                    fsm[i] = RW
                else:
                    new_cmd = act
            elif st == PAUSE:
                new_cmd = STOP
                if pause_ctr[i] == 0:
                    fsm[i] = OBS
                else:
                    pause_ctr[i] -= 1
            elif st == OBS:
                covered += observe(i, t, xs[i], ys[i], tile_m, n_tiles, white, white_new, change_step, flip_p, flip_key,
                                   ri, alpha, beta, obs, last_colour, sampled, stuck)
                rule.observe(i, t, last_colour[i], strat_key, ss, sf, pi, pf, decision)
                fsm[i] = SEND
            elif st == SEND:
                value = rule.message(i, t, last_colour[i], feedback, strat_key, ss, sf, pi, pf, decision)
                if value != NO_MESSAGE and liar[i]:
                    value = lie(value, wrong if t < change_step else wrong_new)
                if value != NO_MESSAGE:
                    q_step, q_send, q_sender, q_recv, q_val, q_head, q_len = enqueue_broadcast(
                        i, t, value, n, xs, ys, comm_range, comm_r2, drop_p, drop_key, latency, ri, q_step, q_send,
                        q_sender, q_recv, q_val, q_head, q_len)
                    q_cap = q_step.shape[0]
                fsm[i] = PULL
            elif st == PULL:
                fsm[i] = rule.pull(i, t, strat_key, ss, sf, pi, pf, alpha, beta, inbox_white, inbox_n, ri, pulled_a,
                                   pulled_b, side, decision, obs_start, theta, p_c)
            else:  # CHECK
                check(i, t, h, obs, obs_start, side, decision, ri, dec_step, dec_val, dec_cap)
                fsm[i] = RW
            if new_cmd != cmd[i]:
                cmd[i] = new_cmd
                seg_x[i] = xs[i]
                seg_y[i] = ys[i]
                seg_th[i] = ths[i]
                seg_c[i] = cos_th[i]
                seg_s[i] = sin_th[i]
                seg_dx[i] = step_m * cos_th[i]
                seg_dy[i] = step_m * sin_th[i]
                seg_k[i] = 0
            phase[i] += 1
            if phase[i] == tau:
                phase[i] = 0

        # -- (3) moves in index order; a blocked translation does not happen
        for i in range(n):
            if not active[i] or t >= crash_at[i]:
                continue
            c = cmd[i]
            if c == FORWARD or c == BACKWARD:
                k = seg_k[i] + 1
                if c == FORWARD:
                    nx = seg_x[i] + k * seg_dx[i]
                    ny = seg_y[i] + k * seg_dy[i]
                else:
                    nx = seg_x[i] - k * seg_dx[i]
                    ny = seg_y[i] - k * seg_dy[i]
                free = lo <= nx <= hi and lo <= ny <= hi
                if free and use_cells:  # robots moved at most one step since the cells were built
                    m_nb = _cell_neighbours(i, cell_of[i], n_cells, cell_head, cell_next, xs, ys, nbx, nby)
                    for q in range(m_nb):
                        dx = nx - nbx[q]
                        dy = ny - nby[q]
                        if dx * dx + dy * dy < min_d2:
                            free = False
                            break
                elif free:
                    for j in range(n):
                        if j != i:
                            dx = nx - xs[j]
                            dy = ny - ys[j]
                            if dx * dx + dy * dy < min_d2:
                                free = False
                                break
                if free:
                    seg_k[i] = k
                    xs[i] = nx
                    ys[i] = ny
            elif c == LEFT or c == RIGHT:
                seg_k[i] += 1
                if c == LEFT:
                    ths[i] = seg_th[i] + seg_k[i] * dtheta
                else:
                    ths[i] = seg_th[i] - seg_k[i] * dtheta
                c_new, s_new = spin_cos_sin(seg_c[i], seg_s[i], seg_k[i], c == LEFT, spin_tab, dtheta)
                cos_th[i] = c_new
                sin_th[i] = s_new
        if events:
            for i in range(n):
                if active[i] and t >= crash_at[i]:  # crashed: never materialized again (its pose is final)
                    synced[i] = n_steps + 1
                    next_event[i] = n_steps + 1
                elif active[i]:
                    synced[i] = t + 1
                    next_event[i] = t + 1 + trivial_steps(
                        i, fsm[i], cmd[i], fwd[i], turn[i], turn_cmd[i], pause_ctr[i], phase[i], tau, cos_th[i],
                        sin_th[i], seg_dx[i], seg_dy[i], xs, ys, layout, size_m, radius_m, step_m, thr_m, clear_m,
                        can_skip, seg_x[i], seg_y[i], seg_c[i], seg_s[i], seg_k[i], dtheta, spin_tab, noise_key[i],
                        t + 1, d_mm, noise_mm, band_mm, range_mm)
                    if next_event[i] > strat_next[i]:  # the strategy's own timed event comes first
                        next_event[i] = strat_next[i]
                    if next_event[i] > crash_at[i]:  # so is its crash (it stops at its pose then)
                        next_event[i] = crash_at[i]
        else:
            t += 1

    write_outputs(ri, decision, xs, ys, ths, pulled_a, pulled_b, alpha, beta, theta, out_ri, out_rf)
    msg_count[0] = n_logged
    return covered


def simulate_batch(white, x0, y0, th0, run_keys, ci, cf, phys, dims, layout, correct,
                   out_ri, out_rf, dec_step, dec_val, ser_pose, ser_belief, ser_state, ser_dec,
                   ser_cov, ser_read, msg_log, msg_count, out_covered, rule, pi, pf, faults, lie, white_new, correct_new):
    """simulate_run on row b of every array (leading batch axis) for each run b, dealt to dims[D_CHUNKS] threads
    (abm.kernels.threads); one strategy (`rule`) per batch, its parameters pi[b], pf[b] per run."""

    def run_chunk(c, runs):
        for b in runs:
            out_covered[b] = simulate_run(
                white[b], x0[b], y0[b], th0[b], run_keys[b], ci[b], cf[b], phys, dims, layout, correct[b],
                out_ri[b], out_rf[b], dec_step[b], dec_val[b], ser_pose[b], ser_belief[b], ser_state[b],
                ser_dec[b], ser_cov[b], ser_read[b], msg_log[b], msg_count[b:b + 1], rule, pi[b], pf[b], faults[b],
                lie, white_new[b], correct_new[b],
            )

    deal(white.shape[0], int(dims[D_CHUNKS]), run_chunk)
