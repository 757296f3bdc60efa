"""Every message of planar_batting_msgs imports, and crosses DDS between two processes intact.

A real process (msg_echo.py) republishes what the test publishes; every field of every message
is set to a value that differs from its default, and the echo must equal what was sent.
"""

import sys
import time
from pathlib import Path

import planar_batting_msgs.msg as pbm
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosidl_parser.definition import (
    AbstractGenericString,
    AbstractNestedType,
    BasicType,
    NamespacedType,
)

TYPE_NAMES = ['ObjectState', 'CameraSegment', 'ParticleSet', 'Belief', 'BatPlan', 'WorldEvent',
              'PlannerStatus']
MSG_DIR = Path(__file__).resolve().parents[2] / 'msg_defs' / 'msg'
ECHO = Path(__file__).with_name('msg_echo.py')


def basic_value(type_name, k):
    """A non-default value of a rosidl basic type, varying with ``k``."""
    if type_name == 'boolean':
        return True
    if type_name in ('double', 'float'):
        return k + 0.25
    if type_name in ('char', 'octet', 'uint8', 'int8'):
        return k % 100 + 1
    return k % 1000 + 1


def slot_value(slot, current, k):
    if isinstance(slot, NamespacedType):
        return fill(current, k)
    if isinstance(slot, AbstractGenericString):
        return f'value {k}'
    if isinstance(slot, AbstractNestedType):
        size = getattr(slot, 'size', 3)
        return [slot_value(slot.value_type, None, k + i) for i in range(size)]
    if isinstance(slot, BasicType):
        return basic_value(slot.typename, k)
    raise TypeError(f'unhandled slot type {slot!r}')


def fill(msg, k=1):
    """Set every field of ``msg`` (recursively) to a non-default value; return ``msg``."""
    for i, (name, slot) in enumerate(zip(msg.get_fields_and_field_types(), msg.SLOT_TYPES)):
        setattr(msg, name, slot_value(slot, getattr(msg, name), 10 * k + i))
    return msg


def plain(value):
    """A message as nested dicts and lists, for comparison."""
    if hasattr(value, 'get_fields_and_field_types'):
        return {name: plain(getattr(value, name)) for name in value.get_fields_and_field_types()}
    if hasattr(value, '__len__') and not isinstance(value, (str, bytes)):
        return [plain(v) for v in value]
    return value


def test_every_design_message_is_defined():
    assert sorted(p.stem for p in MSG_DIR.glob('*.msg')) == sorted(TYPE_NAMES)
    for name in TYPE_NAMES:
        assert hasattr(pbm, name), f'planar_batting_msgs.msg.{name} does not import'
        assert 'header' in getattr(pbm, name).get_fields_and_field_types()


def test_constants():
    assert (pbm.BatPlan.MODE_HOLD, pbm.BatPlan.MODE_SINUSOID, pbm.BatPlan.MODE_STRIKE) == (0, 1, 2)
    kinds = [pbm.WorldEvent.KIND_IMPACT_BAT, pbm.WorldEvent.KIND_IMPACT_WALL,
             pbm.WorldEvent.KIND_GOAL_PASS, pbm.WorldEvent.KIND_DRAIN, pbm.WorldEvent.KIND_SERVE]
    assert kinds == [0, 1, 2, 3, 4]
    assert len(pbm.Belief().position_covariance) == 4


def numeric_fields_without_unit(path):
    """Numeric fields of a .msg file whose comment line above gives no unit in brackets."""
    missing, previous = [], ''
    for line in path.read_text().splitlines():
        line = line.strip()
        words = line.split()
        if line and not line.startswith('#') and '=' not in line and len(words) == 2:
            base = words[0].split('[')[0]
            numeric = base in ('float64', 'float32', 'uint8', 'uint32', 'int32', 'bool')
            if numeric and not ('[' in previous and ']' in previous):
                missing.append(words[1])
        previous = line
    return missing


@pytest.mark.parametrize('name', TYPE_NAMES)
def test_fields_document_their_unit(name):
    assert numeric_fields_without_unit(MSG_DIR / f'{name}.msg') == []


def test_round_trip_between_processes(ros_graph, rclpy_node):
    ros_graph.start('msg_echo', [sys.executable, ECHO, *TYPE_NAMES])
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    node = rclpy_node.node
    received = {name: [] for name in TYPE_NAMES}
    pubs, subs = {}, []
    for name in TYPE_NAMES:
        msg_type = getattr(pbm, name)
        pubs[name] = node.create_publisher(msg_type, f'roundtrip/in/{name}', qos)
        subs.append(node.create_subscription(msg_type, f'roundtrip/out/{name}',
                                             received[name].append, qos))

    def matched():
        ros_graph.raise_if_any_died()
        return (all(p.get_subscription_count() > 0 for p in pubs.values())
                and all(s.get_publisher_count() > 0 for s in subs))

    assert rclpy_node.spin_until(matched, timeout=30), ros_graph.report()
    sent = {}
    for k, name in enumerate(TYPE_NAMES):
        sent[name] = fill(getattr(pbm, name)(), k + 1)
        assert plain(sent[name]) != plain(getattr(pbm, name)())
    # Our reader seeing the echo's writer does not mean that writer has matched our reader
    # yet (discovery is per side; seen once: one type's echo lost): send again until echoed.
    deadline = time.monotonic() + 30
    while not all(received.values()) and time.monotonic() < deadline:
        for name in TYPE_NAMES:
            if not received[name]:
                pubs[name].publish(sent[name])
        rclpy_node.spin_until(lambda: all(received.values()), timeout=0.5)
    assert all(received.values()), (
        f'no echo for {[n for n, r in received.items() if not r]}\n{ros_graph.report()}')
    for name in TYPE_NAMES:
        assert plain(received[name][0]) == plain(sent[name]), name
    assert ros_graph.stop() == {'msg_echo': 0}
