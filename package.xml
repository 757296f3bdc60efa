<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>planar_batting_ros</name>
  <version>0.1.0</version>
  <description>Planar batting under shape, pose and impact uncertainty (Fu, Srinivasa, Pollard,
    Nabbe, ICRA 2007) as a graph of rclpy nodes: world simulator, camera, particle-filter
    estimator, planner, bat controller, MCAP recorder and replay; with a ROS-free core and a
    headless experiment runner.</description>
  <maintainer email="planar-batting@example.com">planar_batting_ros developers</maintainer>
  <license>BSD-3-Clause</license>

  <!-- Python dependencies are rosdep keys here; requirements.txt pins the same for the
       PyPI-wheels environment of the Makefile. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>rmw_implementation</exec_depend>
  <exec_depend>planar_batting_msgs</exec_depend>
  <!-- launch/planar_batting.launch.py (a real ROS install; not on PyPI, never installed here) -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-mcap</exec_depend>
  <exec_depend>python3-rosbags</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>ruff</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
