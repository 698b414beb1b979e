<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>handarm_ros</name>
  <version>0.1.0</version>
  <description>ROS 2 Jazzy node suite and offline toolkit for an anthropomorphic 7-DOF arm with a 5-finger, 6-mobility hand</description>
  <maintainer email="dev@handarm.local">handarm developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- numba (required: its compiled kernels are the one implementation of
       the kinematics and the inverse dynamics; Ubuntu's python3-numba is too
       old for numpy 2), rosbags, mcap and foxglove-sdk (the live view) are also run-time dependencies that
       rosdep cannot install: they come from PyPI (requirements.txt / setup.py
       install_requires). -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
