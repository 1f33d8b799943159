"""chiu2023 — the paper's rule (Chiu, Nagpal, Haghighat 2023; SPEC 4), the default.

Beta posterior over own observations and every received message; a change is credible when
p = I_theta(alpha, beta) (or 1 - p) exceeds p_c on the side that changes the decision; the decision
waits h own observations (hysteresis: the world's CHECK state) and may flip; with feedback (u+) a
decided robot sends its decision instead of its colour. Messages reach it as inbox counts (white, all):
the event kernel's fast path for the paper's radio keeps them as running totals.

PSO (`abm optimize`, SPEC 8) searches (tau, s, d_mm, h): h is searched in the paper's Table I range
[0, 128] (`pso.bounds=code`: the original code's [0, 7972]), not its validation range [0, 1e9] (any hysteresis a run may use);
particle 0 has h = 0, the paper's empirical p = (282, 564, 50, 0).
"""

from abm.kernels.controller import SIDE_NONE, credible_change
from abm.kernels.layout import CHECK, RW
from abm.strategies.base import Param, Strategy
from abm.strategies import interface as I
from abm.strategies.interface import Hooks, hook, no_init, no_observe, no_receive, no_timer
from abm.strategies.reference import RuleReference

BAYES_PARAMS = (
    Param("alpha0", float, 0.0, 1e6, 0.0, doc="prior white count"),
    Param("beta0", float, 0.0, 1e6, 0.0, doc="prior black count"),
    Param("p_c", float, 0.5, 1.0, 0.95, doc="credibility threshold"),
)

# hysteresis, searched in the paper's Table I bound (the `code` bound 7972 lives in abm.pso.space)
H_PARAM = Param("h", int, 0, 10**9, 0, searchable=True, doc="hysteresis (own observations)", pso_lo=0, pso_hi=128)


@hook("message")
def message(i, t, colour, feedback, key, si, sf, pi, pf, decision):
    """SEND: the decision once decided with feedback (u+), else the last observed colour."""
    if feedback != 0 and decision[i] != -1:
        return decision[i]
    return colour


@hook("pull")
def pull(i, t, key, si, sf, pi, pf, alpha, beta, inbox_white, inbox_n, ri, pulled_a, pulled_b, side, decision,
         obs_start, theta, p_c):
    """PULL: consume the inbox into the Beta posterior, then CHECK if a change is credible."""
    I.consume_inbox(i, alpha, beta, inbox_white, inbox_n, ri, pulled_a, pulled_b)
    side[i] = credible_change(alpha[i], beta[i], theta, p_c, decision[i])
    if side[i] != SIDE_NONE:
        return CHECK
    obs_start[i] = 0
    return RW


class Reference(RuleReference):
    """SPEC 4 as written: the messages of the inbox into the posterior, the credibility test."""

    def message(self, r):
        c = self.run.c
        return r.decision if (c.feedback and r.decision != -1) else r.colour

    def credible(self, r, p: float) -> bool:
        p_c = self.run.c.p_c
        return ((r.decision == -1 and (p > p_c or 1 - p > p_c)) or (r.decision == 1 and p > p_c)
                or (r.decision == 0 and 1 - p > p_c))

    def pull(self, r) -> str:
        for m in r.inbox:
            r.alpha += m
            r.beta += 1 - m
        r.consumed += len(r.inbox)
        r.inbox = []
        r.p = p = self.run.belief(r.alpha, r.beta)
        if self.credible(r, p):
            return "CHECK"
        r.o_i = 0
        return "RW"


STRATEGY = Strategy(
    name="chiu2023",
    summary="Beta posterior of own samples and messages, credibility p_c, hysteresis h, decisions may flip",
    params=(*BAYES_PARAMS, H_PARAM),
    hooks=Hooks(no_init, no_observe, message, no_receive, pull, no_timer),
    reference=Reference,
)
