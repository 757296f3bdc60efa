"""planner: ``estimator/particles`` + ``estimator/belief`` + ``joint_states`` -> a BatPlan.

A thin node around the core :class:`~planar_batting_ros.planning.planner.Planner` (Table I's
strategy ``strategy``, "A" .. "J"). Each belief is paired with the particle set of the same stamp
(the estimator publishes both per update; they may arrive in either order) and handed to
``Planner.decide`` with the newest measured joint state, at the belief's stamp; when the decision
is a new plan it is published on ``planner/bat_plan`` (BatPlan, stamped with that time) and logged
with its planning time (``BatPlan.planning_time``, the decision's wall time [s]). Decisions run in
a thread of their own, always on the newest paired belief: while one takes seconds (the look-ahead
on a loaded machine), the executor keeps taking the beliefs that arrive, and the next decision
starts from the latest of them instead of working through a backlog of stale ones. Once a belief is
handled (a plan published of it or not) the node says so on ``planner/status`` (PlannerStatus,
stamped with the belief's stamp): a world_sim paced by it (``paced_by:=planner/status``) holds sim
time until then, so that decisions take no sim time. While it has nothing to decide on, the node
repeats its newest handled stamp every ``IDLE_STATUS_PERIOD`` with ``idle`` set: a frame lost on
its way (published before a subscription matched, a camera or the estimator restarted) would
otherwise hold a paced clock for good. A decision still running after ``SLOW_DECISION`` seconds
has every thread's stack written to the node's log, once. A strike decided too late (its strike time
already past on the node's clock when the decision is done: a long decision near the contact) is
not published, with a warning: the bat controller would refuse it and hold, while the plan it
follows is still the best one it has. A closed-loop strategy publishes HOLD until its first belief;
an open-loop one (E-J) publishes its one sinusoid at its first joint state and needs no estimator.
When sim time jumps back (world_sim restarted, a looping replay;
:class:`~planar_batting_ros.nodes.common.TimeJumps` on the stamps of its inputs) the planner
forgets its plan, its cycle and the messages waiting to be paired, and starts again as at start-up;
a decision still running for the old time is not published.

Parameters: ``strategy``, ``world_config``, ``random_seed``, and every field of
:class:`~planar_batting_ros.planning.planner.PlannerConfig` (validated by it at start-up).
The look-ahead's filter runs with :class:`EstimatorConfig`'s defaults. QoS: beliefs, particles
and joint states as sensor streams; plans and statuses as events.
"""

from __future__ import annotations

import dataclasses
import faulthandler
import sys
import threading
import time

import numpy as np
from planar_batting_msgs.msg import BatPlan, Belief, ParticleSet, PlannerStatus
from rclpy.clock import Clock
from rclpy.node import Node
from sensor_msgs.msg import JointState

from planar_batting_ros.core.config import load_world_config
from planar_batting_ros.core.state import BodyState
from planar_batting_ros.core.warm_up import compile_kernels
from planar_batting_ros.errors import PlanarBattingError
from planar_batting_ros.nodes import conversions
from planar_batting_ros.nodes.common import (
    EVENT_QOS,
    SENSOR_QOS,
    TimeJumps,
    declare,
    default_config_path,
    refusals,
    run,
    seeded_sequence,
    tolerant_publisher,
)
from planar_batting_ros.planning.plan import HOLD, STRIKE
from planar_batting_ros.planning.planner import Planner as PlannerCore
from planar_batting_ros.planning.planner import PlannerConfig
from planar_batting_ros.planning.strategies import STRATEGIES

PAIRING_WINDOW = 1.0  # [s] a belief waits this long (in stamps) for its particle set
# [s] of wall time a belief waits for its particle set before it is given up as handled: paced,
# sim time waits for it, and no later stamp would come to make the window pass.
PAIRING_TIMEOUT = 1.0
IDLE_STATUS_PERIOD = 0.25  # [s] of wall time between the statuses of an idle planner
SLOW_DECISION = 60.0  # [s] of wall time after which a running decision's stacks are logged


def declare_planner_settings(node: Node) -> PlannerConfig:
    """One ROS parameter per PlannerConfig field; returns the validated settings."""
    defaults = PlannerConfig()
    values = {}
    for field in dataclasses.fields(PlannerConfig):
        default = getattr(defaults, field.name)
        if isinstance(default, tuple):
            default = [float(v) for v in default]
        value = declare(node, field.name, default,
                        f"planner setting {field.name} (PlannerConfig in planning/planner.py)",
                        read_only=True)
        values[field.name] = tuple(value) if isinstance(value, list) else value
    try:
        return PlannerConfig(**values).validate()
    except PlanarBattingError:
        raise
    except (TypeError, ValueError) as error:
        raise PlanarBattingError(f"planner settings: {error}") from error


class Planner(Node):
    NODE_NAME = "planner"

    def __init__(self, **kwargs):
        # Compiled (or loaded) before the node joins the graph (the rollouts' kernels).
        compile_kernels()
        super().__init__(self.NODE_NAME, **kwargs)
        name = declare(self, "strategy", "C",
                       f"Table I's strategy: one of {', '.join(STRATEGIES)}", read_only=True)
        path = declare(self, "world_config", default_config_path("world.yaml"),
                       "path of the world YAML (the rollouts' physics, the bat, the goal)",
                       read_only=True)
        seed = declare(self, "random_seed", 2, "seed of the planner's draws; -1: entropy",
                       low=-1, high=2**31 - 1, read_only=True)
        settings = declare_planner_settings(self)
        world = load_world_config(path)
        rng = np.random.default_rng(seeded_sequence(seed))
        self.core = PlannerCore(name, world, settings=settings, rng=rng)
        self.joint: tuple[float, float] | None = None
        self.beliefs: dict[float, Belief] = {}  # waiting for their particle sets, by stamp
        self._arrivals: dict[float, float] = {}  # their wall-clock arrival [s], by stamp
        self.particle_sets: dict[float, ParticleSet] = {}  # waiting for their beliefs
        self.published = None  # the last plan published (core BatPlan)
        self.late = None  # the last plan decided too late to publish
        self.late_decisions = 0
        self.planning_times: list[float] = []
        self._core_lock = threading.Lock()  # the core planner is used by one thread at a time
        self._newest_lock = threading.Lock()
        self._newest = None  # (era, stamp, Belief, ParticleSet) waiting for the decision thread
        self.jumps = TimeJumps()
        self.era = 0  # how many times sim time went back
        self.newest_handled = 0.0  # the newest stamp handled in this era [s]
        self._deciding = False  # the decision thread holds a paired belief
        self._core_era = 0  # the era the core's plan belongs to
        self._wake, self._stop = threading.Event(), threading.Event()
        self._failure: Exception | None = None
        self._decider = threading.Thread(target=self._decide_loop, name="planner decisions",
                                         daemon=True)
        self._decider.start()
        self.plan_pub = tolerant_publisher(self, BatPlan, "planner/bat_plan", EVENT_QOS)
        self.status_pub = tolerant_publisher(self, PlannerStatus, "planner/status", EVENT_QOS)
        self.create_timer(0.25 * PAIRING_TIMEOUT, self._give_up_unpaired, clock=Clock())
        self.create_timer(IDLE_STATUS_PERIOD, self._say_if_idle, clock=Clock())
        self.create_subscription(JointState, "joint_states", self._on_joint, SENSOR_QOS)
        self.create_subscription(Belief, "estimator/belief", self._on_belief, SENSOR_QOS)
        self.create_subscription(ParticleSet, "estimator/particles", self._on_particles,
                                 SENSOR_QOS)
        self.get_logger().info(f"planner: strategy {self.core.strategy.name} "
                               f"({self.core.strategy.description}), seed {seed}")

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _saw(self, stream: str, stamp: float) -> None:
        """Start again if ``stamp`` says sim time went back in ``stream``: a new era, the
        unpaired messages dropped; the core is reset at its next use (a decision may hold it
        for seconds, and the executor must not wait for that)."""
        newest = self.jumps.went_back(stream, stamp)
        if newest is None:
            return
        self.get_logger().warning(f"planner: sim time went back from {newest:.3f} s to "
                                  f"{stamp:.3f} s ({stream}): starting again")
        with self._newest_lock:
            self.era += 1
            self.newest_handled = 0.0
            self.beliefs.clear()
            self.particle_sets.clear()
            self._newest = None

    def _core_of(self, era: int) -> bool:
        """With the core lock held: bring the core to the current era (reset after a jump);
        whether ``era`` is the current one."""
        if self._core_era != self.era:
            self._core_era = self.era
            self.core.reset()
            self.published = self.late = None
        return era == self.era

    def _on_joint(self, msg: JointState) -> None:
        joint = conversions.bat_joint(msg)
        if joint is None:
            return
        now = conversions.to_seconds(msg.header.stamp)
        self._saw("joint_states", now)
        self.joint = joint
        if (self.published is None or self._core_era != self.era) and \
                self._core_lock.acquire(blocking=False):  # else a decision runs: next time
            # Open loop: the one sinusoid; closed loop: HOLD until the first belief.
            try:
                if self._core_of(self.era) and self.published is None:
                    self._publish(self.core.decide(None, None, None, joint, now), now)
            finally:
                self._core_lock.release()

    def _on_belief(self, msg: Belief) -> None:
        stamp = conversions.to_seconds(msg.header.stamp)
        self._saw("estimator/belief", stamp)
        self.beliefs[stamp] = msg
        self._arrivals[stamp] = time.monotonic()
        self._decide_if_paired(stamp)

    def _give_up_unpaired(self) -> None:
        """Beliefs whose particle sets have not come within PAIRING_TIMEOUT (a set published
        before the estimator saw this node, at start-up) are handled without a decision."""
        now = time.monotonic()
        with self._newest_lock:
            given_up = [s for s in self.beliefs if now - self._arrivals[s] > PAIRING_TIMEOUT]
            for stamp in given_up:
                del self.beliefs[stamp]
            era = self.era
        if given_up:
            self.get_logger().warning(f"planner: no particle set came for the belief of "
                                      f"{max(given_up):.3f} s; not deciding on it")
            self._handled(era, max(given_up), 0.0)

    def _on_particles(self, msg: ParticleSet) -> None:
        stamp = conversions.to_seconds(msg.header.stamp)
        self._saw("estimator/particles", stamp)
        self.particle_sets[stamp] = msg
        self._decide_if_paired(stamp)

    def _decide_if_paired(self, stamp: float) -> None:
        self._forget_before(stamp - PAIRING_WINDOW)
        if stamp not in self.beliefs or stamp not in self.particle_sets:
            return
        with self._newest_lock:
            paired = (self.era, stamp, self.beliefs.pop(stamp), self.particle_sets.pop(stamp))
            if self._newest is None or self._newest[1] < stamp:
                self._newest = paired
        self._wake.set()

    def _decide_loop(self) -> None:
        try:
            while not self._stop.is_set():
                if not self._wake.wait(0.1):
                    continue
                self._wake.clear()
                with self._newest_lock:
                    paired, self._newest = self._newest, None
                    self._deciding = paired is not None
                if paired is not None and not self._stop.is_set():
                    started = time.perf_counter()
                    faulthandler.dump_traceback_later(SLOW_DECISION, file=sys.stderr)
                    try:
                        self._decide(*paired)
                    finally:
                        faulthandler.cancel_dump_traceback_later()
                        self._deciding = False
                    self._handled(*paired[:2], time.perf_counter() - started)
        except Exception as error:  # noqa: BLE001 - handed to the main thread
            if self._stop.is_set() or not self.context.ok():
                return  # a publish interrupted by the shutdown
            self._failure = error
            self.context.try_shutdown()

    def _decide(self, era: int, stamp: float, belief_msg: Belief,
                particle_msg: ParticleSet) -> None:
        joint = self.joint
        if joint is None or not self.core.needs_filter:
            return
        rows, weights = conversions.particle_rows(particle_msg)
        if len(weights) == 0:
            return
        with self._core_lock:
            if not self._core_of(era):
                return  # paired before sim time went back
            plan = self.core.decide(conversions.belief_summary(belief_msg),
                                    BodyState.from_matrix(rows), weights / weights.sum(),
                                    joint, stamp)
            if era == self.era:  # else sim time went back while it was decided
                self._publish(plan, stamp)

    def _handled(self, era: int, stamp: float, planning_time: float) -> None:
        """Say on planner/status that the belief of ``stamp`` is handled (what paces sim
        time); a belief of before a jump back paces nothing."""
        if era == self.era:
            self.newest_handled = max(self.newest_handled, stamp)
            self.status_pub.publish(conversions.planner_status(stamp, planning_time,
                                                               self._idle()))

    def _idle(self) -> bool:
        """Nothing to decide on: no decision running or waiting, no belief waiting for its
        particle set (a particle set waiting for its belief does not count: that belief may
        have been lost, and nothing else would ever end the wait)."""
        return not (self._deciding or self._newest is not None or self.beliefs)

    def _say_if_idle(self) -> None:
        if self._idle():
            self.status_pub.publish(conversions.planner_status(self.newest_handled, 0.0, True))

    def _forget_before(self, stamp: float) -> None:
        """Drop unpaired messages stamped before ``stamp`` (their partner was lost)."""
        for waiting in (self.beliefs, self.particle_sets):
            for old in [s for s in waiting if s < stamp]:
                del waiting[old]
        for old in [s for s in self._arrivals if s not in self.beliefs]:
            del self._arrivals[old]

    def _publish(self, plan, now: float) -> None:
        if plan is self.published or plan is self.late:
            return
        if plan.mode == STRIKE and plan.strike_time < self._now():
            self.late, self.late_decisions = plan, self.late_decisions + 1
            self.get_logger().warning(
                f"planner: not publishing a strike due at {plan.strike_time:.3f} s, decided "
                f"for {now:.3f} s in {1e3 * plan.planning_time:.0f} ms: it is "
                f"{self._now():.3f} s already ({self.late_decisions} so far)")
            return
        if (self.published is not None and plan.mode == HOLD
                and self.published.mode == HOLD):
            return  # still holding
        self.published = plan
        if plan.stamp == 0.0 and now:
            plan = dataclasses.replace(plan, stamp=now)
        self.plan_pub.publish(conversions.bat_plan(plan))
        self.planning_times.append(plan.planning_time)
        self.get_logger().info(_describe(plan))

    def close(self) -> None:
        """Stop the decision thread (before the node is destroyed); raise what failed in it."""
        self._stop.set()
        self._wake.set()
        self._decider.join(timeout=30.0)
        if self.planning_times:
            ms = 1e3 * np.asarray(self.planning_times)
            print(f"planner: {len(ms)} plans, planning time p50 {np.median(ms):.1f} ms, "
                  f"max {ms.max():.1f} ms, {self.late_decisions} strikes decided too late"
                  f"{refusals([self.plan_pub])}", file=sys.stderr, flush=True)
        if self._failure is not None:
            raise self._failure


def _describe(plan) -> str:
    """One log line per decision, with its planning time."""
    head = f"planner: {plan.strategy} at {plan.stamp:.3f} s: {plan.mode}"
    if plan.mode == "sinusoid":
        body = (f" A {plan.amplitude:.3f} rad, omega {plan.frequency:.2f} rad/s, from "
                f"{plan.start_time:.3f} to {plan.end_time:.3f} s")
    elif plan.mode == "strike":
        body = (f" {plan.strike_angle:.4f} rad, {plan.strike_rate:.4f} rad/s at "
                f"{plan.strike_time:.3f} s, expected cost {plan.expected_cost:.3g} m^2")
    else:
        body = ""
    return f"{head}{body}; planned in {1e3 * plan.planning_time:.1f} ms"


def main(args=None):
    run(Planner, args)


if __name__ == "__main__":
    main()
