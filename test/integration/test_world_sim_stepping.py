"""world_sim steps in a thread of its own: it keeps sim time going, stops with the node, and a
failure in it ends the node with that error instead of a silently frozen clock."""

import time

import pytest


@pytest.fixture
def world_sim():
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    from planar_batting_ros.nodes.world_sim import WorldSim

    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = WorldSim(context=context)
    try:
        yield node
    finally:
        node._stop.set()
        node.destroy_node()
        context.try_shutdown()


def _wait(predicate, timeout=10.0):
    deadline = time.monotonic() + timeout
    while not predicate() and time.monotonic() < deadline:
        time.sleep(0.01)
    return predicate()


def test_sim_time_advances_without_an_executor_and_stops_with_the_node(world_sim):
    assert _wait(lambda: world_sim.rig.time > 0.2)
    world_sim.close()
    stopped_at = world_sim.rig.time
    time.sleep(0.1)
    assert world_sim.rig.time == stopped_at and not world_sim._stepper.is_alive()


def test_a_failure_in_the_stepping_shuts_the_node_down_and_close_raises_it(world_sim):
    def broken(*args):
        raise ValueError("the rig broke")

    world_sim.rig.step = broken
    assert _wait(lambda: not world_sim.context.ok())
    with pytest.raises(ValueError, match="the rig broke"):
        world_sim.close()
