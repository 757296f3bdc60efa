"""Benchmark: how closely the world's arm meets a strike's target at the contact time.

``python -m planar_batting_ros.bench.strike_tolerance [--targets 2000] [--seed 0]``

Random start states the arm can be in, contact times on the arm's 5 ms period (0.02-2 s ahead)
and targets anywhere in the joint's range; those the strike can reach exactly
(:func:`~planar_batting_ros.planning.strike.is_feasible`) are planned, and
:class:`~planar_batting_ros.core.bat.JointFollower` at 200 Hz follows the setpoints the bat
controller sends, ``(theta(t), theta_dot(t + dt))``. Printed: the largest and 99th-percentile
errors in angle and rate at the contact time, for strikes planned with
:func:`~planar_batting_ros.planning.strike.planning_limits` (the controller's) and at the full
acceleration limit (why the margin).
"""

from __future__ import annotations

import argparse

import numpy as np

from planar_batting_ros.core.bat import JointFollower
from planar_batting_ros.core.config import BatConfig
from planar_batting_ros.planning import strike

PERIOD = 0.005  # [s] the world's arm at 200 Hz


def feasible_cases(config: BatConfig, limits: BatConfig, count: int, seed: int):
    """``count`` (start joint, contact time [s], (angle, rate) target) the strike can reach."""
    rng = np.random.default_rng(seed)
    cases = []
    while len(cases) < count:
        joint = JointFollower(config, rng.uniform(config.angle_min, config.angle_max),
                              rng.uniform(-1, 1))
        duration = PERIOD * rng.integers(4, 400)
        target = (rng.uniform(config.angle_min, config.angle_max), rng.uniform(-1, 1))
        if strike.is_feasible(limits, 0.0, joint.theta, joint.rate, duration, *target):
            cases.append((joint, duration, target))
    return cases


def contact_errors(cases, limits: BatConfig) -> np.ndarray:
    """(M, 2) |angle error| [rad] and |rate error| [rad/s] of the arm at each contact time."""
    errors = []
    for joint, duration, target in cases:
        trajectory = strike.plan_strike(limits, 0.0, joint.theta, joint.rate, duration, *target)
        t = PERIOD * np.arange(int(round(duration / PERIOD)))
        angles, _ = trajectory.sample(t)
        _, rates_ahead = trajectory.sample(t + PERIOD)
        for setpoint in zip(angles, rates_ahead):
            joint.step(*setpoint, PERIOD)
        errors.append((abs(joint.theta - target[0]), abs(joint.rate - target[1])))
    return np.array(errors)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--targets", type=int, default=2000, help="feasible targets tried")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    config = BatConfig()
    for name, limits in (("planning_limits", strike.planning_limits(config)),
                         ("full limits", config)):
        errors = contact_errors(feasible_cases(config, limits, args.targets, args.seed), limits)
        print(f"{name}: {len(errors)} targets, angle error max {errors[:, 0].max():.2e} rad "
              f"(p99 {np.percentile(errors[:, 0], 99):.2e}), rate error max "
              f"{errors[:, 1].max():.2e} rad/s (p99 {np.percentile(errors[:, 1], 99):.2e})")


if __name__ == "__main__":
    main()
