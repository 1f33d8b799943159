"""individual — chiu2023's Bayes rule with the radio off: the baseline every collective rule must beat.

A robot sends nothing and so receives nothing; its motion and observation cycle are chiu2023's
(the SEND step is spent doing nothing), so a run and its chiu2023 twin of the same seed walk the
same paths and sample the same tiles: a paired comparison of communication alone.

PSO searches chiu2023's space (tau, s, d_mm, h), h in [0, 128] (`pso.bounds=code`: [0, 7972]).
"""

from abm.strategies import chiu2023
from abm.strategies.base import Strategy
from abm.strategies.interface import NO_MESSAGE, Hooks, hook, no_init, no_observe, no_receive, no_timer


@hook("message")
def message(i, t, colour, feedback, key, si, sf, pi, pf, decision):
    """SEND: nothing (the radio is off)."""
    return NO_MESSAGE


class Reference(chiu2023.Reference):
    def message(self, r):
        return None


STRATEGY = Strategy(
    name="individual",
    summary="chiu2023 without communication (no message sent or consumed)",
    params=(*chiu2023.BAYES_PARAMS, chiu2023.H_PARAM),
    hooks=Hooks(no_init, no_observe, message, no_receive, chiu2023.pull, no_timer),
    reference=Reference,
    fixed={"feedback": False},
    uses_radio=False,
)
