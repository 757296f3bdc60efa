"""Every node executable the package declares is where ``ros2 run`` looks, starts, joins the
ROS graph under its own name, and exits with code 0 on SIGINT.

The executables are read from the installed package metadata (setup.py's console_scripts), so a
new node is tested as soon as it is declared. A declared node whose module is not written yet is
skipped, with the reason in the test summary.
"""

import os

import pytest
from ament_index_python.packages import get_package_prefix

from planar_batting_ros import launching

NODES = launching.node_executables()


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
def test_node_joins_graph_and_exits_cleanly_on_sigint(name, ros_graph):
    if not launching.entry_module_exists(NODES[name]):
        pytest.skip(f'module of {NODES[name]} is not written yet')
    ros_graph.start_executable(name)
    ros_graph.wait_for_nodes([name], timeout=30)
    codes = ros_graph.stop(sigint_timeout=15)
    assert codes == {name: 0}, ros_graph.report()
