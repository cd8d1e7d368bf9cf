<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>delayed_arm_sim</name>
  <version>0.1.0</version>
  <description>
    Two-link robotic arm with unknown time-varying delays under command-filtered
    adaptive neural-network tracking control (Complexity, 2022), as ROS 2 Jazzy
    nodes on simulated time: plant, reference, controller, recorder, player.
  </description>
  <maintainer email="delayed-arm-sim@example.com">delayed_arm_sim maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- the compiled cores (delayed_arm_sim.core.jit) -->
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- The MCAP Python library (PyPI "mcap").  rosdistro's rosdep/python.yaml
       has no key for "mcap" itself; its key mcap-ros2-support installs the
       PyPI package of that name with pip, which depends on "mcap". -->
  <exec_depend>mcap-ros2-support</exec_depend>
  <!-- PyPI "foxglove-sdk" serves the live view (run/play with the foxglove
       option); rosdistro has no key for it, so
       it is not declared here: in a ROS workspace, `pip install foxglove-sdk`
       (the pip install of this package brings it).  Likewise PyPI "dask" and
       "distributed", for sweeps only: `pip install dask distributed`. -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <!-- PyPI "rosbags", an independent bag reader for the tests (a pip key of
       rosdistro's rosdep/python.yaml). -->
  <test_depend>python3-rosbags-pip</test_depend>
  <!-- PyPI "websockets" and "protobuf": the tests' own Foxglove client. -->
  <test_depend>python3-websockets</test_depend>
  <test_depend>python3-protobuf</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
