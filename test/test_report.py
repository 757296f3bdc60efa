"""``planar-batting report``: figures and a summary of a bag, also of one without world topics.

The bags are synthetic (a known flight, a belief 0.1 m off, known events), written with the bag
layer, so the summary's figures can be checked exactly.
"""

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from planar_batting_msgs.msg import Belief, ObjectState, ParticleSet, WorldEvent
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from planar_batting_ros import cli
from planar_batting_ros.bag import BagWriter

PNG = b"\x89PNG\r\n\x1a\n"
OFFSET = 0.1  # [m] the belief's error in x


def stamp(t):
    sec, nanosec = divmod(int(round(t * 1e9)), 10**9)
    return Time(sec=sec, nanosec=nanosec)


def state(t, dx=0.0):
    msg = ObjectState(shape_id=2, x=2.0 + t + dx, y=6.0 - 0.5 * t * t, phi=0.3 * t, in_play=True)
    msg.header.stamp = stamp(t)
    return msg


def write_run(path, world=True):
    """3 s: truth at 200 Hz, beliefs at 50 Hz, particles at 10 Hz, joint states, events."""
    rng = np.random.default_rng(0)
    with BagWriter(path) as bag:
        topics = {"/estimator/belief": Belief, "/estimator/particles": ParticleSet,
                  "/joint_states": JointState}
        if world:
            topics.update({"/world/object_state": ObjectState, "/world/events": WorldEvent})
        for name, kind in topics.items():
            bag.add_topic(name, f"{kind.__module__.split('.')[0]}/msg/{kind.__name__}")

        def write(topic, msg, t):
            bag.write(topic, serialize_message(msg), int(round(t * 1e9)))

        for k in range(601):
            t = k / 200
            joint = JointState(name=["bat_joint"], position=[0.1], velocity=[0.0])
            joint.header.stamp = stamp(t)
            write("/joint_states", joint, t)
            if world:
                write("/world/object_state", state(t), t)
            if k % 4 == 0:
                belief = Belief(best=state(t, OFFSET), mean=state(t, OFFSET),
                                entropy=2.0 - t / 3, shape_probability=[0.1] * 6 + [0.4],
                                effective_sample_size=50.0, particle_count=100)
                belief.header.stamp = stamp(t)
                write("/estimator/belief", belief, t)
            if k % 20 == 0:
                centre = state(t)
                particles = ParticleSet(x=list(centre.x + rng.normal(0, 0.2, 100)),
                                        y=list(centre.y + rng.normal(0, 0.2, 100)),
                                        weight=[0.01] * 100, shape_id=bytes(k % 7 for k in
                                                                           range(100)))
                particles.header.stamp = stamp(t)
                write("/estimator/particles", particles, t)
        if world:
            for t, kind in ((0.0, WorldEvent.KIND_SERVE), (1.0, WorldEvent.KIND_IMPACT_BAT),
                            (2.0, WorldEvent.KIND_IMPACT_WALL), (2.5, WorldEvent.KIND_GOAL_PASS)):
                event = WorldEvent(kind=kind, x=7.0, y=3.0,
                                   detail="delta=0.15" if kind == WorldEvent.KIND_GOAL_PASS
                                   else "")
                event.header.stamp = stamp(t)
                write("/world/events", event, t)
    return path


def test_report_of_a_simulated_run(tmp_path, capsys):
    run = write_run(tmp_path / "run")
    assert cli.main(["report", str(run), "--times", "0.5", "2.9"]) == 0
    out = tmp_path / "run_report"
    for name in ("trajectory.png", "entropy.png", "particles.png"):
        assert (out / name).read_bytes()[:8] == PNG, name
    summary = (out / "summary.txt").read_text()
    assert summary in capsys.readouterr().out.replace(f"summary: {out / 'summary.txt'}\n", "")
    assert "bat impacts 1, wall impacts 1, goal passes 1, drains 0, serves 1" in summary
    assert "goal passes per delta: 0.15: 1" in summary
    assert f"median {OFFSET:.3f}, p90 {OFFSET:.3f}" in summary
    assert "beliefs: 151 from 0.00 s to 3.00 s; entropy 2.00 -> 1.00 nat" in summary
    # The truth is shape 2 throughout, the belief's most likely shape 6.
    assert ("final shape posterior: most likely rounded_triangle (p = 0.40); true shape "
            "ellipse_0.75x0.33 (p = 0.10)") in summary
    assert "no world topics" not in summary


def test_report_of_a_log_without_world_topics(tmp_path):
    run = write_run(tmp_path / "hardware", world=False)
    assert cli.main(["report", str(run), "--out", str(tmp_path / "out")]) == 0
    summary = (tmp_path / "out" / "summary.txt").read_text()
    assert "no world topics (a hardware log)" in summary
    assert "position error" not in summary and "events:" not in summary
    for name in ("trajectory.png", "entropy.png", "particles.png"):
        assert (tmp_path / "out" / name).read_bytes()[:8] == PNG, name


@pytest.mark.parametrize("make", [lambda p: p / "missing",
                                  lambda p: (p / "notes.txt").write_text("x") and p / "notes.txt"])
def test_report_of_no_bag_is_one_line_and_exit_2(tmp_path, capsys, make):
    assert cli.main(["report", str(make(tmp_path))]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("planar-batting report: error:")
