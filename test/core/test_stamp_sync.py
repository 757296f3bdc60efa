"""The stamp synchronizer: sets released in stamp order, the same whatever the arrival order;
a missing reading waited for while its camera lives, given up once it moved past or went
silent; late readings counted."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planar_batting_ros.core.stamp_sync import StampSynchronizer

FRAME = 20_000_000  # ns


def arrivals(frames, cameras, rng, drop):
    """Readings (camera, stamp, reading) of every camera per frame, each camera's in order,
    the cameras interleaved at random; ``drop`` (camera, frame) pairs never come."""
    queues = [[(k, f * FRAME, (k, f)) for f in range(frames) if (k, f) not in drop]
              for k in range(cameras)]
    out = []
    while any(queues):
        k = rng.choice([i for i, q in enumerate(queues) if q])
        out.append(queues[k].pop(0))
    return out


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 4), st.integers(1, 30), st.integers(0, 2**32 - 1),
       st.sets(st.tuples(st.integers(0, 3), st.integers(0, 29)), max_size=10))
def test_released_sets_do_not_depend_on_arrival_order(cameras, frames, seed, drop):
    drop = {(k, f) for k, f in drop if k < cameras and f < frames - 1}
    results = []
    for order in range(3):
        sync = StampSynchronizer(cameras, silence=1.0)
        released = []
        for camera, stamp, reading in arrivals(frames, cameras,
                                               np.random.default_rng([seed, order]), drop):
            released += sync.add(camera, stamp, reading, now=0.0)
        results.append(released)
    assert results[0] == results[1] == results[2]
    stamps = [s for s, _ in results[0]]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    for stamp, readings in results[0]:
        f = stamp // FRAME
        assert readings == [None if (k, f) in drop else (k, f) for k in range(cameras)]
    # Every frame but possibly the newest ones (waiting for a camera that has not moved on).
    assert len(stamps) >= frames - 1 or drop


def test_a_silent_camera_is_waited_for_then_given_up():
    sync = StampSynchronizer(2, silence=0.25)
    assert sync.add(0, 0, "a0", now=0.0) == []
    assert sync.add(1, 0, "b0", now=0.01) == [(0, ["a0", "b0"])]
    # Camera 1 stops: camera 0's frame waits while camera 1 may only be slow...
    assert sync.add(0, FRAME, "a1", now=0.02) == []
    assert sync.add(0, 2 * FRAME, "a2", now=0.2) == []
    # ...and is fused without it once camera 1 has been silent for 0.25 s.
    assert sync.expire(now=0.27) == [(FRAME, ["a1", None]), (2 * FRAME, ["a2", None])]
    # A reading that comes after its stamp was released is late, and counted.
    assert sync.add(1, FRAME, "b1", now=0.3) == []
    assert sync.late_count == 1


def test_a_camera_that_moved_past_a_stamp_releases_it():
    sync = StampSynchronizer(2, silence=10.0)
    sync.add(0, 0, "a0", now=0.0)
    assert sync.add(1, FRAME, "b1", now=0.0) == [(0, ["a0", None])]
    assert sync.add(0, FRAME, "a1", now=0.0) == [(FRAME, ["a1", "b1"])]


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 3), st.integers(1, 20), st.integers(0, 2**32 - 1))
def test_a_paced_set_waits_for_the_pacing_stream_whatever_the_order(cameras, frames, seed):
    """Joint states (the pacing stream, twice per frame) interleaved at random with the
    cameras' readings: every set is released only once the joints have reached its stamp,
    and the released sets are those of an unpaced synchronizer."""
    rng = np.random.default_rng(seed)
    readings = arrivals(frames, cameras, rng, drop=set())
    joints = [(None, k * FRAME // 2, None) for k in range(2 * frames)]
    merged, r, j = [], 0, 0
    while r < len(readings) or j < len(joints):
        if j == len(joints) or (r < len(readings) and rng.random() < 0.5):
            merged.append(readings[r])
            r += 1
        else:
            merged.append(joints[j])
            j += 1
    paced, unpaced = StampSynchronizer(cameras, 1.0, paced=True), StampSynchronizer(cameras, 1.0)
    released, reference = [], []
    paced_to = -1
    for camera, stamp, reading in merged:
        if camera is None:
            paced_to = stamp
            out = paced.pace(stamp, now=0.0)
        else:
            out = paced.add(camera, stamp, reading, now=0.0)
            reference += unpaced.add(camera, stamp, reading, now=0.0)
        assert all(s <= paced_to for s, _ in out)
        released += out
    assert released == reference


def test_a_silent_pacing_stream_costs_latency_not_sets():
    sync = StampSynchronizer(1, silence=0.25, paced=True)
    assert sync.pace(0, now=0.0) == []
    assert sync.add(0, 0, "a0", now=0.0) == [(0, ["a0"])]
    assert sync.add(0, FRAME, "a1", now=0.02) == []  # the joints have not reached it yet
    assert sync.pace(FRAME, now=0.03) == [(FRAME, ["a1"])]
    assert sync.add(0, 2 * FRAME, "a2", now=0.04) == []
    assert sync.expire(now=0.2) == []
    assert sync.expire(now=0.3) == [(2 * FRAME, ["a2"])]  # the joints stopped: given up
