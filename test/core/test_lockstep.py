"""The headless runner: a run without a filter sees the world a run with one sees."""

from dataclasses import replace

import numpy as np

from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.estimator import EstimatorConfig
from planar_batting_ros.core.rig import SERVE
from planar_batting_ros.experiments.lockstep import run_lockstep


def test_without_a_filter_the_world_and_the_camera_draw_the_same():
    world = WorldConfig()
    filtered = run_lockstep(world, EstimatorConfig(particle_count=50), 3.0, seed=5,
                            kidnap_times=(1.0,))
    bare = run_lockstep(world, None, 3.0, seed=5, kidnap_times=(1.0,))
    assert [f.belief for f in bare.frames] == [None] * len(filtered.frames)
    for a, b in zip(filtered.frames, bare.frames):
        assert a.time == b.time and (a.truth is None) == (b.truth is None)
        assert a.truth is None or np.array_equal(a.truth, b.truth)
        assert len(a.readings) == len(b.readings) == len(world.cameras)
        for ra, rb in zip(a.readings, b.readings):
            assert ra == rb or not (ra.visible or rb.visible)
    assert filtered.events == bare.events


def test_a_world_without_impact_noise_gets_the_same_serves():
    """The position observer of the estimation experiment relies on it."""
    world = WorldConfig()
    runs = [run_lockstep(w, None, 12.0, seed=2, kidnap_times=(6.0,))
            for w in (world, replace(world, impulse_noise_stddev=0.0))]
    serves = [[(e.x, e.y, e.detail) for e in run.events if e.kind == SERVE] for run in runs]
    assert len(serves[0]) == 2 and serves[0] == serves[1]
