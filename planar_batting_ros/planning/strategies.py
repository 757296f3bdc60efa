"""Table I's strategies A-J by name (DESIGN §6; the table's letters are the truth).

============  ================================================================================
strategy      what it does
============  ================================================================================
A             bat the best particle; no impact noise in planning nor in the world
B             bat the best particle; impact noise in planning (Eq. (12), approximated)
C             bat the best particle; no impact noise in planning
D             bat the whole particle set (weighted sum of the particles' costs)
E-I           open loop ``theta = A sin(omega t)`` (Eq. (13)), omega = 0.2, 0.4, 0.6, 0.8, 1.0
J             open loop, omega = 0 (the bat held at 0)
============  ================================================================================

Closed-loop strategies (A-D) alternate information gain (§V-A) and batting to the goal (§V-B),
again and again (§VI-D); open-loop ones need no filter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from planar_batting_ros.errors import ConfigError

BEST, WHOLE_SET = "best", "whole_set"

# The paper's two amplitudes: §VI.1 says pi/6, Table I's caption 0.4 [rad].
PAPER_AMPLITUDE = math.pi / 6
CAPTION_AMPLITUDE = 0.4


@dataclass(frozen=True)
class Strategy:
    name: str  # Table I's letter
    closed_loop: bool
    objective: str = BEST  # closed loop: BEST or WHOLE_SET
    planning_noise: bool = False  # closed loop: Eq. (12) over fixed noise samples
    world_noise: bool = True  # impact noise in the world (off only for A)
    omega: float = 0.0  # open loop: angular frequency of Eq. (13) [rad/s]
    description: str = ""


STRATEGIES: dict[str, Strategy] = {s.name: s for s in (
    Strategy("A", True, BEST, planning_noise=False, world_noise=False,
             description="bat best particle, no uncertainty in planning and world"),
    Strategy("B", True, BEST, planning_noise=True,
             description="bat best particle, with uncertainty in planning"),
    Strategy("C", True, BEST, planning_noise=False,
             description="bat best particle, no uncertainty in planning"),
    Strategy("D", True, WHOLE_SET, planning_noise=False, description="bat whole set"),
    *(Strategy(letter, False, omega=omega, description=f"open loop, omega = {omega:g}")
      for letter, omega in zip("EFGHIJ", (0.2, 0.4, 0.6, 0.8, 1.0, 0.0))),
)}


def strategy(name: str) -> Strategy:
    """The strategy of Table I named ``name`` ("A" .. "J"); ConfigError for any other."""
    try:
        return STRATEGIES[name.strip().upper()]
    except (KeyError, AttributeError):
        raise ConfigError(f"unknown strategy {name!r}; allowed: "
                          f"{', '.join(STRATEGIES)}") from None


def parse_strategies(text: str) -> tuple[Strategy, ...]:
    """``"A,B,E-J"`` or ``"all"`` -> the strategies, in Table I's order, each once."""
    if text.strip().lower() == "all":
        return tuple(STRATEGIES.values())
    names: list[str] = []
    for part in text.split(","):
        part = part.strip().upper()
        if len(part) == 3 and part[1] == "-":
            letters = list(STRATEGIES)
            low, high = strategy(part[0]).name, strategy(part[2]).name
            names += letters[letters.index(low):letters.index(high) + 1]
        elif part:
            names.append(strategy(part).name)
    if not names:
        raise ConfigError(f"no strategy named in {text!r}; allowed: {', '.join(STRATEGIES)}")
    return tuple(STRATEGIES[n] for n in STRATEGIES if n in names)
