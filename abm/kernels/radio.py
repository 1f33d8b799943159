"""The radio (SPEC 5): broadcasts into the stepped kernel's event queue; the event kernel's per-step
send buckets (absorb_sends) enter the inboxes once every robot is past their step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, uint64

from abm.kernels import rng
from abm.kernels.cells import query
from abm.kernels.layout import R_DELIVERED, R_DROPPED, R_SENT


@njit(cache=True, _nrt=False)
def broadcast(i, t, value, n, xs, ys, comm_range, comm_r2, drop_p, drop_key, latency, ri, q_step, q_send, q_sender,
              q_recv, q_val, q_head, q_len, q_cap):
    """Robot i broadcasts `value` at step t (SEND, or a strategy's timed broadcast): into the queue for
    every other robot in range that the counter-based drop spares. Returns q_len."""
    seq = ri[i, R_SENT]
    ri[i, R_SENT] += 1
    for j in range(n):
        if j == i:
            continue
        ok = True
        if comm_range < math.inf:
            dx = xs[i] - xs[j]
            dy = ys[i] - ys[j]
            ok = dx * dx + dy * dy <= comm_r2
        if ok and drop_p > 0.0:
            ok = rng.uniform01(rng.mix(rng.mix(drop_key[i], uint64(seq)), uint64(j))) >= drop_p
        if ok:
            slot = (q_head + q_len) % q_cap
            q_step[slot] = t + latency
            q_send[slot] = t
            q_sender[slot] = i
            q_recv[slot] = j
            q_val[slot] = value
            q_len += 1
        else:
            ri[i, R_DROPPED] += 1
    return q_len


# the event kernel's paper radio (unlimited range, no drops, latency 1): every message reaches every other
# robot, so the inboxes are kept as running totals, O(1) per message (`absorb_sends`): tot holds the totals
# of all messages absorbed (white, count, deliveries before the run's end); own[k] robot k's own share of
# them and (O_BASE_*) what its inbox had reached when it last pulled
T_WHITE, T_N, T_DELIVERED = range(3)
O_WHITE, O_N, O_DELIVERED, O_BASE_WHITE, O_BASE_N = range(5)


@njit(cache=True, _nrt=False, inline="always")
def _deliver(k, val, s, latency, n_steps, clock, inbox_white, inbox_n, ri, pend):
    """A message of step s reaches robot k: deliverable from step s + latency on. When robot k's clock is
    there already, any PULL of robot k from now on consumes it (the inbox); else it waits in robot k's
    ring of pending deliveries (pend[k, slot] = delivery step, white, count; one slot per delivery step: a
    slot that still holds an older step's messages, due before robot k's clock, empties into the inbox)."""
    d = s + latency
    if d <= n_steps - 1:
        ri[k, R_DELIVERED] += 1
    if d <= clock[k]:
        inbox_white[k] += val
        inbox_n[k] += 1
        return
    slot = d & (pend.shape[1] - 1)
    if pend[k, slot, 0] != d:
        if pend[k, slot, 0] >= 0:
            inbox_white[k] += pend[k, slot, 1]
            inbox_n[k] += pend[k, slot, 2]
        pend[k, slot, 0] = d
        pend[k, slot, 1] = 0
        pend[k, slot, 2] = 0
    pend[k, slot, 1] += val
    pend[k, slot, 2] += 1


@njit(cache=True, _nrt=False)
def inbox_at_pull(k, t, inbox_white, inbox_n, pend, tot, own):
    """Robot k pulls at step t: its inbox is complete (its pending deliveries due by t, or the running
    totals less its own messages and what it consumed before)."""
    if own.shape[0] > 0:
        inbox_white[k] = tot[T_WHITE] - own[k, O_WHITE] - own[k, O_BASE_WHITE]
        inbox_n[k] = tot[T_N] - own[k, O_N] - own[k, O_BASE_N]
        own[k, O_BASE_WHITE] = tot[T_WHITE] - own[k, O_WHITE]  # (what the PULL consumes now)
        own[k, O_BASE_N] = tot[T_N] - own[k, O_N]
        return
    if pend.shape[0] == 0:
        return
    for slot in range(pend.shape[1]):
        if 0 <= pend[k, slot, 0] <= t:
            inbox_white[k] += pend[k, slot, 1]
            inbox_n[k] += pend[k, slot, 2]
            pend[k, slot, 0] = -1


@njit(cache=True, _nrt=False)
def deliveries_from_totals(n, ri, tot, own):
    """At the run's end (running totals): every robot received every other robot's messages."""
    if own.shape[0] > 0:
        for k in range(n):
            ri[k, R_DELIVERED] = tot[T_DELIVERED] - own[k, O_DELIVERED]


@njit(cache=True, _nrt=False)
def absorb_totals(absorbed, upto, n_steps, hmask, b_cnt, b_sender, b_val, tot, own):
    """`absorb_sends` for the paper's radio (running totals): few arguments. A call, not inlined: numba's
    inline="always" binds each array parameter in the event kernel with an atomic reference count up and
    down (see `abm.kernels.stepped`'s docstring), a call to an `_nrt=False` function with none."""
    while absorbed < upto:
        slot = absorbed & hmask
        for e in range(b_cnt[slot]):
            snd = b_sender[slot, e]
            val = b_val[slot, e]
            tot[T_WHITE] += val
            tot[T_N] += 1
            own[snd, O_WHITE] += val
            own[snd, O_N] += 1
            if absorbed + 1 <= n_steps - 1:
                tot[T_DELIVERED] += 1
                own[snd, O_DELIVERED] += 1
        b_cnt[slot] = 0
        absorbed += 1
    return absorbed


@njit(cache=True, _nrt=False)
def absorb_sends(absorbed, upto, n, n_steps, hmask, b_cnt, b_sender, b_seq, b_val, drop_key, drop_p,
                 inbox_white, inbox_n, ri, latency, comm_range, clock, xs, ys, hx, hy, cell_w, n_cells, c_head,
                 c_nxt, slack_m, rcv, pend, tot, own, each, receive, key, si, sf, pi, pf, order, crash_at):
    """Sends of steps absorbed .. upto - 1 (complete: every robot is past them) reach every other robot
    in range at send time (positions from the pose histories hx, hy), with their counter-based drops,
    exactly as `broadcast` enqueues them; receivers out of range count as dropped, as there. A finite
    range with a cell list (c_head non-empty) looks only at the cells within range + slack_m of the sender
    (slack_m: how far a robot may now be from where it stood at any step still in the history, plus how
    far the running robot may be from the cell it is listed in); the paper's radio (own non-empty) adds
    to the running totals. A rule that hears each message (`each`: its `receive` hook, with its state key, si,
    sf, pi, pf) gets them in the order of SPEC 5, (delivery step, sender, sequence): a step's sends sorted by
    sender into `order` (a robot's own sends of one step are in sequence already); the kernel absorbs a step
    only once every robot's clock is at its delivery step. A robot crashed by the delivery step (crash_at, issue 29)
    still counts the delivery but its rule hears nothing. Returns the new `absorbed`."""
    comm_r2 = comm_range * comm_range
    local = comm_range < math.inf
    cells = local and c_head.shape[0] > 0
    if own.shape[0] > 0:
        return absorb_totals(absorbed, upto, n_steps, hmask, b_cnt, b_sender, b_val, tot, own)
    while absorbed < upto:
        s = absorbed
        slot = s & hmask
        n_e = b_cnt[slot]
        for e in range(n_e):
            order[e] = e
        if each:  # insertion sort by sender, stable (so each sender's sends stay in sequence)
            for e in range(1, n_e):
                v = order[e]
                q = e - 1
                while q >= 0 and b_sender[slot, order[q]] > b_sender[slot, v]:
                    order[q + 1] = order[q]
                    q -= 1
                order[q + 1] = v
        for ee in range(n_e):
            e = order[ee]
            snd = b_sender[slot, e]
            seq = b_seq[slot, e]
            val = b_val[slot, e]
            if cells:
                m = query(hx[snd, slot], hy[snd, slot], comm_range + slack_m, snd, xs, ys, cell_w, n_cells, c_head,
                          c_nxt, rcv)
            else:
                m = n
            reached = 0
            for q in range(m):
                k = rcv[q] if cells else q
                if k == snd:
                    continue
                if local:  # (the FSMs of a step run before its moves: every robot at the start of step s)
                    dx = hx[snd, slot] - hx[k, slot]
                    dy = hy[snd, slot] - hy[k, slot]
                    if dx * dx + dy * dy > comm_r2:
                        continue
                reached += 1
                if drop_p > 0.0 and rng.uniform01(rng.mix(rng.mix(drop_key[snd], uint64(seq)), uint64(k))) < drop_p:
                    ri[snd, R_DROPPED] += 1
                    continue
                if each:
                    d = s + latency
                    if d <= n_steps - 1:
                        ri[k, R_DELIVERED] += 1
                        if d < crash_at[k]:
                            receive(k, d, snd, s, val, key, si, sf, pi, pf, ri)
                else:
                    _deliver(k, val, s, latency, n_steps, clock, inbox_white, inbox_n, ri, pend)
            ri[snd, R_DROPPED] += n - 1 - reached
        b_cnt[slot] = 0
        absorbed += 1
    return absorbed


@njit(cache=True)
def enqueue_broadcast(i, t, value, n, xs, ys, comm_range, comm_r2, drop_p, drop_key, latency, ri, q_step, q_send,
                      q_sender, q_recv, q_val, q_head, q_len):
    """The stepped kernel's broadcast: the event ring grown first if n - 1 more events might not fit, then
    `broadcast`. Returns the ring (five arrays) and its q_head, q_len."""
    if q_len + n > q_step.shape[0]:
        q_step, q_send, q_sender, q_recv, q_val = grown_queue(q_step, q_send, q_sender, q_recv, q_val, q_head, q_len, n)
        q_head = 0
    q_len = broadcast(i, t, value, n, xs, ys, comm_range, comm_r2, drop_p, drop_key, latency, ri, q_step, q_send,
                      q_sender, q_recv, q_val, q_head, q_len, q_step.shape[0])
    return q_step, q_send, q_sender, q_recv, q_val, q_head, q_len


@njit(cache=True)
def grown_queue(q_step, q_send, q_sender, q_recv, q_val, q_head, q_len, need):
    """The event ring with room for `need` more events: the same events in the same order, from slot 0,
    in arrays at least twice as large (the queue starts small: a full swarm's worst case, n (n - 1)
    latency events in flight, is 10^8 slots for 10,000 robots). Returns the five arrays."""
    cap = q_step.shape[0]
    new_cap = max(2 * cap, q_len + need + 1)
    a_step = np.zeros(new_cap, np.int64)
    a_send = np.zeros(new_cap, np.int64)
    a_sender = np.zeros(new_cap, np.int64)
    a_recv = np.zeros(new_cap, np.int64)
    a_val = np.zeros(new_cap, np.int64)
    for k in range(q_len):
        src = (q_head + k) % cap
        a_step[k] = q_step[src]
        a_send[k] = q_send[src]
        a_sender[k] = q_sender[src]
        a_recv[k] = q_recv[src]
        a_val[k] = q_val[src]
    return a_step, a_send, a_sender, a_recv, a_val


@njit(cache=True, _nrt=False)
def bucket_send(slot, j, value, ri, b_cnt, b_sender, b_seq, b_val):
    """The event kernel's SEND: robot j's broadcast enters the send bucket of its step (`slot`)."""
    e = b_cnt[slot]
    b_sender[slot, e] = j
    b_seq[slot, e] = ri[j, R_SENT]
    b_val[slot, e] = value
    b_cnt[slot] = e + 1
    ri[j, R_SENT] += 1
