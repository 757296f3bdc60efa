"""What the planner wants the bat to do next: the BatPlan message's content, ROS-free.

A plan is one of three modes (``msg_defs/msg/BatPlan.msg`` mirrors them):

- ``HOLD``: keep the joint where it is (rate 0);
- ``SINUSOID``: the cyclic controller of Eq. (10), ``theta(t) = A sin(omega (t - start_time))``
  from ``start_time`` to ``end_time`` (the open-loop baselines E-J run one without end);
- ``STRIKE``: reach ``(strike_angle, strike_rate)`` at ``strike_time``, the predicted contact.

Times are on the node's clock (sim time in simulation) [s]; angles [rad], rates [rad/s].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

HOLD, SINUSOID, STRIKE = "hold", "sinusoid", "strike"
MODES = (HOLD, SINUSOID, STRIKE)


@dataclass(frozen=True)
class BatPlan:
    mode: str = HOLD
    strategy: str = ""  # Table I's letter, "A" .. "J"
    amplitude: float = 0.0  # SINUSOID [rad]
    frequency: float = 0.0  # SINUSOID angular frequency omega [rad/s]
    start_time: float = 0.0  # SINUSOID [s]
    end_time: float = math.inf  # SINUSOID [s]; inf: no end
    strike_time: float = math.nan  # STRIKE: predicted contact [s]
    strike_angle: float = math.nan  # STRIKE [rad]
    strike_rate: float = math.nan  # STRIKE [rad/s]
    expected_cost: float = math.nan  # expected squared distance of the COM to the goal [m^2]
    planning_time: float = 0.0  # wall time spent computing the plan [s]
    stamp: float = 0.0  # when it was made, on the node's clock [s]
