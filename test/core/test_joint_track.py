"""The joint track interpolates its samples exactly as np.interp does."""

import numpy as np

from planar_batting_ros.core.joint_track import JointTrack


def test_state_at_is_np_interp_bit_for_bit_inside_the_samples():
    for seed in range(20):
        rng = np.random.default_rng(seed)
        stamps = np.cumsum(rng.uniform(1e-4, 0.02, rng.integers(2, 400)))
        theta, rate = rng.normal(size=(2, len(stamps)))
        track = JointTrack(horizon=np.inf)
        for sample in zip(stamps, theta, rate):
            assert track.add(*sample)
        inside = np.concatenate([rng.uniform(stamps[0], stamps[-1], 200), stamps[1:-1]])
        for stamp in inside:
            assert track.state_at(stamp) == (np.interp(stamp, stamps, theta),
                                             np.interp(stamp, stamps, rate))


def test_beyond_the_samples_the_track_holds_or_extrapolates():
    track = JointTrack()
    track.add(1.0, 0.1, 0.5)
    track.add(2.0, 0.3, -0.5)
    assert track.state_at(0.5) == (0.1, 0.5)
    assert track.state_at(3.0) == (0.3 - 0.5, -0.5)
