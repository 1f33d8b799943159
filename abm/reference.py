"""Plain-Python reference of one run's step semantics (SPEC 2-7), slow and obviously literal.

No skipping of what could matter: every robot in RW reads its four front sensors with noise every step
(the only ones RW looks at), in CA all ten; a ray cast leaves out only the bodies beyond every sensor's
range (they cannot change a reading); the radio is a heapq of events keyed (delivery step, sender,
sequence, receiver). Shared pieces are only the pure functions whose own tests pin them down
(counter-based hashes, the ray cast, scipy's betainc), so the numba kernel's optimisations (bounded
sensing skips, ring-buffer queue, early exits) are what this checks. The decision rule is the strategy's
own reference (abm.strategies.reference.RuleReference), called hook by hook where the kernels call its
numba hooks: a plug-in's tests hold its rule to this run (`compare_with_kernel(ReferenceRun(sc,
controller, seed).run(sc.n_steps), simulate(sc, controller, [seed], msg_capacity=...))` is empty when
kernel and reference agree).
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.special import betainc as scipy_betainc

from abm import strategies
from abm.kernels import rng
from abm.engine import BatchResult
from abm.world import change
from abm.world.fitness import robot_fitness
from abm.world.scenario import Scenario, correct_decisions, fault_arrays, initial_poses, run_key, tile_pattern
from abm.kernels.sensing import ray_distance_m

RW, CA, PAUSE, OBS, SEND, PULL, CHECK = "RW", "CA", "PAUSE", "OBS", "SEND", "PULL", "CHECK"
STATE_ID = {RW: 0, CA: 1, PAUSE: 2, OBS: 3, SEND: 4, PULL: 5, CHECK: 6}


def belief(a: float, b: float, theta: float) -> float:
    if a == 0.0 and b == 0.0:
        return 0.5
    return float(scipy_betainc(a, b, theta))


@dataclass
class Robot:
    index: int
    x: float
    y: float
    th: float
    alpha: float
    beta: float
    state: str = RW
    command: str = "stop"
    seg: tuple = (0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0)  # x0, y0, th0, dx, dy, cos0, sin0
    c: float = 1.0  # direction (cos, sin) of the heading: the segment start's, rotated by each spin step
    s: float = 0.0
    moves: int = 0
    forward_count: int = 0
    turn_count: int = 0
    turn_dir: str = "left"
    pause: int = 0
    draws: int = 0
    o: int = 0
    o_i: int = 0
    decision: int = -1
    colour: int = 0
    p: float = 0.5
    inbox: list = field(default_factory=list)
    decisions: list = field(default_factory=list)  # (step, value)
    rule: dict = field(default_factory=dict)  # the strategy's own state (its RuleReference)
    sent: int = 0
    delivered: int = 0
    dropped: int = 0
    consumed: int = 0
    ca_steps: int = 0
    ca_run: int = 0
    ca_longest: int = 0
    fault: str = "none"  # issue 29: none, byzantine, crash (from step crash_at on), stuck (its sensor reads stuck)
    crash_at: float = math.inf
    stuck: int = -1


class ReferenceRun:
    def __init__(self, sc: Scenario, controller, seed: int):
        self.sc, self.c, self.seed = sc, controller, seed
        self.white = tile_pattern(sc, seed)
        xs, ys, ths = initial_poses(sc, seed)
        self.key = int(run_key(seed))
        self.robots = [Robot(i, float(xs[i]), float(ys[i]), float(ths[i]), float(controller.alpha0),
                             float(controller.beta0)) for i in range(sc.robot.n)]
        from abm.kernels import layout as L

        for r, (kind, arg) in zip(self.robots, fault_arrays(sc, seed).tolist()):
            r.fault = L.FAULT_NAMES[kind]
            if kind == L.FAULT_CRASH:
                r.crash_at = arg
            elif kind == L.FAULT_STUCK:
                r.stuck = arg
        self.correct = int(correct_decisions(sc, self.white[None])[0])
        self.wrong = 1 - self.correct  # what a Byzantine robot claims
        # a surface that changes (issue 29): at the start of step change_step the tiles become white_new and the
        # truth correct_new (abm.world.change)
        self.change_step = sc.change_step
        if self.change_step is not None:
            self.white_new = change.changed_white(sc.arena, seed, self.white)
            self.correct_new = int(change.truth_after(sc, self.white_new[None])[0])
        for r in self.robots:
            r.c, r.s = math.cos(r.th), math.sin(r.th)
            r.seg = (r.x, r.y, r.th, 0.0, 0.0, r.c, r.s)
            r.p = belief(r.alpha, r.beta, controller.theta)
        self.layout = sc.layout()
        # the sensors' (x, y, cos, sin) rows as Python floats: the same doubles, without numpy's per-scalar cost
        self.sensors = [tuple(float(v) for v in row) for row in self.layout]
        # a body whose centre is farther than this from a robot's centre is beyond every sensor's range (range +
        # the farthest sensor origin + the body radius, and 1 mm to spare): its ray hit would be at least the range,
        # so it cannot change any reading (min(t, range)) and the ray casts leave it out
        reach = (sc.robot.sensor_range_mm / 1000.0 + max(math.hypot(px, py) for px, py, _, _ in self.sensors)
                 + sc.robot.radius_m + 1e-3)
        self.reach2 = reach * reach
        # each robot's counter-based streams (SPEC 7), keyed once per run
        self.noise_key = [rng.py_stream_key(self.key, rng.PURPOSE_NOISE, r.index) for r in self.robots]
        self.walk_key = [rng.py_stream_key(self.key, rng.PURPOSE_WALK, r.index) for r in self.robots]
        self.drop_key = [rng.py_stream_key(self.key, rng.PURPOSE_DROP, r.index) for r in self.robots]
        self.colour_key = [rng.py_stream_key(self.key, rng.PURPOSE_COLOUR, r.index) for r in self.robots]
        self.queue: list = []
        self.sampled: set[int] = set()
        self.step_m = sc.robot.speed_mps * sc.sim.dt_s
        # a move stays inside [radius, size - radius]^2 and clear of every other body ((2 radius)^2 apart)
        rad = sc.robot.radius_m
        self.inside_lo, self.inside_hi, self.contact2 = rad, sc.arena.size_m - rad, (2 * rad) ** 2
        self.dtheta = 2.0 * sc.robot.speed_mps / sc.robot.track_m * sc.sim.dt_s
        self.t = 0
        self.messages: list = []  # (send_step, deliver_step, sender, receiver, value)
        self.samples: list = []
        # the decision rule: its own plain-Python reference, called hook by hook (abm.strategies.reference)
        self.strategy = strategies.get(controller.strategy)
        self.rule = self.strategy.reference(self, self.strategy.param_values(controller))
        self.rule.init()

    # ---- what a rule's reference may use ------------------------------------------------
    def stream_key(self, r: Robot) -> int:
        return rng.py_stream_key(self.key, rng.PURPOSE_STRATEGY, r.index)

    def belief(self, a: float, b: float) -> float:
        return belief(a, b, self.c.theta)

    def decide(self, r: Robot, value: int) -> None:
        """A new decision of robot r, logged at t + 1."""
        r.decision = value
        r.decisions.append((self.t + 1, value))

    def broadcast(self, r: Robot, value: int) -> None:
        if r.fault == "byzantine":  # every broadcast of a Byzantine robot is its rule's liar message
            value = int(self.strategy.liar.py_func(value, self.wrong))
        seq = r.sent
        r.sent += 1
        comms = self.sc.comms
        dk = self.drop_key[r.index]
        for q in self.robots:
            if q is r:
                continue
            ok = comms.range_m is None or (r.x - q.x) ** 2 + (r.y - q.y) ** 2 <= comms.range_m**2
            if ok and comms.drop_prob > 0:
                ok = rng.py_uniform01(rng.py_mix(rng.py_mix(dk, seq), q.index)) >= comms.drop_prob
            if ok:
                heapq.heappush(self.queue, (self.t + comms.latency_steps, r.index, seq, q.index, value, self.t))
            else:
                r.dropped += 1

    # ---- sensing ------------------------------------------------------------------------
    def readings(self, r: Robot, n_sensors: int = 10) -> list[float]:
        """Sensors 0..n_sensors-1 of robot r at step t (SPEC 3), each with its counter-based noise."""
        # the other bodies within reach of r's sensors (the farther ones cannot change a reading), in index order
        xs, ys, reach2 = [], [], self.reach2
        for q in self.robots:
            if q is not r and (r.x - q.x) ** 2 + (r.y - q.y) ** 2 <= reach2:
                xs.append(q.x)
                ys.append(q.y)
        x, y, c, s = r.x, r.y, r.c, r.s
        step_key = rng.py_mix(self.noise_key[r.index], self.t)  # py_sensor_normal's (robot, step) key, once
        out = []
        rng_mm, noise = self.sc.robot.sensor_range_mm, self.sc.robot.sensor_noise_mm
        size_m, radius_m, cast = self.sc.arena.size_m, self.sc.robot.radius_m, ray_distance_m.py_func
        mix, normal, sensors, n_bodies = rng.py_mix, rng.py_normal_zig, self.sensors, len(xs)
        for k in range(n_sensors):
            px, py, ch, sh = sensors[k]
            ox = x + px * c - py * s
            oy = y + px * s + py * c
            ux = c * ch - s * sh
            uy = s * ch + c * sh
            t = cast(ox, oy, ux, uy, size_m, xs, ys, n_bodies, -1, radius_m)
            exact = min(t * 1000.0, rng_mm)
            if noise == 0.0:
                out.append(exact)
                continue
            v = exact + noise * normal(mix(step_key, k))  # = rng.py_sensor_normal(key, t, k)
            out.append(min(max(v, 0.0), rng_mm))
        return out

    # ---- controller ---------------------------------------------------------------------
    def set_command(self, r: Robot, cmd: str) -> None:
        if cmd != r.command:
            r.command = cmd
            r.seg = (r.x, r.y, r.th, self.step_m * r.c, self.step_m * r.s, r.c, r.s)
            r.moves = 0

    def walk(self, r: Robot) -> None:
        if r.forward_count > 0:
            self.set_command(r, "forward")
            r.forward_count -= 1
        elif r.turn_count > 0:
            self.set_command(r, r.turn_dir)
            r.turn_count -= 1
        else:
            wk = self.walk_key[r.index]
            c3 = 3 * r.draws
            r.forward_count = int(rng.py_uniform01(rng.py_mix(wk, c3)) * int(self.c.s))
            r.turn_count = int(rng.py_uniform01(rng.py_mix(wk, c3 + 1)) * self.c.turn_steps_max)
            r.turn_dir = "left" if rng.py_uniform01(rng.py_mix(wk, c3 + 2)) < 0.5 else "right"
            r.draws += 1

    def transition(self, r: Robot) -> None:
        c, d, t = self.c, self.c.d_mm, self.t
        if t >= r.crash_at:
            return  # crashed: no timer, sensing, FSM, send
        if self.strategy.timed:
            value = self.rule.timer(r)
            if value is not None:
                self.broadcast(r, value)
        if r.state == CA:
            r.ca_steps += 1
            r.ca_run += 1
            r.ca_longest = max(r.ca_longest, r.ca_run)
        else:
            r.ca_run = 0
        if r.state == RW:
            s = self.readings(r, 4)  # RW reads only the four front sensors (the others would go unused)
            if any(v < d for v in s):
                r.state = CA
                return
            if (t + r.index) % int(c.tau) == 0:
                r.state = PAUSE
                r.pause = c.pause_steps
            self.walk(r)
        elif r.state == CA:
            s = self.readings(r)
            if all(v > d for v in s[:4]):
                r.state = RW
                return
            if (s[0] < d and s[1] < d) or (s[2] < d and s[3] < d):
                cmd = "backward"
            elif s[6] < d or s[7] < d:
                cmd = "left"
            elif s[8] < d or s[9] < d:
                cmd = "right"
            elif s[2] < s[3] or s[4] < s[5]:
                cmd = "right"
            elif s[3] < s[2] or s[5] < s[4]:
                cmd = "left"
            else:
                cmd = "right" if s[0] < s[1] else "left"
            self.set_command(r, cmd)
        elif r.state == PAUSE:
            self.set_command(r, "stop")
            if r.pause == 0:
                r.state = OBS
            else:
                r.pause -= 1
        elif r.state == OBS:
            n_t, tile_m = self.sc.arena.tiles, self.sc.tile_m
            ix = min(max(int(r.x / tile_m), 0), n_t - 1)
            iy = min(max(int(r.y / tile_m), 0), n_t - 1)
            colour = int(self.white[iy * n_t + ix])
            flip = self.sc.arena.colour_flip_prob
            if r.stuck >= 0:
                colour = r.stuck
            elif flip > 0:
                fk = self.colour_key[r.index]
                if rng.py_uniform01(rng.py_mix(fk, r.o)) < flip:
                    colour = 1 - colour
            r.alpha += colour
            r.beta += 1 - colour
            r.o += 1
            r.colour = colour
            self.rule.observe(r, colour)
            self.sampled.add(iy * n_t + ix)
            r.state = SEND
        elif r.state == SEND:
            value = self.rule.message(r)
            if value is not None:
                self.broadcast(r, value)
            r.state = PULL
        elif r.state == PULL:
            r.state = CHECK if self.rule.pull(r) == "CHECK" else RW
        elif r.state == CHECK:
            decide = False
            if int(c.h) == 0:
                decide = True
            else:
                if r.o_i == 0:
                    r.o_i = r.o
                if r.o - r.o_i >= int(c.h):
                    decide = True
                    r.o_i = 0
            if decide:
                r.decision = 0 if r.p > c.p_c else 1
                r.decisions.append((t + 1, r.decision))
            r.state = RW

    # ---- motion -------------------------------------------------------------------------
    def move(self, r: Robot) -> None:
        if self.t >= r.crash_at:
            return  # crashed: it stays where it stopped (an obstacle)
        x0, y0, th0, dx, dy, c0, s0 = r.seg
        if r.command in ("forward", "backward"):
            k = r.moves + 1
            sign = 1.0 if r.command == "forward" else -1.0
            nx = x0 + k * dx if sign > 0 else x0 - k * dx
            ny = y0 + k * dy if sign > 0 else y0 - k * dy
            lo, hi, contact2 = self.inside_lo, self.inside_hi, self.contact2
            inside = lo <= nx <= hi and lo <= ny <= hi
            if inside and all((nx - q.x) ** 2 + (ny - q.y) ** 2 >= contact2 for q in self.robots if q is not r):
                r.moves = k
                r.x, r.y = nx, ny
        elif r.command in ("left", "right"):
            # SPEC 2 from the segment start: the heading th0 +- m dtheta, and its direction (cos0, sin0)
            # rotated by m dtheta (angle addition, as the kernels do)
            r.moves += 1
            m = r.moves
            cm, sm = math.cos(m * self.dtheta), math.sin(m * self.dtheta)
            if r.command == "left":
                r.th = th0 + m * self.dtheta
                r.c, r.s = c0 * cm - s0 * sm, s0 * cm + c0 * sm
            else:
                r.th = th0 - m * self.dtheta
                r.c, r.s = c0 * cm + s0 * sm, s0 * cm - c0 * sm

    def step(self) -> None:
        t = self.t
        if t == self.change_step:  # the surface changes now: observations from this step on read the new one
            self.white = self.white_new
            self.wrong = 1 - self.correct_new
        while self.queue and self.queue[0][0] <= t:
            deliver, sender, _, receiver, value, sent_at = heapq.heappop(self.queue)
            q = self.robots[receiver]
            if self.strategy.messages == "counts":
                q.inbox.append(value)
            elif deliver < q.crash_at:  # a crashed robot's rule hears nothing more
                self.rule.receive(q, sender, sent_at, value)
            q.delivered += 1
            self.messages.append((sent_at, deliver, sender, receiver, value))
        for r in self.robots:
            self.transition(r)
        for r in self.robots:
            self.move(r)
        self.t += 1

    def sample(self) -> tuple:
        return (self.t, [(r.x, r.y, r.th, r.p, STATE_ID[r.state], r.decision) for r in self.robots], len(self.sampled))

    def run(self, n_steps: int, sample_every: int = 0) -> "ReferenceRun":
        for _ in range(n_steps):
            if sample_every and self.t % sample_every == 0:
                self.samples.append(self.sample())
            self.step()
        if sample_every and self.t % sample_every == 0:
            self.samples.append(self.sample())
        return self

    def truth_at(self, logged_step: int) -> int:
        """The truth a decision logged at `logged_step` (made during step logged_step - 1) is judged against."""
        if self.change_step is not None and logged_step - 1 >= self.change_step:
            return self.correct_new
        return self.correct

    def robot_fitness(self) -> list[float]:
        final = self.correct if self.change_step is None else self.correct_new
        return [robot_fitness([s * self.sc.sim.dt_s for s, _ in r.decisions], [v for _, v in r.decisions],
                              [self.truth_at(s) for s, _ in r.decisions], self.sc.penalty_s, final_correct=final)
                for r in self.robots]


def compare_with_kernel(ref: ReferenceRun, res: BatchResult, b: int = 0) -> list[str]:
    """Differences between the reference and row b of a kernel result (empty list: identical)."""
    from abm.kernels import stepped as K

    diffs = []
    ri, rf = res.robot_int[b], res.robot_float[b]
    for r in ref.robots:
        i = r.index
        pose_k = (rf[i, K.F_X], rf[i, K.F_Y], rf[i, K.F_THETA])
        if pose_k != (r.x, r.y, r.th):
            diffs.append(f"robot {i} pose kernel={pose_k} ref={(r.x, r.y, r.th)}")
        n = ri[i, K.R_N_DEC]
        kd = list(zip(res.dec_step[b, i, :n].tolist(), res.dec_val[b, i, :n].tolist()))
        if kd != r.decisions:
            diffs.append(f"robot {i} decisions kernel={kd} ref={r.decisions}")
        counters = {
            "n_obs": (ri[i, K.R_N_OBS], r.o), "sent": (ri[i, K.R_SENT], r.sent),
            "delivered": (ri[i, K.R_DELIVERED], r.delivered), "dropped": (ri[i, K.R_DROPPED], r.dropped),
            "consumed": (ri[i, K.R_CONSUMED], r.consumed), "ca_steps": (ri[i, K.R_CA_STEPS], r.ca_steps),
            "ca_longest": (ri[i, K.R_CA_LONGEST], r.ca_longest), "final": (ri[i, K.R_FINAL], r.decision),
            "alpha": (rf[i, K.F_ALPHA], r.alpha), "beta": (rf[i, K.F_BETA], r.beta),
        }
        for name, (kv, rv) in counters.items():
            if kv != rv:
                diffs.append(f"robot {i} {name} kernel={kv} ref={rv}")
        if abs(res.robot_fitness[b, i] - ref.robot_fitness()[i]) > 1e-9:
            diffs.append(f"robot {i} fitness kernel={res.robot_fitness[b, i]} ref={ref.robot_fitness()[i]}")
    if res.msg_log is not None:
        m = int(res.msg_count[b])
        km = [tuple(int(v) for v in row) for row in res.msg_log[b, :m]]
        if km != ref.messages:
            diffs.append(f"messages differ: kernel {len(km)} ref {len(ref.messages)}")
    return diffs
