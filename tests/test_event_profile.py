"""The event kernel's profiler (abm.bench.event_profile, issue 30) patches the kernel's source by its lines: every
probe must still find its line in today's kernel, and the probed copy must be valid Python that keeps the kernel's
code (it adds lines, it changes none but the two signatures it widens)."""

from __future__ import annotations

from pathlib import Path

from abm.bench import event_profile as P
from abm.kernels import events

PROBES = ["def simulate_run_async(_acc, _cnt, ", "simulate_run_async(PROF_ACC, PROF_CNT, ", "_cat = 0", "_cat = 1",
          "_cat = 2", "_cat = 3", "_cat = 4", "_cat = (5 if st == RW else 6) if k > 0 else 18", "_cat = 7", "_cat = 8",
          "_cat = 9", "_cat = 10", "_cat = 11 + (", "_wc = 20 if", "_acc[24]", "_acc[25]", "_acc[26]"]


def test_every_probe_finds_its_line():
    src = Path(events.__file__).read_text()
    probed = P.probe_source(src)
    compile(probed, "abm_event_profile_copy.py", "exec")
    assert probed.count("_tsc()") == P.N_PROBES
    missing = [p for p in PROBES if p not in probed]
    assert not missing, missing
    # the kernel's own lines are all there, in order (the probes only add lines)
    kept = iter(probed.split("\n"))
    widened = ("def simulate_run_async(", "out_covered[b] = simulate_run_async(")
    for line in src.split("\n"):
        if line.strip().startswith(widened):
            continue
        assert any(line == p for p in kept), line
