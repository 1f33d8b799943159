"""What `abm optimize` searches: the world's walk parameters (tau, s, d_mm; SPEC 8) followed by the
chosen strategy's `searchable` parameters in declaration order (abm.strategies).

    chiu2023, individual: (tau, s, d_mm, h)                       the paper's vector
    ebert2020:            (tau, s, d_mm, p_c)
    dmvd, dmmd, dc:       (tau, s, d_mm, explore_mean_s, dissemination_g_s)

Bounds: the walk's are the paper's Table I (`bounds=paper`) or the original code's (`bounds=code`:
s <= t_a); a strategy parameter's are its `Param.pso_bounds` (its PSO range where the strategy
declares one, else its validation range), and under `bounds=code` the original code's bound where
that code had one (h <= 7972). Particle 0 (the "empirical" particle) is the paper's walk
(282, 564, 50) followed by each strategy parameter's default; for chiu2023 that is the paper's
p = (282, 564, 50, 0). tau, s and integer strategy parameters (h) are truncated when a particle is
evaluated (`controllers`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from abm import config as C
from abm.errors import ConfigError

WALK = ("tau", "s", "d_mm")
EMPIRICAL_WALK = (282.0, 564.0, 50.0)  # the paper's p without h
BOUNDS = ("paper", "code")
CODE_UPPER = {"h": 7972.0}  # the original code's bounds of strategy parameters (pso.bounds=code)


def walk_bounds(name: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(lower, upper) of (tau, s, d_mm): the paper's Table I, or the original code's."""
    t_s, t_a = C.T_S_STEPS, C.T_A_STEPS
    lower = (t_s / 5, t_s / 5, 5.0)
    if name == "paper":
        return lower, (5 * t_s, 5 * t_a, 145.0)
    if name == "code":
        return lower, (5 * t_s, t_a, 145.0)
    raise ConfigError("pso.bounds", name, f"one of {list(BOUNDS)}")


@dataclass(frozen=True)
class SearchSpace:
    """One dimension per name: bounds, the empirical particle, and which are truncated to integers."""

    strategy: str
    names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    empirical: tuple[float, ...]
    integer: tuple[bool, ...]

    @property
    def dim(self) -> int:
        return len(self.names)

    def controllers(self, base, positions: np.ndarray, feedback: bool | None = None) -> list:
        """Controllers for positions [P, dim] (in `names` order) on top of `base`; integer
        dimensions truncated."""
        positions = np.asarray(positions, dtype=float)
        if positions.ndim != 2 or positions.shape[1] != self.dim:
            raise ValueError(f"positions of shape {positions.shape} are not {self.dim}-D rows {list(self.names)} "
                             f"(strategy {self.strategy})")
        out = []
        fb = base.feedback if feedback is None else bool(feedback)
        from abm.strategies.base import controller_fields

        fields = controller_fields()
        for row in positions:
            values = {n: int(v) if i else float(v) for n, v, i in zip(self.names, row, self.integer)}
            own = {n: v for n, v in values.items() if n not in fields}  # a plug-in's: controller.params
            values = {n: v for n, v in values.items() if n in fields}
            params = {**(base.params or {}), **own} if own else base.params
            out.append(dataclasses.replace(base, name="particle", feedback=fb, params=params, **values))
        return out

    def describe(self, x) -> str:
        """`(tau=282, s=564, d=50.0, h=0)`: integers truncated, d_mm as d."""
        parts = []
        for n, v, i in zip(self.names, x, self.integer):
            v = float(v)
            if n == "d_mm":
                parts.append(f"d={v:.1f}")
            else:
                parts.append(f"{n}={int(v)}" if i else f"{n}={v:.4g}")
        return f"({', '.join(parts)})"


def space(strategy: str = "chiu2023", bounds: str = "paper") -> SearchSpace:
    """The search space of `strategy` under the named walk bounds."""
    from abm import strategies

    strat = strategies.get(strategy)
    lower, upper = walk_bounds(bounds)
    names, lower, upper = list(WALK), list(lower), list(upper)
    empirical, integer = list(EMPIRICAL_WALK), [True, True, False]
    for p in strat.params:
        if not p.searchable:
            continue
        lo, hi = p.pso_bounds
        if bounds == "code" and p.name in CODE_UPPER:
            hi = CODE_UPPER[p.name]
        names.append(p.name)
        lower.append(lo)
        upper.append(hi)
        empirical.append(float(p.default))
        integer.append(p.kind is int)
    return SearchSpace(strategy, tuple(names), tuple(lower), tuple(upper), tuple(empirical), tuple(integer))


def space_of(controller, bounds: str = "paper") -> SearchSpace:
    """The search space of a controller config's strategy."""
    return space(getattr(controller, "strategy", "chiu2023"), bounds)
