"""The event kernel's scheduler for large swarms: an indexed binary min-heap of the robots keyed by
(clock, index), so the robot to resume (the lowest clock, the lowest index on ties) is at the root.
Clocks only grow: a robot whose clock grew sinks (O(log n)); small swarms scan their clocks instead.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True, _nrt=False)
def _less(a, b, clock):
    return clock[a] < clock[b] or (clock[a] == clock[b] and a < b)


@njit(cache=True, _nrt=False)
def heap_init(n, heap, pos):
    """All clocks equal (zero): the robots in index order form a heap."""
    for i in range(n):
        heap[i] = i
        pos[i] = i


@njit(cache=True, _nrt=False)
def sink(i, n, clock, heap, pos):
    """Robot i's clock grew: restore the heap below it."""
    p = pos[i]
    while True:
        c = 2 * p + 1
        if c >= n:
            break
        if c + 1 < n and _less(heap[c + 1], heap[c], clock):
            c += 1
        if not _less(heap[c], i, clock):
            break
        heap[p] = heap[c]
        pos[heap[p]] = p
        p = c
    heap[p] = i
    pos[i] = p


@njit(cache=True, _nrt=False)
def second_min(n, n_steps, clock, heap):
    """The lowest clock among the robots other than the root (n_steps if there is none)."""
    m = n_steps
    if n > 1:
        m = min(m, clock[heap[1]])
    if n > 2:
        m = min(m, clock[heap[2]])
    return m
