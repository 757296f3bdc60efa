"""The rig, camera and estimator stepped together on one sim clock, without ROS.

This is the headless twin of the node graph (world_sim -> camera -> estimator, with the bat's
joint states fed to the estimator): the same core objects, called in the same order, so figures
measured here hold for the graph. Joint states reach the estimator at the physics rate, camera
readings at the camera rate (every camera of the world at the same instants, as DESIGN §3 has
them, fused in one update).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from planar_batting_ros.core import camera as camera_model
from planar_batting_ros.core.config import CameraConfig, WorldConfig
from planar_batting_ros.core.estimator import Belief, EstimatorConfig, ParticleFilter
from planar_batting_ros.core.joint_track import JointTrack
from planar_batting_ros.core.rig import SimulatedRig, WorldEvent
from planar_batting_ros.core.state import BodyState


def sinusoid(amplitude: float, frequency: float):
    """The open-loop bat of Eq. (10): theta = A sin(omega t), as (theta, rate) setpoints."""
    def command(t: float) -> tuple[float, float]:
        return amplitude * math.sin(frequency * t), amplitude * frequency * math.cos(frequency * t)
    return command


@dataclass
class Frame:
    """One camera frame: the truth (None when no object is on the table) and the belief."""

    time: float
    truth: np.ndarray | None  # (7,) x, y, phi, vx, vy, omega, shape
    belief: Belief | None  # None when the run had no filter
    readings: list[camera_model.CameraReading]  # one per camera of the world, in its order
    update_seconds: float = math.nan  # wall time the filter's update took [s]


@dataclass
class Snapshot:
    """The particle set after one frame's update (for figures like the paper's Figs. 6-7)."""

    time: float
    particles: BodyState
    weights: np.ndarray
    bat_angle: float  # [rad]


@dataclass
class Run:
    frames: list[Frame] = field(default_factory=list)
    events: list[WorldEvent] = field(default_factory=list)
    snapshots: list[Snapshot] = field(default_factory=list)
    estimator: ParticleFilter | None = None  # the filter as the run left it
    track: JointTrack | None = None
    bat_history: JointTrack | None = None  # every joint state of the run (no horizon)


def image(rig: SimulatedRig, camera: CameraConfig, rng: np.random.Generator
          ) -> camera_model.CameraReading:
    """One noisy reading of the rig's object by ``camera`` ("not visible" with none in play)."""
    if not rig.in_play:
        return camera_model.CameraReading(False, math.nan, math.nan)
    u_low, u_high, in_front = camera_model.project(rig.shapes, rig.object, camera)
    return camera_model.observe(u_low[0], u_high[0], in_front[0], camera, rng)


def run_lockstep(world: WorldConfig, estimator: EstimatorConfig | None, duration: float,
                 seed: int, command=sinusoid(math.pi / 6, 0.6), physics_period: float = 0.005,
                 on_frame=None, kidnap_times=(), snapshot_every: int = 0) -> Run:
    """Simulate ``duration`` seconds; every camera frame updates the filter.

    ``seed`` fixes the world (serves, impact noise), each camera's noise and the filter's draws
    through independent streams (a camera's draws do not depend on which others there are);
    ``estimator`` None runs the rig and the cameras alone (the frames carry no belief; the
    world and cameras draw the same). ``on_frame(frame, filter)``,
    if given, sees each frame. At each of ``kidnap_times`` the object is taken off the table
    (a drain the filter is not told of).
    Every ``snapshot_every``-th frame (0: none) the particle set is kept in ``Run.snapshots``.
    """
    kidnaps = sorted(kidnap_times)
    world_seed, camera_seed, filter_seed = np.random.SeedSequence(seed).spawn(3)
    rig = SimulatedRig(world, seed=world_seed, physics_period=physics_period)
    camera_rngs = [np.random.default_rng(s) for s in camera_seed.spawn(len(world.cameras))]
    pf = None if estimator is None else ParticleFilter(estimator, world, rig.simulator,
                                                       np.random.default_rng(filter_seed))
    track = JointTrack()
    history = JointTrack(horizon=math.inf)
    per_frame = max(1, round(1.0 / (world.cameras[0].rate * physics_period)))
    run = Run(estimator=pf, track=track, bat_history=history)
    steps = round(duration / physics_period)
    for k in range(steps):
        if kidnaps and rig.time >= kidnaps[0] - 1e-9:
            kidnaps.pop(0)
            event = rig.remove_object()
            if event is not None:
                run.events.append(event)
        run.events.extend(rig.step(*command(rig.time)))
        track.add(rig.time, rig.joint.theta, rig.joint.rate)
        history.add(rig.time, rig.joint.theta, rig.joint.rate)
        if (k + 1) % per_frame:
            continue
        truth = None if not rig.in_play else rig.object.as_matrix()[0]
        readings = [image(rig, camera, rng) for camera, rng in zip(world.cameras, camera_rngs)]
        started = time.perf_counter()
        belief = None if pf is None else pf.update(readings, rig.time, track)
        frame = Frame(rig.time, truth, belief, readings, time.perf_counter() - started)
        run.frames.append(frame)
        if pf is not None and snapshot_every and len(run.frames) % snapshot_every == 0:
            run.snapshots.append(Snapshot(rig.time, pf.particles.copy(), pf.weights,
                                          rig.joint.theta))
        if on_frame is not None:
            on_frame(frame, pf)
    return run
