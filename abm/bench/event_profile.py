"""The event kernel's profile (issue 30): how many events of each kind a canonical run holds, and what each costs.

`python -m abm.bench.event_profile [PRESET] [N_RUNS]` writes an instrumented copy of `abm.kernels.events` (into a
temporary folder: nothing of abm changes), which reads the CPU's cycle counter at every turn of the scheduler's and
the running robot's loops and adds the cycles since the last reading to the kind of event the turn was (a closed-form
walk window, one CA step, a PULL, a wait, a switch to another robot, ...), plus a few calls timed on their own
(`skip.wall_trivial_steps` by case, `controller.ca_transition`, a PULL's parts). It then runs N_RUNS seeds of the
canonical scenario on one thread and prints events per run, nanoseconds per event and each kind's share of the
cycles. The counts are exact; the times are only as quiet as the machine (compare two versions in turns), and the
probes themselves cost some 10-20 ns a turn. Results are the kernel's own (the copy changes no arithmetic).
Developer tool: it patches the kernel's source by its lines (`probe_source`), and tests/test_event_profile.py checks
that every probe still finds its line.
"""

from __future__ import annotations

import importlib
import sys
import tempfile
import time
from pathlib import Path

KINDS = ["switch (scheduler, absorb, limits)", "other (loop top, sample, waits)", "crash", "timer",
         "observation cycle in one go", "walk window (closed form)", "pause window (closed form)", "static cluster",
         "wait: history/limit", "wait: PULL", "wait: blocked by neighbour", "step RW", "step CA", "step PAUSE",
         "step OBS", "step SEND", "step PULL", "step CHECK", "step into CA only (trig)",
         "  of which wall_trivial_steps", "    far from walls", "    blocked", "    moving", "    spin",
         "  ca_transition", "  PULL: absorb + inbox", "  PULL: rule.pull"]
N_PROBES = 11  # cycle-counter readings the instrumented copy holds (tests/test_event_profile.py)

_HEAD = """
import numpy as _np
from numba import types as _types
from numba.extending import intrinsic as _intrinsic
from llvmlite import ir as _ir
from numba.core import cgutils as _cgutils
PROF_ACC = _np.zeros(32, _np.uint64)
PROF_CNT = _np.zeros(32, _np.int64)
@_intrinsic
def _tsc(typingctx):
    sig = _types.uint64()
    def codegen(context, builder, signature, args):
        fnty = _ir.FunctionType(_ir.IntType(64), [])
        fn = _cgutils.get_or_insert_function(builder.module, fnty, "llvm.readcyclecounter")
        return builder.call(fn, [])
    return sig, codegen
"""


def probe_source(src: str) -> str:
    """The event kernel's source with its probes (simulate_run_async takes two more arguments first: the cycle and
    count accumulators; simulate_batch passes PROF_ACC, PROF_CNT)."""
    lines = src.split("\n")
    out = []

    def ind(s):
        return len(s) - len(s.lstrip())

    state = None
    for l in lines:
        s = l.strip()
        lead = " " * ind(l)
        if s.startswith("def simulate_run_async("):
            l = l.replace("def simulate_run_async(", "def simulate_run_async(_acc, _cnt, ")
            state = "run"
        if state == "run" and s == "while True:" and ind(l) == 4:
            out.append(l)
            out.append(" " * 8 + "_now = _tsc(); _acc[_cat] += _now - _prev; _cnt[_cat] += 1; _prev = _now; _cat = 0")
            continue
        if state == "run" and s.startswith("while True:") and ind(l) == 8:
            out.append(l)
            out.append(" " * 12 + "_now = _tsc(); _acc[_cat] += _now - _prev; _cnt[_cat] += 1; _prev = _now; _cat = 1")
            continue
        if state == "run" and s.startswith("clock = np.zeros(n, np.int64)"):
            out.append(l)
            out.append(lead + "_cat = 1; _prev = _tsc()")
            continue
        if state == "run" and s.startswith("if t >= crash_at[j]:"):
            out.append(l); out.append(lead + "    _cat = 2"); continue
        if state == "run" and s.startswith("if timed and t >= strat_next[j]:"):
            out.append(l); out.append(lead + "    _cat = 3"); continue
        if state == "run" and s.startswith("if t + n_cyc <= lim:"):
            out.append(l); out.append(lead + "    _cat = 4"); continue
        if state == "run" and s.startswith("if k > 0 or trig:"):
            out.append(l); out.append(lead + "    _cat = (5 if st == RW else 6) if k > 0 else 18"); continue
        if state == "run" and s.startswith("if touching:") and ind(l) == 16:
            out.append(l); out.append(lead + "    _cat = 7"); continue
        if state == "run" and s.startswith("k, n_exit = wall_trivial_steps("):
            out.append(lead + "_w0 = _tsc()")
            tail = [lead + t for t in (
                "_wd = _tsc() - _w0; _acc[19] += _wd; _cnt[19] += 1",
                "_wall = min(min(xs[j], ys[j]), min(size_m - xs[j], size_m - ys[j])) - 1e-9",
                "_wc = 20 if (can_skip and _wall >= clear_m + (step_m * k_in if moving else 0.0)) else (21 if blocked "
                "else (22 if moving else 23))",
                "_acc[_wc] += _wd; _cnt[_wc] += 1")]
            state = "call"
        if state == "run" and s.startswith("break") and ind(l) == 16 and "sent all it may send" in s:
            out.append(lead + "_cat = 9"); out.append(l); continue
        if state == "run" and s.startswith("break") and ind(l) == 20 and "sends deliverable by t" in s:
            out.append(lead + "_cat = 9"); out.append(l); continue
        if state == "run" and s == "if t >= limit:" and ind(l) == 12:
            out.append(l); out.append(lead + "    _cat = 8"); continue
        if state == "run" and s == "if blocked:" and ind(l) == 12:
            out.append(l); out.append(lead + "    _cat = 10"); continue
        if state == "run" and s == "ri[j, R_STEPPED] += 1" and ind(l) == 12:
            out.append(l); out.append(lead + "_cat = 11 + (0 if st == RW else 1 if st == CA else 2 if st == PAUSE else 3 if st == OBS else 4 if st == SEND else 5 if st == PULL else 6)"); continue
        if state == "run" and s.startswith("act = ca_transition("):
            out.append(lead + "_c0 = _tsc()")
            tail, state = [lead + "_acc[24] += _tsc() - _c0; _cnt[24] += 1"], "call"
        if state == "run" and s.startswith("if totals:") and ind(l) == 16:
            out.append(lead + "_p0 = _tsc()"); out.append(l); continue
        if state == "run" and s.startswith("fsm[j] = rule.pull("):
            out.append(lead + "_p1 = _tsc(); _acc[25] += _p1 - _p0; _cnt[25] += 1")
            tail, state = [lead + "_acc[26] += _tsc() - _p1; _cnt[26] += 1"], "call"
        if state == "call":  # a timed call, up to its last line (the one that ends with its closing parenthesis)
            out.append(l)
            if s.endswith(")"):
                out.extend(tail)
                state = "run"
            continue
        if s.startswith("out_covered[b] = simulate_run_async("):
            l = l.replace("simulate_run_async(", "simulate_run_async(PROF_ACC, PROF_CNT, ")
        if state == "run" and s.startswith("if absorbed < n_steps:") and ind(l) == 4:
            out.append(lead + "_now = _tsc(); _acc[_cat] += _now - _prev; _cnt[_cat] += 1")
            state = None
        out.append(l)
    text = "\n".join(out)
    return text.replace("from __future__ import annotations\n", "from __future__ import annotations\n" + _HEAD, 1)


def profile(preset: str = "optimized_u_minus", n_runs: int = 128) -> str:
    """Runs n_runs canonical seeds of a bench preset on the instrumented copy; returns the table."""
    from numba import njit

    import abm.engine as E
    from abm.bench import PRESETS
    from abm.config import RunConfig
    from abm.kernels import events
    from abm.world.scenario import Scenario

    folder = Path(tempfile.mkdtemp(prefix="abm-event-profile-"))
    (folder / "abm_event_profile_copy.py").write_text(probe_source(Path(events.__file__).read_text()))
    sys.path.insert(0, str(folder))
    mod = importlib.import_module("abm_event_profile_copy")
    sc = Scenario.from_config(RunConfig())
    ctrl = PRESETS[preset]
    kernel = E.KA
    E.KA = mod
    try:
        E.simulate(sc, ctrl, [0], threads=1, kernel="events")  # compiles the copy
        mod.PROF_ACC[:] = 0
        mod.PROF_CNT[:] = 0
        tsc = njit(lambda: mod._tsc())
        c0, w0 = tsc(), time.perf_counter()
        time.sleep(0.5)
        ghz = (tsc() - c0) / (time.perf_counter() - w0) / 1e9
        t0 = time.perf_counter()
        E.simulate(sc, ctrl, list(range(n_runs)), threads=1, kernel="events")
        wall = time.perf_counter() - t0
    finally:
        E.KA = kernel
    acc = mod.PROF_ACC.astype(float) / ghz
    cnt = mod.PROF_CNT
    tot = acc[:19].sum()
    rows = [f"{preset}: {n_runs} runs, {wall / n_runs * 1e3:.2f} ms a run (probed), cycle counter {ghz:.2f} GHz",
            f"{'event':<38} {'per run':>9} {'ns each':>8} {'share':>6}"]
    for k, name in enumerate(KINDS):
        if cnt[k]:
            rows.append(f"{name:<38} {cnt[k] / n_runs:>9.0f} {acc[k] / cnt[k]:>8.0f} {acc[k] / tot * 100:>5.1f}%")
    return "\n".join(rows)


if __name__ == "__main__":
    print(profile(sys.argv[1] if len(sys.argv) > 1 else "optimized_u_minus", int(sys.argv[2]) if len(sys.argv) > 2 else 128))
