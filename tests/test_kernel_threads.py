"""abm.kernels.threads.deal: every run exactly once, taken in order by the first free chunk, errors raised after every
chunk ended."""

from __future__ import annotations

import threading
import time

import pytest

from abm.kernels.threads import deal


@pytest.mark.parametrize("n_runs,n_chunks", [(0, 4), (1, 4), (7, 1), (7, 3), (64, 8), (5, 9)])
def test_deal_gives_every_run_once_in_order(n_runs, n_chunks):
    seen, lock, names = [], threading.Lock(), set()

    def run_chunk(c, runs):
        for b in runs:
            with lock:
                seen.append((c, b))
                if c == 0:
                    names.add(threading.current_thread().name)

    deal(n_runs, n_chunks, run_chunk)
    assert sorted(b for _, b in seen) == list(range(n_runs))
    assert [b for _, b in seen] == list(range(n_runs))  # handed out in order (appended as taken, under the lock)
    assert {c for c, _ in seen} <= set(range(max(1, min(n_chunks, n_runs))))
    assert names <= {threading.current_thread().name}  # the caller takes chunk 0


def test_deal_gives_a_free_chunk_the_next_run():
    """A chunk held up by a long run does not hold up the runs after it: the other chunk takes them all."""
    release, taken = threading.Event(), {0: [], 1: []}

    def run_chunk(c, runs):
        for b in runs:
            taken[c].append(b)
            if b == 0:
                assert release.wait(10), "run 0 was never released"
            elif len(taken[0]) + len(taken[1]) == 10:
                release.set()  # every other run is taken: run 0 may end

    deal(10, 2, run_chunk)
    slow = 0 if 0 in taken[0] else 1
    assert taken[slow] == [0] and taken[1 - slow] == list(range(1, 10))


def test_deal_takes_no_new_run_once_a_chunk_failed():
    taken = []

    def run_chunk(c, runs):
        for b in runs:
            taken.append(b)
            if b == 2:
                raise ValueError("run 2 failed")
            time.sleep(0.002)  # (a run takes time: 1,000 of them 2 s, were none left out)

    with pytest.raises(ValueError, match="run 2 failed"):
        deal(50, 1, run_chunk)
    assert taken == [0, 1, 2]
    taken.clear()
    with pytest.raises(ValueError, match="run 2 failed"):
        deal(1000, 2, run_chunk)
    assert 2 in taken and len(taken) < 500


def test_deal_raises_a_chunks_error_after_the_others_finished():
    done = []

    def run_chunk(c, runs):
        if c == 1:
            raise ValueError("chunk 1 failed")
        done.append(c)

    with pytest.raises(ValueError, match="chunk 1 failed"):
        deal(6, 3, run_chunk)
    assert sorted(done) == [0, 2]
