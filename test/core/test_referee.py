"""The referee scores the world's one object in floats and a batch of bodies in numpy passes:
both count the same entries by the same rule."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planar_batting_ros.core.config import WorldConfig
from planar_batting_ros.core.referee import Referee

GOAL = WorldConfig().goal
STEP = st.tuples(st.floats(0.0, 0.3), st.floats(-0.2, 0.2), st.floats(-0.2, 0.2), st.booleans(),
                 st.booleans())  # closest, end offset from the goal, live, a new serve before


@settings(max_examples=200, deadline=None)
@given(st.lists(STEP, min_size=1, max_size=60))
def test_one_body_is_scored_as_in_a_batch(steps):
    one, batch = Referee(GOAL), Referee(GOAL, count=3)
    for closest, dx, dy, live, serve in steps:
        if serve:
            one.reset()
            batch.reset(0)
        end = np.array(GOAL.center) + [dx, dy]
        alone = one.update(np.array([closest]), end[None], np.array([live]))
        together = batch.update(np.array([closest, 0.0, 1.0]), np.stack([end, end, end + 1.0]),
                                np.array([live, False, True]))
        assert alone.shape == (1, len(GOAL.deltas)) and alone.dtype == bool
        np.testing.assert_array_equal(alone[0], together[0])
        np.testing.assert_array_equal(one.inside[0], batch.inside[0])
    # the others never pass: one is out of play, one is a metre away
    np.testing.assert_array_equal(one.passes, batch.passes)
