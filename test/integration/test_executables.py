"""Every node executable the package declares is where ``ros2 run`` looks, starts, joins the
ROS graph under its own name, and exits with code 0 on SIGINT.

The executables are read from the installed package metadata (setup.py's console_scripts), so a
new node is tested as soon as it is declared; a declared node whose module is missing fails.
"""

import os

import pytest
from ament_index_python.packages import get_package_prefix

from planar_batting_ros import launching

NODES = launching.node_executables()


def required_arguments(name, tmp_path):
    """What a node cannot start without: the recorder a bag directory of its own (not one in
    the working directory), replay a bag (looped, so that it runs until stopped)."""
    if name == 'recorder':
        return ['--ros-args', '-p', f'output:={tmp_path / "recorded"}']
    if name == 'replay':
        from planar_batting_ros.bag import BagWriter

        with BagWriter(tmp_path / 'bag') as bag:
            bag.add_topic('/replayed', 'std_msgs/msg/String')
            for k in range(2):  # 'k' as CDR: header, length 2, 'k', NUL
                bag.write('/replayed', b'\x00\x01\x00\x00\x02\x00\x00\x00k\x00', k * 10**9)
        return ['--ros-args', '-p', f'bag:={tmp_path / "bag"}', '-p', 'loop:=true']
    return []


def test_the_design_nodes_are_declared():
    assert {'world_sim', 'camera', 'estimator'} <= set(NODES)
    for name, target in NODES.items():
        assert target == f'planar_batting_ros.nodes.{name}:main', (name, target)


@pytest.mark.parametrize('name', sorted(NODES))
def test_executable_is_installed_for_ros2_run(name):
    path = os.path.join(get_package_prefix('planar_batting_ros'), 'lib', 'planar_batting_ros',
                        name)
    assert os.path.isfile(path) and os.access(path, os.X_OK), f'{path} is not executable'


@pytest.mark.parametrize('name', sorted(NODES))
def test_node_joins_graph_and_exits_cleanly_on_sigint(name, ros_graph, tmp_path):
    ros_graph.start_executable(name, required_arguments(name, tmp_path))
    ros_graph.wait_for_nodes([name], timeout=30)
    codes = ros_graph.stop(sigint_timeout=15)
    assert codes == {name: 0}, ros_graph.report()
