"""The radio (SPEC 5): broadcasts into the stepped kernel's event queue; the event kernel's per-step
send buckets (absorb_sends) enter the inboxes once every robot is past their step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, uint64

from abm import rng
from abm.cells import query
from abm.layout import R_DELIVERED, R_DROPPED, R_SENT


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


@njit(cache=True, _nrt=False, inline="always")
def _deliver(k, val, s, latency, n_steps, clock, inbox_white, inbox_n, ri, pend_tag, pend_w, pend_n):
    """A message of step s reaches robot k: deliverable from step s + latency on. When robot k's clock is
    there already, any PULL of robot k from now on consumes it (the inbox); else it waits in robot k's
    ring of pending deliveries, one slot per delivery step (a slot that still holds an older step's
    messages, due before robot k's clock, empties into the inbox first)."""
    d = s + latency
    if d <= n_steps - 1:
        ri[k, R_DELIVERED] += 1
    if d <= clock[k]:
        inbox_white[k] += val
        inbox_n[k] += 1
        return
    slot = d & (pend_tag.shape[1] - 1)
    if pend_tag[k, slot] != d:
        if pend_tag[k, slot] >= 0:
            inbox_white[k] += pend_w[k, slot]
            inbox_n[k] += pend_n[k, slot]
        pend_tag[k, slot] = d
        pend_w[k, slot] = 0
        pend_n[k, slot] = 0
    pend_w[k, slot] += val
    pend_n[k, slot] += 1


@njit(cache=True, _nrt=False)
def due_pending(k, t, inbox_white, inbox_n, pend_tag, pend_w, pend_n):
    """Robot k pulls at step t: its pending deliveries due by t enter its inbox."""
    for slot in range(pend_tag.shape[1]):
        if 0 <= pend_tag[k, slot] <= t:
            inbox_white[k] += pend_w[k, slot]
            inbox_n[k] += pend_n[k, slot]
            pend_tag[k, slot] = -1


@njit(cache=True, _nrt=False)
def absorb_sends(absorbed, upto, n, n_steps, hmask, b_cnt, b_sender, b_seq, b_val, drop_key, drop_p,
                 inbox_white, inbox_n, ri, latency, comm_range, clock, xs, ys, hx, hy, cell_w, n_cells, c_head,
                 c_nxt, slack_m, rcv, pend_tag, pend_w, pend_n):
    """Sends of steps absorbed .. upto - 1 (complete: every robot is past them) reach every other robot
    in range at send time (positions from the pose histories hx, hy), with their counter-based drops,
    exactly as `broadcast` enqueues them; receivers out of range count as dropped, as there. A finite
    range with a cell list (c_head non-empty) looks only at the robots whose current position is within
    range + slack_m of the sender (no robot is further than slack_m from where it stood at any step
    still in the history). Returns the new `absorbed`."""
    comm_r2 = comm_range * comm_range
    local = comm_range < math.inf
    cells = local and c_head.shape[0] > 0
    while absorbed < upto:
        s = absorbed
        slot = s & hmask
        for e in range(b_cnt[slot]):
            snd = b_sender[slot, e]
            seq = b_seq[slot, e]
            val = b_val[slot, e]
            if cells:
                sx = hx[snd, slot]
                sy = hy[snd, slot]
                m = query(sx, sy, comm_range + slack_m, snd, xs, ys, cell_w, n_cells, c_head, c_nxt, rcv)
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
                _deliver(k, val, s, latency, n_steps, clock, inbox_white, inbox_n, ri, pend_tag, pend_w, pend_n)
            ri[snd, R_DROPPED] += n - 1 - reached
        b_cnt[slot] = 0
        absorbed += 1
    return absorbed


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
