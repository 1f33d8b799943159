"""ebert2020 — Bayes Bots (Ebert, Gauci, Mallmann-Trenn, Nagpal, ICRA 2020), STRATEGIES.md.

Prior Beta(1, 1) (uniform); the decision is taken the first time p > p_c (black) or 1 - p > p_c
(white) and is final; positive feedback (u+, default on) makes a decided robot broadcast its decision
in place of its observation; no hysteresis (h = 0). A receiver counts each (sender, observation
index) once: the radio here delivers each broadcast once per receiver and nothing re-broadcasts, so
every message consumed is a distinct (sender, index) (`tests/test_strategies.py` checks the
consumed count against the distinct senders' sequence numbers in the message log).

PSO (`abm optimize strategy=ebert2020`) searches (tau, s, d_mm, p_c); p_c in [0.5, 0.999], not its
validation range [0.5, 1]: at p_c = 1 no posterior is ever credible (no robot would decide), so the
top is kept just below it (0.999 is stricter than the paper's strictest 0.99); particle 0 has the
default p_c = 0.95.
"""

from abm.kernels.controller import SIDE_NONE, credible_change
from abm.kernels.layout import CHECK, RW
from abm.strategies import chiu2023
from abm.strategies.base import Param, Strategy
from abm.strategies.interface import Hooks, consume_inbox, hook, no_init, no_observe, no_receive, no_timer


@hook("pull")
def pull(i, t, key, si, sf, pi, pf, alpha, beta, inbox_white, inbox_n, ri, pulled_a, pulled_b, side, decision,
         obs_start, theta, p_c):
    """PULL: chiu2023's, but a decided robot only consumes (its decision is final) and goes on walking."""
    consume_inbox(i, alpha, beta, inbox_white, inbox_n, ri, pulled_a, pulled_b)
    if decision[i] != -1:
        side[i] = SIDE_NONE
    else:
        side[i] = credible_change(alpha[i], beta[i], theta, p_c, decision[i])
    if side[i] != SIDE_NONE:
        return CHECK
    obs_start[i] = 0
    return RW


class Reference(chiu2023.Reference):
    def credible(self, r, p: float) -> bool:
        return r.decision == -1 and super().credible(r, p)  # the first decision is final


STRATEGY = Strategy(
    name="ebert2020",
    summary="Beta(1, 1) posterior of own samples and messages, first credible decision is final, u+ by default",
    params=(
        Param("alpha0", float, 0.0, 1e6, 1.0, doc="prior white count"),
        Param("beta0", float, 0.0, 1e6, 1.0, doc="prior black count"),
        Param("p_c", float, 0.5, 1.0, 0.95, searchable=True, doc="credibility threshold (paper: 0.9, 0.95, 0.99)",
              pso_lo=0.5, pso_hi=0.999),
    ),
    hooks=Hooks(no_init, no_observe, chiu2023.message, no_receive, pull, no_timer),
    reference=Reference,
    defaults={"alpha0": 1.0, "beta0": 1.0, "p_c": 0.95, "feedback": True, "h": 0},
    fixed={"h": 0},
    final_decisions=True,
)
