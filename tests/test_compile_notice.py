"""A first command on a cold numba cache says what it is doing (issue 28): one line before the kernels
compile, a line every few seconds while they do, and one when they are cached; a warm cache says nothing."""

from __future__ import annotations

import time

from abm.kernels import numba_cache


def test_a_cold_cache_is_announced_and_followed_until_the_kernel_is_cached(tmp_path):
    lines: list[str] = []
    assert numba_cache.is_cold(cache_dir=str(tmp_path))
    assert numba_cache.say_while_compiling(lines.append, every_s=0.6, cache_dir=str(tmp_path))
    assert len(lines) == 1 and "compiling the simulation kernels" in lines[0] and "about" in lines[0]
    time.sleep(1.5)
    assert any(ln.startswith("abm: compiling ...") for ln in lines[1:])
    entry = tmp_path / "kernels_x" / f"{numba_cache.DEFAULT_KERNEL}-1234.py311.nbi"
    entry.parent.mkdir()
    entry.write_bytes(b"")  # what numba writes once the kernel is compiled
    deadline = time.monotonic() + 5
    while not lines[-1].startswith("abm: kernels compiled") and time.monotonic() < deadline:
        time.sleep(0.1)
    assert lines[-1].startswith("abm: kernels compiled")
    assert not numba_cache.is_cold(cache_dir=str(tmp_path))
    quiet: list[str] = []
    assert not numba_cache.say_while_compiling(quiet.append, cache_dir=str(tmp_path)) and quiet == []
    assert not numba_cache.is_cold()  # this process's own cache: the session compiled the event kernel
